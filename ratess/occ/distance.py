"""Exact distances to, and samples on, the ORIGINAL OpenCASCADE faces: the oracle of
:mod:`ratess.verify`.

Nothing here uses ratess's Bézier conversion: every number comes from the OCC shape
itself (its surfaces, pcurves and 3D edge curves), so the check it feeds is independent
of the mesher.

Distance to a union of faces (not to a solid)
---------------------------------------------
The distance from a point ``p`` to a trimmed face ``F`` is attained either at an
interior point of ``F`` where ``p - x`` is normal to the surface (a critical point of the
distance on the *untrimmed* surface that lies inside the trim), or on the boundary of
``F`` (on an edge: a critical point of the distance along the edge curve, or an edge end
point).  :meth:`FaceSet.distance` computes exactly that:

* the global minimum over the face's uv box first (``Extrema_ExtPS``, flag MIN): if it is no better than the best distance so far, the face is skipped; if
  its foot is clearly inside the trim, it is the face distance (the face lies within the
  box).  Otherwise:
* on non-analytic surfaces, a Newton projection (``ShapeAnalysis_Surface.NextValueOfUV``)
  from the nearest of 48 x 48 seeds spread at equal 3D arc-length steps is taken too:
  OCC's sampled-grid Extrema (and ``BRepExtrema_DistShapeShape``, built on it) was
  measured to miss the foot by 1.27 instead of 0.0006 on the strongly rational B-spline
  face of ``samples/freeform.step``;
* ``Extrema_ExtPS`` on the face's surface over the face's uv bounds gives the critical
  points (analytic solvers for planes, cylinders, cones, spheres, tori; a sampled grid
  plus Newton for other surfaces); each foot is classified against the trim (see
  below) and only feet strictly IN the face are kept (a foot OCC classifies ON, within
  the face's tolerance of the boundary, may lie outside the face, where the distance is
  to the boundary: the exact edge distances stand for it, never below the truth);
* ``Extrema_ExtPC`` on every (non-degenerate) edge of the face, plus the edge end points;
* the face distance is the minimum of the two.

A point inside a closed solid is therefore at its true distance from the boundary
surface, never 0.  Faces are culled per point by their bounding boxes (``Bnd_Box`` from
the exact geometry, not from a triangulation, united with the face's edge boxes and, on
spheres and tori, the interior extremes in closed form, see ``FaceSet._compute_boxes``:
OCC's box alone was measured to miss part of a torus face; a box distance is a lower
bound of the face distance): faces are visited in increasing box distance and a point stops once its
next box is farther than the best exact distance found.  Edges are culled the same way
by their own boxes.

When an Extrema query fails or raises, that (point, face) pair falls back to
``BRepExtrema_DistShapeShape`` (vertex vs face).  If that fails too, the distance to the
nearest of a few known points of the face (its edge end points and a surface point) is
used: an upper bound of the face distance, never a silent 0.  Every fallback is counted
in :attr:`FaceSet.stats`.

Trim classification
-------------------
Each face's boundary in uv is discretized from its pcurves (every edge occurrence, so
both sides of a seam) until the chord sagitta, measured at interval midpoints, is below
``1e-4`` of the uv box diagonal.  A uv point farther from that polygon than a band (twice
the largest measured sagitta plus the largest gap between consecutive pcurve ends) is
classified by even-odd crossing counting in numpy; points inside the band go to OCC's
``IntTools_FClass2d`` (which itself hands points near the boundary to the exact
``BRepClass_FClassifier``).

Face indices
------------
Faces are numbered in the order of ``TopExp.MapShapes(shape, TopAbs_FACE)`` (first
occurrence in a depth-first walk of the shape, each face once), 0-based.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy.spatial import cKDTree

from OCP.Bnd import Bnd_Box
from OCP.BRep import BRep_Tool
from OCP.BRepAdaptor import BRepAdaptor_Curve, BRepAdaptor_Curve2d, BRepAdaptor_Surface
from OCP.BRepBndLib import BRepBndLib
from OCP.BRepBuilderAPI import BRepBuilderAPI_Copy, BRepBuilderAPI_MakeVertex
from OCP.BRepExtrema import BRepExtrema_DistShapeShape
from OCP.BRepGProp import BRepGProp
from OCP.BRepMesh import BRepMesh_IncrementalMesh
from OCP.BRepTools import BRepTools
from OCP.collections import IndexedMap_TopoDS_Shape_TopTools_ShapeMapHasher as _ShapeMap
from OCP.Extrema import Extrema_ExtAlgo_Grad, Extrema_ExtFlag_MIN, Extrema_ExtPC, Extrema_ExtPS
from OCP.GCPnts import GCPnts_AbscissaPoint
from OCP.GeomAbs import (
    GeomAbs_BezierSurface,
    GeomAbs_BSplineSurface,
    GeomAbs_Circle,
    GeomAbs_Cone,
    GeomAbs_Cylinder,
    GeomAbs_Line,
    GeomAbs_Plane,
    GeomAbs_Sphere,
    GeomAbs_Torus,
)
from OCP.gp import gp_Pnt, gp_Pnt2d, gp_Vec
from OCP.GProp import GProp_GProps
from OCP.IntTools import IntTools_FClass2d
from OCP.ShapeAnalysis import ShapeAnalysis_Surface
from OCP.TopAbs import TopAbs_EDGE, TopAbs_FACE, TopAbs_IN, TopAbs_ON, TopAbs_REVERSED
from OCP.TopExp import TopExp, TopExp_Explorer
from OCP.TopLoc import TopLoc_Location
from OCP.TopoDS import TopoDS, TopoDS_Face, TopoDS_Shape

from ..errors import InvalidInputError

__all__ = ["FaceSet", "Triangulation", "occ_triangulation"]

# parameter tolerance handed to the Extrema solvers (parameter space, not a length)
_EXTREMA_PARAM_TOL = 1e-10
_ANALYTIC = (GeomAbs_Plane, GeomAbs_Cylinder, GeomAbs_Cone, GeomAbs_Sphere, GeomAbs_Torus)


def _unique_faces(shape: TopoDS_Shape) -> list[TopoDS_Face]:
    fmap = _ShapeMap()
    TopExp.MapShapes_s(shape, TopAbs_FACE, fmap)
    return [TopoDS.Face(fmap.FindKey(i)) for i in range(1, fmap.Extent() + 1)]


def _as_points(points, what: str = "points") -> np.ndarray:
    """``points`` as a finite float64 ``(N, 3)`` array (the verifier's own check)."""
    from ..verify import _as_points as check

    return check(points, what)


def _box_of(shape, gap_rel: float = 1e-9, optimal: bool = False) -> np.ndarray | None:
    """(2, 3) exact-geometry box of a face or edge (not from a triangulation), enlarged
    by a relative ``gap_rel``; None if OCC fails or the box is void.  ``optimal``: OCC's
    ``AddOptimal`` (numerical extremes over the geometry) instead of ``Add``."""
    box = Bnd_Box()
    try:
        if optimal:
            BRepBndLib.AddOptimal_s(shape, box, False, True)
        else:
            BRepBndLib.Add_s(shape, box, False)
    except Exception:
        return None
    if box.IsVoid():
        return None
    a, b = box.CornerMin(), box.CornerMax()
    out = np.array([[a.X(), a.Y(), a.Z()], [b.X(), b.Y(), b.Z()]])
    if not np.all(np.isfinite(out)):
        return None
    g = gap_rel * max(1.0, float(np.max(np.abs(out))))
    out[0] -= g
    out[1] += g
    return out


def _pole_box(surf, uv_bounds) -> np.ndarray | None:
    """(2, 3) box of the poles of a B-spline or Bezier surface (``BRepAdaptor_Surface``,
    located) restricted to the uv box ``(u0, u1, v0, v1)`` (clipped to the surface's own
    domain): it contains the surface over that box by the convex hull property when every
    weight is positive.  None for other surfaces, non-positive weights or OCC failure."""
    t = surf.GetType()
    try:
        if t == GeomAbs_BSplineSurface:
            s = surf.BSpline().Copy()
        elif t == GeomAbs_BezierSurface:
            s = surf.Bezier().Copy()
        else:
            return None
        U0, U1, V0, V1 = s.Bounds()
        u0, u1, v0, v1 = uv_bounds
        if not s.IsUPeriodic():
            u0, u1 = max(u0, U0), min(u1, U1)
        if not s.IsVPeriodic():
            v0, v1 = max(v0, V0), min(v1, V1)
        if u1 > u0 and v1 > v0:
            s.Segment(u0, u1, v0, v1)
        nu, nv = s.NbUPoles(), s.NbVPoles()
        P = np.array([[(q.X(), q.Y(), q.Z()) for q in (s.Pole(i, j) for j in range(1, nv + 1))]
                      for i in range(1, nu + 1)]).reshape(-1, 3)
        W = np.array([s.Weight(i, j) for i in range(1, nu + 1) for j in range(1, nv + 1)])
    except Exception:
        return None
    if not (np.all(W > 0) and np.all(np.isfinite(P))):
        return None
    return np.stack([P.min(axis=0), P.max(axis=0)])


def _box_distance2(P: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """(N, 3) points, (B, 2, 3) boxes -> (N, B) squared distance point-to-box (one
    coordinate at a time: (N, B) temporaries only)."""
    out = np.zeros((len(P), len(boxes)))
    for a in range(3):
        p = P[:, a : a + 1]
        g = np.maximum(boxes[None, :, 0, a] - p, p - boxes[None, :, 1, a])
        np.maximum(g, 0.0, out=g)
        g *= g
        out += g
    return out


@dataclass
class Triangulation:
    """An OCC ``BRepMesh`` triangulation of a face set, as plain arrays.

    ``vertices`` (V, 3), ``triangles`` (T, 3) int64 (wound by the face orientation),
    ``triangle_face`` (T,) the face index of each triangle, ``deflection`` the largest
    deflection BRepMesh reports for its faces (``Poly_Triangulation.Deflection``; an
    estimate measured by BRepMesh, not a proven bound), ``node_tolerance`` the largest
    tolerance of the faces/edges meshed (nodes lie on the faces within it), ``failed``
    the faces that produced no triangles.  Vertices are per face (not merged along
    edges)."""

    vertices: np.ndarray
    triangles: np.ndarray
    triangle_face: np.ndarray
    deflection: float
    node_tolerance: float
    failed: list[int]


class _Edge:
    """Cached Extrema machinery of one edge: its curve adaptor, an initialized
    ``Extrema_ExtPC``, its end points and its box."""

    __slots__ = ("edge", "curve", "ext", "ends", "degenerate", "t0", "t1", "ok", "box", "closed")

    def __init__(self, edge):
        self.edge = edge
        self.degenerate = bool(BRep_Tool.Degenerated_s(edge))
        self.curve = None
        self.ext = None
        self.ok = True
        self.t0 = self.t1 = 0.0
        ends = []
        if not self.degenerate:
            try:
                self.curve = BRepAdaptor_Curve(edge)
                self.t0 = self.curve.FirstParameter()
                self.t1 = self.curve.LastParameter()
                self.ext = Extrema_ExtPC()
                self.ext.Initialize(self.curve, self.t0, self.t1, _EXTREMA_PARAM_TOL)
                ends = [self.curve.Value(self.t0), self.curve.Value(self.t1)]
            except Exception:  # OCC failure: the face-level fallback takes over
                self.ok = False
        if not ends:
            ends = [gp_Pnt(*q) for q in _edge_vertex_points(edge)]
        self.ends = ends
        #: a line segment ("line", A, B) or a circular arc ("circle", O, X, Y, N, R,
        #: t0, t1) for :meth:`distance2_closed`, else None
        self.closed = None
        if self.ok and self.curve is not None and len(ends) == 2:
            try:
                self.closed = self._closed_form()
            except Exception:
                self.closed = None
        box = _box_of(edge) if not self.degenerate else None
        if box is None:
            pts = np.array([(q.X(), q.Y(), q.Z()) for q in ends]).reshape(-1, 3)
            if self.degenerate and len(pts):
                box = np.stack([pts.min(axis=0), pts.max(axis=0)])
            else:  # unknown extent: never cull
                box = np.array([[-np.inf] * 3, [np.inf] * 3])
        self.box = box

    def _closed_form(self):
        t = self.curve.GetType()
        A, B = (np.array([q.X(), q.Y(), q.Z()]) for q in self.ends)
        if t == GeomAbs_Line:
            return ("line", A, B)
        if t == GeomAbs_Circle and self.t1 > self.t0 and self.t1 - self.t0 <= 2 * math.pi * (1 + 1e-12):
            c = self.curve.Circle()
            ax = c.Position()
            O, X, Y, N = (np.array([v.X(), v.Y(), v.Z()]) for v in (ax.Location(), ax.XDirection(),
                                                                   ax.YDirection(), ax.Direction()))
            R = float(c.Radius())
            # OCC's parametrization, checked at the ends and the middle
            tm = 0.5 * (self.t0 + self.t1)
            qm = self.curve.Value(tm)
            for tt, ref in ((self.t0, A), (self.t1, B), (tm, np.array([qm.X(), qm.Y(), qm.Z()]))):
                mine = O + R * (math.cos(tt) * X + math.sin(tt) * Y)
                if not np.linalg.norm(mine - ref) <= 1e-9 * max(1.0, float(np.abs(ref).max())):
                    return None
            return ("circle", O, X, Y, N, R, self.t0, self.t1)
        return None

    def distance2_closed(self, P: np.ndarray) -> np.ndarray:
        """(n, 3) -> (n,) squared distances to a line segment or circular arc edge
        (``closed``) in closed form: the orthogonal foot when it lies on the segment /
        within the arc, and the two end points."""
        c = self.closed
        A, B = (np.array([q.X(), q.Y(), q.Z()]) for q in self.ends)
        out = np.minimum(np.sum((P - A) ** 2, axis=1), np.sum((P - B) ** 2, axis=1))
        if c[0] == "line":
            D = c[2] - c[1]
            dd = float(D @ D)
            if dd > 0:
                t = np.clip(((P - c[1]) @ D) / dd, 0.0, 1.0)
                out = np.minimum(out, np.sum((P - (c[1] + t[:, None] * D)) ** 2, axis=1))
            return out
        _, O, X, Y, N, R, t0, t1 = c
        q = P - O
        x, y = q @ X, q @ Y
        rho = np.hypot(x, y)
        th = t0 + np.mod(np.arctan2(y, x) - t0, 2 * math.pi)
        on = (th <= t1) & (rho > 0)
        ang = np.where(on, th, t0)
        F = O + R * (np.cos(ang)[:, None] * X + np.sin(ang)[:, None] * Y)
        foot = np.sum((P - F) ** 2, axis=1)
        return np.where(on, np.minimum(out, foot), out)

    def distance2(self, p: gp_Pnt) -> float:
        """Squared distance from ``p`` to the edge; raises on OCC failure."""
        out = math.inf
        for q in self.ends:
            d2 = p.SquareDistance(q)
            if d2 < out:
                out = d2
        if self.degenerate:
            return out
        if not self.ok:
            raise RuntimeError("edge adaptor failed")
        self.ext.Perform(p)
        if self.ext.IsDone():
            for i in range(1, self.ext.NbExt() + 1):
                d2 = self.ext.SquareDistance(i)
                if d2 < out:
                    out = d2
        else:
            # e.g. a point on the axis of a circle (every point extremal): the distance
            # is attained everywhere, e.g. at the mid parameter
            m = self.curve.Value(0.5 * (self.t0 + self.t1))
            out = min(out, p.SquareDistance(m))
        return out


def _edge_vertex_points(edge) -> np.ndarray:
    out = []
    try:
        for v in (TopExp.FirstVertex_s(edge), TopExp.LastVertex_s(edge)):
            if not v.IsNull():
                q = BRep_Tool.Pnt_s(v)
                out.append((q.X(), q.Y(), q.Z()))
    except Exception:
        pass
    return np.array(out, dtype=np.float64).reshape(-1, 3)


class _UVTrim:
    """The trim of one face as a uv polygon, for fast classification (module docstring).

    Raises on OCC failure; the caller then classifies with ``IntTools_FClass2d`` only."""

    def __init__(self, face: TopoDS_Face, uv_bounds, class2d):
        u0, u1, v0, v1 = uv_bounds
        diag = math.hypot(u1 - u0, v1 - v0)
        if not (math.isfinite(diag) and diag > 0):
            raise ValueError("degenerate uv box")
        target = 1e-4 * diag
        polys, ends = [], []
        sag_max = 0.0
        exp = TopExp_Explorer(face, TopAbs_EDGE)
        while exp.More():
            edge = TopoDS.Edge(exp.Current())
            exp.Next()
            c2 = BRepAdaptor_Curve2d(edge, face)
            t0, t1 = c2.FirstParameter(), c2.LastParameter()
            if c2.GetType() == GeomAbs_Line:  # a segment: its two ends are exact
                pts = np.array([_p2(c2.Value(float(t0))), _p2(c2.Value(float(t1)))])
                polys.append(pts)
                ends.append(pts[[0, -1]])
                continue
            n = 16
            while True:
                t = np.linspace(t0, t1, n + 1)
                pts = np.array([_p2(c2.Value(float(x))) for x in t])
                tm = 0.5 * (t[:-1] + t[1:])
                mid = np.array([_p2(c2.Value(float(x))) for x in tm])
                sag = _point_segment_distance(mid, pts[:-1], pts[1:])
                s = float(sag.max()) if len(sag) else 0.0
                if s <= target or n >= 4096:
                    break
                n *= 4
            sag_max = max(sag_max, s)
            polys.append(pts)
            ends.append(pts[[0, -1]])
        if not polys:
            raise ValueError("face without edges")
        E = np.concatenate(ends)  # (2P, 2): start and end of each polyline
        # close the polygon exactly: consecutive pcurves end a hair apart (or a closed
        # edge ends a hair from its start), and a crossing ray through such a gap would
        # flip the parity.  Each end is snapped, with its nearest other end (its partner
        # in the wire), to their midpoint when the pairing is mutual.  The largest gap
        # goes into the band.
        gap = 0.0
        if len(E) > 1:
            dd, ii = cKDTree(E).query(E, k=2)
            partner = ii[:, 1]
            gap = float(dd[:, 1].max())
            for j in range(len(E)):
                k = int(partner[j])
                if k > j and partner[k] == j:
                    m = 0.5 * (E[j] + E[k])
                    for e in (j, k):
                        poly = polys[e // 2]
                        poly[0 if e % 2 == 0 else -1] = m
        self.band = 2.0 * sag_max + gap + 1e-12 * diag
        A = np.concatenate([p[:-1] for p in polys])
        B = np.concatenate([p[1:] for p in polys])
        self.A, self.B = A, B
        # densified polygon vertices for the near-boundary test
        L = np.linalg.norm(B - A, axis=1)
        self.rho = max(4.0 * self.band, 10.0 * target)
        k = np.maximum(1, np.ceil(L / self.rho)).astype(np.int64)
        seg = np.repeat(np.arange(len(A)), k)
        frac = (np.arange(len(seg)) - np.repeat(np.cumsum(k) - k, k)) / np.repeat(k, k)
        dense = A[seg] + (B[seg] - A[seg]) * frac[:, None]
        self.tree = cKDTree(np.concatenate([dense, B]))
        self._vseg = np.concatenate([seg, np.arange(len(B))])  # segment of each tree point
        self.class2d = class2d
        self.bounds = (u0, u1, v0, v1)

    def _near(self, uv: np.ndarray, k: int = 8) -> np.ndarray:
        """(N, 2) -> (N,) bool: possibly within ``band`` of the polygon.  A segment
        within ``band`` of a point has a tree point (densified vertex) within
        ``band + rho / 2``; when the ``k`` nearest tree points include all of those (the
        k-th is farther), the exact point-segment distances to their segments decide."""
        d, _ = self.tree.query(uv)
        near = d < self.band + 0.5 * self.rho
        c = np.nonzero(near & (d >= self.band))[0]
        if len(c) and self.tree.n > k:
            dk, ik = self.tree.query(uv[c], k=k)
            full = dk[:, -1] > self.band + 0.5 * self.rho  # every candidate segment seen
            cc, ik = c[full], ik[full]
            if len(cc):
                segs = self._vseg[ik]  # (n, k)
                P = np.repeat(uv[cc], k, axis=0)
                ds = _point_segment_distance(P, self.A[segs.ravel()], self.B[segs.ravel()]).reshape(len(cc), k)
                near[cc] = ds.min(axis=1) < self.band
        return near

    def _occ(self, uv: np.ndarray, strict: bool) -> np.ndarray:
        ok = (TopAbs_IN,) if strict else (TopAbs_IN, TopAbs_ON)
        return np.array([self.class2d.Perform(gp_Pnt2d(float(a), float(b)), True) in ok for a, b in uv], dtype=bool)

    def classify_fast(self, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, 2) uv -> ``(inside (N,), near (N,))``: even-odd classification, reliable
        where ``near`` is False (outside the band around the boundary)."""
        uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        out = np.zeros(len(uv), dtype=bool)
        if not len(uv):
            return out, np.zeros(0, dtype=bool)
        near = self._near(uv)
        far = np.nonzero(~near)[0]
        S = len(self.A)
        chunk = max(1, 2_000_000 // max(S, 1))
        a0, a1, b0, b1 = self.A[:, 0], self.A[:, 1], self.B[:, 0], self.B[:, 1]
        for s in range(0, len(far), chunk):
            sel = far[s : s + chunk]
            u, v = uv[sel, 0:1], uv[sel, 1:2]
            straddle = (a1 <= v) != (b1 <= v)
            with np.errstate(divide="ignore", invalid="ignore"):
                uc = a0 + (v - a1) * (b0 - a0) / (b1 - a1)
            cross = straddle & (uc < u)
            out[sel] = (np.count_nonzero(cross, axis=1) % 2) == 1
        return out, near

    def classify(self, uv: np.ndarray, strict: bool = False) -> np.ndarray:
        """(N, 2) uv -> (N,) bool: inside the trim (``strict``: IN only, else IN or ON)."""
        uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        out, near = self.classify_fast(uv)
        nr = np.nonzero(near)[0]
        if len(nr):
            out[nr] = self._occ(uv[nr], strict)
        return out

    def classify_grid(self, uu: np.ndarray, vv: np.ndarray, strict: bool = True) -> np.ndarray:
        """A uv grid (``uu`` (nu,), ``vv`` (nv,)) -> (nu, nv) bool inside, by scanlines."""
        out = np.zeros((len(uu), len(vv)), dtype=bool)
        a0, a1, b0, b1 = self.A[:, 0], self.A[:, 1], self.B[:, 0], self.B[:, 1]
        for j, v in enumerate(vv):
            straddle = (a1 <= v) != (b1 <= v)
            if not straddle.any():
                continue
            with np.errstate(divide="ignore", invalid="ignore"):
                uc = np.sort(a0[straddle] + (v - a1[straddle]) * (b0[straddle] - a0[straddle]) / (b1[straddle] - a1[straddle]))
            out[:, j] = (np.searchsorted(uc, uu, side="left") % 2) == 1
        UU, VV = np.meshgrid(uu, vv, indexing="ij")
        uv = np.stack([UU.ravel(), VV.ravel()], axis=1)
        near = self._near(uv)
        if near.any():
            flat = out.ravel()
            flat[near] = self._occ(uv[near], strict)
            out = flat.reshape(out.shape)
        return out


def _xyz(q) -> tuple[float, float, float]:
    return (q.X(), q.Y(), q.Z())


def _p2(q) -> tuple[float, float]:
    return (q.X(), q.Y())


def _point_segment_distance(P: np.ndarray, A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """(N, 2) points, (N, 2) segment ends -> (N,) distances."""
    D = B - A
    dd = np.sum(D * D, axis=1)
    t = np.divide(np.sum((P - A) * D, axis=1), dd, out=np.zeros_like(dd), where=dd > 0)
    t = np.clip(t, 0.0, 1.0)
    return np.linalg.norm(P - (A + t[:, None] * D), axis=1)


# --------------------------------------------------------------------------- fast projection (pure numpy)


def _cubic_basis(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N,) in [0, 1] -> cubic Bernstein values and derivatives, each (N, 4)."""
    t = 1.0 - s
    B = np.stack([t * t * t, 3.0 * s * t * t, 3.0 * s * s * t, s * s * s], axis=1)
    D = np.stack([-3.0 * t * t, 3.0 * t * (t - 2.0 * s), 3.0 * s * (2.0 * t - s), 3.0 * s * s], axis=1)
    return B, D


def _block_boxes(pts: np.ndarray, blocks: int = 16) -> np.ndarray:
    """(nu, nv, k, 3) control points of a grid of cells -> (B, 2, 3) boxes of blocks of
    cells (at most ``blocks`` x ``blocks`` blocks), each containing its cells' points."""
    nu, nv = pts.shape[:2]
    iu = np.linspace(0, nu, min(nu, blocks) + 1).astype(np.int64)
    iv = np.linspace(0, nv, min(nv, blocks) + 1).astype(np.int64)
    lo_c = pts.min(axis=2)  # (nu, nv, 3)
    hi_c = pts.max(axis=2)
    out = []
    for a, b in zip(iu[:-1], iu[1:]):
        for c, d in zip(iv[:-1], iv[1:]):
            out.append([lo_c[a:b, c:d].reshape(-1, 3).min(axis=0), hi_c[a:b, c:d].reshape(-1, 3).max(axis=0)])
    return np.array(out)


class HermiteGrid:
    """C1 bicubic Hermite interpolant of a surface over a (non-uniform) uv grid, for
    vectorized local projection.  Pure numpy: the surface is only seen through its
    samples.

    ``uu`` (nu,), ``vv`` (nv,) increasing node parameters (nu, nv >= 2); ``P``, ``Su``,
    ``Sv``, ``Suv`` (nu, nv, 3): the surface point and its partials at the nodes.  Each
    cell is the bicubic Bézier patch with those corner points, tangents and twists (so
    the interpolant matches the surface to first order at every node and is exact for
    bicubic polynomial surfaces, planes included).

    :meth:`project` is a damped Gauss-Newton minimization of ``|X(u, v) - p|`` over the
    uv box from the nearest node: a LOCAL minimum of the INTERPOLANT.  The caller turns
    its uv into a real surface point (the distance to which is an upper bound of the
    distance to the surface, whatever the interpolation error)."""

    def __init__(self, uu, vv, P, Su, Sv, Suv):
        self.uu = np.asarray(uu, dtype=np.float64)
        self.vv = np.asarray(vv, dtype=np.float64)
        P, Su, Sv, Suv = (np.asarray(a, dtype=np.float64) for a in (P, Su, Sv, Suv))
        nu, nv = len(self.uu), len(self.vv)
        if nu < 2 or nv < 2 or P.shape != (nu, nv, 3) or not (np.all(np.diff(self.uu) > 0) and np.all(np.diff(self.vv) > 0)):
            raise InvalidInputError("HermiteGrid needs increasing nodes (>= 2 each way) and (nu, nv, 3) samples")
        hu = np.diff(self.uu)[:, None, None]  # (nu-1, 1, 1)
        hv = np.diff(self.vv)[None, :, None]
        nets = np.empty((nu - 1, nv - 1, 4, 4, 3))
        for a in (0, 1):
            for b in (0, 1):
                sl = (slice(a, nu - 1 + a), slice(b, nv - 1 + b))
                sa, sb = (1.0 if a == 0 else -1.0), (1.0 if b == 0 else -1.0)
                ia, ib = 3 * a, 3 * b
                ja, jb = (1 if a == 0 else 2), (1 if b == 0 else 2)
                p, du, dv, dt = P[sl], Su[sl] * hu / 3.0, Sv[sl] * hv / 3.0, Suv[sl] * hu * hv / 9.0
                nets[:, :, ia, ib] = p
                nets[:, :, ja, ib] = p + sa * du
                nets[:, :, ia, jb] = p + sb * dv
                nets[:, :, ja, jb] = p + sa * du + sb * dv + sa * sb * dt
        self.nets = nets.reshape(-1, 4, 4, 3)
        self._nv1 = nv - 1
        #: boxes of blocks of cells: the interpolant lies in them (convex hull property)
        self.boxes = _block_boxes(nets.reshape(nu - 1, nv - 1, 16, 3))
        self.nodes = P.reshape(-1, 3)
        UU, VV = np.meshgrid(self.uu, self.vv, indexing="ij")
        self.node_uv = np.stack([UU.ravel(), VV.ravel()], axis=1)
        self.tree = cKDTree(self.nodes)
        self.lo = np.array([self.uu[0], self.vv[0]])
        self.hi = np.array([self.uu[-1], self.vv[-1]])

    def _cells(self, uv: np.ndarray):
        i = np.clip(np.searchsorted(self.uu, uv[:, 0], side="right") - 1, 0, len(self.uu) - 2)
        j = np.clip(np.searchsorted(self.vv, uv[:, 1], side="right") - 1, 0, len(self.vv) - 2)
        hu = self.uu[i + 1] - self.uu[i]
        hv = self.vv[j + 1] - self.vv[j]
        s = (uv[:, 0] - self.uu[i]) / hu
        t = (uv[:, 1] - self.vv[j]) / hv
        return i * self._nv1 + j, s, t, hu, hv

    def evaluate(self, uv) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(N, 2) uv (clamped to the grid) -> ``(X, X_u, X_v)``, each (N, 3)."""
        uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        uv = np.stack([np.clip(uv[:, 0], self.uu[0], self.uu[-1]), np.clip(uv[:, 1], self.vv[0], self.vv[-1])], axis=1)
        c, s, t, hu, hv = self._cells(uv)
        Bs, Ds = _cubic_basis(s)
        Bt, Dt = _cubic_basis(t)
        Q = self.nets[c]  # (N, 4, 4, 3)
        A = np.einsum("ni,nijk->njk", Bs, Q)
        Ad = np.einsum("ni,nijk->njk", Ds, Q)
        X = np.einsum("nj,njk->nk", Bt, A)
        Xu = np.einsum("nj,njk->nk", Bt, Ad) / hu[:, None]
        Xv = np.einsum("nj,njk->nk", Dt, A) / hv[:, None]
        return X, Xu, Xv

    def project(self, P, *, iters: int = 20, cap2=None) -> tuple[np.ndarray, np.ndarray]:
        """(N, 3) -> ``(uv (N, 2), d2 (N,))``: a local minimum of the squared distance
        to the interpolant from the nearest node (damped Gauss-Newton clamped to the uv
        box, with an active set on the bounds: a step that does not decrease the
        distance is halved and retried on the next iteration).  ``cap2`` (N,): points
        still farther than twice ``sqrt(cap2)`` after 3 iterations are abandoned (their
        value is then not a local minimum; the caller skips them)."""
        return _gauss_newton(self, P, iters, cap2)


def _point_and_partials(Q, Bs, Ds, Bt, Dt, hu, hv):
    """One rational Bézier patch per point: homogeneous nets ``Q (N, n+1, m+1, 4)``, the
    Bernstein values and derivatives at each point's local parameters ``Bs, Ds (N, n+1)``,
    ``Bt, Dt (N, m+1)``, the patches' parameter lengths ``hu, hv (N,)`` -> ``(X, X_u,
    X_v)``, each (N, 3): the point and its partial derivatives in the face parameters."""
    A = np.einsum("ni,nijk->njk", Bs, Q)
    Ad = np.einsum("ni,nijk->njk", Ds, Q)
    H = np.einsum("nj,njk->nk", Bt, A)
    Hu = np.einsum("nj,njk->nk", Bt, Ad) / hu[:, None]
    Hv = np.einsum("nj,njk->nk", Dt, A) / hv[:, None]
    w = H[:, 3:4]
    X = H[:, :3] / w
    return X, (Hu[:, :3] - X * Hu[:, 3:4]) / w, (Hv[:, :3] - X * Hv[:, 3:4]) / w


def _bernstein_d(n: int, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N,) in [0, 1] -> Bernstein values and derivatives of degree ``n``, (N, n+1) each."""
    from ..bezier import _bernstein

    B = _bernstein(n, t)
    D = np.zeros_like(B)
    if n > 0:
        L = _bernstein(n - 1, t)
        D[:, 1:] += n * L
        D[:, :-1] -= n * L
    return B, D


class BezierPatches:
    """A face's surface as a grid of rational Bézier patches in the face's own
    parameters (``ratess.occ.topology.surface_to_patches``: the knot spans of its
    B-spline), for vectorized local projection like :class:`HermiteGrid`.  Pure numpy.

    ``nets`` (nu_s, nv_s, n+1, m+1, 4) homogeneous control points (weights last),
    ``uk`` (nu_s+1,), ``vk`` (nv_s+1,) the span breaks.  Seeds: a grid of each patch,
    at least 4 a direction and about 48 a direction over the face."""

    def __init__(self, nets, uk, vk):
        nets = np.asarray(nets, dtype=np.float64)
        self.uk, self.vk = np.asarray(uk, dtype=np.float64), np.asarray(vk, dtype=np.float64)
        if nets.ndim != 5 or nets.shape[:2] != (len(self.uk) - 1, len(self.vk) - 1) or nets.shape[4] != 4:
            raise InvalidInputError("BezierPatches needs (nu, nv, n+1, m+1, 4) nets and nu+1, nv+1 breaks")
        if not (np.all(np.diff(self.uk) > 0) and np.all(np.diff(self.vk) > 0)) or np.any(nets[..., 3] <= 0):
            raise InvalidInputError("BezierPatches needs increasing breaks and positive weights")
        self._nv = nets.shape[1]
        self.n, self.m = nets.shape[2] - 1, nets.shape[3] - 1
        self.nets = nets.reshape(-1, self.n + 1, self.m + 1, 4)
        #: boxes of blocks of patches: with positive weights each patch lies in the
        #: convex hull of its projected control points
        proj = nets[..., :3] / nets[..., 3:4]
        self.boxes = _block_boxes(proj.reshape(nets.shape[0], nets.shape[1], -1, 3))
        self.lo = np.array([self.uk[0], self.vk[0]])
        self.hi = np.array([self.uk[-1], self.vk[-1]])
        gu = (np.arange(max(4, -(-48 // (len(self.uk) - 1)))) + 0.5) / max(4, -(-48 // (len(self.uk) - 1)))
        gv = (np.arange(max(4, -(-48 // (len(self.vk) - 1)))) + 0.5) / max(4, -(-48 // (len(self.vk) - 1)))
        us = (self.uk[:-1, None] + np.diff(self.uk)[:, None] * gu[None, :]).ravel()
        vs = (self.vk[:-1, None] + np.diff(self.vk)[:, None] * gv[None, :]).ravel()
        UU, VV = np.meshgrid(us, vs, indexing="ij")
        self.node_uv = np.stack([UU.ravel(), VV.ravel()], axis=1)
        self.nodes, _, _ = self.evaluate(self.node_uv)
        self.tree = cKDTree(self.nodes)

    def evaluate(self, uv) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(N, 2) uv (clamped to the patches) -> ``(X, X_u, X_v)``, each (N, 3)."""
        uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        u = np.clip(uv[:, 0], self.lo[0], self.hi[0])
        v = np.clip(uv[:, 1], self.lo[1], self.hi[1])
        i = np.clip(np.searchsorted(self.uk, u, side="right") - 1, 0, len(self.uk) - 2)
        j = np.clip(np.searchsorted(self.vk, v, side="right") - 1, 0, len(self.vk) - 2)
        hu, hv = self.uk[i + 1] - self.uk[i], self.vk[j + 1] - self.vk[j]
        Bs, Ds = _bernstein_d(self.n, (u - self.uk[i]) / hu)
        Bt, Dt = _bernstein_d(self.m, (v - self.vk[j]) / hv)
        Q = self.nets[i * self._nv + j]  # (N, n+1, m+1, 4)
        return _point_and_partials(Q, Bs, Ds, Bt, Dt, hu, hv)

    def project(self, P, *, iters: int = 20, cap2=None) -> tuple[np.ndarray, np.ndarray]:
        """As :meth:`HermiteGrid.project`, on the patches."""
        return _gauss_newton(self, P, iters, cap2)


def _gauss_newton(surf, P, iters: int, cap2=None) -> tuple[np.ndarray, np.ndarray]:
    """One evaluator (``surf.evaluate``, ``surf.tree``, ``surf.node_uv``, ``surf.lo``,
    ``surf.hi``, optional ``surf.periods``): see :meth:`HermiteGrid.project`."""
    P = np.asarray(P, dtype=np.float64).reshape(-1, 3)
    N = len(P)
    if N == 0:
        return np.zeros((0, 2)), np.zeros(0)
    _, k = surf.tree.query(P)
    uv0 = surf.node_uv[np.asarray(k).reshape(-1)]
    per = getattr(surf, "periods", (None, None))
    wrap = np.array([p is not None for p in per])
    T = np.array([p if p is not None else 1.0 for p in per])
    return _gauss_newton_pairs(
        lambda uv, idx: surf.evaluate(uv), P, uv0, np.broadcast_to(surf.lo, (N, 2)), np.broadcast_to(surf.hi, (N, 2)),
        np.broadcast_to(wrap, (N, 2)), np.broadcast_to(T, (N, 2)), iters, cap2)


def _gauss_newton_pairs(evaluate, P, uv0, lo, hi, wrap, T, iters: int, cap2=None):
    """Damped Gauss-Newton for N (point, surface) pairs at once.

    ``evaluate(uv (n, 2), idx (n,)) -> (X, X_u, X_v)`` evaluates pair ``idx[i]``'s
    surface at ``uv[i]``; ``P`` (N, 3) the points, ``uv0`` (N, 2) the seeds, ``lo``,
    ``hi`` (N, 2) each pair's uv box, ``wrap`` (N, 2) bool: that direction is a whole
    period ``T`` (N, 2) and wraps instead of stopping at the seam (the foot of a point
    near the seam may be on the other side).  Returns ``(uv (N, 2), d2 (N,))``."""
    N = len(P)
    scale = np.maximum(hi - lo, 1e-300)

    def _box(x, idx):
        y = np.clip(x, lo[idx], hi[idx])
        w = wrap[idx]
        if w.any():
            y[w] = (lo[idx] + np.mod(x - lo[idx], T[idx]))[w]
        return y

    uv = np.array(uv0, dtype=np.float64)
    act = np.arange(N)
    X, Xu, Xv = evaluate(uv, act)
    r = X - P
    f = np.sum(r * r, axis=1)
    step = np.zeros((N, 2))
    fresh = np.ones(N, dtype=bool)  # the step must be recomputed from the derivatives
    for it in range(iters):
        if cap2 is not None and it == 3 and len(act):
            act = act[f[act] <= 4.0 * cap2[act]]
        if not len(act):
            break
        nf = act[fresh[act]]
        if len(nf):
            ra, xu, xv = r[nf], Xu[nf], Xv[nf]
            a = np.einsum("ij,ij->i", xu, xu)
            b = np.einsum("ij,ij->i", xu, xv)
            c = np.einsum("ij,ij->i", xv, xv)
            gu = np.einsum("ij,ij->i", xu, ra)
            gv = np.einsum("ij,ij->i", xv, ra)
            lam = 1e-12 * (a + c) + 1e-300
            a, c = a + lam, c + lam
            det = a * c - b * b
            s = np.stack([-(c * gu - b * gv) / det, -(a * gv - b * gu) / det], axis=1)
            # active set: a coordinate on its bound with the step pointing out stays
            # there, the other one takes its own 1D Gauss-Newton step
            cur, l0, h0, wr = uv[nf], lo[nf], hi[nf], wrap[nf]
            out_u = (((cur[:, 0] <= l0[:, 0]) & (s[:, 0] < 0)) | ((cur[:, 0] >= h0[:, 0]) & (s[:, 0] > 0))) & ~wr[:, 0]
            out_v = (((cur[:, 1] <= l0[:, 1]) & (s[:, 1] < 0)) | ((cur[:, 1] >= h0[:, 1]) & (s[:, 1] > 0))) & ~wr[:, 1]
            s[out_u, 0] = 0.0
            s[out_u, 1] = -gv[out_u] / c[out_u]
            s[out_v, 1] = 0.0
            s[out_v & ~out_u, 0] = -gu[out_v & ~out_u] / a[out_v & ~out_u]
            s[out_u & out_v] = 0.0
            s[~np.isfinite(s)] = 0.0
            step[nf] = s
        trial = _box(uv[act] + step[act], act)
        tX, tXu, tXv = evaluate(trial, act)
        tr = tX - P[act]
        tf = np.einsum("ij,ij->i", tr, tr)
        ok = tf < f[act]
        g = act[ok]
        moved = np.max(np.abs(step[g]) / scale[g], axis=1)
        uv[g], X[g], Xu[g], Xv[g], f[g], r[g] = trial[ok], tX[ok], tXu[ok], tXv[ok], tf[ok], tr[ok]
        fresh[g] = True
        bad = act[~ok]
        step[bad] *= 0.5
        fresh[bad] = False
        # done: converged (the accepted move, or the halved step, below 1e-11 of the box;
        # distances are stationary there, so the remaining error is second order)
        live = (np.max(np.abs(_box(uv[bad] + step[bad], bad) - uv[bad]) / scale[bad], axis=1) > 1e-11) & (
            np.max(np.abs(step[bad]) / scale[bad], axis=1) > 1e-11
        )
        act = np.concatenate([g[moved > 1e-11], bad[live]])
    return uv, f


class _EvaluatorBank:
    """The evaluators (:class:`BezierPatches`, :class:`HermiteGrid`) of many faces
    stacked by degree, so one vectorized Gauss-Newton serves (point, face) pairs of
    different faces at once (many small faces otherwise cost a numpy call sequence
    each).  ``grids``: ``{face: evaluator}``.  Pure numpy."""

    def __init__(self, grids: dict):
        self.faces = {}
        groups: dict = {}
        for f, g in grids.items():
            if isinstance(g, BezierPatches):
                nets, uk, vk = g.nets, g.uk, g.vk
            else:  # HermiteGrid: polynomial bicubic cells, weight 1
                nets = np.concatenate([g.nets, np.ones(g.nets.shape[:3] + (1,))], axis=3)
                uk, vk = g.uu, g.vv
            key = nets.shape[1:3]
            groups.setdefault(key, []).append((f, nets, uk, vk, g))
        self.groups = []
        for key, items in groups.items():
            nets = np.concatenate([it[1] for it in items])
            ku, kv, ru, rv = [], [], [], []
            off = su = sv = 0
            for gi, (f, n_, uk, vk, g) in enumerate(items):
                self.faces[f] = (len(self.groups), off, su, len(uk) - 1, sv, len(vk) - 1, len(vk) - 1, g)
                ku.append(2.0 * f + (uk - uk[0]) / (uk[-1] - uk[0]))
                kv.append(2.0 * f + (vk - vk[0]) / (vk[-1] - vk[0]))
                ru.append(uk)
                rv.append(vk)
                off += len(n_)
                su += len(uk)
                sv += len(vk)
            self.groups.append((key[0] - 1, key[1] - 1, nets, np.concatenate(ku), np.concatenate(kv),
                                np.concatenate(ru), np.concatenate(rv)))

    def project(self, P, faces, cap2, iters: int = 20):
        """``P`` (N, 3), ``faces`` (N,) a face with an evaluator for each point, ``cap2``
        (N,) -> ``(uv (N, 2), d2 (N,))`` as :meth:`HermiteGrid.project`, all pairs at once."""
        N = len(P)
        uv0 = np.zeros((N, 2))
        lo, hi = np.zeros((N, 2)), np.zeros((N, 2))
        wrap = np.zeros((N, 2), dtype=bool)
        T = np.ones((N, 2))
        meta = np.zeros((N, 6), dtype=np.int64)  # group, net offset, u start, u spans, v start, v spans
        for f in np.unique(faces):
            sel = np.nonzero(faces == f)[0]
            gi, off, su, nu, sv, nv, _, g = self.faces[int(f)]
            _, k = g.tree.query(P[sel])
            uv0[sel] = g.node_uv[np.asarray(k).reshape(-1)]
            lo[sel], hi[sel] = g.lo, g.hi
            per = getattr(g, "periods", (None, None))
            for a in (0, 1):
                if per[a] is not None:
                    wrap[sel, a] = True
                    T[sel, a] = per[a]
            meta[sel] = (gi, off, su, nu, sv, nv)
        fl = np.asarray(faces, dtype=np.float64)

        def evaluate(uv, idx):
            X, Xu, Xv = np.empty((len(idx), 3)), np.empty((len(idx), 3)), np.empty((len(idx), 3))
            m = meta[idx]
            for gi in np.unique(m[:, 0]):
                s = np.nonzero(m[:, 0] == gi)[0]
                n, mm, nets, ku, kv, ru, rv = self.groups[int(gi)]
                ii, ms = idx[s], m[s]
                u = np.clip(uv[s, 0], lo[ii, 0], hi[ii, 0])
                v = np.clip(uv[s, 1], lo[ii, 1], hi[ii, 1])
                tu = 2.0 * fl[ii] + (u - lo[ii, 0]) / (hi[ii, 0] - lo[ii, 0])
                tv = 2.0 * fl[ii] + (v - lo[ii, 1]) / (hi[ii, 1] - lo[ii, 1])
                iu = np.clip(np.searchsorted(ku, tu, side="right") - 1, ms[:, 2], ms[:, 2] + ms[:, 3] - 1)
                iv = np.clip(np.searchsorted(kv, tv, side="right") - 1, ms[:, 4], ms[:, 4] + ms[:, 5] - 1)
                hu, hv = ru[iu + 1] - ru[iu], rv[iv + 1] - rv[iv]
                Bs, Ds = _bernstein_d(n, (u - ru[iu]) / hu)
                Bt, Dt = _bernstein_d(mm, (v - rv[iv]) / hv)
                Q = nets[ms[:, 1] + (iu - ms[:, 2]) * ms[:, 5] + (iv - ms[:, 4])]
                X[s], Xu[s], Xv[s] = _point_and_partials(Q, Bs, Ds, Bt, Dt, hu, hv)
            return X, Xu, Xv

        return _gauss_newton_pairs(evaluate, P, uv0, lo, hi, wrap, T, iters, cap2)


class _ArcLength:
    """Piecewise-linear map from [0, 1] (fraction of 3D arc length) to a parameter:
    ``knots`` (m,) parameters, ``speed`` (m-1,) the largest 3D chord of each interval
    over the other direction (so equal steps are at most that long in 3D everywhere)."""

    def __init__(self, knots: np.ndarray, speed: np.ndarray):
        cum = np.concatenate([[0.0], np.cumsum(np.maximum(speed, 0.0))])
        self.total = float(cum[-1])
        if not self.total > 0:  # degenerate direction: plain parameter steps
            cum = np.linspace(0.0, 1.0, len(knots))
        self._cum = cum / cum[-1]
        self._knots = knots

    def at(self, frac: np.ndarray) -> np.ndarray:
        return np.interp(frac, self._cum, self._knots)


class _Elementary:
    """An elementary surface in OCC's parametrization (``ElSLib``), pure numpy once
    built: ``kind`` one of "plane", "cylinder", "cone", "sphere", "torus"; ``O``, ``X``,
    ``Y``, ``Z`` (3,) the located frame (``gp_Ax3``: location, X, Y and main
    directions); ``a``, ``b`` the radius / reference radius / major radius and the cone's
    semi-angle / torus' minor radius.

    :meth:`foot` gives each point's orthogonal foot in closed form (the nearest point of
    the untrimmed surface; for a cone, on the generatrix line in the point's half-plane
    through the axis), as uv and as the surface point at that uv: an actual point of the
    surface whatever the case, so its distance is an upper bound of the distance to the
    surface."""

    def __init__(self, kind, ax, a=0.0, b=0.0):
        self.kind = kind
        self.O, self.X, self.Y, self.Z = (
            np.array([v.X(), v.Y(), v.Z()]) for v in (ax.Location(), ax.XDirection(), ax.YDirection(), ax.Direction())
        )
        self.a, self.b = float(a), float(b)

    @classmethod
    def of(cls, surf):
        """From a ``BRepAdaptor_Surface``; None for other surface types."""
        t = surf.GetType()
        if t == GeomAbs_Plane:
            return cls("plane", surf.Plane().Position())
        if t == GeomAbs_Cylinder:
            c = surf.Cylinder()
            return cls("cylinder", c.Position(), c.Radius())
        if t == GeomAbs_Cone:
            c = surf.Cone()
            return cls("cone", c.Position(), c.RefRadius(), c.SemiAngle())
        if t == GeomAbs_Sphere:
            c = surf.Sphere()
            return cls("sphere", c.Position(), c.Radius())
        if t == GeomAbs_Torus:
            c = surf.Torus()
            return cls("torus", c.Position(), c.MajorRadius(), c.MinorRadius())
        return None

    def point(self, uv: np.ndarray) -> np.ndarray:
        """(N, 2) -> (N, 3) surface points."""
        u, v = uv[:, 0:1], uv[:, 1:2]
        if self.kind == "plane":
            return self.O + u * self.X + v * self.Y
        radial = np.cos(u) * self.X + np.sin(u) * self.Y
        if self.kind == "cylinder":
            return self.O + self.a * radial + v * self.Z
        if self.kind == "cone":
            return self.O + (self.a + v * math.sin(self.b)) * radial + v * math.cos(self.b) * self.Z
        if self.kind == "sphere":
            return self.O + self.a * np.cos(v) * radial + self.a * np.sin(v) * self.Z
        return self.O + (self.a + self.b * np.cos(v)) * radial + self.b * np.sin(v) * self.Z  # torus

    def interior_extent(self, uv_bounds) -> np.ndarray:
        """``(K, 3)`` surface points over the uv box ``(u0, u1, v0, v1)`` that include,
        for each coordinate axis ``e``, every interior critical point of ``e . S(u, v)``
        (K may be 0).  With the face's edges this bounds the face: the extremes of a
        coordinate over a face are on its boundary or at such a critical point.

        Planes, cylinders and cones have none that matter (a coordinate is linear along
        the straight rulings, so an extreme is also reached on the boundary).  For a
        sphere or torus ``e . S = e.O + (a + b cos v) A cos(u - alpha) + b (e.Z) sin v``
        with ``A cos(u - alpha) = (e.X) cos u + (e.Y) sin u``: the critical points have
        ``u = alpha`` or ``alpha + pi`` and ``tan v = (e.Z) / (+-A)``, or ``cos v = 0``
        / ``a + b cos v = 0`` (where the u-derivative vanishes for every u).  Every
        candidate combination whose (u, v), shifted by periods, lies in the box is
        returned: extra points are points of the surface over the box, so a box
        containing them stays a box of a superset of the face."""
        if self.kind not in ("sphere", "torus"):
            return np.zeros((0, 3))
        u0, u1, v0, v1 = (float(x) for x in uv_bounds)
        a, b = (0.0, self.a) if self.kind == "sphere" else (self.a, self.b)
        us, vs = [0.5 * (u0 + u1)], [math.pi / 2, -math.pi / 2]
        if b > 0 and abs(a) <= b:
            c = math.acos(-a / b)
            vs += [c, -c]
        for e in np.eye(3):
            p, q, z = float(e @ self.X), float(e @ self.Y), float(e @ self.Z)
            al = math.atan2(q, p)
            A = math.hypot(p, q)
            us += [al, al + math.pi]
            for v in (math.atan2(z, A), math.atan2(z, -A)):  # tan v = z / (+-A), all branches
                vs += [v, v + math.pi, v - math.pi]
        two_pi = 2.0 * math.pi
        slack = 1e-12 * max(1.0, abs(u0), abs(u1), abs(v0), abs(v1))

        def inside(x, lo, hi, periodic):
            if periodic:
                x = lo + math.fmod(x - lo, two_pi)
                if x < lo - slack:
                    x += two_pi
            return x if lo - slack <= x <= hi + slack else None

        uu = [x for x in (inside(u, u0, u1, True) for u in us) if x is not None]
        vv = [x for x in (inside(v, v0, v1, self.kind == "torus") for v in vs) if x is not None]
        if not uu or not vv:
            return np.zeros((0, 3))
        UU, VV = np.meshgrid(uu, vv, indexing="ij")
        return self.point(np.stack([UU.ravel(), VV.ravel()], axis=1))

    def foot(self, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, 3) -> ``(uv (N, 2), Q (N, 3))``: the closed-form feet (class docstring)."""
        q = P - self.O
        x, y, h = q @ self.X, q @ self.Y, q @ self.Z
        if self.kind == "plane":
            uv = np.stack([x, y], axis=1)
        else:
            u = np.arctan2(y, x)
            rho = np.hypot(x, y)
            if self.kind == "cylinder":
                v = h
            elif self.kind == "cone":
                v = (rho - self.a) * math.sin(self.b) + h * math.cos(self.b)
            elif self.kind == "sphere":
                v = np.arctan2(h, rho)
            else:
                v = np.arctan2(h, rho - self.a)
            uv = np.stack([u, v], axis=1)
        return uv, self.point(uv)


class _Face:
    """Cached per-face machinery, built lazily."""

    def __init__(self, face: TopoDS_Face, index: int):
        self.face = face
        self.index = index
        self.surf = BRepAdaptor_Surface(face)
        self.uv = tuple(float(x) for x in BRepTools.UVBounds_s(face))
        self.tolerance = float(BRep_Tool.Tolerance_s(face))
        self.edge_ids = np.zeros(0, dtype=np.int64)
        self._ext = None
        self._ext_failed = False
        self._ext_min = None
        self._ext_min_failed = False
        self._arclength = None
        self._seeds = None
        self._sas = None
        self._grid = None  # (eps, HermiteGrid | None)
        self.grid_error = None  # measured interpolation error of the last grid built
        self._extent = None
        #: closed-form Extrema (planes, quadrics, tori); others get a seeded local
        #: projection besides the sampled-grid Extrema
        self.analytic = self.surf.GetType() in _ANALYTIC
        self._plane = None  # closed_form(), cached (False: none)
        self._class2d = None
        self._trim = None
        self._trim_failed = False
        self.known_points = np.zeros((0, 3))  # points on the face: the last-resort bound

    def arclength(self):
        """``(lu, lv)``: :class:`_ArcLength` maps of the uv box along u and along v, from
        a 33 x 33 grid of surface points (cached)."""
        if self._arclength is None:
            u0, u1, v0, v1 = self.uv
            m = 33
            us, vs = np.linspace(u0, u1, m), np.linspace(v0, v1, m)
            el = self.closed_form()
            if el is not None:  # the same points in closed form (checked against OCC)
                UU, VV = np.meshgrid(us, vs, indexing="ij")
                G = el.point(np.stack([UU.ravel(), VV.ravel()], axis=1)).reshape(m, m, 3)
            else:
                G = np.array([[self.value(u, v) for v in vs] for u in us])  # (m, m, 3)
            su = np.max(np.linalg.norm(np.diff(G, axis=0), axis=2), axis=1)  # (m-1,)
            sv = np.max(np.linalg.norm(np.diff(G, axis=1), axis=2), axis=0)
            flat = G.reshape(-1, 3)
            self._extent = float(np.linalg.norm(flat.max(axis=0) - flat.min(axis=0)))
            self._arclength = (_ArcLength(us, su), _ArcLength(vs, sv))
        return self._arclength

    def seeds(self):
        """``(uv (K, 2), cKDTree of their 3D points)``: a 48 x 48 grid over the uv box
        with lines at equal steps of 3D arc length, seeds for local projection."""
        if self._seeds is None:
            lu, lv = self.arclength()
            n = 48
            uu, vv = lu.at((np.arange(n) + 0.5) / n), lv.at((np.arange(n) + 0.5) / n)
            UU, VV = np.meshgrid(uu, vv, indexing="ij")
            uv = np.stack([UU.ravel(), VV.ravel()], axis=1)
            X = np.array([self.value(float(a), float(b)) for a, b in uv])
            self._seeds = (uv, cKDTree(X))
        return self._seeds

    def local_projection(self, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(n, 3) -> ``(d2 (n,), uv (n, 2))``: Newton projection
        (``ShapeAnalysis_Surface.NextValueOfUV``) from the nearest seed of each point;
        inf where it fails."""
        uvs, tree = self.seeds()
        if self._sas is None:
            self._sas = ShapeAnalysis_Surface(BRep_Tool.Surface_s(self.face))
        _, ii = tree.query(P)
        d2 = np.full(len(P), np.inf)
        uv = np.zeros((len(P), 2))
        for i, k in enumerate(np.asarray(ii).reshape(-1)):
            try:
                p = gp_Pnt(float(P[i, 0]), float(P[i, 1]), float(P[i, 2]))
                r = self._sas.NextValueOfUV(gp_Pnt2d(float(uvs[k, 0]), float(uvs[k, 1])), p, 1e-12, -1.0)
                u, v = r.X(), r.Y()
                q = self.surf.Value(u, v)
                d2[i] = p.SquareDistance(q)
                uv[i] = (u, v)
            except Exception:
                continue
        return d2, uv

    def fast_grid(self, eps: float, nmax: int = 129):
        """The face's :class:`HermiteGrid` (cached), refined (nodes doubled along u or
        v) until the interpolant is within ``eps`` of the surface at the midpoints of
        the cell edges and at the cell centres (measured, not proven), or ``nmax``
        nodes a direction; None if OCC fails.  A finer ``eps`` than the cached one
        rebuilds it."""
        if self._grid is not None and self._grid[0] <= eps:
            return self._grid[1]
        grid = None
        if not self.analytic:
            try:
                grid = self._build_patches(eps)
            except Exception:
                grid = None
        if grid is None:
            try:
                grid = self._build_grid(eps, nmax)
            except Exception:
                grid = None
        if grid is not None:
            per = []
            for is_per, period, lo, hi in (
                (self.surf.IsUPeriodic(), self.surf.UPeriod if self.surf.IsUPeriodic() else None, grid.lo[0], grid.hi[0]),
                (self.surf.IsVPeriodic(), self.surf.VPeriod if self.surf.IsVPeriodic() else None, grid.lo[1], grid.hi[1]),
            ):
                T = float(period()) if is_per else None
                per.append(T if T is not None and hi - lo >= T * (1 - 1e-12) else None)
            grid.periods = tuple(per)
        self._grid = (eps, grid)
        return grid

    def _d2(self, u: float, v: float):
        p, du, dv = gp_Pnt(), gp_Vec(), gp_Vec()
        duu, dvv, duv = gp_Vec(), gp_Vec(), gp_Vec()
        try:
            self.surf.D2(u, v, p, du, dv, duu, dvv, duv)
            t = (duv.X(), duv.Y(), duv.Z())
        except Exception:  # not C2 there: first order only
            self.surf.D1(u, v, p, du, dv)
            t = (0.0, 0.0, 0.0)
        return (p.X(), p.Y(), p.Z()), (du.X(), du.Y(), du.Z()), (dv.X(), dv.Y(), dv.Z()), t

    def _build_patches(self, eps: float):
        """:class:`BezierPatches` of the face's surface, or None when the patches are
        not at equal parameters with OCC's surface within ``eps`` (checked at their
        seeds: revolution surfaces, for one, convert to a different parametrization)."""
        from .topology import surface_to_patches

        uvb = self.uv
        patches, uk, vk, _, _, _ = surface_to_patches(BRep_Tool.Surface_s(self.face), uvb, math.inf, 1e-9)
        nu, nv = len(uk) - 1, len(vk) - 1
        if len(patches) != nu * nv or len({p.net.shape for p in patches}) != 1:
            return None
        nets = np.stack([p.net for p in patches]).reshape(nu, nv, *patches[0].net.shape)
        bp = BezierPatches(nets, uk, vk)
        Y = np.array([self.value(float(a), float(b)) for a, b in bp.node_uv])
        err = float(np.max(np.linalg.norm(bp.nodes - Y, axis=1)))
        if not err <= eps:
            return None
        # add the 48 x 48 seeds at equal 3D arc-length steps (strongly rational
        # patches bunch equal parameter steps in 3D)
        suv, stree = self.seeds()
        bp.node_uv = np.concatenate([bp.node_uv, suv])
        bp.nodes = np.concatenate([bp.nodes, stree.data])
        bp.tree = cKDTree(bp.nodes)
        self.grid_error = err
        return bp

    def _build_grid(self, eps: float, nmax: int):
        plane = self.surf.GetType() == GeomAbs_Plane
        if plane:  # linear in (u, v): no arc-length map needed
            u0, u1, v0, v1 = self.uv
            lu = _ArcLength(np.array([u0, u1]), np.array([1.0]))
            lv = _ArcLength(np.array([v0, v1]), np.array([1.0]))
        else:
            lu, lv = self.arclength()
        n0 = 2 if plane else 9
        nu = nv = n0
        while True:
            uu = np.unique(lu.at(np.linspace(0.0, 1.0, nu)))
            vv = np.unique(lv.at(np.linspace(0.0, 1.0, nv)))
            D = [[self._d2(float(a), float(b)) for b in vv] for a in uu]
            arr = np.array(D, dtype=np.float64)  # (nu, nv, 4, 3)
            grid = HermiteGrid(uu, vv, arr[:, :, 0], arr[:, :, 1], arr[:, :, 2], arr[:, :, 3])
            mu, mv = 0.5 * (uu[:-1] + uu[1:]), 0.5 * (vv[:-1] + vv[1:])
            err = []
            for a, b in ((mu, vv), (uu, mv), (mu, mv)):
                A, B = np.meshgrid(a, b, indexing="ij")
                uv = np.stack([A.ravel(), B.ravel()], axis=1)
                X, _, _ = grid.evaluate(uv)
                Y = np.array([self.value(float(x), float(y)) for x, y in uv])
                err.append(float(np.max(np.linalg.norm(X - Y, axis=1))))
            self.grid_error = max(err)
            ref_u, ref_v = max(err[0], err[2]) > eps, max(err[1], err[2]) > eps
            if not (ref_u and nu < nmax) and not (ref_v and nv < nmax):
                return grid
            if ref_u and nu < nmax:
                nu = 2 * nu - 1
            if ref_v and nv < nmax:
                nv = 2 * nv - 1


    def extps(self):
        if self._ext is None and not self._ext_failed:
            u0, u1, v0, v1 = self.uv
            try:
                ext = Extrema_ExtPS()
                ext.Initialize(self.surf, u0, u1, v0, v1, _EXTREMA_PARAM_TOL, _EXTREMA_PARAM_TOL)
                self._ext = ext
            except Exception:
                self._ext_failed = True
        return self._ext

    def extps_min(self):
        """``Extrema_ExtPS`` with ``Extrema_ExtFlag_MIN``: only the global minimum over
        the uv box (about half the cost of all extrema on B-spline surfaces).  The
        default gradient algorithm: ``Extrema_ExtAlgo_Tree`` is faster still but was
        measured to return a wrong local minimum (1.42 instead of 0.33) on the rational
        B-spline top face of ``samples/freeform.step``."""
        if self._ext_min is None and not self._ext_min_failed:
            u0, u1, v0, v1 = self.uv
            try:
                ext = Extrema_ExtPS()
                ext.SetFlag(Extrema_ExtFlag_MIN)
                ext.SetAlgo(Extrema_ExtAlgo_Grad)
                ext.Initialize(self.surf, u0, u1, v0, v1, _EXTREMA_PARAM_TOL, _EXTREMA_PARAM_TOL)
                self._ext_min = ext
            except Exception:
                self._ext_min_failed = True
        return self._ext_min

    def class2d(self):
        if self._class2d is None:
            self._class2d = IntTools_FClass2d(self.face, max(self.tolerance, 1e-7))
        return self._class2d

    def trim(self):
        if self._trim is None and not self._trim_failed:
            try:
                self._trim = _UVTrim(self.face, self.uv, self.class2d())
            except Exception:
                self._trim_failed = True
        return self._trim

    def wrap(self, uv: np.ndarray) -> np.ndarray:
        """(N, 2) -> (N, 2): periodic parameters shifted by periods into the uv bounds
        where a shift does so."""
        uv = np.array(uv, dtype=np.float64).reshape(-1, 2)
        u0, u1, v0, v1 = self.uv
        for axis, per, lo, hi in (
            (0, self.surf.IsUPeriodic(), u0, u1),
            (1, self.surf.IsVPeriodic(), v0, v1),
        ):
            if not per:
                continue
            T = self.surf.UPeriod() if axis == 0 else self.surf.VPeriod()
            x = uv[:, axis]
            out = (x < lo - 1e-12) | (x > hi + 1e-12)
            uv[out, axis] = lo + np.mod(x[out] - lo, T)
        return uv

    def classify_fast(self, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, 2) -> ``(inside (N,), undecided (N,))``: the numpy polygon test; points
        near the boundary (or every point, without a polygon) are undecided."""
        uv = self.wrap(uv)
        tr = self.trim()
        if tr is None:
            return np.zeros(len(uv), dtype=bool), np.ones(len(uv), dtype=bool)
        return tr.classify_fast(uv)

    def classify_exact(self, uv: np.ndarray, strict: bool = False) -> np.ndarray:
        """(N, 2) -> (N,) bool with OCC's ``IntTools_FClass2d``: IN (or ON)."""
        uv = self.wrap(uv)
        ok = (TopAbs_IN,) if strict else (TopAbs_IN, TopAbs_ON)
        c = self.class2d()
        return np.array([c.Perform(gp_Pnt2d(float(a), float(b)), True) in ok for a, b in uv], dtype=bool)

    def classify(self, uv: np.ndarray, strict: bool = False) -> np.ndarray:
        """(N, 2) -> (N,) bool: IN (or ON, unless ``strict``) the trim."""
        uv = self.wrap(uv)
        tr = self.trim()
        if tr is not None:
            return tr.classify(uv, strict)
        ok = (TopAbs_IN,) if strict else (TopAbs_IN, TopAbs_ON)
        c = self.class2d()
        return np.array([c.Perform(gp_Pnt2d(float(a), float(b)), True) in ok for a, b in uv], dtype=bool)

    def value(self, u: float, v: float) -> tuple[float, float, float]:
        q = self.surf.Value(u, v)
        return (q.X(), q.Y(), q.Z())

    def closed_form(self):
        """The face's surface as an :class:`_Elementary` (plane, cylinder, cone, sphere,
        torus in OCC's own parametrization, checked against ``BRepAdaptor_Surface.Value``
        at five uv points of the face's box), or None (other surfaces, or a mismatch)."""
        if self._plane is None:
            el = False
            try:
                el = _Elementary.of(self.surf)
                if el is not None:
                    u0, u1, v0, v1 = self.uv
                    uv = np.array([(u0, v0), (u1, v0), (u0, v1), (u1, v1), (0.5 * (u0 + u1), 0.5 * (v0 + v1))])
                    ref = np.array([self.value(float(a), float(b)) for a, b in uv])
                    mine = el.point(uv)
                    size = max(1.0, float(np.abs(ref).max()))
                    if not float(np.max(np.linalg.norm(ref - mine, axis=1))) <= 1e-9 * size:
                        el = False
            except Exception:
                el = False
            self._plane = el if el is not None else False
        return self._plane or None


class FaceSet:
    """A union of OCC faces, as the verifier sees the B-rep.

    ``FaceSet(faces)`` takes a list of ``TopoDS_Face``; :meth:`from_shape` takes all
    faces of a shape (each once, see the module docstring for the order).

    ``stats`` counts exact (point, face) queries and fallbacks over the object's life:
    ``{"pairs", "dss_fallback", "bound_fallback"}``.
    """

    def __init__(self, faces: Sequence[TopoDS_Face]):
        faces = list(faces)
        if not faces:
            raise InvalidInputError("a FaceSet needs at least one face")
        for f in faces:
            if not isinstance(f, TopoDS_Shape) or f.IsNull() or f.ShapeType() != TopAbs_FACE:
                raise InvalidInputError(f"not a TopoDS_Face: {f!r}")
        self.faces = [TopoDS.Face(f) for f in faces]
        bare = [i for i, f in enumerate(self.faces) if BRep_Tool.Surface_s(f) is None]
        if bare:  # OCC would crash evaluating them (occt/nist_ftc_08: every face)
            raise InvalidInputError(f"{len(bare)} of {len(self.faces)} faces have no surface geometry "
                                    f"(face {bare[0]} first): nothing to measure against")
        self.stats = {"pairs": 0, "dss_fallback": 0, "bound_fallback": 0}
        self._faces = [_Face(f, i) for i, f in enumerate(self.faces)]
        # edges, shared between faces
        emap = _ShapeMap()
        self._edges: list[_Edge] = []
        for fd in self._faces:
            fe = _ShapeMap()
            TopExp.MapShapes_s(fd.face, TopAbs_EDGE, fe)
            ids = []
            for i in range(1, fe.Extent() + 1):
                e = fe.FindKey(i)
                k = emap.FindIndex(e)
                if k == 0:
                    k = emap.Add(e)
                    self._edges.append(_Edge(TopoDS.Edge(e)))
                ids.append(k - 1)
            fd.edge_ids = np.array(ids, dtype=np.int64)
            pts = [
                np.array([(q.X(), q.Y(), q.Z()) for q in self._edges[k].ends]).reshape(-1, 3)
                for k in ids
            ]
            try:
                u0, u1, v0, v1 = fd.uv
                pts.append(np.array([fd.value(0.5 * (u0 + u1), 0.5 * (v0 + v1))]))
            except Exception:
                pass
            fd.known_points = np.concatenate(pts) if pts else np.zeros((0, 3))
        self.edge_boxes = (
            np.stack([e.box for e in self._edges]) if self._edges else np.zeros((0, 2, 3))
        )
        self.boxes = self._compute_boxes()
        fin = self.boxes[np.all(np.isfinite(self.boxes), axis=(1, 2))]
        size = float(np.linalg.norm(fin[:, 1].max(axis=0) - fin[:, 0].min(axis=0))) if len(fin) else 1.0
        #: distances closer than this to each other are not told apart (1e-9 of the
        #: size of the face set): a foot this close to the boundary distance is not
        #: classified, the boundary distance is kept
        self.resolution = 1e-9 * max(size, 1e-300)

    @classmethod
    def from_shape(cls, shape) -> "FaceSet":
        """All faces of an OCC shape (a ``TopoDS_Shape``, or anything with a
        ``.wrapped`` ``TopoDS_Shape`` such as a build123d object)."""
        w = getattr(shape, "wrapped", shape)
        if not isinstance(w, TopoDS_Shape) or w.IsNull():
            raise InvalidInputError(f"not an OCC shape: {type(shape).__name__}")
        faces = _unique_faces(w)
        if not faces:
            raise InvalidInputError("the shape has no faces")
        return cls(faces)

    @property
    def n_faces(self) -> int:
        return len(self.faces)

    # ------------------------------------------------------------------ geometry info

    def _compute_boxes(self) -> np.ndarray:
        """(F, 2, 3) boxes [lo, hi] of each face from the exact geometry (not from a
        triangulation), enlarged by the face tolerance; infinite when unknown.

        The culling is only sound if each box contains its face, and OCC's
        ``BRepBndLib::Add`` box alone does not always: on a torus face of
        asitus/0081 (R 147, r 10, a corner of 0.26 x 1.09 rad) it misses the face's
        own corner vertex by 0.21 mm, and the verifier (and ``BRepExtrema_DistShapeShape``,
        which prunes with the same boxes) then reported mesh points 0.0016 from that
        face as 0.108 away.  So each box is the union of OCC's box, the boxes of the
        face's edges (OCC's curve boxes), and for spheres and tori the interior
        critical points of each coordinate (:meth:`_Elementary.interior_extent`):
        a coordinate's extremes over a face are on its boundary or at such points
        (planes, cylinders, cones and other ruled faces reach them on the boundary).
        B-spline and Bezier faces add the box of the poles of the surface segment over
        the face's uv bounds (the convex hull; OCC's own box was measured to miss
        surface points on the boundary of B-spline faces of cornetta by 0.005).  Other
        surfaces (revolution, extrusion, offset, ...) add OCC's ``AddOptimal`` box
        (numerical, not proven: extrusions are ruled, so their edges bound them)."""
        out = np.empty((self.n_faces, 2, 3))
        for i, fd in enumerate(self._faces):
            box = _box_of(fd.face)
            if box is None:  # unbounded or failed: never cull this face
                box = np.array([[-np.inf] * 3, [np.inf] * 3])
            parts = [box]
            parts += [self._edges[k].box for k in fd.edge_ids]
            t = fd.surf.GetType()
            el = fd.closed_form()
            if el is not None:
                pts = el.interior_extent(fd.uv)
                if len(pts):
                    parts.append(np.stack([pts.min(axis=0), pts.max(axis=0)]))
            elif t in (GeomAbs_Sphere, GeomAbs_Torus):  # no verified closed form: never cull
                parts.append(np.array([[-np.inf] * 3, [np.inf] * 3]))
            elif t in (GeomAbs_BSplineSurface, GeomAbs_BezierSurface):
                pb = _pole_box(fd.surf, fd.uv)
                parts.append(pb if pb is not None else np.array([[-np.inf] * 3, [np.inf] * 3]))
            elif t not in _ANALYTIC:
                opt = _box_of(fd.face, optimal=True)
                parts.append(opt if opt is not None else np.array([[-np.inf] * 3, [np.inf] * 3]))
            P = np.stack(parts)
            out[i, 0] = P[:, 0].min(axis=0) - fd.tolerance
            out[i, 1] = P[:, 1].max(axis=0) + fd.tolerance
        return out

    def bounding_box(self) -> np.ndarray:
        """(2, 3) box of all faces."""
        b = self.boxes
        return np.stack([b[:, 0].min(axis=0), b[:, 1].max(axis=0)])

    def face_areas(self) -> np.ndarray:
        """(F,) surface area of each face (``BRepGProp.SurfaceProperties``; 0 on failure)."""
        out = np.zeros(self.n_faces)
        for i, fd in enumerate(self._faces):
            try:
                props = GProp_GProps()
                BRepGProp.SurfaceProperties_s(fd.face, props)
                out[i] = abs(props.Mass())
            except Exception:
                out[i] = 0.0
        return out

    # ------------------------------------------------------------------ distance

    def box_lower_bounds(self, points) -> np.ndarray:
        """(N, 3) -> (N, F): distance from each point to each face's box, a lower bound
        of the distance to the face."""
        return np.sqrt(_box_distance2(_as_points(points), self.boxes))

    def face_distance(self, points, face: int) -> np.ndarray:
        """(N, 3) -> (N,) exact distance from each point to the single face ``face``."""
        P = _as_points(points)
        if not (0 <= face < self.n_faces):
            raise InvalidInputError(f"face index {face} out of range [0, {self.n_faces})")
        return np.sqrt(self._face_distance2(face, P, np.full(len(P), np.inf)))

    def _face_distance2(self, f: int, P: np.ndarray, cap2: np.ndarray) -> np.ndarray:
        """Squared distances (n,) from points ``P`` (n, 3) to face ``f``.  Values at or
        above ``cap2`` (n,) (the caller's best so far) are only lower bounds: parts of
        the face that cannot come closer than ``cap2`` are skipped.

        First the global minimum of the distance over the face's uv box (a superset of
        the face): when it is at least ``cap2`` it is the lower bound returned; when its
        foot is clearly inside the trim it is the face distance (the face is part of the
        box, its boundary too).  Every other point takes :meth:`_face_distance2_full`."""
        fd = self._faces[f]
        n = len(P)
        self.stats["pairs"] += n
        out = np.full(n, np.inf)
        rest = np.ones(n, dtype=bool)
        seeded = None
        if not fd.analytic:
            try:
                seeded = fd.local_projection(P)
            except Exception:
                seeded = None
        ext = fd.extps_min()
        if ext is not None:
            own, d2s, uvs = [], [], []
            for i in range(n):
                try:
                    ext.Perform(gp_Pnt(float(P[i, 0]), float(P[i, 1]), float(P[i, 2])))
                    if not ext.IsDone() or ext.NbExt() == 0:
                        continue
                    j = min(range(1, ext.NbExt() + 1), key=ext.SquareDistance)
                    d2, uv = ext.SquareDistance(j), ext.Point(j).Parameter()
                except Exception:
                    continue
                if seeded is not None and seeded[0][i] < d2:
                    d2, uv = float(seeded[0][i]), tuple(seeded[1][i])
                own.append(i)
                d2s.append(d2)
                uvs.append(uv)
            if own:
                own_a, d2_a = np.array(own, dtype=np.int64), np.array(d2s)
                far = d2_a >= cap2[own_a]
                out[own_a[far]] = d2_a[far]
                rest[own_a[far]] = False
                k = np.nonzero(~far)[0]
                if len(k):
                    try:
                        inside, undecided = fd.classify_fast(np.array(uvs)[k])
                        sure = k[inside & ~undecided]
                        out[own_a[sure]] = d2_a[sure]
                        rest[own_a[sure]] = False
                    except Exception:
                        pass
        r = np.nonzero(rest)[0]
        if len(r):
            extra = None if seeded is None else (seeded[0][r], seeded[1][r])
            out[r] = self._face_distance2_full(f, P[r], cap2[r], extra)
        return out

    def _face_distance2_full(self, f: int, P: np.ndarray, cap2: np.ndarray, extra=None) -> np.ndarray:
        """:meth:`_face_distance2` the long way: all surface extrema; feet clearly inside/outside the trim (numpy polygon
        test); edges (culled by box against the best so far); then the feet near the
        boundary that would still win, each classified by OCC unless it is within
        ``self.resolution`` of the boundary distance already found (then the boundary
        distance, the larger, is kept)."""
        fd = self._faces[f]
        n = len(P)
        out = np.full(n, np.inf)
        failed = np.zeros(n, dtype=bool)
        gps = [gp_Pnt(float(x), float(y), float(z)) for x, y, z in P]
        ext = fd.extps()
        owner_a = np.zeros(0, dtype=np.int64)
        d2_a = np.zeros(0)
        uv_a = np.zeros((0, 2))
        undecided = np.zeros(0, dtype=bool)
        if ext is None:
            failed[:] = True
        else:
            owner, d2s, uvs = [], [], []
            for i, p in enumerate(gps):
                try:
                    ext.Perform(p)
                    if not ext.IsDone():
                        # e.g. the centre of a sphere (every point extremal): the boundary
                        # distance below is then the distance (all surface points tie)
                        continue
                    c = cap2[i]
                    for j in range(1, ext.NbExt() + 1):
                        d2 = ext.SquareDistance(j)
                        if d2 < c:
                            owner.append(i)
                            d2s.append(d2)
                            uvs.append(ext.Point(j).Parameter())
                except Exception:
                    failed[i] = True
            if extra is not None:  # the seeded local projections: one more foot each
                for i in np.nonzero(extra[0] < cap2)[0]:
                    owner.append(int(i))
                    d2s.append(float(extra[0][i]))
                    uvs.append(tuple(extra[1][i]))
            if owner:
                owner_a = np.array(owner, dtype=np.int64)
                d2_a = np.array(d2s)
                uv_a = np.array(uvs, dtype=np.float64)
                try:
                    inside, undecided = fd.classify_fast(uv_a)
                    sure = inside & ~undecided
                    np.minimum.at(out, owner_a[sure], d2_a[sure])
                except Exception:
                    failed[owner_a] = True
                    undecided = np.zeros(len(owner_a), dtype=bool)
        # edges, culled by their boxes against min(current, cap)
        ids = fd.edge_ids
        if len(ids):
            lb = _box_distance2(P, self.edge_boxes[ids])  # (n, E)
            ii, jj = np.nonzero(lb < np.minimum(out, cap2)[:, None])
            for i, j in zip(ii.tolist(), jj.tolist()):
                if failed[i] or lb[i, j] >= min(out[i], cap2[i]):
                    continue
                try:
                    d2 = self._edges[ids[j]].distance2(gps[i])
                except Exception:
                    failed[i] = True
                    continue
                if d2 < out[i]:
                    out[i] = d2
        # feet near the boundary that would still win
        if undecided.any():
            k = np.nonzero(undecided)[0]
            lim = np.minimum(out[owner_a[k]], cap2[owner_a[k]])
            k = k[d2_a[k] < lim]
            if len(k):
                res = self.resolution
                gapd = np.sqrt(np.minimum(out[owner_a[k]], cap2[owner_a[k]])) - np.sqrt(d2_a[k])
                k = k[gapd > res]
            if len(k):
                try:
                    # strictly IN, as in the fast path: a foot OCC calls ON (within
                    # the face's tolerance of the boundary, which can far exceed the
                    # mesh tolerance) may lie outside the face, where the true distance
                    # is to the boundary; the exact edge distances (an upper bound
                    # then, never below the truth) stand for it
                    ins = fd.classify_exact(uv_a[k], strict=True)
                    np.minimum.at(out, owner_a[k[ins]], d2_a[k[ins]])
                except Exception:
                    failed[owner_a[k]] = True
        for i in np.nonzero(failed | (~np.isfinite(out) & (len(ids) == 0)))[0]:
            out[i] = self._fallback2(gps[i], P[i], f)
        return out

    def _fallback2(self, p: gp_Pnt, pa: np.ndarray, f: int) -> float:
        fd = self._faces[f]
        try:
            v = BRepBuilderAPI_MakeVertex(p).Vertex()
            dss = BRepExtrema_DistShapeShape(v, fd.face)
            if dss.IsDone() and dss.NbSolution() > 0:
                self.stats["dss_fallback"] += 1
                return float(dss.Value()) ** 2
        except Exception:
            pass
        self.stats["bound_fallback"] += 1
        if len(fd.known_points):
            return float(np.min(np.sum((fd.known_points - pa) ** 2, axis=1)))
        return math.inf

    def distance(self, points, *, chunk: int = 4096) -> tuple[np.ndarray, np.ndarray]:
        """Exact distance from each point to the union of the faces.

        ``points`` (N, 3) -> ``(dist (N,), face_index (N,) int64)``: the distance and the
        index of a nearest face.  Faces are visited per point in increasing box distance
        until the next box is farther than the best distance found (exact culling)."""
        def visit(Pc, active, fr, best2, r, order):
            d2 = np.full(len(active), np.inf)
            for f in np.unique(fr):
                sel = fr == f
                d2[sel] = self._face_distance2(int(f), Pc[active[sel]], best2[active[sel]])
            return d2

        return self._nearest_faces(_as_points(points), chunk, visit)

    def _nearest_faces(self, P: np.ndarray, chunk: int, visit, finish=None, *, near: int = 128,
                       local: int = 256) -> tuple[np.ndarray, np.ndarray]:
        """The box-ordered search both distance paths share: ``P (N, 3)`` -> ``(dist (N,),
        face (N,) int64)``.  Per chunk of points, faces are visited in increasing box
        distance (rank ``r``) until the next box is farther than the best distance found;
        ``visit(Pc, active (a,), faces (a,), best2 (n,), r, order (n, K)) -> d2 (a,)``
        measures the active points of the chunk ``Pc`` against their rank-``r`` face
        (``order``: each point's candidate faces by box distance), and
        ``finish(Pc, best2, bestf)`` may amend the chunk's result in place.

        With more than ``near`` faces, the points are taken in the leaf order of a k-d
        tree (so a chunk is a union of spatially compact groups of ``local`` points),
        and each group's candidates are the ``near`` faces whose boxes are nearest to the
        group's own box.  The distance ``t`` from the group's box to the nearest other
        face box is a lower bound of each group point's box distance to every
        non-candidate face, so the candidates with a box distance below ``t``, in
        increasing order, are exactly the start of the point's full ranking: they are
        visited first; only a point whose best distance is still above ``t`` then ranks
        every face not yet visited (an (m, F) box-distance matrix for those points
        only).  The faces visited, and their order, are those of the full ranking."""
        N = len(P)
        F = self.n_faces
        dist = np.empty(N)
        face = np.zeros(N, dtype=np.int64)
        if F <= near or N <= local:
            for s in range(0, N, chunk):
                Pc = P[s : s + chunk]
                n = len(Pc)
                best2, bestf = np.full(n, np.inf), np.zeros(n, dtype=np.int64)
                cols = np.broadcast_to(np.arange(F), (n, F))
                self._rank_loop(Pc, np.arange(n), _box_distance2(Pc, self.boxes), cols, best2, bestf, visit)
                if finish is not None:
                    finish(Pc, best2, bestf)
                dist[s : s + n], face[s : s + n] = np.sqrt(best2), bestf
            return dist, face
        perm = np.asarray(cKDTree(P, leafsize=16).indices, dtype=np.int64)
        for s in range(0, N, chunk):
            rows = perm[s : s + chunk]
            Pc = P[rows]
            n = len(Pc)
            cand = np.empty((n, near), dtype=np.int64)
            thr2 = np.empty(n)
            lb2 = np.empty((n, near))
            for g0 in range(0, n, local):
                Q = Pc[g0 : g0 + local]
                lo, hi = Q.min(axis=0), Q.max(axis=0)
                g = np.maximum(np.maximum(self.boxes[:, 0] - hi, lo - self.boxes[:, 1]), 0.0)
                cb2 = np.sum(g * g, axis=1)  # (F,) group box to face boxes
                part = np.argpartition(cb2, near)
                cand[g0 : g0 + local] = part[:near]
                thr2[g0 : g0 + local] = cb2[part[near]]
                lb2[g0 : g0 + local] = _box_distance2(Q, self.boxes[part[:near]])  # (m, K)
            seen = lb2 < thr2[:, None]  # the start of each point's full ranking
            lb2[~seen] = np.inf
            best2, bestf = np.full(n, np.inf), np.zeros(n, dtype=np.int64)
            self._rank_loop(Pc, np.arange(n), lb2, cand, best2, bestf, visit)
            more = np.nonzero(best2 > thr2)[0]
            if len(more):
                lbf = _box_distance2(Pc[more], self.boxes)  # (m, F)
                r_, c_ = np.nonzero(seen[more])
                lbf[r_, cand[more][r_, c_]] = np.inf  # visited already
                cols = np.broadcast_to(np.arange(F), (len(more), F))
                self._rank_loop(Pc, more, lbf, cols, best2, bestf, visit, first=False)
            if finish is not None:
                finish(Pc, best2, bestf)
            dist[rows], face[rows] = np.sqrt(best2), bestf
        return dist, face

    @staticmethod
    def _rank_loop(Pc, sub, lb2, cols, best2, bestf, visit, first: bool = True) -> None:
        """Visit, for the points ``Pc[sub]`` (m,), the faces ``cols`` (m, K) in increasing
        squared box distance ``lb2`` (m, K) while it is below their best; ``best2``,
        ``bestf`` (n,) updated in place (``first``: ``bestf`` starts at each point's
        first face)."""
        loc = np.argsort(lb2, axis=1, kind="stable")
        lbs = np.take_along_axis(lb2, loc, axis=1)
        order = np.take_along_axis(np.asarray(cols), loc, axis=1)
        Psub = Pc[sub]
        b2 = best2[sub]
        bf = order[:, 0].copy() if first else bestf[sub]
        for r in range(lbs.shape[1]):
            active = np.nonzero(lbs[:, r] < b2)[0]
            if not len(active):
                break
            fr = order[active, r]
            d2 = visit(Psub, active, fr, b2, r, order)
            better = d2 < b2[active]
            b2[active[better]] = d2[better]
            bf[active[better]] = fr[better]
        best2[sub] = b2
        bestf[sub] = bf

    def fast_distance(self, points, *, eps: float, chunk: int = 4096) -> tuple[np.ndarray, np.ndarray]:
        """Fast upper bounds of the distance from each point to the union of the faces.

        ``points`` (N, 3), ``eps`` (> 0) the interpolation accuracy asked of each face's
        :class:`HermiteGrid` -> ``(dist (N,), face (N,) int64)``.

        Faces are visited per point in increasing box distance, as in :meth:`distance`.
        On each face the point is projected onto the face's interpolant (vectorized
        Gauss-Newton, :meth:`HermiteGrid.project`), or in closed form on planes,
        cylinders, cones, spheres and tori (:class:`_Elementary`, OCC's parametrization
        checked against ``BRepAdaptor_Surface.Value`` when built); the foot's uv is
        evaluated on the surface and classified against the trim (numpy polygon test, OCC's
        ``IntTools_FClass2d`` near the boundary).  A foot clearly inside the trim gives
        the distance to that surface point; for the others the face's edges are measured
        exactly (lines and circular arcs in closed form, :meth:`_Edge.distance2_closed`;
        others by ``Extrema_ExtPC``; culled by their boxes), and a foot near the boundary
        that would beat the edges by more than ``resolution`` is classified by OCC and
        kept when strictly IN.  Every value is thus the distance to
        an actual point of a face: an UPPER BOUND of the true distance, whatever the
        interpolation error or a missed minimum (either only makes it larger).  A face
        is skipped when the interpolant's local minimum is farther than the best so far
        (plus ``2 eps``) -- a heuristic that can only make the bound larger too.  Faces
        whose grid cannot be built use the exact path (:meth:`_face_distance2`); points
        left without any value (every foot outside, no edge) get :meth:`distance`.

        Before projecting, a point farther (minus ``2 eps``) from every block box of the
        face's evaluator (:func:`_block_boxes`) than its best so far skips the face.

        Counted in ``stats``: ``fast_pairs`` (point, face) pairs projected,
        ``fast_box_skips`` pairs skipped by the block boxes,
        ``fast_edge_pairs`` (point, edge) exact edge queries, ``fast_classified`` feet
        near a boundary classified by OCC, ``fast_exact_faces`` pairs
        on faces without a grid, ``fast_fallback_points``."""
        from ..verify import _check_positive

        P = _as_points(points)
        eps = _check_positive(eps, "eps", allow_none=False)
        for k in ("fast_pairs", "fast_box_skips", "fast_edge_pairs", "fast_classified", "fast_exact_faces",
                  "fast_fallback_points", "fast_closed_form_pairs", "fast_edge_closed_form"):
            self.stats.setdefault(k, 0)

        def visit(Pc, active, fr, best2, r, order):
            if r == 0:  # the evaluator bank covers the first ranks' faces at once
                first = np.unique(order[:, : min(order.shape[1], 8)])
                first = first[[self._faces[int(f)].closed_form() is None for f in first]]
                if len(first):
                    self._bank_for(eps, first)
            return self._fast_pairs(Pc[active], fr, best2[active], eps)

        def finish(Pc, best2, bestf):
            lost = np.nonzero(~np.isfinite(best2))[0]
            if len(lost):
                self.stats["fast_fallback_points"] += len(lost)
                d, fl = self.distance(Pc[lost])
                best2[lost], bestf[lost] = d * d, fl

        return self._nearest_faces(P, chunk, visit, finish)

    def _bank_for(self, eps: float, faces) -> "_EvaluatorBank":
        """The evaluator bank at ``eps`` covering ``faces`` (rebuilt when a face is new)."""
        bank, have, beps = getattr(self, "_bank", (None, set(), None))
        need = {int(f) for f in faces}
        if bank is None or beps != eps or not need <= have:
            have = (have | need) if beps == eps else need
            grids = {f: self._faces[f].fast_grid(eps) for f in sorted(have)}
            bank = _EvaluatorBank({f: g for f, g in grids.items() if g is not None})
            self._bank = (bank, have, eps)
        return bank

    def _fast_pairs(self, P: np.ndarray, faces: np.ndarray, cap2: np.ndarray, eps: float) -> np.ndarray:
        """(n, 3) points, (n,) a face each, (n,) best so far -> (n,) squared distances to
        actual points of those faces (upper bounds of the face distances), inf where a
        face was skipped or gave nothing below ``cap2``.  See :meth:`fast_distance`."""
        n = len(P)
        out = np.full(n, np.inf)
        keep = np.ones(n, dtype=bool)
        for f in np.unique(faces):
            sel = np.nonzero(faces == f)[0]
            fd = self._faces[int(f)]
            el = fd.closed_form()
            if el is not None:
                # an elementary surface: the foot in closed form, no evaluator
                uv, Q = el.foot(P[sel])
                d2 = np.sum((P[sel] - Q) ** 2, axis=1)
                self.stats["fast_closed_form_pairs"] += len(sel)
                out[sel] = self._finish(int(f), P[sel], uv, d2, cap2[sel], 0.0, Q=Q)
                keep[sel] = False
                continue
            grid = fd.fast_grid(eps)
            if grid is None:
                self.stats["fast_exact_faces"] += len(sel)
                out[sel] = self._face_distance2(int(f), P[sel], cap2[sel])
                keep[sel] = False
                continue
            # the boxes of the evaluator's blocks: a point farther from all of them than
            # its best so far (plus 2 eps for the interpolation error) skips the face
            fin = sel[np.isfinite(cap2[sel])]
            if len(fin):
                lb = np.sqrt(np.min(_box_distance2(P[fin], grid.boxes), axis=1))
                skip = fin[lb - 2.0 * eps >= np.sqrt(cap2[fin])]
                keep[skip] = False
                self.stats["fast_box_skips"] += len(skip)
        k = np.nonzero(keep)[0]
        if not len(k):
            return out
        self.stats["fast_pairs"] += len(k)
        bank = self._bank_for(eps, np.unique(faces[k]))  # (closed forms never get here)
        uv, d2i = bank.project(P[k], faces[k], cap2[k] + 4.0 * eps * eps)
        fk = faces[k]
        for f in np.unique(fk):
            s = np.nonzero(fk == f)[0]
            out[k[s]] = self._finish(int(f), P[k[s]], uv[s], d2i[s], cap2[k[s]], eps)
        return out

    def _finish(self, f: int, P: np.ndarray, uv: np.ndarray, d2i: np.ndarray, cap2: np.ndarray, eps: float,
                Q: np.ndarray | None = None) -> np.ndarray:
        """The projected feet ``uv`` (n, 2) of points ``P`` on face ``f`` (``d2i`` their
        squared distance to the evaluator) -> (n,) squared distances to actual face
        points: the foot on OCC's surface when IN/ON the trim, else the exact edge
        distances; inf where skipped.  ``Q`` (n, 3): the feet's surface points when
        known (a plane's orthogonal feet), else evaluated by OCC."""
        fd = self._faces[f]
        n = len(P)
        out = np.full(n, np.inf)
        go = np.nonzero(np.sqrt(d2i) - 2.0 * eps < np.sqrt(cap2))[0]
        if not len(go):
            return out
        uv = uv[go]
        surf = fd.surf
        if Q is not None:
            Q = Q[go]
        else:
            try:
                Q = np.array([_xyz(surf.Value(float(a), float(b))) for a, b in uv]).reshape(-1, 3)
            except Exception:  # OCC refused a parameter: this face takes the exact path
                self.stats["fast_exact_faces"] += n
                return self._face_distance2(f, P, cap2)
        d2 = np.sum((P[go] - Q) ** 2, axis=1)
        try:
            inside, und = fd.classify_fast(uv)
        except Exception:
            inside, und = np.zeros(len(go), dtype=bool), np.ones(len(go), dtype=bool)
        sure = inside & ~und
        out[go[sure]] = d2[sure]
        # feet outside, and feet near the boundary: the edges first (exact, cheap); a
        # near foot is classified by OCC (expensive) only when it would beat them by
        # more than the resolution
        self._edges_into(fd, P, go[~sure], out, cap2)
        k = np.nonzero(und)[0]
        if len(k):
            gk = go[k]
            lim = np.sqrt(np.minimum(out[gk], cap2[gk]))
            k = k[np.sqrt(d2[k]) < lim - self.resolution]
        if len(k):
            self.stats["fast_classified"] += len(k)
            try:
                # strictly IN: a foot merely ON the boundary (within the face's
                # tolerance, which can be far larger than the mesh tolerance) is not
                # taken as a face point; the exact edge distances stand for it
                ins = fd.classify_exact(uv[k], strict=True)
            except Exception:
                ins = np.zeros(len(k), dtype=bool)
            gk = go[k[ins]]
            out[gk] = np.minimum(out[gk], d2[k[ins]])
        return out

    def _edges_into(self, fd, P: np.ndarray, rows: np.ndarray, out: np.ndarray, cap2: np.ndarray) -> None:
        """``out[rows]`` lowered to the exact squared distance to the edges of face
        ``fd`` where that is below ``min(out, cap2)`` (edges culled by their boxes,
        nearest box first)."""
        ids = fd.edge_ids
        if not len(rows) or not len(ids):
            return
        lb = _box_distance2(P[rows], self.edge_boxes[ids])  # (m, E)
        # lines and circles in closed form, all rows at once (the nearest box first)
        closed = [j for j in range(len(ids)) if self._edges[ids[j]].closed is not None]
        if closed:
            closed.sort(key=lambda j: float(np.min(lb[:, j])))
            for j in closed:
                r = np.nonzero(lb[:, j] < np.minimum(out[rows], cap2[rows]))[0]
                if not len(r):
                    continue
                self.stats["fast_edge_closed_form"] += len(r)
                e2 = self._edges[ids[j]].distance2_closed(P[rows[r]])
                out[rows[r]] = np.minimum(out[rows[r]], e2)
            lb[:, closed] = np.inf  # done
        for row, i in enumerate(rows.tolist()):
            cand = np.nonzero(lb[row] < min(out[i], cap2[i]))[0]
            if not len(cand):
                continue
            p = gp_Pnt(float(P[i, 0]), float(P[i, 1]), float(P[i, 2]))
            for j in cand[np.argsort(lb[row, cand], kind="stable")].tolist():
                if lb[row, j] >= min(out[i], cap2[i]):
                    break
                self.stats["fast_edge_pairs"] += 1
                try:
                    e2 = self._edges[ids[j]].distance2(p)
                except Exception:
                    continue
                if e2 < out[i]:
                    out[i] = e2

    def distance_reference(self, points) -> tuple[np.ndarray, np.ndarray]:
        """Naive reference for tests: ``BRepExtrema_DistShapeShape`` from each point (a
        vertex) to every face, no culling, no caching.  (N, 3) -> (dist (N,), face (N,)).

        Not an oracle everywhere: near the corner of torus face 58 of asitus/0081 it
        returns 0.108 (a point on an edge) for points whose foot lies inside the face at
        0.0016 (``BRepExtrema_ExtPF`` on the face finds it; tests/test_distance_boxes.py)
        — it has the same blind spot as that face's ``Bnd_Box``.  Where it errs it errs
        high (its values are distances to actual face points)."""
        P = _as_points(points)
        dist = np.empty(len(P))
        face = np.zeros(len(P), dtype=np.int64)
        for i, pa in enumerate(P):
            v = BRepBuilderAPI_MakeVertex(gp_Pnt(*map(float, pa))).Vertex()
            best, bf = math.inf, 0
            for f, F in enumerate(self.faces):
                dss = BRepExtrema_DistShapeShape(v, F)
                if dss.IsDone() and dss.NbSolution() > 0 and dss.Value() < best:
                    best, bf = float(dss.Value()), f
            dist[i], face[i] = best, bf
        return dist, face

    # ------------------------------------------------------------------ sampling

    def sample(
        self,
        spacing: float | None = None,
        *,
        count: int | None = None,
        min_per_face: int = 4,
        max_per_face: int = 200_000,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Points on every face, inside its trim.

        Give either ``spacing`` (target 3D distance between neighbouring samples) or
        ``count`` (approximate total number of samples; the spacing is then
        ``sqrt(total area / count)``).

        For each face: a cell-centred uv grid over ``BRepTools.UVBounds`` with as many
        cells along u (v) as the 3D length of the face's uv box along u (v) divided by
        the spacing (at most ``max_per_face`` cells), classified strictly IN the trim,
        evaluated on the surface (``BRepAdaptor_Surface``, or for planes, cylinders,
        cones, spheres and tori the same parametrization in closed form,
        :meth:`_Face.closed_form`); plus points along every edge
        of the face at about the same spacing, evaluated as ``surface(pcurve(t))`` (so
        every sample lies on the face's own surface).  A face whose grid yields fewer
        than ``min_per_face`` interior points has its grid refined (up to 4 times);
        every face gets at least its edge points.

        Returns ``(points (M, 3), face_index (M,) int64, uv (M, 2))``."""
        if (spacing is None) == (count is None):
            raise InvalidInputError("give exactly one of spacing and count")
        if count is not None:
            if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count <= 0:
                raise InvalidInputError(f"count must be a positive integer; got {count!r}")
            area = float(self.face_areas().sum())
            if not area > 0:
                raise InvalidInputError("the faces have no area; give a spacing")
            spacing = math.sqrt(area / count)
        try:
            spacing = float(spacing)
        except (TypeError, ValueError) as exc:
            raise InvalidInputError(f"spacing must be a number; got {spacing!r}") from exc
        if not (math.isfinite(spacing) and spacing > 0):
            raise InvalidInputError(f"spacing must be positive and finite; got {spacing!r}")
        if min_per_face < 1 or max_per_face < min_per_face:
            raise InvalidInputError("need 1 <= min_per_face <= max_per_face")
        pts, fidx, uvs = [], [], []
        for f, fd in enumerate(self._faces):
            try:
                P, UV = self._sample_face(fd, spacing, min_per_face, max_per_face)
            except Exception:
                P, UV = np.zeros((0, 3)), np.zeros((0, 2))
            if len(P) == 0 and len(fd.known_points):
                # last resort: the face's vertices (on its boundary); uv unknown -> nan
                P = fd.known_points
                UV = np.full((len(P), 2), np.nan)
            pts.append(P)
            uvs.append(UV)
            fidx.append(np.full(len(P), f, dtype=np.int64))
        return np.concatenate(pts), np.concatenate(fidx), np.concatenate(uvs)

    def _sample_face(self, fd: _Face, spacing: float, min_per_face: int, max_per_face: int):
        u0, u1, v0, v1 = fd.uv
        lu, lv = fd.arclength()
        nu = max(1, math.ceil(lu.total / spacing))
        nv = max(1, math.ceil(lv.total / spacing))
        while nu * nv > max_per_face:
            nu, nv = max(1, (nu + 1) // 2), max(1, (nv + 1) // 2)
        trim = fd.trim()
        inner_uv = np.zeros((0, 2))
        for _ in range(5):
            uu = lu.at((np.arange(nu) + 0.5) / nu)
            vv = lv.at((np.arange(nv) + 0.5) / nv)
            if trim is not None:
                keep = trim.classify_grid(uu, vv, strict=True)
                UU, VV = np.meshgrid(uu, vv, indexing="ij")
                inner_uv = np.stack([UU[keep], VV[keep]], axis=1)
            else:
                UU, VV = np.meshgrid(uu, vv, indexing="ij")
                cand = np.stack([UU.ravel(), VV.ravel()], axis=1)
                inner_uv = cand[fd.classify(cand, strict=True)]
            if len(inner_uv) >= min_per_face or nu * nv * 4 > max_per_face:
                break
            nu, nv = max(2, nu * 2), max(2, nv * 2)
        # edge points, on the face's surface through the pcurves
        edge_uv = []
        for k in fd.edge_ids:
            ed = self._edges[k]
            try:
                c2 = BRepAdaptor_Curve2d(ed.edge, fd.face)
                t0, t1 = c2.FirstParameter(), c2.LastParameter()
                if ed.degenerate or ed.curve is None:
                    n = 3
                else:
                    L = GCPnts_AbscissaPoint.Length_s(ed.curve)
                    n = min(max(3, math.ceil(L / spacing) + 1), max_per_face)
                for t in np.linspace(t0, t1, n):
                    q = c2.Value(float(t))
                    # a pcurve may leave the surface's domain by a hair: stay on it
                    edge_uv.append((min(max(q.X(), u0), u1), min(max(q.Y(), v0), v1)))
            except Exception:
                continue
        UV = np.concatenate([inner_uv, np.array(edge_uv, dtype=np.float64).reshape(-1, 2)])
        el = fd.closed_form()
        if el is not None:  # OCC's parametrization in closed form (checked at build)
            P = el.point(UV)
        else:
            P = np.array([fd.value(float(a), float(b)) for a, b in UV], dtype=np.float64).reshape(-1, 3)
        return P, UV

    # ------------------------------------------------------------------ triangulation

    def triangulate(self, deflection: float, angular: float = 0.5) -> Triangulation:
        """An OCC ``BRepMesh_IncrementalMesh`` of every face at the absolute
        ``deflection``, made on copies of the faces (the caller's shape keeps its own
        triangulation).  Faces that fail to mesh contribute no triangles."""
        return occ_triangulation(self.faces, deflection, angular)


def occ_triangulation(faces, deflection: float, angular: float = 0.5) -> Triangulation:
    """``BRepMesh_IncrementalMesh`` (absolute ``deflection``, ``angular`` in radians) of
    each face of ``faces`` (a list of faces, or a shape: all its faces), each meshed on
    its own copy; triangles gathered from ``BRep_Tool.Triangulation`` with their
    locations and wound by the face orientation.  See :class:`Triangulation`."""
    for name, x in (("deflection", deflection), ("angular", angular)):
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not (math.isfinite(x) and x > 0):
            raise InvalidInputError(f"{name} must be positive and finite; got {x!r}")
    if isinstance(faces, TopoDS_Shape) or hasattr(faces, "wrapped"):
        faces = _unique_faces(getattr(faces, "wrapped", faces))
    V, T, TF, failed = [], [], [], []
    defl, ntol = 0.0, 0.0
    offset = 0
    for f, face in enumerate(faces):
        try:
            cp = BRepBuilderAPI_Copy(face, False, False).Shape()
            BRepMesh_IncrementalMesh(cp, float(deflection), False, float(angular), False)
            cf = _unique_faces(cp)[0]
            loc = TopLoc_Location()
            poly = BRep_Tool.Triangulation_s(cf, loc)
            if poly is None or poly.NbTriangles() == 0:
                failed.append(f)
                continue
            from .brepmesh import triangulation_arrays

            nodes, tris = triangulation_arrays(poly, loc, face.Orientation() == TopAbs_REVERSED)
            V.append(nodes)
            T.append(tris + offset)
            TF.append(np.full(len(tris), f, dtype=np.int64))
            offset += len(nodes)
            defl = max(defl, float(poly.Deflection()))
            ntol = max(ntol, float(BRep_Tool.Tolerance_s(face)), _max_edge_tolerance(face))
        except Exception:
            failed.append(f)
            continue
    if not V:
        return Triangulation(
            np.zeros((0, 3)), np.zeros((0, 3), np.int64), np.zeros(0, np.int64), defl, ntol, failed
        )
    return Triangulation(np.concatenate(V), np.concatenate(T), np.concatenate(TF), defl, ntol, failed)


def _max_edge_tolerance(face) -> float:
    fe = _ShapeMap()
    TopExp.MapShapes_s(face, TopAbs_EDGE, fe)
    t = 0.0
    for i in range(1, fe.Extent() + 1):
        t = max(t, float(BRep_Tool.Tolerance_s(TopoDS.Edge(fe.FindKey(i)))))
    return t
