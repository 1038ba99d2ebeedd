"""First-derivative bounds of rational Bézier curves and surfaces (pure numpy).

The mesher needs them for one term of its error budget: the sliver between a trimming
pcurve and its chord in the (u, v) domain (see ``docs/guarantee.md``).  They follow the
same homogeneous idea as the paper's second-derivative bounds:

    r_u = (R_u - r w_u) / w = (R~_u - (r - c) w_u) / w,    R~ = R - c w,

for any centre ``c``.  With rho = max_ij |P_ij - c| >= |r - c| (convex hull) and
w >= w_min = min_ij w_ij,

    |r_u| <= max_ij ( |Delta_u R~|_ij + rho |Delta_u w|_ij ) * n / w_min,

the max taken over the Bézier coefficients of the hodograph (convexity of the norm).
"""
from __future__ import annotations

import numpy as np

from ..bezier import as_curve, as_surface
from ..errors import InvalidInputError

__all__ = ["curve_speed_bound", "surface_gradient_bound", "surface_gradient_bounds_many"]

try:  # the compiled loop of surface_gradient_bounds_many (setup.py; session 15)
    from ._csurfaces import gradient_bounds as _compiled_gradients
except ImportError:  # pragma: no cover - exercised where the extension is not built
    _compiled_gradients = None

#: Whether :func:`surface_gradient_bounds_many` runs the compiled loop.
COMPILED = _compiled_gradients is not None


def _centre_and_radius(points: np.ndarray) -> tuple[np.ndarray, float]:
    """Centre of the axis-aligned box of ``points (K, d)`` and the largest distance to it."""
    lo = points.min(axis=0)
    hi = points.max(axis=0)
    c = 0.5 * (lo + hi)
    rho = float(np.sqrt(((points - c) ** 2).sum(axis=1)).max())
    return c, rho


def curve_speed_bound(P) -> float:
    """An upper bound of |r'(s)| over s in [0, 1] for the rational Bézier curve ``P``.

    ``P``: ``(n+1, d+1)`` homogeneous.  Returns a float (0 for a single point).
    """
    P = as_curve(P)
    n = P.shape[0] - 1
    if n == 0:
        return 0.0
    w = P[:, -1]
    pts = P[:, :-1] / w[:, None]
    c, rho = _centre_and_radius(pts)
    Rt = P[:, :-1] - c[None, :] * w[:, None]
    dR = np.linalg.norm(np.diff(Rt, axis=0), axis=1)
    dw = np.abs(np.diff(w))
    return float(n * (dR + rho * dw).max() / w.min())


def surface_gradient_bound(S) -> tuple[float, float]:
    """Upper bounds ``(G_u, G_v)`` of |r_u| and |r_v| over [0, 1]^2 for the patch ``S``.

    ``S``: ``(n+1, m+1, d+1)`` homogeneous.  |r_u du + r_v dv| <= G_u |du| + G_v |dv|.
    """
    S = as_surface(S)
    n, m = S.shape[0] - 1, S.shape[1] - 1
    w = S[..., -1]
    pts = (S[..., :-1] / w[..., None]).reshape(-1, S.shape[-1] - 1)
    c, rho = _centre_and_radius(pts)
    Rt = S[..., :-1] - c * w[..., None]
    w_min = float(w.min())
    out = []
    for axis, deg in ((0, n), (1, m)):
        if deg == 0:
            out.append(0.0)
            continue
        dR = np.linalg.norm(np.diff(Rt, axis=axis), axis=-1)
        dw = np.abs(np.diff(w, axis=axis))
        out.append(float(deg * (dR + rho * dw).max() / w_min))
    return out[0], out[1]


def surface_gradient_bounds_many(S) -> np.ndarray:
    """:func:`surface_gradient_bound` of ``K`` patches of one degree at once.

    ``S``: ``(K, n+1, m+1, d+1)`` homogeneous nets (positive weights).  Returns ``(K, 2)``
    = ``(G_u, G_v)`` per patch, the same bound (and the same arithmetic) as the scalar
    function, vectorized over the patches."""
    S = np.asarray(S, dtype=np.float64)
    if S.ndim != 4 or S.shape[-1] < 2:
        raise InvalidInputError(f"S must have shape (K, n+1, m+1, d+1); got {S.shape}")
    if not np.all(np.isfinite(S)) or not np.all(S[..., -1] > 0):
        raise InvalidInputError("S must be finite with positive weights")
    return _gradient_bounds_unchecked(S)


def _gradient_bounds_unchecked(S: np.ndarray) -> np.ndarray:
    """:func:`surface_gradient_bounds_many` of float64 nets already known to be finite
    with positive weights: the compiled loop (``ratess.steps._csurfaces.gradient_bounds``,
    bit-identical) when it is built and ``d <= 3``, else :func:`_gradient_bounds_numpy`."""
    if _compiled_gradients is not None and 2 <= S.shape[-1] <= 4 and S.shape[1] and S.shape[2]:
        out = np.empty((S.shape[0], 2))
        _compiled_gradients(np.ascontiguousarray(S), out)
        return out
    return _gradient_bounds_numpy(S)


def _gradient_bounds_numpy(S: np.ndarray) -> np.ndarray:
    """:func:`surface_gradient_bounds_many` in numpy: the reference of the compiled loop
    and its fallback (``S`` checked by the caller)."""
    K, n1, m1, d1 = S.shape
    w = S[..., -1]
    pts = (S[..., :-1] / w[..., None]).reshape(K, -1, d1 - 1)
    c = 0.5 * (pts.min(axis=1) + pts.max(axis=1))  # (K, d)
    rho = np.sqrt(((pts - c[:, None, :]) ** 2).sum(axis=2)).max(axis=1)  # (K,)
    Rt = S[..., :-1] - c[:, None, None, :] * w[..., None]
    w_min = w.reshape(K, -1).min(axis=1)
    out = np.zeros((K, 2))
    for j, (axis, deg) in enumerate(((1, n1 - 1), (2, m1 - 1))):
        if deg == 0:
            continue
        dR = np.linalg.norm(np.diff(Rt, axis=axis), axis=-1)
        dw = np.abs(np.diff(w, axis=axis))
        out[:, j] = deg * (dR + rho[:, None, None] * dw).reshape(K, -1).max(axis=1) / w_min
    return out
