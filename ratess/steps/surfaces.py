"""Step sizes for rational Bézier surfaces: Section 4 of Zheng & Sederberg (1998).

A patch ``S`` of degree ``(n, m)`` is homogeneous, ``S_ij = (w_ij P_ij, w_ij)``, over the
unit square.  Theorem 4 of the paper: the rational surface ``r = R / w`` deviates by at
most ``eps`` from the fractional-linear triangle ``L`` that interpolates it at the
vertices of the right triangle with legs ``(du, dv)`` when

    D_uu du^2 + 2 D_uv du dv + D_vv dv^2 <= 8 eps w_min                        (31)

where ``w_min <= inf w`` and each ``D`` bounds ``N(second partial)`` over the patch, for the
norm ``N(R, w) = |R| + k |w|`` on homogeneous vectors with ``k = r - eps`` (eq. 32);
``r >= sup |r(u, v)|``.  With ``eps`` against ``r`` there are three cases, named as in
:mod:`ratess.steps.curves`:

* ``"eps<r"``: ``k = r - eps > 0``;
* ``"r<=eps<2r"``: ``k = 0`` (only ``|R''|`` counts);
* ``"2r<=eps"``: every triangle is within ``eps`` (``|r - L| <= |r| + |L| <= 2r``), all
  ``D`` are 0 and the steps are 1 (rule ``"flat"``).

The right-hand side ``8 eps w_min`` is called ``scale`` here; :mod:`ratess.steps.triangles`
certifies *any* parameter triangle against the same ``(D_uu, D_uv, D_vv, scale)``, and
:meth:`SurfaceBounds.in_face_params` expresses them in face parameters.  The derivation of
everything (including the weight-point and translation variants and Cheng's bound) is in
``docs/bounds.md``.

Methods (:data:`SURFACE_METHODS`):

* ``"new"``: eq. (33): the ``D`` are the largest ``N`` over the control nets of the
  homogeneous second partials (:func:`ratess.bezier.surface_second_nets`), ``r`` the
  largest ``|P_ij|``, ``w_min`` the smallest ``w_ij``;
* ``"new-w"``: the nets replaced by their tensor-product weight points (end rows/columns
  and midpoints of adjacent coefficients, in each direction): :func:`weight_point_net`;
* ``"new-t"``: the control points first translated by the centre of their axis-aligned
  box (``center``); ``r`` is then the largest ``|P_ij - center|``;
* ``"new-tw"``: both;
* ``"cheng"``: Cheng (1992): the homogeneous surface as a polynomial one in ``d+1``
  dimensions, Euclidean norms of its second-difference nets, and the tolerance
  ``eps_H`` of eq. (4) (``scale = 8 eps_H``; ``k`` is ``None`` since ``N`` is the
  Euclidean norm of ``(R, w)``; the cases are those of eq. (4), :data:`CHENG_CASES`,
  computed by :func:`ratess.steps.curves.cheng_eps_h`).

:func:`surface_step` turns the bounds into ``(du, dv)`` by the rules after Theorem 4
(:data:`SURFACE_RULES`) and, for ``method="best"``, returns whichever of the four proven
"new" variants predicts the fewest grid triangles.
"""
from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, replace
from fractions import Fraction

import numpy as np

from ..bezier import _hodograph, as_surface, surface_second_nets
from ..errors import InvalidInputError
from .curves import cheng_eps_h

__all__ = [
    "COMPILED",
    "CHENG_CASES",
    "SURFACE_CASES",
    "SURFACE_METHODS",
    "SURFACE_RULES",
    "SurfaceBounds",
    "SurfaceStep",
    "step_from_bounds",
    "surface_bounds",
    "surface_bounds_many",
    "surface_step",
    "surface_steps_many",
    "weight_point_net",
]

try:  # the compiled loop of surface_bounds_many, built at install with a C compiler (setup.py)
    from ._csurfaces import max_rows as _compiled_max_rows, surface_bounds as _compiled_bounds
    from ._csurfaces import round_into_31 as _compiled_round
    _COMPILED_ROWS = _compiled_max_rows()
except ImportError:  # pragma: no cover - exercised where the extension is not built
    _compiled_bounds = None
    _compiled_round = None
    _COMPILED_ROWS = 0

#: Whether :func:`surface_bounds_many` runs the compiled loop (``ratess.steps._csurfaces``).
COMPILED = _compiled_bounds is not None

SURFACE_METHODS = ("cheng", "new", "new-w", "new-t", "new-tw")
"""The proven bounds :func:`surface_bounds` computes (``surface_step`` also takes ``"best"``)."""

BEST_CANDIDATES = ("new", "new-w", "new-t", "new-tw")
"""The methods ``method="best"`` compares (each is a proven bound; ties go to the first)."""

SURFACE_CASES = ("eps<r", "r<=eps<2r", "2r<=eps")
"""``eps`` against ``r``: which line of eq. (32) applies (the ``new`` methods)."""

CHENG_CASES = ("eps<=r", "r<eps<=2r", "2r<eps")
"""The lines of eq. (4) (``"cheng"``; as in :func:`ratess.steps.curves.cheng_eps_h`)."""

SURFACE_RULES = ("flat", "D_uu=D_vv=0", "D_uu=0", "D_vv=0", "ratio", "ratio-capped")
"""Which rule chose ``(du, dv)`` in :func:`step_from_bounds`:

* ``"flat"``: all ``D`` are 0 (``2r <= eps``, or a plane): ``du = dv = 1``;
* ``"D_uu=D_vv=0"``, ``D_uv > 0``: ``du = dv = sqrt(scale / (2 D_uv))`` (the paper's
  ``sqrt(4 eps w / D_uv)``);
* ``"D_uu=0"``: ``du = 1`` and ``dv`` solves (31) with equality (the paper's closed form);
* ``"D_vv=0"``: ``dv = 1`` and ``du`` solves (31);
* ``"ratio"``: ``du / dv = sqrt(D_vv / D_uu)`` and (31) with equality;
* ``"ratio-capped"``: the ratio rule gave a step above 1; that step is set to 1 and the
  other one re-solved from (31) with equality (it only grows).

Every step is finally capped at 1.
"""


# ----------------------------------------------------------------------------------------
# results
# ----------------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class SurfaceBounds:
    """The data of Theorem 4 for one patch: ``(31)`` reads
    ``D_uu du^2 + 2 D_uv |du dv| + D_vv dv^2 <= scale``.

    * ``method``: one of :data:`SURFACE_METHODS`;
    * ``eps``: the tolerance;
    * ``D_uu, D_uv, D_vv``: upper bounds of ``N(S_uu), N(S_uv), N(S_vv)`` over the patch
      (eq. 27/32 with ``k``, from the control nets, eq. 33, or their weight points); all 0
      in the flat case (``"2r<=eps"``, Cheng ``"2r<eps"``);
    * ``r``: the radius used, ``>= sup |r(u, v) - center|`` (largest ``|P_ij - center|``);
    * ``w_min``: the smallest control weight, a lower bound of ``inf w``;
    * ``k``: the weight factor of the norm ``N(R, w) = |R| + k |w|``: ``r - eps`` in the
      case ``"eps<r"``, 0 otherwise; ``None`` for ``"cheng"``, whose ``N`` is the
      Euclidean norm of ``(R, w)``;
    * ``case``: one of :data:`SURFACE_CASES` (``"cheng"``: :data:`CHENG_CASES`, the lines
      of eq. (4));
    * ``center``: ``(d,)`` the translation subtracted from the control points (zeros
      unless the method has ``-t``);
    * ``scale``: the right-hand side, ``8 eps w_min`` (Cheng: ``8 eps_H``; in the flat case,
      where eq. (4) has ``eps_H = +infinity``, ``8 eps w_min``: with all ``D`` zero any
      positive value certifies everything);
    * ``u_range, v_range``: ``None`` while the ``D`` are in patch parameters (the unit
      square); the face-parameter intervals of the patch after :meth:`in_face_params`.
    """

    method: str
    eps: float
    D_uu: float
    D_uv: float
    D_vv: float
    r: float
    w_min: float
    k: float | None
    case: str
    center: np.ndarray
    scale: float
    u_range: tuple[float, float] | None = None
    v_range: tuple[float, float] | None = None

    @property
    def D(self) -> np.ndarray:
        """``(3,)``: ``(D_uu, D_uv, D_vv)``, the layout :func:`ratess.steps.triangles.triangle_ratio` takes."""
        return np.array([self.D_uu, self.D_uv, self.D_vv], dtype=np.float64)

    @property
    def in_patch_params(self) -> bool:
        """True while the ``D`` refer to the patch's own parameters in [0, 1]^2."""
        return self.u_range is None

    def in_face_params(self, u_range, v_range) -> "SurfaceBounds":
        """The same bounds in face parameters ``(U, V)``.

        The patch covers ``u_range x v_range`` of the face and its Bézier parameters are
        ``u = to_local(U, *u_range)``, ``v = to_local(V, *v_range)``
        (:func:`ratess.brep.to_local`), so by the chain rule
        ``S_UU = S_uu / (dU)^2``, ``S_UV = S_uv / (dU dV)``, ``S_VV = S_vv / (dV)^2`` with
        ``dU = U1 - U0``, ``dV = V1 - V0``.  The returned bounds have
        ``D_uu / dU^2, D_uv / |dU dV|, D_vv / dV^2`` and the same ``scale``: a triangle in
        face parameters gets exactly the certificate of its image in patch parameters
        (the quadratic form ``q`` of ``docs/bounds.md`` takes the same value on a face
        displacement and on its patch image).  Every other field is unchanged;
        ``u_range``/``v_range`` record the intervals.

        ``u_range, v_range``: pairs of finite floats with distinct ends.  Raises
        :class:`InvalidInputError` on bad ranges or when the bounds are already in face
        parameters.
        """
        if not self.in_patch_params:
            raise InvalidInputError("these bounds are already in face parameters")
        u0, u1 = _as_range(u_range, "u_range")
        v0, v1 = _as_range(v_range, "v_range")
        # derivative of the affine map to_local(., lo, hi), i.e. 1 / (hi - lo)
        su = 1.0 / abs(u1 - u0)
        sv = 1.0 / abs(v1 - v0)
        return replace(
            self,
            D_uu=self.D_uu * su * su,
            D_uv=self.D_uv * su * sv,
            D_vv=self.D_vv * sv * sv,
            u_range=(u0, u1),
            v_range=(v0, v1),
        )


@dataclass(frozen=True, eq=False)
class SurfaceStep:
    """Steps ``(du, dv)`` in patch parameters, each in (0, 1], satisfying (31) exactly
    (checked in rational arithmetic on the stored floats).

    ``bounds``: the :class:`SurfaceBounds` they come from; ``rule``: one of
    :data:`SURFACE_RULES`; ``method``: the method of ``bounds`` (for ``"best"``: the
    winner).
    """

    du: float
    dv: float
    bounds: SurfaceBounds
    rule: str

    @property
    def method(self) -> str:
        return self.bounds.method

    @property
    def cells(self) -> tuple[int, int]:
        """``(ceil(1/du), ceil(1/dv))``: grid cells of the unit square in u and v."""
        return math.ceil(1.0 / self.du), math.ceil(1.0 / self.dv)

    @property
    def grid_triangles(self) -> int:
        """Predicted triangles of the uniform grid, ``2 ceil(1/du) ceil(1/dv)``."""
        nu, nv = self.cells
        return 2 * nu * nv


# ----------------------------------------------------------------------------------------
# validation
# ----------------------------------------------------------------------------------------

def _as_eps(eps) -> float:
    if isinstance(eps, (bool, np.bool_)) or not isinstance(eps, numbers.Real):
        raise InvalidInputError(f"eps must be a real number; got {eps!r}")
    e = float(eps)
    if not math.isfinite(e) or e <= 0.0:
        raise InvalidInputError(f"eps must be finite and > 0; got {eps!r}")
    return e


def _as_method(method, allowed: tuple[str, ...]) -> str:
    if not isinstance(method, str) or method not in allowed:
        raise InvalidInputError(f"unknown method {method!r}; expected one of {allowed}")
    return method


def _as_range(rng, what: str) -> tuple[float, float]:
    try:
        lo, hi = rng
    except (TypeError, ValueError):
        raise InvalidInputError(f"{what} must be a pair (lo, hi); got {rng!r}") from None
    out = []
    for x in (lo, hi):
        if isinstance(x, (bool, np.bool_)) or not isinstance(x, numbers.Real) or not math.isfinite(float(x)):
            raise InvalidInputError(f"{what} must hold two finite numbers; got {rng!r}")
        out.append(float(x))
    if out[0] == out[1]:
        raise InvalidInputError(f"{what} must have distinct ends; got {rng!r}")
    return out[0], out[1]


# ----------------------------------------------------------------------------------------
# control-net bounds
# ----------------------------------------------------------------------------------------

def _weight_points_1d(H: np.ndarray, axis: int) -> np.ndarray:
    """Farin's weight points of a Bézier net along ``axis``: the two end coefficients and
    the midpoints of adjacent ones, ``p + 1 -> p + 2`` entries (``p = 0`` keeps the single
    coefficient twice; an empty axis stays empty)."""
    if H.shape[axis] == 0:
        return H.copy()
    first = np.take(H, [0], axis=axis)
    last = np.take(H, [-1], axis=axis)
    a = np.take(H, np.arange(H.shape[axis] - 1), axis=axis)
    b = np.take(H, np.arange(1, H.shape[axis]), axis=axis)
    return np.concatenate([first, 0.5 * (a + b), last], axis=axis)


def weight_point_net(H) -> np.ndarray:
    """Tensor-product weight points of a Bézier net.

    ``H``: ``(p+1, q+1, ...)`` Bernstein coefficients over the unit square (trailing axes
    ride along).  Returns ``(p+2, q+2, ...)`` (a zero-size axis stays zero-size): in each
    direction the end rows/columns and the midpoints of adjacent coefficients.  The
    polynomial lies in the convex hull of these points (``docs/bounds.md``, section 6), so
    every convex function (a norm) of it is bounded by its maximum over them.
    """
    H = np.asarray(H, dtype=np.float64)
    if H.ndim < 2:
        raise InvalidInputError(f"a surface net needs two parameter axes; got shape {H.shape}")
    return _weight_points_1d(_weight_points_1d(H, 0), 1)


def _max_norm(H: np.ndarray, k: float | None) -> float:
    """``max_ij N(H_ij)`` over a homogeneous net ``(.., .., d+1)``, 0 for an empty net.
    ``k = None``: the Euclidean norm of the whole vector (Cheng); else ``|R| + k |w|``."""
    if H.size == 0:
        return 0.0
    if k is None:
        vals = np.linalg.norm(H, axis=-1)
    else:
        vals = np.linalg.norm(H[..., :-1], axis=-1) + k * np.abs(H[..., -1])
    return float(vals.max())


def _case(eps: float, r: float) -> str:
    if eps < r:
        return "eps<r"
    if eps < 2.0 * r:
        return "r<=eps<2r"
    return "2r<=eps"


def surface_bounds(S, eps, method: str) -> SurfaceBounds:
    """The bounds of Theorem 4 for the patch ``S`` with tolerance ``eps``.

    ``S``: ``(n+1, m+1, d+1)`` homogeneous net (validated by
    :func:`ratess.bezier.as_surface`); ``eps``: finite float > 0; ``method``: one of
    :data:`SURFACE_METHODS` (see the module docstring).  Returns a
    :class:`SurfaceBounds` in patch parameters.  Raises :class:`InvalidInputError` on
    bad arguments.
    """
    S = as_surface(S)
    eps = _as_eps(eps)
    method = _as_method(method, SURFACE_METHODS)
    d = S.shape[-1] - 1
    w = S[..., -1]
    w_min = float(w.min())
    P = S[..., :-1] / w[..., None]
    if method in ("new-t", "new-tw"):
        pts = P.reshape(-1, d)
        center = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
        S = S.copy()
        S[..., :-1] = S[..., :-1] - w[..., None] * center
        P = P - center
    else:
        center = np.zeros(d)
    center.setflags(write=False)
    r = float(np.linalg.norm(P, axis=-1).max())

    if method == "cheng":
        # eq. (4), with its own case boundaries (shared with ratess.steps.curves)
        k = None
        eps_h, case = cheng_eps_h(r, w_min, eps)
        flat = eps_h is None
        # +infinity in the flat case: the D are 0 there and any finite scale will do
        scale = 8.0 * (w_min * eps if flat else eps_h)
    else:
        case = _case(eps, r)
        flat = case == "2r<=eps"
        k = r - eps if case == "eps<r" else 0.0
        scale = 8.0 * eps * w_min

    if flat:
        D = (0.0, 0.0, 0.0)
    else:
        nets = surface_second_nets(S)
        if method in ("new-w", "new-tw"):
            nets = tuple(weight_point_net(H) for H in nets)
        D = tuple(_max_norm(H, k) for H in nets)
    return SurfaceBounds(
        method=method,
        eps=eps,
        D_uu=D[0],
        D_uv=D[1],
        D_vv=D[2],
        r=r,
        w_min=w_min,
        k=k,
        case=case,
        center=center,
        scale=scale,
    )


# ----------------------------------------------------------------------------------------
# steps
# ----------------------------------------------------------------------------------------

def _lhs31_exact(Duu: float, Duv: float, Dvv: float, du: float, dv: float) -> Fraction:
    """The left side of (31) in exact rational arithmetic on the given floats."""
    fu, fv = Fraction(du), Fraction(dv)
    return Fraction(Duu) * fu * fu + 2 * Fraction(Duv) * fu * fv + Fraction(Dvv) * fv * fv


def _solve_other(Daa: float, Dab: float, Dbb: float, scale: float, a: float) -> float:
    """Given one step ``a``, the other step ``b`` with ``Daa a^2 + 2 Dab a b + Dbb b^2 = scale``
    (``Daa a^2 < scale``), in the cancellation-free form
    ``b = (scale - Daa a^2) / (sqrt((Dab a)^2 + Dbb (scale - Daa a^2)) + Dab a)``."""
    rest = scale - Daa * a * a
    return rest / (math.sqrt((Dab * a) ** 2 + Dbb * rest) + Dab * a)


def _rule_steps(Duu: float, Duv: float, Dvv: float, scale: float) -> tuple[float, float, str]:
    if Duu == 0.0 and Duv == 0.0 and Dvv == 0.0:
        return 1.0, 1.0, "flat"
    if Duu == 0.0 and Dvv == 0.0:
        s = math.sqrt(scale / (2.0 * Duv))
        return min(s, 1.0), min(s, 1.0), "D_uu=D_vv=0"
    if Duu == 0.0:
        return 1.0, min(_solve_other(0.0, Duv, Dvv, scale, 1.0), 1.0), "D_uu=0"
    if Dvv == 0.0:
        return min(_solve_other(0.0, Duv, Duu, scale, 1.0), 1.0), 1.0, "D_vv=0"
    g = math.sqrt(Duu) * math.sqrt(Dvv)
    den = 2.0 * (Duu * Dvv + Duv * g)
    du = math.sqrt(scale * Dvv / den)
    dv = math.sqrt(scale * Duu / den)
    if du <= 1.0 and dv <= 1.0:
        return du, dv, "ratio"
    if du > 1.0:  # du/dv is fixed, so at most one re-solve is needed before the final caps
        return 1.0, min(_solve_other(Duu, Duv, Dvv, scale, 1.0), 1.0), "ratio-capped"
    return min(_solve_other(Dvv, Duv, Duu, scale, 1.0), 1.0), 1.0, "ratio-capped"


def step_from_bounds(bounds: SurfaceBounds) -> SurfaceStep:
    """``(du, dv)`` from the bounds by the rules after Theorem 4 (:data:`SURFACE_RULES`).

    ``bounds`` must be in patch parameters.  The returned steps are in (0, 1] and satisfy
    (31), ``D_uu du^2 + 2 D_uv du dv + D_vv dv^2 <= scale``, exactly for the stored floats
    (checked in rational arithmetic; a solved step that misses by rounding is moved down
    by one ulp at a time, a step set to 1 by the rule is left alone).
    """
    if not isinstance(bounds, SurfaceBounds):
        raise InvalidInputError(f"bounds must be a SurfaceBounds; got {type(bounds).__name__}")
    if not bounds.in_patch_params:
        raise InvalidInputError("steps are in patch parameters; pass bounds before in_face_params")
    Duu, Duv, Dvv, scale = bounds.D_uu, bounds.D_uv, bounds.D_vv, bounds.scale
    du, dv, rule = _rule_steps(Duu, Duv, Dvv, scale)
    target = Fraction(scale)
    # only the solved steps move (a step the rule set to 1 stays 1 unless both are 1)
    move_u, move_v = (du < 1.0 or dv == 1.0), (dv < 1.0 or du == 1.0)
    for _ in range(256):
        if _lhs31_exact(Duu, Duv, Dvv, du, dv) <= target:
            break
        if move_u:
            du = float(np.nextafter(du, 0.0))
        if move_v:
            dv = float(np.nextafter(dv, 0.0))
    else:  # pragma: no cover - a few ulps always suffice
        raise ArithmeticError("could not round the steps into (31)")
    if not (du > 0.0 and dv > 0.0):
        # only when scale underflows against the D (absurd inputs): no step is provable
        raise InvalidInputError(
            f"the bounds admit no positive step (D = {bounds.D.tolist()}, scale = {scale!r})"
        )
    return SurfaceStep(du=du, dv=dv, bounds=bounds, rule=rule)


def surface_step(S, eps, method: str = "best") -> SurfaceStep:
    """Parameter steps ``(du, dv)`` for the patch ``S`` within tolerance ``eps``.

    ``S``: ``(n+1, m+1, d+1)`` homogeneous net; ``eps``: finite float > 0; ``method``: one
    of :data:`SURFACE_METHODS` or ``"best"``, which computes ``new``, ``new-w``,
    ``new-t`` and ``new-tw`` (each a proven bound) and returns the one with the fewest
    predicted grid triangles ``2 ceil(1/du) ceil(1/dv)`` (ties: first in that order).
    Every right triangle with legs ``(du', dv')``, ``0 < du' <= du``, ``0 < dv' <= dv``,
    inside the unit square (either half of a grid cell) is then within ``eps`` of the
    surface (Theorem 4).  Raises :class:`InvalidInputError` on bad arguments.
    """
    S = as_surface(S)
    eps = _as_eps(eps)
    method = _as_method(method, SURFACE_METHODS + ("best",))
    if method != "best":
        return step_from_bounds(surface_bounds(S, eps, method))
    best = None
    for m in BEST_CANDIDATES:
        st = step_from_bounds(surface_bounds(S, eps, m))
        if best is None or st.grid_triangles < best.grid_triangles:
            best = st
    return best


# ----------------------------------------------------------------------------------------
# many patches at once
# ----------------------------------------------------------------------------------------

def surface_bounds_many(S, eps, method: str) -> dict:
    """:func:`surface_bounds` of ``K`` patches of one degree at once (the ``new``
    methods), with the same arithmetic, vectorized over the patches.

    ``S``: ``(K, n+1, m+1, d+1)``; ``eps``: float > 0 or ``(K,)``; ``method``: one of
    ``BEST_CANDIDATES``.  Returns a dict of arrays: ``D (K, 3)``, ``scale (K,)``,
    ``r (K,)``, ``w_min (K,)``, ``k (K,)``, ``flat (K,)`` bool, ``center (K, d)``.
    Every row equals the corresponding fields of ``surface_bounds(S[i], eps, method)``.
    """
    S = np.asarray(S, dtype=np.float64)
    if S.ndim != 4 or S.shape[-1] < 2:
        raise InvalidInputError(f"S must have shape (K, n+1, m+1, d+1); got {S.shape}")
    if not np.isfinite(S).all() or not (S[..., -1] > 0).all():
        raise InvalidInputError("S must be finite with positive weights")
    method = _as_method(method, BEST_CANDIDATES)
    K = S.shape[0]
    d = S.shape[-1] - 1
    eps = np.broadcast_to(np.asarray(eps, dtype=np.float64), (K,))
    if not np.isfinite(eps).all() or (eps <= 0).any():
        raise InvalidInputError("eps must be finite and > 0")
    if (_compiled_bounds is not None and S.shape[1] <= _COMPILED_ROWS and S.shape[2] <= _COMPILED_ROWS
            and d <= 3 and K):
        return _surface_bounds_compiled(S, eps, method)
    return _surface_bounds_numpy(S, eps, method)


def _surface_bounds_compiled(S: np.ndarray, eps: np.ndarray, method: str) -> dict:
    """:func:`surface_bounds_many` by the compiled loop (``ratess.steps._csurfaces``) on
    validated inputs: the same fields, bit for bit."""
    K = S.shape[0]
    d = S.shape[-1] - 1
    D = np.empty((K, 3))
    scale, r, w_min, k = np.empty(K), np.empty(K), np.empty(K), np.empty(K)
    flat = np.empty(K, dtype=np.uint8)
    center = np.empty((K, d))
    _compiled_bounds(np.ascontiguousarray(S), np.ascontiguousarray(eps), int(method in ("new-t", "new-tw")),
                     int(method in ("new-w", "new-tw")), D, scale, r, w_min, k, flat, center)
    return {"D": D, "scale": scale, "r": r, "w_min": w_min, "k": k, "flat": flat.view(bool), "center": center}


def _surface_bounds_numpy(S: np.ndarray, eps: np.ndarray, method: str) -> dict:
    """:func:`surface_bounds_many` in numpy on validated inputs (``S (K, n+1, m+1, d+1)``,
    ``eps (K,)``): the reference of the compiled loop and its fallback."""
    K = S.shape[0]
    d = S.shape[-1] - 1
    w = S[..., -1]
    w_min = w.reshape(K, -1).min(axis=1)
    P = S[..., :-1] / w[..., None]
    if method in ("new-t", "new-tw"):
        pts = P.reshape(K, -1, d)
        center = 0.5 * (pts.min(axis=1) + pts.max(axis=1))
        S = S.copy()
        S[..., :-1] = S[..., :-1] - w[..., None] * center[:, None, None, :]
        P = P - center[:, None, None, :]
    else:
        center = np.zeros((K, d))
    r = np.sqrt((P * P).sum(axis=-1)).reshape(K, -1).max(axis=1)  # np.linalg.norm(P, axis=-1)
    flat = ~(eps < 2.0 * r)
    k = np.where(eps < r, r - eps, 0.0)
    scale = 8.0 * eps * w_min
    nets = (
        _hodograph(S, 2, axis=1),
        _hodograph(_hodograph(S, 1, axis=1), 1, axis=2),
        _hodograph(S, 2, axis=2),
    )
    D = np.zeros((K, 3))
    for j, H in enumerate(nets):
        if H.size == 0:
            continue
        if method in ("new-w", "new-tw"):
            H = _weight_points_1d(_weight_points_1d(H, 1), 2)
        HR = H[..., :-1]
        vals = np.sqrt((HR * HR).sum(axis=-1)) + k[:, None, None] * np.abs(H[..., -1])  # norm(HR, axis=-1) + ...
        D[:, j] = vals.reshape(K, -1).max(axis=1)
    D[flat] = 0.0
    return {"D": D, "scale": scale, "r": r, "w_min": w_min, "k": k, "flat": flat, "center": center}


def _round_into_31(D: np.ndarray, scale: np.ndarray, du: np.ndarray, dv: np.ndarray):
    """The ulp-stepping of :func:`step_from_bounds`, vectorized: the solved steps move down
    one ulp at a time until (31) holds exactly.  The float left side decides where it is
    conclusive (margin :data:`_LHS_SAFE`); where it is not (the rule solves (31) with
    equality, so that is the common case) the steps keep moving down for up to
    :data:`_FLOAT_ULPS` ulps until the float test is conclusive, and only then is exact
    rational arithmetic used.  The steps may therefore end up to that many ulps below
    :func:`step_from_bounds`'s (both satisfy (31) exactly).  Returns ``(du, dv, ok)``;
    ``ok`` False where 256 steps did not suffice or a step is not positive (the caller
    falls back to the scalar path).  The float steps run in the compiled loop
    (``ratess.steps._csurfaces.round_into_31``) when it is built, the few exact
    decisions here; else :func:`_round_into_31_numpy`, the reference."""
    if _compiled_round is None:
        return _round_into_31_numpy(D, scale, du, dv)
    move_u = (du < 1.0) | (dv == 1.0)
    move_v = (dv < 1.0) | (du == 1.0)
    du = np.array(du, dtype=np.float64)
    dv = np.array(dv, dtype=np.float64)
    K = len(du)
    status = np.empty(K, dtype=np.uint8)
    at = np.empty(K, dtype=np.int64)
    D = np.ascontiguousarray(D, dtype=np.float64)
    scale = np.ascontiguousarray(scale, dtype=np.float64)
    _compiled_round(D, scale, du, dv, move_u.astype(np.uint8), move_v.astype(np.uint8), status, at,
                    _LHS_SAFE, _FLOAT_ULPS, _MAX_ULP_STEPS)
    for k in np.nonzero(status == 1)[0].tolist():
        # the float test was inconclusive at step at[k] >= _FLOAT_ULPS: from there on as
        # the numpy loop does it, for this patch alone
        Dk, st = D[k], float(scale[k])
        u, v = du[k], dv[k]
        status[k] = 2
        for it in range(int(at[k]), _MAX_ULP_STEPS):
            lhs = Dk[0] * u * u + 2.0 * Dk[1] * u * v + Dk[2] * v * v
            good = lhs * _LHS_SAFE <= st
            if not good and lhs <= st * _LHS_SAFE:  # (it >= _FLOAT_ULPS here)
                good = _lhs31_exact(Dk[0], Dk[1], Dk[2], u, v) <= Fraction(st)
            if good:
                status[k] = 0
                break
            if move_u[k]:
                u = np.nextafter(u, 0.0)
            if move_v[k]:
                v = np.nextafter(v, 0.0)
        du[k], dv[k] = u, v
    ok = (du > 0.0) & (dv > 0.0) & (status == 0)
    return du, dv, ok


def _round_into_31_numpy(D: np.ndarray, scale: np.ndarray, du: np.ndarray, dv: np.ndarray):
    """:func:`_round_into_31` in numpy: the reference of the compiled loop and its
    fallback."""
    du, dv = du.copy(), dv.copy()
    move_u = (du < 1.0) | (dv == 1.0)
    move_v = (dv < 1.0) | (du == 1.0)
    todo = np.arange(len(du))
    for it in range(_MAX_ULP_STEPS):
        if not len(todo):
            break
        Dt, st, u, v = D[todo], scale[todo], du[todo], dv[todo]
        lhs = Dt[:, 0] * u * u + 2.0 * Dt[:, 1] * u * v + Dt[:, 2] * v * v
        good = lhs * _LHS_SAFE <= st
        unsure = np.nonzero(~good & (lhs <= st * _LHS_SAFE))[0]
        for j in (unsure if it >= _FLOAT_ULPS else ()):
            good[j] = _lhs31_exact(Dt[j, 0], Dt[j, 1], Dt[j, 2], u[j], v[j]) <= Fraction(st[j])
        todo = todo[~good]
        mu, mv = todo[move_u[todo]], todo[move_v[todo]]
        du[mu] = np.nextafter(du[mu], 0.0)
        dv[mv] = np.nextafter(dv[mv], 0.0)
    ok = (du > 0.0) & (dv > 0.0)
    ok[todo] = False
    return du, dv, ok


# a float evaluation of the left side of (31) (five products, two sums of non-negative
# terms) is within 8 units of rounding of the exact value: passing with this margin
# implies the exact rational check of step_from_bounds passes (it would not move a step)
_LHS_SAFE = 1.0 + 16.0 * np.finfo(np.float64).eps
# ulps the steps may move down on the float test alone before exact arithmetic decides
_FLOAT_ULPS = 24
# ulp steps tried before the vectorized path gives a patch up to the scalar one
_MAX_ULP_STEPS = 256


def _rule_steps_many(D: np.ndarray, scale: np.ndarray):
    """:func:`_rule_steps` vectorized: ``D (K, 3)``, ``scale (K,)`` -> ``du, dv (K,)``."""
    Duu, Duv, Dvv = D[:, 0], D[:, 1], D[:, 2]
    du = np.ones(len(scale))
    dv = np.ones(len(scale))
    with np.errstate(divide="ignore", invalid="ignore"):
        z_uu, z_vv, z_uv = Duu == 0.0, Dvv == 0.0, Duv == 0.0
        both = z_uu & z_vv & ~z_uv
        sq = np.sqrt(scale / (2.0 * Duv))
        du = np.where(both, np.minimum(sq, 1.0), du)
        dv = np.where(both, np.minimum(sq, 1.0), dv)

        def solve_other(Daa, Dab, Dbb, a):
            rest = scale - Daa * a * a
            return rest / (np.sqrt((Dab * a) ** 2 + Dbb * rest) + Dab * a)

        only_u = z_uu & ~z_vv
        dv = np.where(only_u, np.minimum(solve_other(0.0, Duv, Dvv, 1.0), 1.0), dv)
        only_v = z_vv & ~z_uu
        du = np.where(only_v, np.minimum(solve_other(0.0, Duv, Duu, 1.0), 1.0), du)
        gen = ~z_uu & ~z_vv
        g = np.sqrt(Duu) * np.sqrt(Dvv)
        den = 2.0 * (Duu * Dvv + Duv * g)
        ru = np.sqrt(scale * Dvv / den)
        rv = np.sqrt(scale * Duu / den)
        fine = (ru <= 1.0) & (rv <= 1.0)
        capu = ru > 1.0
        gu = np.where(fine, ru, np.where(capu, 1.0, np.minimum(solve_other(Dvv, Duv, Duu, 1.0), 1.0)))
        gv = np.where(fine, rv, np.where(capu, np.minimum(solve_other(Duu, Duv, Dvv, 1.0), 1.0), 1.0))
        du = np.where(gen, gu, du)
        dv = np.where(gen, gv, dv)
    return du, dv


def surface_steps_many(S, eps, method: str = "best"):
    """:func:`surface_step` of ``K`` patches of one degree at once.

    ``S``: ``(K, n+1, m+1, d+1)``; ``eps``: float > 0 or ``(K,)``; ``method``: ``"best"`` or one of
    ``BEST_CANDIDATES``.  Returns ``(du (K,), dv (K,), methods (K,) list of str, D (K, 3),
    scale (K,))``: per patch the steps, the winning method and its bounds, equal to
    ``surface_step(S[i], eps, method)`` (steps, method, ``bounds.D``, ``bounds.scale``).
    The steps are rounded into (31) as :func:`step_from_bounds` does (exact arithmetic
    where floating point is not conclusive); a patch where that fails goes through
    :func:`surface_step` itself.
    """
    S = np.asarray(S, dtype=np.float64)
    cands = BEST_CANDIDATES if method == "best" else (_as_method(method, BEST_CANDIDATES),)
    K = S.shape[0]
    best = None
    all_safe = np.ones(K, dtype=bool)
    for m in cands:
        b = surface_bounds_many(S, eps, m)
        D, sc = b["D"], b["scale"]
        du, dv = _rule_steps_many(D, sc)
        du, dv, safe = _round_into_31(D, sc, du, dv)
        all_safe &= safe
        tri = 2.0 * np.ceil(1.0 / du) * np.ceil(1.0 / dv)
        cur = {"du": du, "dv": dv, "D": D, "scale": sc, "tri": tri, "method": np.full(K, m, dtype=object)}
        if best is None:
            best = cur
        else:
            win = cur["tri"] < best["tri"]  # ties go to the earlier candidate
            for key in best:
                w_ = win[:, None] if best[key].ndim == 2 else win
                best[key] = np.where(w_, cur[key], best[key])
    du, dv, D, sc = best["du"].copy(), best["dv"].copy(), best["D"].copy(), best["scale"].copy()
    methods = [str(m) for m in best["method"]]
    # the scalar path wherever any candidate's rounding failed (the choice among the
    # candidates depends on every candidate's steps)
    eps_k = np.broadcast_to(np.asarray(eps, dtype=np.float64), (K,))
    for i in np.nonzero(~all_safe)[0]:
        st = surface_step(S[i], float(eps_k[i]), method)
        du[i], dv[i] = st.du, st.dv
        D[i] = st.bounds.D
        sc[i] = st.bounds.scale
        methods[i] = st.method
    return du, dv, methods, D, sc
