"""A certificate for triangles on extrusion patches (cylinders, linear extrusions).

A rational Bézier patch of degree 1 in ``v`` whose two rows carry the same weights,

    S(u, v) = A(u) + v D(u),   D(u) = sum_i B_i(u) w_i d_i / w(u),   d_i = P_i1 - P_i0,

is an extrusion of the rational curve ``A`` (row 0 of the net) along ``h`` when every
``d_i`` equals ``h``; with ``eta = max_i |d_i - h|`` (``h`` the mean of the ``d_i``),
``|D(u) - h| <= eta`` for every ``u`` (convex combination).  For a parameter triangle
``T`` with vertices ``p_i = (u_i, v_i)`` and the *linear* interpolant
``M_T(x) = sum_i l_i S(p_i)`` (``l`` the barycentric coordinates of ``x`` in ``T``;
``M_T`` maps ``T`` onto the flat triangle ``conv{S(p_i)}``, edges onto edges):

    S(x) - M_T(x) = [A(u_x) - sum l_i A(u_i)] + [v_x E(u_x) - sum l_i v_i E(u_i)],

``E = D - h`` (the ``v h`` terms cancel: ``v`` is linear).  Taylor at ``u_x = sum l_i u_i``
with ``M = sup |A''|`` over ``[u_min, u_max]`` bounds the first bracket by
``(M / 2) sum l_i (u_i - u_x)^2 <= M (u_max - u_min)^2 / 8`` (a variance of values in an
interval of that width), the second by ``2 eta`` (``v`` in [0, 1]).  Rows whose weights
differ by rounding (``w_i1 = w_i0 (1 + delta_i)``, ``|delta_i| <= delta``): the patch
``S'`` with row 1's weights replaced by row 0's is an exact ruled patch as above, every
rational basis function changes by a factor within ``1 +- 2 delta / (1 - delta)``, so
``|S - S'| <= zeta = 2 delta / (1 - delta) rho`` (``rho`` the largest distance of a
control point to the centre of their box) and ``|S(x) - M_T(x)| <= |S' - M'_T| + 2 zeta``
(``M_T - M'_T = sum l_i (S - S')(p_i)``); ``eta`` then carries ``zeta`` too.  ``M`` is bounded on
the curve restricted (blossoming) to ``[u_min, u_max]``, reparameterized to [0, 1], so
that ``(u_max - u_min) = 1`` there: with ``Q = A - c w`` (translated by the centre ``c``
of the control points' box), ``rho = max |P_i - c|``, ``w_min = min w_i > 0``,

    A' = (Q' - w' (A - c)) / w,        |A'| <= G = (n max|dQ| + n max|dw| rho) / w_min,
    A'' = (Q'' - 2 w' A' - w'' (A - c)) / w,
    M <= (n(n-1) max|d2Q| + 2 n max|dw| G + n(n-1) max|d2w| rho) / w_min,

(hodograph coefficients, convexity of the norm; ``A`` lies in the hull of its control
points).  The triangle is certified at ``eps`` when ``M / 8 + 2 eta <= eps``.  See
``docs/guarantee.md``, section 7 ("Extrusion patches").  Pure numpy.
"""
from __future__ import annotations

import numpy as np

__all__ = ["extrusion_curve", "extrusion_ratio", "extrusion_curve_bound"]

# relative size of the row differences' spread below which a patch is treated as an
# extrusion (the spread itself is carried in the certificate as 2 eta; not a tolerance)
_MAX_SPREAD = 1e-9


def extrusion_curve(net: np.ndarray):
    """``(axis, A (n+1, 4), eta)`` if the homogeneous net ``(n+1, m+1, 4)`` is an
    extrusion along ``v`` (``axis = 1``: ``m = 1``) or along ``u`` (``axis = 0``), else
    None.  ``A``: the homogeneous net of the extruded curve (parameter the other axis);
    ``eta``: the largest deviation of the row differences from their mean, plus the
    weight-rounding term ``zeta``."""
    for axis in (1, 0):
        H = net if axis == 1 else np.swapaxes(net, 0, 1)
        if H.shape[1] != 2 or H.shape[0] < 2:
            continue
        w0, w1 = H[:, 0, 3], H[:, 1, 3]
        if not (np.all(w0 > 0) and np.all(w1 > 0)):
            continue
        # rows whose weights differ by rounding: S' (row 1 with row 0's weights) differs
        # from S by zeta <= 2 delta / (1 - delta) rho (module docstring)
        delta = float(np.abs(w1 / w0 - 1.0).max())
        if delta > _MAX_SPREAD:
            continue
        P = H[:, :, :3] / H[:, :, 3:]
        d = P[:, 1] - P[:, 0]
        h = d.mean(axis=0)
        eta = float(np.linalg.norm(d - h, axis=1).max())
        c = 0.5 * (P.min(axis=(0, 1)) + P.max(axis=(0, 1)))
        rho = float(np.linalg.norm(P - c, axis=2).max())
        zeta = 2.0 * delta / (1.0 - delta) * rho
        ext = float(np.ptp(P, axis=(0, 1)).max())
        if eta <= _MAX_SPREAD * max(ext, 1e-300):
            return axis, np.ascontiguousarray(H[:, 0, :]), eta + zeta
    return None


def extrusion_curve_bound(A: np.ndarray) -> np.ndarray:
    """Bound ``M`` on ``|A''|`` (module docstring) of each homogeneous curve
    ``A (K, n+1, 4)`` over its own parameter interval [0, 1]; +inf where a weight is not
    positive.  Returns ``(K,)``."""
    n = A.shape[1] - 1
    w = A[..., 3]
    out = np.full(A.shape[0], np.inf)
    good = np.all(w > 0, axis=1) & np.all(np.isfinite(A), axis=(1, 2))
    if not good.any() or n < 1:
        return np.where(good, 0.0, out) if n < 1 else out
    A, w = A[good], w[good]
    P = A[..., :3] / w[..., None]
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
        d2Q = np.zeros(len(w))
        d2w = np.zeros(len(w))
    M = (n * (n - 1) * d2Q + 2.0 * n * dw * G + n * (n - 1) * d2w * rho) / wmin
    out[good] = M
    return out


def extrusion_ratio(A_restricted: np.ndarray, eta: np.ndarray, eps: np.ndarray) -> np.ndarray:
    """``(M / 8 + 2 eta) / eps`` of each triangle (<= 1: certified), ``A_restricted
    (K, n+1, 4)`` the extruded curve restricted to the triangle's extent along it, ``eta
    (K,)``, ``eps (K,)`` > 0.  Returns ``(K,)``."""
    return (extrusion_curve_bound(A_restricted) / 8.0 + 2.0 * eta) / eps
