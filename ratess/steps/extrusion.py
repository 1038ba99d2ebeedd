"""A certificate for triangles on ruled patches (cylinders, cones, extrusions, any patch
of degree 1 in one parameter whose two rows carry the same weights).  Pure numpy.

Such a patch (the ruling along ``v``; the other case is the transpose) is

    S(u, v) = A(u) + v D(u),   A = row 0,   D(u) = sum_i b_i(u) d_i,   d_i = P_i1 - P_i0,

with ``b_i = B_i w_i / w`` the rational basis of row 0 (both rows share it), so ``D`` is
the rational curve with control points ``d_i`` and the same weights.  For a parameter
triangle ``T`` with vertices ``p_i`` and the *linear* interpolant
``M_T(x) = sum_i l_i S(p_i)`` (``l`` the barycentric coordinates of ``x`` in ``T``; it
maps ``T`` onto the flat triangle ``conv{S(p_i)}``, edges onto edges), Taylor's formula
at ``x`` with integral remainder (``sum l_i (p_i - x) = 0`` cancels the first order):

    |S(x) - M_T(x)| <= 1/2 sum_i l_i Q(p_i - x),
    Q(du, dv) = (M_A + v_max M_D) du^2 + 2 G_D |du dv|        (S_vv = 0),

with ``M_A >= |A''|``, ``M_D >= |D''|``, ``G_D >= |D'|`` over the triangle's box and
``v_max >= |v|`` there.  That is the quadratic form of ``ratess.steps.triangles``
(``D_uu = M_A + v_max M_D``, ``D_uv = G_D``, ``D_vv = 0``), whose smallest-enclosing-
circle argument gives ``1/2 sum l_i Q(p_i - x) <= diam_a(T)^2 / 8``: the triangle is
certified at ``eps`` when ``triangle_ratio(D, 8 eps, T) <= 1``.  The bounds are taken on
the patch restricted (blossoming) to the triangle's box, in its unit-square parameters
(``v_max = 1``), where, for a rational curve ``C`` with control points ``P_i``, weights
``w_i > 0``, ``Q = (C - c) w`` (``c`` the centre of the control points' box),
``rho = max |P_i - c|``:

    |C'| <= G = (n max|dQ| + n max|dw| rho) / w_min,
    |C''| <= M = (n(n-1) max|d2Q| + 2 n max|dw| G + n(n-1) max|d2w| rho) / w_min

(``C' = (Q' - w'(C - c)) / w``, ``C'' = (Q'' - 2 w' C' - w''(C - c)) / w``, hodograph
coefficients, convexity of the norm, ``C`` in the hull of its control points).  For an
extrusion (``d_i`` all equal) ``G_D = M_D = 0`` and the bound is ``M_A du_span^2 / 8``,
the curve's own sagitta bound.

Rows whose weights differ by rounding (``w_i1 = w_i0 (1 + delta_i)``, ``|delta_i| <=
delta``): the patch ``S'`` with row 1's weights replaced by row 0's is ruled as above;
every rational basis function changes by a factor within ``1 +- 2 delta / (1 - delta)``,
so ``|S - S'| <= zeta = 2 delta / (1 - delta) rho`` and ``|S(x) - M_T(x)| <= |S' - M'_T|
+ 2 zeta`` (``M_T - M'_T = sum l_i (S - S')(p_i)``): the certificate is taken at
``eps - 2 zeta``.  See ``docs/guarantee.md``, section 7 ("Ruled patches").
"""
from __future__ import annotations

import numpy as np

from .triangles import triangle_ratio

__all__ = ["ruled_axis", "ruled_axis_many", "ruled_bounds", "ruled_ratio", "ruled_ratio_sets", "curve_derivative_bounds"]

try:  # the compiled loop of ruled_bounds (setup.py; session 15)
    from ._csurfaces import max_rows as _compiled_max_rows, ruled_bounds as _compiled_ruled_bounds
    _COMPILED_ROWS = _compiled_max_rows()
except ImportError:  # pragma: no cover - exercised where the extension is not built
    _compiled_ruled_bounds = None
    _COMPILED_ROWS = 0

#: Whether :func:`ruled_bounds` runs the compiled loop (``ratess.steps._csurfaces``).
COMPILED = _compiled_ruled_bounds is not None

# largest relative difference of the two rows' weights treated as rounding (its effect is
# carried in the certificate as 2 zeta; not a tolerance)
_MAX_DELTA = 1e-9


def ruled_axis(net: np.ndarray):
    """``(axis, zeta)`` if the homogeneous net ``(n+1, m+1, 4)`` is ruled: degree 1 along
    ``axis`` (1: ``v``, 0: ``u``) with the two rows' weights equal up to a relative
    ``delta <= 1e-9`` (``zeta``: module docstring), else None."""
    for axis in (1, 0):
        H = net if axis == 1 else np.swapaxes(net, 0, 1)
        if H.shape[1] != 2 or H.shape[0] < 2:
            continue
        w0, w1 = H[:, 0, 3], H[:, 1, 3]
        if not (np.all(w0 > 0) and np.all(w1 > 0)):
            continue
        delta = float(np.abs(w1 / w0 - 1.0).max())
        if delta > _MAX_DELTA:
            continue
        P = H[:, :, :3] / H[:, :, 3:]
        c = 0.5 * (P.min(axis=(0, 1)) + P.max(axis=(0, 1)))
        rho = float(np.linalg.norm(P - c, axis=2).max())
        return axis, 2.0 * delta / (1.0 - delta) * rho
    return None


def ruled_axis_many(nets: list) -> list:
    """:func:`ruled_axis` of every net of ``nets`` (a list): the nets of one shape
    stacked, each axis tried on the ones not yet found ruled, every reduction per net
    over the same elements (the values :func:`ruled_axis` gives)."""
    out: list = [None] * len(nets)
    groups: dict = {}
    for k, n in enumerate(nets):
        groups.setdefault(n.shape, []).append(k)
    for shape, idx in groups.items():
        if len(shape) != 3 or shape[2] != 4:
            for k in idx:
                out[k] = ruled_axis(nets[k])
            continue
        N = np.stack([nets[k] for k in idx])  # (G, n+1, m+1, 4)
        pending = np.ones(len(idx), dtype=bool)
        for axis in (1, 0):
            H = N if axis == 1 else np.swapaxes(N, 1, 2)
            if H.shape[2] != 2 or H.shape[1] < 2 or not pending.any():
                continue
            rows = np.flatnonzero(pending)
            w0, w1 = H[rows, :, 0, 3], H[rows, :, 1, 3]
            ok = (w0 > 0).all(axis=1) & (w1 > 0).all(axis=1)
            with np.errstate(divide="ignore", invalid="ignore"):
                delta = np.abs(w1 / w0 - 1.0).max(axis=1)
            ok &= ~(delta > _MAX_DELTA)
            rows, delta = rows[ok], delta[ok]
            if not len(rows):
                continue
            Hs = H[rows]
            P = Hs[..., :3] / Hs[..., 3:]
            c = 0.5 * (P.min(axis=(1, 2)) + P.max(axis=(1, 2)))
            rho = np.linalg.norm(P - c[:, None, None, :], axis=3).max(axis=(1, 2))
            zeta = 2.0 * delta / (1.0 - delta) * rho
            for j, z in zip(rows.tolist(), zeta.tolist()):
                out[idx[j]] = (axis, z)
            pending[rows] = False
    return out


def curve_derivative_bounds(P: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(G, M)``: bounds on ``|C'|`` and ``|C''|`` over [0, 1] of the rational curves with
    Cartesian control points ``P (K, n+1, 3)`` and weights ``w (K, n+1)`` > 0 (module
    docstring); ``(K,)`` each."""
    n = P.shape[1] - 1
    K = P.shape[0]
    if n < 1:
        return np.zeros(K), np.zeros(K)
    c = 0.5 * (P.min(axis=1) + P.max(axis=1))
    rho = np.linalg.norm(P - c[:, None, :], axis=2).max(axis=1)
    Q = (P - c[:, None, :]) * w[..., None]
    wmin = w.min(axis=1)
    dQ = np.linalg.norm(np.diff(Q, axis=1), axis=2).max(axis=1)
    dw = np.abs(np.diff(w, axis=1)).max(axis=1)
    G = (n * dQ + n * dw * rho) / wmin
    if n >= 2:
        d2Q = np.linalg.norm(np.diff(Q, 2, axis=1), axis=2).max(axis=1)
        d2w = np.abs(np.diff(w, 2, axis=1)).max(axis=1)
    else:
        d2Q = np.zeros(K)
        d2w = np.zeros(K)
    M = (n * (n - 1) * d2Q + 2.0 * n * dw * G + n * (n - 1) * d2w * rho) / wmin
    return G, M


def ruled_bounds(nets: np.ndarray) -> np.ndarray:
    """``(K, 3)``: ``(M_A + M_D, G_D, 0)`` of ruled nets ``(K, n+1, 2, 4)`` (ruling along
    the second axis), in their own unit-square parameters; +inf where a weight is not
    positive or a value is not finite.  Runs the compiled loop (bit-identical) when it is
    built, else :func:`_ruled_bounds_numpy`."""
    if (_compiled_ruled_bounds is not None and nets.ndim == 4 and nets.shape[2:] == (2, 4)
            and 1 <= nets.shape[1] <= _COMPILED_ROWS):
        out = np.empty((nets.shape[0], 3))
        _compiled_ruled_bounds(np.ascontiguousarray(nets, dtype=np.float64), out)
        return out
    return _ruled_bounds_numpy(nets)


def _ruled_bounds_numpy(nets: np.ndarray) -> np.ndarray:
    """:func:`ruled_bounds` in numpy: the reference of the compiled loop and its fallback."""
    out = np.full((nets.shape[0], 3), np.inf)
    w = nets[:, :, 0, 3]
    good = np.all(w > 0, axis=1) & np.all(nets[:, :, :, 3] > 0, axis=(1, 2)) & np.all(np.isfinite(nets), axis=(1, 2, 3))
    if not good.any():
        return out
    H = nets[good]
    w = H[:, :, 0, 3]
    P0 = H[:, :, 0, :3] / H[:, :, 0, 3:]
    P1 = H[:, :, 1, :3] / H[:, :, 1, 3:]
    _, MA = curve_derivative_bounds(P0, w)
    GD, MD = curve_derivative_bounds(P1 - P0, w)
    out[good] = np.stack([MA + MD, GD, np.zeros(len(MA))], axis=1)
    return out


def ruled_ratio(nets: np.ndarray, tri_local: np.ndarray, eps: np.ndarray, zeta) -> np.ndarray:
    """Certificate ratio (<= 1: certified) of each triangle ``tri_local (K, 3, 2)`` given
    in the unit-square parameters of its restricted ruled net ``nets (K, n+1, 2, 4)``
    (ruling along the second axis), at ``eps (K,)``, with the weight-rounding term
    ``zeta`` (scalar or ``(K,)``).  ``(K,)``; +inf where ``eps <= 2 zeta`` or the bounds
    are unusable."""
    return ruled_ratio_sets(nets, tri_local[None], eps, zeta)[0]


def ruled_ratio_sets(nets: np.ndarray, tri_sets: np.ndarray, eps: np.ndarray, zeta) -> np.ndarray:
    """:func:`ruled_ratio` of ``J`` triangles per net at once, the bounds of each net taken
    once: ``tri_sets (J, K, 3, 2)`` (or ``(J, 1, 3, 2)``, broadcast over the nets), the
    other arguments as there.  ``(J, K)``: row ``j`` equals ``ruled_ratio(nets,
    tri_sets[j], eps, zeta)`` bit for bit (the same element-wise operations)."""
    K = nets.shape[0]
    J = tri_sets.shape[0]
    D = ruled_bounds(nets)
    room = np.asarray(eps, dtype=np.float64) - 2.0 * np.asarray(zeta, dtype=np.float64)
    room = np.broadcast_to(room, (K,))
    out = np.full((J, K), np.inf)
    ok = np.all(np.isfinite(D), axis=1) & (room > 0)
    if ok.any():
        n_ok = int(np.count_nonzero(ok))
        tri = np.broadcast_to(tri_sets, (J, K, 3, 2))[:, ok].reshape(J * n_ok, 3, 2)
        Dk = np.broadcast_to(D[ok], (J, n_ok, 3)).reshape(J * n_ok, 3)
        sk = np.broadcast_to(8.0 * room[ok], (J, n_ok)).reshape(J * n_ok)
        out[:, ok] = triangle_ratio(Dk, sk, tri, iterations=4).reshape(J, n_ok)
    return out
