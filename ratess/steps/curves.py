"""Global parameter step sizes for rational Bézier curves (Zheng & Sederberg 1998, Section 3).

Given a rational Bézier curve ``r(t) = R(t) / w(t)``, ``t`` in [0, 1], and a tolerance
``eps``, :func:`curve_step` returns a step ``delta`` such that over *every* sub-interval
``[a, a + h]`` of [0, 1] with ``h <= delta`` the curve stays within ``eps`` of an
interpolant of its end points (eq. (9) and the modified definition of delta after Fig. 2).
Which interpolant depends on the method:

* the *fractional-linear* one ``L(t) = L_n(t) / L_d(t)`` of eq. (10) (the homogeneous end
  points joined linearly, then projected) for ``"cheng"``, ``"new"``, ``"new-w"``,
  ``"new-t"``, ``"new-tw"`` -- Theorem 3, eq. (15), and Corollary 1, eq. (17);
* the *linear* one (the chord parameterized linearly in ``t``) for ``"approx-D"`` and
  ``"exact-D"`` -- eq. (1) / eq. (25), ``delta = sqrt(8 eps / D)`` with ``D >= sup |r''|``.

The methods, named as in Table 1 of the paper:

``"cheng"``
    The Remarks formula ``delta_c = sqrt(8 eps_H / (n(n-1) max_i |Delta^2 (w_i P_i, w_i)|))``
    with ``eps_H`` of eq. (4), ``sup |r| <= r = max_i |P_i|`` and ``inf w >= min_i w_i``.
    Remark 1 proves ``delta_c <= delta`` of ``"new"``, so it is a valid (weaker) bound.
``"cheng-printed"``
    ``"cheng"`` with one more factor ``min_i w_i`` inside the square root
    (``eps_H * min_i w_i``).  This is the variant that reproduces the printed "cheng" row
    of Table 1 (see ``docs/paper.md``).  It is **not** a valid bound in general: it is not
    invariant under scaling all weights by a constant (which leaves the curve unchanged),
    and for ``min_i w_i > 1`` it can exceed ``"new"``.
``"new"``
    Corollary 1, eq. (17): second differences of the homogeneous net (eqs. (18)-(20)),
    ``r = max_i |P_i|``, ``w = min_i w_i``, the three cases ``eps < r``,
    ``r <= eps < 2r``, ``2r <= eps``.
``"new-w"``
    eq. (17) with the second-derivative hull of eqs. (19)/(20) replaced by the hull of the
    "weight points" of eq. (22), giving eqs. (23)/(24).
``"new-t"``
    Steps 1-2 of the algorithm of Section 3.3: translate the control points by the centre
    of their axis-aligned bounding box, then eq. (17).  (Step 1 says "bounding box of the
    curve"; the box of the *control points* is what reproduces Table 1.)
``"new-tw"``
    Both: translate, then eqs. (22)-(24) inside eq. (17).  The paper's recommended method.
``"approx-D"``
    eq. (25) with ``D = max_i |N_i / W_i|``, the largest rational Bernstein control point
    of ``r''(t) = N(t) / w(t)^3`` written in degree ``3n``
    (:func:`ratess.bezier.rational_second_derivative`); a convex-hull bound on ``|r''|``.
``"exact-D"``
    eq. (25) with ``D = sup_t |r''(t)|`` computed: the stationary points of
    ``|r''|^2 = |N|^2 / W^2`` (``W = w^3``) are the roots of
    ``g = (|N|^2)' W - 2 |N|^2 W'``, isolated in Bernstein form by subdivision and
    Descartes' rule of signs and refined by bisection; ``D`` is the maximum of ``|r''|``
    over those roots and the end points.

The step is in the Bézier parameter and capped at 1.  Every function here is pure numpy.
"""
from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

from ..bezier import as_curve, bernstein_matrix, bernstein_multiply, curve_hodograph_h
from ..bezier import rational_second_derivative
from ..errors import InvalidInputError

__all__ = [
    "CURVE_METHODS",
    "CurveStep",
    "curve_step",
    "weight_points",
    "second_derivative_bound",
    "cheng_eps_h",
    "sup_rational_norm",
]

CURVE_METHODS = (
    "cheng",
    "cheng-printed",
    "new",
    "new-w",
    "new-t",
    "new-tw",
    "approx-D",
    "exact-D",
)

_TRANSLATED = ("new-t", "new-tw")
_WEIGHT_POINTS = ("new-w", "new-tw")


@dataclass(frozen=True, eq=False)
class CurveStep:
    """The result of :func:`curve_step`.

    ``method``: one of :data:`CURVE_METHODS`.
    ``step``: the step in the Bézier parameter, in (0, 1].
    ``eps``: the tolerance it was computed for.
    ``r``: the radius bound ``max_i |P_i - center|`` used (eq. (17), eq. (4)); for
    ``approx-D`` / ``exact-D`` it is reported but not used.
    ``w_min``: ``min_i w_i`` (the bound on ``inf w(t)``).
    ``D``: the derivative bound that went into the formula: the maximum in the
    denominator of eq. (17) (factor ``n(n-1)`` included), ``n(n-1) max |Delta^2 (wP, w)|``
    for Cheng, ``D`` of eq. (25) for approx-D / exact-D; ``None`` when no bound entered
    (``2r <= eps``).  ``0.0`` means the relevant derivative vanishes (step 1).
    ``case``: which case applied -- ``"eps<r"``, ``"r<=eps<2r"``, ``"2r<=eps"`` for the
    eq. (17) family; ``"eps<=r"``, ``"r<eps<=2r"``, ``"2r<eps"`` (eq. (4)) for Cheng;
    for approx-D ``"bernstein-hull"`` or ``"D=0"``; for exact-D where the sup was attained
    (``"sup at t=0 (end point)"``, ``"sup at t=0.2317 (stationary point)"``) or ``"D=0"``.
    ``center``: ``(d,)`` read-only, the translation subtracted from the control points
    (zeros when none).
    """

    method: str
    step: float
    eps: float
    r: float
    w_min: float
    D: float | None
    case: str
    center: np.ndarray


# ----------------------------------------------------------------------------------------
# validation
# ----------------------------------------------------------------------------------------

def _as_eps(eps) -> float:
    """The tolerance epsilon of eq. (9): a finite real number > 0."""
    if isinstance(eps, (bool, np.bool_)) or not isinstance(eps, numbers.Real):
        raise InvalidInputError(f"eps must be a positive real number; got {eps!r}")
    e = float(eps)
    if not math.isfinite(e) or not e > 0.0:
        raise InvalidInputError(f"eps must be a finite number > 0; got {eps!r}")
    return e


def _as_method(method) -> str:
    """One of the Table 1 method names (:data:`CURVE_METHODS`)."""
    if not isinstance(method, str) or method not in CURVE_METHODS:
        raise InvalidInputError(
            f"unknown curve step method {method!r}; expected one of {', '.join(CURVE_METHODS)}"
        )
    return method


# ----------------------------------------------------------------------------------------
# the pieces of eq. (17) and eq. (22)-(24)
# ----------------------------------------------------------------------------------------

def weight_points(H: np.ndarray) -> np.ndarray:
    """The "weight points" of eq. (22) of a second-derivative net.

    ``H``: ``(m+1, k)``, the Bézier net (degree ``m = n - 2``) of the homogeneous second
    derivative ``(R'', w'')`` (factor ``n(n-1)`` included, e.g.
    ``curve_hodograph_h(P, 2)``), ``m >= 0``.  Returns ``(m+2, k)`` = ``(n, k)``:
    ``W_0 = H_0``, ``W_i = (H_{i-1} + H_i) / 2`` for ``i = 1..m``, ``W_{m+1} = H_m``.
    The curve ``(R'', w'')`` lies in their convex hull (its de Casteljau points at 1/2 are
    averages of the midpoints), which gives eqs. (23) and (24).
    """
    H = np.asarray(H, dtype=np.float64)
    if H.ndim != 2 or H.shape[0] < 1:
        raise InvalidInputError(f"H must have shape (m+1, k) with m >= 0; got {H.shape}")
    return np.concatenate([H[:1], 0.5 * (H[:-1] + H[1:]), H[-1:]], axis=0)


def second_derivative_bound(H: np.ndarray, r: float, eps: float) -> tuple[float | None, str]:
    """The maximum in the denominator of eq. (17) (eq. (19)/(20), or (23)/(24)).

    ``H``: ``(M, d+1)`` points whose convex hull contains ``(R''(t), w''(t))`` for all
    ``t`` (rows ``(R-part, w-part)``, factor ``n(n-1)`` included; ``M = 0`` means the
    second derivative vanishes).  ``r``: the radius bound, ``eps`` the tolerance.
    Returns ``(D, case)``:

    * ``eps < r``: ``D = max_i (|HR_i| + (r - eps) |Hw_i|)``, case ``"eps<r"``;
    * ``r <= eps < 2r``: ``D = max_i |HR_i|``, case ``"r<=eps<2r"``;
    * ``2r <= eps``: ``D = None`` (no bound needed, the step is 1), case ``"2r<=eps"``.
    """
    H = np.asarray(H, dtype=np.float64)
    if eps >= 2.0 * r:
        return None, "2r<=eps"
    if H.shape[0] == 0:
        return 0.0, ("eps<r" if eps < r else "r<=eps<2r")
    norm_R = np.linalg.norm(H[:, :-1], axis=1)
    if eps < r:
        return float(np.max(norm_R + (r - eps) * np.abs(H[:, -1]))), "eps<r"
    return float(np.max(norm_R)), "r<=eps<2r"


def cheng_eps_h(r: float, w_min: float, eps: float) -> tuple[float | None, str]:
    """Cheng's homogeneous tolerance, eq. (4), with ``sup |r(t)| <= r`` and
    ``inf w(t) >= w_min``.  Returns ``(eps_H, case)``; ``eps_H = None`` stands for
    ``+infinity`` (case ``"2r<eps"``)."""
    if eps <= r:
        return w_min * eps / math.sqrt(1.0 + (r - eps) ** 2), "eps<=r"
    if eps <= 2.0 * r:
        return w_min * eps, "r<eps<=2r"
    return None, "2r<eps"


def _step_from(numerator: float, D: float | None) -> float:
    """``min(1, sqrt(numerator / D))`` (eqs. (17), (25), the Remarks formula) with ``D``
    ``None`` or 0 meaning step 1."""
    if D is None or D <= 0.0:
        return 1.0
    return min(1.0, math.sqrt(numerator / D))


# ----------------------------------------------------------------------------------------
# sup of |N(t)| / W(t) (exact-D)
# ----------------------------------------------------------------------------------------

def _bernstein_derivative(c: np.ndarray) -> np.ndarray:
    """``(K+1, ...) -> (K, ...)``: Bernstein coefficients of the derivative (degree K-1),
    as in eq. (18) (``K * Delta c``).
    Applied to scalar (signed) coefficient arrays, which :func:`curve_hodograph_h` rejects
    (it validates weights)."""
    K = c.shape[0] - 1
    if K == 0:
        return np.zeros((1,) + c.shape[1:])
    return K * np.diff(c, axis=0)


def _split_half(C: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Batched de Casteljau subdivision at 1/2 of ``B`` polynomials at once (the root
    isolation behind exact-D, eq. (25)).

    ``C``: ``(B, K+1)`` Bernstein coefficients on ``B`` intervals.  Returns
    ``(left, right)``, each ``(B, K+1)``, on the left and right halves."""
    B, K1 = C.shape
    left = np.empty_like(C)
    right = np.empty_like(C)
    Q = C
    for level in range(K1):
        left[:, level] = Q[:, 0]
        right[:, K1 - 1 - level] = Q[:, -1]
        if level < K1 - 1:
            Q = 0.5 * (Q[:, :-1] + Q[:, 1:])
    return left, right


def _bernstein_root_candidates(
    g: np.ndarray, g_abs: np.ndarray, xtol: float, rtol: float, max_rows: int
) -> np.ndarray:
    """Points of (0, 1) that include (to within ``xtol``) every real root of ``g``
    (the stationary points of ``|r''|`` for exact-D, eq. (25)).

    ``g``: ``(K+1,)`` Bernstein coefficients on [0, 1]; ``g_abs``: ``(K+1,)`` non-negative
    magnitudes of the terms that were summed to get ``g`` (a rounding-error scale: a
    coefficient with ``|g_i| <= rtol * g_abs_i`` has an unknown sign).

    Breadth-first subdivision: an interval whose coefficients all have the same certain
    sign holds no root (convex hull / Descartes' rule of signs) and is dropped; an interval
    whose coefficients are *all* of unknown sign (``g`` is zero to rounding there) is
    reported by its end points and middle; every other interval (at least one sign
    variation: exactly one root when there is one variation) is bisected until it is
    shorter than ``xtol`` and then reported by its midpoint.  If more than ``max_rows``
    intervals are alive at once (never seen in practice) the midpoints of all of them are
    reported and the search stops.  Returns ``(T,)``.
    """
    C = g[None, :].astype(np.float64)
    A = g_abs[None, :].astype(np.float64)
    lo = np.zeros(1)
    width = 1.0
    out: list[np.ndarray] = []
    while C.shape[0] > 0:
        unknown = np.abs(C) <= rtol * A
        s = np.sign(C)
        s[unknown] = 0.0
        all_unknown = unknown.all(axis=1)
        if np.any(all_unknown):
            l0 = lo[all_unknown]
            out.extend([l0, l0 + 0.5 * width, l0 + width])
        # rows that certainly hold no root: all signs certain and equal
        pos = (s > 0).all(axis=1)
        neg = (s < 0).all(axis=1)
        keep = ~(pos | neg | all_unknown)
        C, A, lo = C[keep], A[keep], lo[keep]
        if C.shape[0] == 0:
            break
        if width <= xtol or C.shape[0] > max_rows:
            out.append(lo + 0.5 * width)
            break
        CL, CR = _split_half(C)
        AL, AR = _split_half(A)
        width *= 0.5
        C = np.concatenate([CL, CR])
        A = np.concatenate([AL, AR])
        lo = np.concatenate([lo, lo + width])
    if not out:
        return np.zeros(0)
    t = np.concatenate(out)
    return t[(t > 0.0) & (t < 1.0)]


def sup_rational_norm(N: np.ndarray, W: np.ndarray, xtol: float = 1e-12) -> tuple[float, float]:
    """``sup_{t in [0,1]} |N(t)| / W(t)`` for Bernstein polynomials ``N``, ``W > 0``: with
    ``r'' = N / w^3`` this is the exact ``D`` of eq. (25) (the "exact-D" of Table 1).

    ``N``: ``(K+1, k)`` Bernstein coefficients of a vector polynomial (any ``k >= 1``);
    ``W``: ``(K+1,)`` positive Bernstein coefficients.  ``xtol``: the parameter width to
    which stationary points are located (the error in the sup is second order in it).
    Returns ``(sup, t_at)``.

    ``f = |N|^2 / W^2`` is stationary where ``g = (|N|^2)' W - 2 |N|^2 W' = 0``
    (``f' = g / W^3``); ``g`` is formed in Bernstein form (degree ``3K - 1``), its roots
    in (0, 1) are isolated by :func:`_bernstein_root_candidates`, and ``|N|/W`` is evaluated
    there and at both end points.
    """
    N = np.asarray(N, dtype=np.float64)
    W = np.asarray(W, dtype=np.float64)
    if N.ndim != 2 or W.ndim != 1 or N.shape[0] != W.shape[0] or N.shape[0] < 1:
        raise InvalidInputError(
            f"N must be (K+1, k) and W (K+1,); got {N.shape} and {W.shape}"
        )
    if not np.all(W > 0.0):
        raise InvalidInputError("W must have positive Bernstein coefficients")
    K = N.shape[0] - 1
    scale_N = float(np.max(np.abs(N)))
    if scale_N == 0.0:
        return 0.0, 0.0
    Nn = N / scale_N
    Wn = W / float(np.max(W))
    cand = [np.array([0.0, 1.0])]
    if K >= 1:
        A = bernstein_multiply(Nn, Nn).sum(axis=1)  # |N|^2, degree 2K
        A_abs = bernstein_multiply(np.abs(Nn), np.abs(Nn)).sum(axis=1)
        A1 = _bernstein_derivative(A)
        A1_abs = 2 * K * (A_abs[:-1] + A_abs[1:])
        W1 = _bernstein_derivative(Wn)
        W1_abs = K * (Wn[:-1] + Wn[1:])
        g = bernstein_multiply(A1, Wn) - 2.0 * bernstein_multiply(A, W1)
        g_abs = bernstein_multiply(A1_abs, Wn) + 2.0 * bernstein_multiply(A_abs, W1_abs)
        rtol = 64.0 * (3 * K + 1) * np.finfo(np.float64).eps
        cand.append(_bernstein_root_candidates(g, g_abs, xtol, rtol, max_rows=4096))
    t = np.concatenate(cand)
    Bt = bernstein_matrix(K, t)
    f = np.linalg.norm(Bt @ N, axis=1) / (Bt @ W)
    i = int(np.argmax(f))
    return float(f[i]), float(t[i])


# ----------------------------------------------------------------------------------------
# the entry point
# ----------------------------------------------------------------------------------------

def curve_step(P, eps, method: str = "new-tw") -> CurveStep:
    """A global parameter step for a rational Bézier curve (Zheng & Sederberg 1998).

    ``P``: ``(n+1, d+1)`` homogeneous net (rows ``(w_i P_i, w_i)``, any ``n >= 0``,
    ``d >= 1``); ``eps > 0``: the tolerance; ``method``: one of :data:`CURVE_METHODS`
    (see the module docstring: eq. (4) + Remarks for ``cheng``, eq. (17) for ``new``,
    eqs. (22)-(24) for ``-w``, Section 3.3 Steps 1-2 for ``-t``, eq. (25) for
    ``approx-D`` / ``exact-D``).

    Returns a :class:`CurveStep`.  Degree 0 and 1 curves (fractional linear) get step 1
    for the fractional-linear methods; ``2r <= eps`` gives step 1 (eq. (17), third case).
    Raises :class:`InvalidInputError` for a malformed net, ``eps <= 0`` or NaN, or an
    unknown method.
    """
    P = as_curve(P)
    eps = _as_eps(eps)
    method = _as_method(method)
    d = P.shape[1] - 1
    w = P[:, -1]
    pts = P[:, :-1] / w[:, None]
    w_min = float(np.min(w))
    center = np.zeros(d)
    if method in _TRANSLATED:
        center = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
        pts = pts - center
        P = np.concatenate([pts * w[:, None], w[:, None]], axis=1)
    center.setflags(write=False)
    r = float(np.max(np.linalg.norm(pts, axis=1)))

    def result(step: float, D: float | None, case: str) -> CurveStep:
        return CurveStep(method=method, step=float(step), eps=eps, r=r, w_min=w_min,
                         D=D, case=case, center=center)

    if method in ("approx-D", "exact-D"):
        R2 = rational_second_derivative(P)  # (3n+1, d+1): N then w^3
        N, W3 = R2[:, :-1], R2[:, -1]
        if method == "approx-D":
            D = float(np.max(np.linalg.norm(N / W3[:, None], axis=1)))
            return result(_step_from(8.0 * eps, D), D, "bernstein-hull" if D > 0 else "D=0")
        D, t_at = sup_rational_norm(N, W3)
        if D <= 0.0:
            return result(1.0, 0.0, "D=0")
        where = "end point" if t_at in (0.0, 1.0) else "stationary point"
        return result(_step_from(8.0 * eps, D), D, f"sup at t={t_at:.6g} ({where})")

    H = curve_hodograph_h(P, 2)  # (n-1, d+1), n(n-1) Delta^2 (wP, w); (0, d+1) if n < 2
    if method in ("cheng", "cheng-printed"):
        eps_h, case = cheng_eps_h(r, w_min, eps)
        M = float(np.max(np.linalg.norm(H, axis=1))) if H.shape[0] else 0.0
        if eps_h is None:
            return result(1.0, M, case)
        if method == "cheng-printed":
            eps_h *= w_min
        return result(_step_from(8.0 * eps_h, M), M, case)

    if method in _WEIGHT_POINTS and H.shape[0] > 0:
        H = weight_points(H)
    D, case = second_derivative_bound(H, r, eps)
    return result(_step_from(8.0 * w_min * eps, D), D, case)


def _new_tw_step(P: np.ndarray, eps: float) -> float:
    """``curve_step(P, eps, "new-tw").step`` without the argument checks and the
    :class:`CurveStep` record: the same floating-point operations on the same values
    (``tests/test_steps_curves.py`` compares, bit for bit).  For the edge sampler's
    many small nets, where the checks cost more than the bound.  ``P (n+1, d+1)``
    float64, ``eps`` a float > 0; a net the checks would reject (non-finite, a
    non-positive weight) goes through :func:`curve_step`, which raises."""
    if not (isinstance(P, np.ndarray) and P.dtype == np.float64 and P.ndim == 2 and P.shape[0] >= 1
            and P.shape[1] >= 2 and isinstance(eps, float) and math.isfinite(eps) and eps > 0.0):
        return curve_step(P, eps, "new-tw").step
    w = P[:, -1]
    if not (np.isfinite(P).all() and (w > 0.0).all()):
        return curve_step(P, eps, "new-tw").step
    n = P.shape[0] - 1
    pts = P[:, :-1] / w[:, None]
    w_min = float(w.min())
    center = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
    pts = pts - center
    Pt = np.concatenate([pts * w[:, None], w[:, None]], axis=1)
    if not np.isfinite(Pt).all():  # (curve_hodograph_h's check of the translated net)
        return curve_step(P, eps, "new-tw").step
    r = float(np.sqrt((pts * pts).sum(axis=1)).max())  # np.linalg.norm(pts, axis=1)
    if eps >= 2.0 * r or n < 2:  # no bound needed, or the second derivative vanishes
        return 1.0
    d1 = Pt[1:] - Pt[:-1]  # (np.diff(Pt, n=2, axis=0): subtract twice)
    H = float(math.perm(n, 2)) * (d1[1:] - d1[:-1])  # curve_hodograph_h(Pt, 2)
    H = np.concatenate([H[:1], 0.5 * (H[:-1] + H[1:]), H[-1:]], axis=0)  # weight_points
    HR = H[:, :-1]
    norm_R = np.sqrt((HR * HR).sum(axis=1))  # np.linalg.norm(H[:, :-1], axis=1)
    if eps < r:
        D = float((norm_R + (r - eps) * np.abs(H[:, -1])).max())
    else:
        D = float(norm_R.max())
    if D <= 0.0:
        return 1.0
    return min(1.0, math.sqrt(8.0 * w_min * eps / D))
