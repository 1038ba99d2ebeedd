"""OpenCASCADE as an independent oracle for :mod:`ratess.bezier` (tests only).

Builds ``Geom_BezierCurve`` / ``Geom_BezierSurface`` from our homogeneous nets (OCC takes
*unweighted* poles plus a separate weight array) and evaluates OCC's ``D2`` at given
parameters, returning numpy arrays in our derivative order.

OCC facts this relies on (OCCT 7.8 / 8.0):

* the Bézier degree is at most ``Geom_BezierCurve.MaxDegree() == 25`` (same for surfaces);
* at least 2 poles are needed in every direction (degree 0 is rejected);
* weights must exceed ``gp::Resolution()``; when all weights are equal OCC silently stores
  a non-rational curve with the same poles, which is the same curve (tested);
* ``Geom_BezierSurface`` poles are ``Array2`` with rows along U, columns along V;
* ``Geom_Surface.D2(U, V, P, D1U, D1V, D2U, D2V, D2UV)`` puts the mixed partial *last*;
  :func:`occ_surface_derivs` reorders it to ours ``(S, S_u, S_v, S_uu, S_uv, S_vv)``.
"""
from __future__ import annotations

import numpy as np

from OCP.Geom import Geom_BezierCurve, Geom_BezierSurface
from OCP.gp import gp_Pnt, gp_Vec

try:  # OCP 7.8 exposes the TColgp / TColStd typedefs
    from OCP.TColgp import TColgp_Array1OfPnt as _Array1Pnt
    from OCP.TColgp import TColgp_Array2OfPnt as _Array2Pnt
    from OCP.TColStd import TColStd_Array1OfReal as _Array1Real
    from OCP.TColStd import TColStd_Array2OfReal as _Array2Real
except ImportError:  # OCP 8.0 binds the NCollection templates directly
    from OCP.OCP.collections import Array1_double as _Array1Real
    from OCP.OCP.collections import Array1_gp_Pnt as _Array1Pnt
    from OCP.OCP.collections import Array2_double as _Array2Real
    from OCP.OCP.collections import Array2_gp_Pnt as _Array2Pnt

from ..bezier import as_curve, as_surface
from ..errors import InvalidInputError

__all__ = ["MAX_DEGREE", "occ_bezier_curve", "occ_bezier_surface", "occ_curve_derivs", "occ_surface_derivs"]

MAX_DEGREE = int(Geom_BezierCurve.MaxDegree_s())


def _check_dims(shape: tuple[int, ...], what: str) -> None:
    if shape[-1] != 4:
        raise InvalidInputError(f"OCC {what}s are 3D: the net must end in 4 = d+1 entries; got shape {shape}")
    for k in shape[:-1]:
        if k < 2 or k - 1 > MAX_DEGREE:
            raise InvalidInputError(
                f"OCC {what}s need degree 1..{MAX_DEGREE} in every direction; got shape {shape}"
            )


def occ_bezier_curve(P) -> Geom_BezierCurve:
    """``Geom_BezierCurve`` from a homogeneous 3D net ``P`` of shape ``(n+1, 4)``, ``1 <= n <= 25``."""
    P = as_curve(P)
    _check_dims(P.shape, "curve")
    n1 = P.shape[0]
    poles = _Array1Pnt(1, n1)
    weights = _Array1Real(1, n1)
    for i in range(n1):
        w = float(P[i, 3])
        poles.SetValue(i + 1, gp_Pnt(*(float(x) / w for x in P[i, :3])))
        weights.SetValue(i + 1, w)
    return Geom_BezierCurve(poles, weights)


def occ_bezier_surface(S) -> Geom_BezierSurface:
    """``Geom_BezierSurface`` from a homogeneous 3D net ``S`` of shape ``(n+1, m+1, 4)``."""
    S = as_surface(S)
    _check_dims(S.shape, "surface")
    n1, m1 = S.shape[:2]
    poles = _Array2Pnt(1, n1, 1, m1)
    weights = _Array2Real(1, n1, 1, m1)
    for i in range(n1):
        for j in range(m1):
            w = float(S[i, j, 3])
            poles.SetValue(i + 1, j + 1, gp_Pnt(*(float(x) / w for x in S[i, j, :3])))
            weights.SetValue(i + 1, j + 1, w)
    return Geom_BezierSurface(poles, weights)


def _xyz(p) -> tuple[float, float, float]:
    return (p.X(), p.Y(), p.Z())


def occ_curve_derivs(P, t) -> np.ndarray:
    """OCC's point, first and second derivative of the rational Bézier curve ``P``.

    ``P``: ``(n+1, 4)``; ``t``: ``(T,)``.  Returns ``(3, T, 3)`` like
    :func:`ratess.bezier.curve_derivs`.
    """
    curve = occ_bezier_curve(P)
    t = np.atleast_1d(np.asarray(t, dtype=np.float64))
    if t.ndim != 1:
        raise InvalidInputError(f"t must be 1-D (T,); got shape {t.shape}")
    out = np.empty((3, t.shape[0], 3))
    for k, tk in enumerate(t):
        p, v1, v2 = gp_Pnt(), gp_Vec(), gp_Vec()
        curve.D2(float(tk), p, v1, v2)
        out[0, k], out[1, k], out[2, k] = _xyz(p), _xyz(v1), _xyz(v2)
    return out


def occ_surface_derivs(S, u, v) -> np.ndarray:
    """OCC's value and partials up to order 2 of the rational Bézier surface ``S``.

    ``S``: ``(n+1, m+1, 4)``; ``u, v``: ``(N,)`` paired.  Returns ``(6, N, 3)`` in our
    order ``(S, S_u, S_v, S_uu, S_uv, S_vv)`` (OCC's D2 yields ``D2U, D2V, D2UV``).
    """
    surface = occ_bezier_surface(S)
    u = np.atleast_1d(np.asarray(u, dtype=np.float64))
    v = np.atleast_1d(np.asarray(v, dtype=np.float64))
    if u.ndim != 1 or u.shape != v.shape:
        raise InvalidInputError(f"u and v must be paired 1-D arrays; got {u.shape} and {v.shape}")
    out = np.empty((6, u.shape[0], 3))
    for k in range(u.shape[0]):
        p = gp_Pnt()
        du, dv, duu, dvv, duv = gp_Vec(), gp_Vec(), gp_Vec(), gp_Vec(), gp_Vec()
        surface.D2(float(u[k]), float(v[k]), p, du, dv, duu, dvv, duv)
        out[:, k] = [_xyz(p), _xyz(du), _xyz(dv), _xyz(duu), _xyz(duv), _xyz(dvv)]
    return out
