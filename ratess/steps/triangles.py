"""A certificate for any parameter triangle of a rational Bézier patch (numpy; its loop
also compiled, ``_ctriangles.pyx``).

Theorem 4 of Zheng & Sederberg covers right triangles with axis-parallel legs.  The same
Taylor argument covers every triangle (``docs/bounds.md``, sections 2-5): with the bounds
``(D_uu, D_uv, D_vv, scale)`` of :func:`ratess.steps.surfaces.surface_bounds`, a triangle
``p_0 p_1 p_2`` is within ``eps`` of the surface (parametric deviation between the surface
and its fractional-linear interpolant, hence also both one-sided Hausdorff distances) when

    diam_a(T)^2 <= scale       for some a > 0,

where ``diam_a(T)`` is the diameter of the smallest circle enclosing the triangle in the
coordinates ``(sqrt(A) u, sqrt(B) v)``, ``A = D_uu + a D_uv``, ``B = D_vv + D_uv / a``.
The smallest enclosing circle is the circumcircle of an acute triangle and has the
longest side as diameter otherwise (right, obtuse, degenerate).  For the right triangle
with legs ``(du, dv)`` and ``a = dv / du`` this is exactly (31).

:func:`triangle_ratio` returns ``min_a diam_a(T)^2 / scale`` (<= 1: certified).  Any ``a``
gives a valid bound, so the minimization only buys tightness: ``diam_a^2`` is convex in
``log a``; the three edge slopes ``|dv_k / du_k|`` are tried first (when the triangle is
obtuse in that metric with edge ``k`` longest, that slope is the exact optimum), the rest
by a vectorized golden-section search in ``log a`` on a bracket proven to contain the
optimum.  No Python loop runs per triangle (the compiled loop runs one C loop).
"""
from __future__ import annotations

import numbers

import numpy as np

from ..errors import InvalidInputError
from .surfaces import SurfaceBounds

__all__ = ["triangle_ratio", "triangle_ratio_for", "COMPILED"]

try:  # the compiled loop, built at install when a C compiler is there (setup.py)
    from ._ctriangles import triangle_ratios as _compiled_ratios
except ImportError:  # pragma: no cover - exercised where the extension is not built
    _compiled_ratios = None

#: Whether :func:`triangle_ratio` runs the compiled loop (``ratess.steps._ctriangles``);
#: False: the numpy path, the same certificate, slower.
COMPILED = _compiled_ratios is not None

_GOLD = 0.5 * (np.sqrt(5.0) - 1.0)  # 0.618..., the golden-section shrink factor (not a tolerance)
# a few ulps: "the candidate value equals q_k up to its own rounding" (only decides whether
# the golden-section search may be skipped; the value used is the candidate's either way)
_ONE_PLUS = 1.0 + 8.0 * np.finfo(np.float64).eps


# ----------------------------------------------------------------------------------------
# validation
# ----------------------------------------------------------------------------------------

def _as_finite(x, what: str) -> np.ndarray:
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{what} must be a real array: {exc}") from None
    if not np.isfinite(arr).all():
        raise InvalidInputError(f"{what} must be finite")
    return arr


def _as_triangles(tri_uv) -> np.ndarray:
    tri = _as_finite(tri_uv, "tri_uv")
    if tri.ndim != 3 or tri.shape[1:] != (3, 2):
        raise InvalidInputError(f"tri_uv must have shape (T, 3, 2); got {tri.shape}")
    return tri


def _as_D(D, T: int) -> np.ndarray:
    D = _as_finite(D, "D")
    if D.shape == (3,):
        D = np.broadcast_to(D, (T, 3))
    elif D.shape != (T, 3):
        raise InvalidInputError(f"D must have shape (3,) or (T, 3) = ({T}, 3); got {D.shape}")
    if (D < 0.0).any():
        raise InvalidInputError("D (D_uu, D_uv, D_vv) must be >= 0")
    return D


def _as_scale(scale, T: int) -> np.ndarray:
    s = _as_finite(scale, "scale")
    if s.ndim == 0:
        s = np.broadcast_to(s, (T,))
    elif s.shape != (T,):
        raise InvalidInputError(f"scale must be a scalar or have shape ({T},); got {s.shape}")
    if (s <= 0.0).any():
        raise InvalidInputError("scale (8 eps w_min) must be > 0")
    return s


def _as_iterations(iterations) -> int:
    if isinstance(iterations, (bool, np.bool_)) or not isinstance(iterations, numbers.Integral) or iterations < 0:
        raise InvalidInputError(f"iterations must be an integer >= 0; got {iterations!r}")
    return int(iterations)


# ----------------------------------------------------------------------------------------
# the smallest enclosing circle in the metric diag(A, B)
# ----------------------------------------------------------------------------------------

def _diam2(A, B, U, W, cross2):
    """Squared diameter of the smallest circle enclosing each triangle in the metric
    ``A du^2 + B dv^2``.

    ``A, B``: ``(M,)`` >= 0; ``U, W``: triples of ``(M,)`` arrays, the squared ``du`` and
    ``dv`` of the three edges; ``cross2``: ``(M,)`` the squared cross product of two edge
    vectors (4 area^2).  Acute: the circumdiameter ``e0 e1 e2 / (A B cross^2)``; otherwise
    (right, obtuse, or degenerate in the metric) the longest side.  Returns ``(M,)``.
    """
    e0 = A * U[0] + B * W[0]
    e1 = A * U[1] + B * W[1]
    e2 = A * U[2] + B * W[2]
    emax = np.maximum(np.maximum(e0, e1), e2)
    den = A * B * cross2
    acute = (2.0 * emax < e0 + e1 + e2) & (den > 0.0)
    circ = (e0 * e1) * e2 / np.where(acute, den, 1.0)
    # an enclosing circle is never smaller than its longest chord: keeps rounding honest
    return np.where(acute, np.maximum(circ, emax), emax)


def _golden_min(t_lo, t_hi, f, iterations: int) -> np.ndarray:
    """Vectorized golden-section minimization of the convex ``f(t) (M,) -> (M,)`` on
    ``[t_lo, t_hi]``; returns the smallest value evaluated (every value is a valid bound)."""
    lo, hi = t_lo, t_hi
    x1 = hi - _GOLD * (hi - lo)
    x2 = lo + _GOLD * (hi - lo)
    f1 = f(x1)
    f2 = f(x2)
    best = np.minimum(f1, f2)
    for _ in range(iterations):
        left = f1 < f2  # the minimum lies in [lo, x2]
        hi = np.where(left, x2, hi)
        lo = np.where(left, lo, x1)
        xn = np.where(left, hi - _GOLD * (hi - lo), lo + _GOLD * (hi - lo))
        fn = f(xn)
        x1, x2, f1, f2 = (
            np.where(left, xn, x2),
            np.where(left, x1, xn),
            np.where(left, fn, f2),
            np.where(left, f1, fn),
        )
        best = np.minimum(best, fn)
    return best


def _min_diam2_reference(D: np.ndarray, du: np.ndarray, dv: np.ndarray, cross: np.ndarray,
                         iterations: int) -> np.ndarray:
    """``min_{a>0} diam_a^2`` for triangles with edge components ``du, dv (M, 3)``, cross
    product ``cross (M,)`` and bounds ``D (M, 3)``.  Returns ``(M,)``.  The plain form
    of :func:`_min_diam2` (edge by edge), the reference its tests compare with."""
    M = du.shape[0]
    Duu, Duv, Dvv = (np.ascontiguousarray(D[:, j]) for j in range(3))
    U = tuple(np.ascontiguousarray(du[:, k] ** 2) for k in range(3))
    W = tuple(np.ascontiguousarray(dv[:, k] ** 2) for k in range(3))
    cross2 = cross * cross
    # q(edge k) = D_uu du^2 + 2 D_uv |du dv| + D_vv dv^2
    q = tuple(Duu * U[k] + 2.0 * Duv * np.abs(du[:, k] * dv[:, k]) + Dvv * W[k] for k in range(3))
    out = np.empty(M)

    # collinear in (u, v): the error is (1/2) max_l sum l_i q(h_i) = q(longest edge)/4 exactly
    degen = cross == 0.0
    out[degen] = np.maximum(np.maximum(q[0], q[1]), q[2])[degen]

    # D_uv = 0: the form is already diagonal, there is no a to choose
    diag = ~degen & (Duv == 0.0)
    if diag.any():
        out[diag] = _diam2(Duu[diag], Dvv[diag], [x[diag] for x in U], [x[diag] for x in W], cross2[diag])

    gen = ~degen & (Duv > 0.0)
    if not gen.any():
        return out
    Duu, Duv, Dvv, cross2 = Duu[gen], Duv[gen], Dvv[gen], cross2[gen]
    U = [x[gen] for x in U]
    W = [x[gen] for x in W]
    q = [x[gen] for x in q]

    def f_a(a):
        return _diam2(Duu + a * Duv, Dvv + Duv / a, U, W, cross2)

    # candidates a = |dv_k / du_k| (edges with a finite positive slope; a non-degenerate
    # triangle has at least one).  There e_k(a) = q_k, and diam_a^2 >= e_k(a) >= q_k for
    # every a, so a candidate whose diameter is edge k is the exact optimum.
    V = np.full(Duu.shape, np.inf)
    settled = np.zeros(Duu.shape, dtype=bool)
    for k in range(3):
        ok = (U[k] > 0.0) & (W[k] > 0.0)
        a = np.sqrt(np.where(ok, W[k], 1.0) / np.where(ok, U[k], 1.0))
        dk = np.where(ok, f_a(a), np.inf)
        settled |= ok & (dk <= q[k] * _ONE_PLUS)
        V = np.minimum(V, dk)
    todo = ~settled
    if iterations > 0 and todo.any():
        Du, Dm, Dv, Vt, c2 = Duu[todo], Duv[todo], Dvv[todo], V[todo], cross2[todo]
        Ut = [x[todo] for x in U]
        Wt = [x[todo] for x in W]
        lo = np.zeros(Du.shape)
        hi = np.full(Du.shape, np.inf)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # -> inf, 0: fine
            for k in range(3):
                # the optimum a* has a*^2 = F_v / F_u at the maximizing barycentric
                # weights, a weighted mediant of the squared edge slopes: a* lies between
                # the smallest and the largest slope (horizontal 0, vertical infinity) ...
                s = np.where(Ut[k] > 0.0, np.sqrt(Wt[k] / Ut[k]), np.inf)
                # ... and every edge k has e_k(a*) <= diam_{a*}^2 <= V, i.e.
                # D_uv (a du_k^2 + dv_k^2 / a) <= c_k := V - D_uu du_k^2 - D_vv dv_k^2
                c = np.maximum(Vt - Du * Ut[k] - Dv * Wt[k], 0.0)
                a_hi = np.where(Ut[k] > 0.0, c / (Dm * Ut[k]), np.inf)
                a_lo = np.where((Wt[k] > 0.0) & (c > 0.0), Dm * Wt[k] / c, 0.0)
                if k == 0:
                    s_min, s_max = s, s
                else:
                    s_min, s_max = np.minimum(s_min, s), np.maximum(s_max, s)
                lo = np.maximum(lo, a_lo)
                hi = np.minimum(hi, a_hi)
        lo = np.maximum(lo, s_min)
        hi = np.minimum(hi, s_max)
        # both ends are finite and positive for a non-degenerate triangle; rounding can
        # leave lo > hi only where they (nearly) coincide
        hi = np.maximum(hi, lo)
        # (only an absurd rounding could break finiteness; such triangles keep V)
        good = (lo > 0.0) & (hi < np.inf)
        if not good.all():
            Du, Dm, Dv, Vt, c2, lo, hi = (x[good] for x in (Du, Dm, Dv, Vt, c2, lo, hi))
            Ut = [x[good] for x in Ut]
            Wt = [x[good] for x in Wt]
            todo[todo] = good

        def f_t(t):
            a = np.exp(t)
            return _diam2(Du + a * Dm, Dv + Dm / a, Ut, Wt, c2)

        V[todo] = np.minimum(Vt, _golden_min(np.log(lo), np.log(hi), f_t, iterations))
    out[gen] = V
    return out


def _diam2_edges(A, B, U, W, cross2):
    """:func:`_diam2` with the edges stacked: ``U, W (3, M)`` and ``A, B`` of shape
    ``(..., M)`` (a leading axis evaluates several metrics at once).  The same
    operations on the same values per element.  Returns ``(..., M)``."""
    e = A[..., None, :] * U + B[..., None, :] * W  # (..., 3, M): A U_k + B W_k
    e0, e1, e2 = e[..., 0, :], e[..., 1, :], e[..., 2, :]
    emax = np.maximum(np.maximum(e0, e1), e2)
    den = A * B * cross2
    acute = (2.0 * emax < e0 + e1 + e2) & (den > 0.0)
    circ = (e0 * e1) * e2 / np.where(acute, den, 1.0)
    return np.where(acute, np.maximum(circ, emax), emax)


def _golden_min_fast(t_lo, t_hi, f, iterations: int) -> np.ndarray:
    """:func:`_golden_min` with the shrunk width computed once per step: the same
    values.  (``f`` is called on arrays of the reference's shapes: ``np.exp`` is not
    correctly rounded, and its SIMD and tail paths need not agree on a value.)"""
    lo, hi = t_lo, t_hi
    x1 = hi - _GOLD * (hi - lo)
    x2 = lo + _GOLD * (hi - lo)
    f1 = f(x1)
    f2 = f(x2)
    best = np.minimum(f1, f2)
    for _ in range(iterations):
        left = f1 < f2  # the minimum lies in [lo, x2]
        hi = np.where(left, x2, hi)
        lo = np.where(left, lo, x1)
        w = _GOLD * (hi - lo)
        xn = np.where(left, hi - w, lo + w)
        fn = f(xn)
        x1, x2, f1, f2 = (
            np.where(left, xn, x2),
            np.where(left, x1, xn),
            np.where(left, fn, f2),
            np.where(left, f1, fn),
        )
        best = np.minimum(best, fn)
    return best


def _min_diam2(D: np.ndarray, du: np.ndarray, dv: np.ndarray, cross: np.ndarray, iterations: int) -> np.ndarray:
    """``min_{a>0} diam_a^2`` for triangles with edge components ``du, dv (M, 3)``, cross
    product ``cross (M,)`` and bounds ``D (M, 3)``.  Returns ``(M,)``.

    :func:`_min_diam2_reference` with the three edges stacked in ``(3, M)`` arrays (one
    array operation where it made three, the three slope candidates in one metric
    evaluation): the same floating-point operations on the same values, element by
    element, hence the same results bit for bit (``tests/test_steps_triangles.py``)."""
    M = du.shape[0]
    Duu, Duv, Dvv = (np.ascontiguousarray(D[:, j]) for j in range(3))
    duT = np.ascontiguousarray(du.T)  # (3, M)
    dvT = np.ascontiguousarray(dv.T)
    U = duT ** 2
    W = dvT ** 2
    cross2 = cross * cross
    # q(edge k) = D_uu du^2 + 2 D_uv |du dv| + D_vv dv^2
    q = Duu * U + 2.0 * Duv * np.abs(duT * dvT) + Dvv * W  # (3, M)
    out = np.empty(M)

    # collinear in (u, v): the error is (1/2) max_l sum l_i q(h_i) = q(longest edge)/4 exactly
    degen = cross == 0.0
    out[degen] = np.maximum(np.maximum(q[0], q[1]), q[2])[degen]

    # D_uv = 0: the form is already diagonal, there is no a to choose
    diag = ~degen & (Duv == 0.0)
    if diag.any():
        out[diag] = _diam2_edges(Duu[diag], Dvv[diag], U[:, diag], W[:, diag], cross2[diag])

    gen = ~degen & (Duv > 0.0)
    if not gen.any():
        return out
    Duu, Duv, Dvv, cross2 = Duu[gen], Duv[gen], Dvv[gen], cross2[gen]
    U = U[:, gen]
    W = W[:, gen]
    q = q[:, gen]

    # candidates a = |dv_k / du_k| (see _min_diam2_reference), all three edges at once
    ok = (U > 0.0) & (W > 0.0)  # (3, G)
    a = np.sqrt(np.where(ok, W, 1.0) / np.where(ok, U, 1.0))
    dk = np.where(ok, _diam2_edges(Duu + a * Duv, Dvv + Duv / a, U, W, cross2), np.inf)
    hit = ok & (dk <= q * _ONE_PLUS)
    settled = (hit[0] | hit[1]) | hit[2]
    V = np.minimum(np.minimum(np.minimum(np.full(Duu.shape, np.inf), dk[0]), dk[1]), dk[2])
    todo = ~settled
    if iterations > 0 and todo.any():
        Du, Dm, Dv, Vt, c2 = Duu[todo], Duv[todo], Dvv[todo], V[todo], cross2[todo]
        Ut = U[:, todo]
        Wt = W[:, todo]
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # -> inf, 0: fine
            # the bracket of the optimum (see _min_diam2_reference), all edges at once
            s = np.where(Ut > 0.0, np.sqrt(Wt / Ut), np.inf)
            c = np.maximum(Vt - Du * Ut - Dv * Wt, 0.0)
            a_hi = np.where(Ut > 0.0, c / (Dm * Ut), np.inf)
            a_lo = np.where((Wt > 0.0) & (c > 0.0), Dm * Wt / c, 0.0)
            s_min = np.minimum(np.minimum(s[0], s[1]), s[2])
            s_max = np.maximum(np.maximum(s[0], s[1]), s[2])
            lo = np.maximum(np.maximum(np.maximum(np.zeros(Du.shape), a_lo[0]), a_lo[1]), a_lo[2])
            hi = np.minimum(np.minimum(np.minimum(np.full(Du.shape, np.inf), a_hi[0]), a_hi[1]), a_hi[2])
        lo = np.maximum(lo, s_min)
        hi = np.minimum(hi, s_max)
        hi = np.maximum(hi, lo)
        good = (lo > 0.0) & (hi < np.inf)
        if not good.all():
            Du, Dm, Dv, Vt, c2, lo, hi = (x[good] for x in (Du, Dm, Dv, Vt, c2, lo, hi))
            Ut = Ut[:, good]
            Wt = Wt[:, good]
            todo[todo] = good

        def f_t(t):
            a = np.exp(t)
            return _diam2_edges(Du + a * Dm, Dv + Dm / a, Ut, Wt, c2)

        V[todo] = np.minimum(Vt, _golden_min_fast(np.log(lo), np.log(hi), f_t, iterations))
    out[gen] = V
    return out


# ----------------------------------------------------------------------------------------
# public API
# ----------------------------------------------------------------------------------------

def triangle_ratio(D, scale, tri_uv, *, iterations: int = 16) -> np.ndarray:
    """Certified deviation of each triangle divided by its allowance (<= 1: certified).

    ``D``: ``(T, 3)`` or ``(3,)`` (broadcast) the bounds ``(D_uu, D_uv, D_vv)`` >= 0 in the
    parameters of ``tri_uv``; ``scale``: ``(T,)`` or a scalar > 0, the right-hand side of
    (31) (``8 eps w_min``, Cheng: ``8 eps_H``); ``tri_uv``: ``(T, 3, 2)`` vertex
    parameters.  Returns ``(T,)``: ``min_a diam_a(T)^2 / scale`` (module docstring).
    The parametric deviation is at most ``eps * max(1, ratio)`` (``docs/bounds.md``,
    section 6), so ``ratio <= 1`` certifies the triangle.  Any ``a`` is valid, so
    a ratio is never below the true ``min_a``; ``iterations`` golden-section steps (on the
    triangles the edge-slope candidates do not settle) only buy tightness.

    The result is accurate to floating rounding (relative ~1e-15); zero-area triangles
    get the exact bound ``q(longest edge) / scale``, coincident vertices 0.
    Raises :class:`InvalidInputError` on bad shapes, non-finite values, negative ``D`` or
    non-positive ``scale``.
    """
    tri = _as_triangles(tri_uv)
    T = tri.shape[0]
    D = _as_D(D, T)
    scale = _as_scale(scale, T)
    iterations = _as_iterations(iterations)
    if T == 0:
        return np.zeros(0)
    if _compiled_ratios is not None:
        return _triangle_ratio_compiled(D, scale, tri, iterations)[0]
    return _triangle_ratio_numpy(D, scale, tri, iterations)


def _triangle_ratio_compiled(D, scale, tri, iterations: int) -> tuple[np.ndarray, np.ndarray]:
    """The compiled loop (:mod:`ratess.steps._ctriangles`) on validated inputs ``D (T, 3)``
    (or a broadcast view), ``scale (T,)``, ``tri (T, 3, 2)``: ``(ratio (T,), a (T,))``,
    ``a`` the metric parameter of each value (0 where none is chosen)."""
    T = tri.shape[0]
    out = np.empty(T)
    a = np.empty(T)
    _compiled_ratios(np.ascontiguousarray(D, dtype=np.float64), np.ascontiguousarray(scale, dtype=np.float64),
                     np.ascontiguousarray(tri, dtype=np.float64), iterations, out, a)
    return out, a


def _triangle_ratio_numpy(D, scale, tri, iterations: int) -> np.ndarray:
    """:func:`triangle_ratio` in numpy on validated inputs (the reference of the compiled
    loop, and its fallback when that is not built).  Returns ``(T,)``."""
    T = tri.shape[0]
    # edge k is opposite vertex k
    edges = tri[:, [2, 0, 1], :] - tri[:, [1, 2, 0], :]  # (T, 3, 2)
    # normalize by the extent so that products of squares cannot under/overflow
    h = np.abs(edges).max(axis=(1, 2))
    live = h > 0.0
    out = np.zeros(T)
    if not live.any():
        return out
    e = edges[live] / h[live, None, None]
    du, dv = e[..., 0], e[..., 1]
    # cross of (p1 - p0) and (p2 - p0): edge 2 = p1 - p0, -edge 1 = p2 - p0
    cross = -(du[:, 2] * dv[:, 1] - dv[:, 2] * du[:, 1])
    # and the D by their largest (the ratio is homogeneous of degree 1 in D)
    Dl = D[live]
    Dmax = Dl.max(axis=1)
    Dn = Dl / np.where(Dmax > 0.0, Dmax, 1.0)[:, None]
    d2 = _min_diam2(Dn, du, dv, cross, iterations)
    out[live] = d2 * Dmax * (h[live] ** 2) / scale[live]
    return out


def triangle_ratio_for(bounds: SurfaceBounds, tri_uv, *, iterations: int = 16) -> np.ndarray:
    """:func:`triangle_ratio` with the ``D`` and ``scale`` of ``bounds``.

    ``tri_uv``: ``(T, 3, 2)`` in the parameters of ``bounds``: patch parameters, or face
    parameters after :meth:`SurfaceBounds.in_face_params`.  Returns ``(T,)``.
    """
    if not isinstance(bounds, SurfaceBounds):
        raise InvalidInputError(f"bounds must be a SurfaceBounds; got {type(bounds).__name__}")
    return triangle_ratio(bounds.D, bounds.scale, tri_uv, iterations=iterations)
