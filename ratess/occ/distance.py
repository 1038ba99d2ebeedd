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

* ``Extrema_ExtPS`` on the face's surface over the face's uv bounds gives all critical
  points (analytic solvers for planes, cylinders, cones, spheres, tori; a sampled grid
  plus Newton for other surfaces); each foot is classified against the trim with
  ``IntTools_FClass2d`` (exact near the boundary) and only feet IN or ON the face are kept;
* ``Extrema_ExtPC`` on every (non-degenerate) edge of the face, plus the edge end points;
* the face distance is the minimum of the two.

A point inside a closed solid is therefore at its true distance from the boundary
surface, never 0.  Faces are culled per point by their bounding boxes (``Bnd_Box`` from
the exact geometry, not from a triangulation; a box distance is a lower bound of the
face distance): faces are visited in increasing box distance and the search stops once
the next box is farther than the best exact distance found.

When an Extrema query fails or raises, that (point, face) pair falls back to
``BRepExtrema_DistShapeShape`` (vertex vs face).  If that fails too, the distance to the
nearest of a few known points of the face (its edge end points and a surface point) is
used: an upper bound of the face distance, never a silent 0.  Every fallback is counted
in :attr:`FaceSet.stats`.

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
from OCP.Extrema import Extrema_ExtPC, Extrema_ExtPS
from OCP.GCPnts import GCPnts_AbscissaPoint
from OCP.gp import gp_Pnt, gp_Pnt2d
from OCP.GProp import GProp_GProps
from OCP.IntTools import IntTools_FClass2d
from OCP.TopExp import TopExp
from OCP.TopAbs import TopAbs_EDGE, TopAbs_FACE, TopAbs_IN, TopAbs_ON, TopAbs_REVERSED
from OCP.TopLoc import TopLoc_Location
from OCP.TopoDS import TopoDS, TopoDS_Face, TopoDS_Shape

from ..errors import InvalidInputError

__all__ = ["FaceSet", "Triangulation", "occ_triangulation"]

# parameter tolerances handed to the Extrema solvers (parameter space, not lengths)
_EXTREMA_PARAM_TOL = 1e-10


def _unique_faces(shape: TopoDS_Shape) -> list[TopoDS_Face]:
    fmap = _ShapeMap()
    TopExp.MapShapes_s(shape, TopAbs_FACE, fmap)
    return [TopoDS.Face(fmap.FindKey(i)) for i in range(1, fmap.Extent() + 1)]


def _as_points(points, what: str = "points") -> np.ndarray:
    try:
        P = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{what} must be a numeric (N, 3) array") from exc
    if P.ndim != 2 or P.shape[1] != 3:
        raise InvalidInputError(f"{what} must have shape (N, 3); got {P.shape}")
    if not np.all(np.isfinite(P)):
        raise InvalidInputError(f"{what} contain NaN or infinite coordinates")
    return P


@dataclass
class Triangulation:
    """An OCC ``BRepMesh`` triangulation of a face set, as plain arrays.

    ``vertices`` (V, 3), ``triangles`` (T, 3) int64 (wound by the face orientation),
    ``triangle_face`` (T,) the face index of each triangle, ``deflection`` the largest
    deflection BRepMesh reports for its faces (``Poly_Triangulation.Deflection``; an
    estimate measured by BRepMesh, not a proven bound), ``node_tolerance`` the largest
    tolerance of the edges/faces whose nodes were used (the nodes lie on the face within
    it).  Vertices are per face (not merged along edges)."""

    vertices: np.ndarray
    triangles: np.ndarray
    triangle_face: np.ndarray
    deflection: float
    node_tolerance: float


class _Edge:
    """Cached Extrema machinery of one edge: its curve adaptor, an initialized
    ``Extrema_ExtPC``, its end points and its bounding box (for culling)."""

    __slots__ = ("edge", "curve", "ext", "ends", "degenerate", "t0", "t1", "ok", "box")

    def __init__(self, edge):
        self.edge = edge
        self.degenerate = bool(BRep_Tool.Degenerated_s(edge))
        self.curve = None
        self.ext = None
        self.ok = True
        self.box = None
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
                box = Bnd_Box()
                BRepBndLib.Add_s(edge, box, False)
                if not box.IsVoid():
                    a, b = box.CornerMin(), box.CornerMax()
                    g = 1e-9 * max(1.0, abs(a.X()), abs(a.Y()), abs(a.Z()), abs(b.X()), abs(b.Y()), abs(b.Z()))
                    self.box = (a.X() - g, a.Y() - g, a.Z() - g, b.X() + g, b.Y() + g, b.Z() + g)
            except Exception:  # OCC failure: the face-level fallback takes over
                self.ok = False
        if not ends:
            ends = [gp_Pnt(*q) for q in _edge_vertex_points(edge)]
        self.ends = ends

    def distance2(self, p: gp_Pnt, best: float) -> float:
        """Squared distance from ``p`` to the edge, or any value >= ``best`` when the
        edge cannot come closer than ``best`` (box culling); raises on OCC failure."""
        if self.box is not None:
            x, y, z = p.X(), p.Y(), p.Z()
            x0, y0, z0, x1, y1, z1 = self.box
            dx = x0 - x if x < x0 else (x - x1 if x > x1 else 0.0)
            dy = y0 - y if y < y0 else (y - y1 if y > y1 else 0.0)
            dz = z0 - z if z < z0 else (z - z1 if z > z1 else 0.0)
            lb = dx * dx + dy * dy + dz * dz
            if lb >= best:
                return lb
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
            # a point on the axis of a circle (every point extremal), say: the distance
            # is then attained everywhere, e.g. at the mid parameter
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


class _Face:
    """Cached per-face machinery, built lazily."""

    def __init__(self, face: TopoDS_Face, index: int):
        self.face = face
        self.index = index
        self.surf = BRepAdaptor_Surface(face)
        self.uv = tuple(float(x) for x in BRepTools.UVBounds_s(face))
        self.tolerance = float(BRep_Tool.Tolerance_s(face))
        self.edge_ids: list[int] = []
        self._ext = None
        self._ext_failed = False
        self._class2d = None
        self.known_points = np.zeros((0, 3))  # points on the face: the last-resort bound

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

    def class2d(self):
        if self._class2d is None:
            self._class2d = IntTools_FClass2d(self.face, max(self.tolerance, 1e-7))
        return self._class2d

    def inside(self, u: float, v: float) -> bool:
        """Is (u, v) IN or ON the trim?  ``IntTools_FClass2d``: a point-in-polygon test
        against the discretized pcurves, which hands every point within the polygon's
        deflection band of the boundary to the exact ``BRepClass_FClassifier``, and
        which shifts periodic parameters by periods to the face's range."""
        st = self.class2d().Perform(gp_Pnt2d(u, v), True)
        return st == TopAbs_IN or st == TopAbs_ON

    def value(self, u: float, v: float) -> tuple[float, float, float]:
        q = self.surf.Value(u, v)
        return (q.X(), q.Y(), q.Z())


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
            fd.edge_ids = ids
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
        self.boxes = self._compute_boxes()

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
        triangulation), enlarged by the face tolerance and a relative margin."""
        out = np.empty((self.n_faces, 2, 3))
        for i, fd in enumerate(self._faces):
            box = Bnd_Box()
            ok = False
            try:
                BRepBndLib.Add_s(fd.face, box, False)
                ok = not box.IsVoid()
            except Exception:
                ok = False
            if ok:
                a, b = box.CornerMin(), box.CornerMax()
                lo, hi = np.array([a.X(), a.Y(), a.Z()]), np.array([b.X(), b.Y(), b.Z()])
            else:  # unbounded or failed: never cull this face
                lo, hi = np.full(3, -np.inf), np.full(3, np.inf)
            out[i, 0], out[i, 1] = lo, hi
        finite = np.isfinite(out)
        if finite.any():
            span = float(np.max(np.abs(out[finite])))
            margin = 1e-9 * max(span, 1.0)
            tols = np.array([fd.tolerance for fd in self._faces])
            out[:, 0] -= (margin + tols)[:, None]
            out[:, 1] += (margin + tols)[:, None]
        return out

    def bounding_box(self) -> np.ndarray:
        """(2, 3) box of all faces."""
        b = self.boxes
        return np.stack([b[:, 0].min(axis=0), b[:, 1].max(axis=0)])

    def face_areas(self) -> np.ndarray:
        """(F,) surface area of each face (``BRepGProp.SurfaceProperties``)."""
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

    def box_lower_bounds(self, points: np.ndarray) -> np.ndarray:
        """(N, F) distance from each point to each face's box: a lower bound of the
        distance to the face."""
        P = np.asarray(points, dtype=np.float64)
        lo, hi = self.boxes[None, :, 0, :], self.boxes[None, :, 1, :]
        p = P[:, None, :]
        gap = np.maximum(np.maximum(lo - p, p - hi), 0.0)
        return np.sqrt(np.sum(gap * gap, axis=2))

    def face_distance(self, point, face: int) -> float:
        """Exact distance from one point (3,) to face ``face`` (trim respected)."""
        pa = np.asarray(point, dtype=np.float64).reshape(3)
        return math.sqrt(self._face_distance2(gp_Pnt(*pa), pa, face, {}))

    def _face_distance2(self, p: gp_Pnt, pa: np.ndarray, f: int, edge_memo: dict) -> float:
        self.stats["pairs"] += 1
        fd = self._faces[f]
        try:
            best = math.inf
            ext = fd.extps()
            if ext is None:
                raise RuntimeError("Extrema_ExtPS initialization failed")
            ext.Perform(p)
            if ext.IsDone():
                for i in range(1, ext.NbExt() + 1):
                    d2 = ext.SquareDistance(i)
                    if d2 >= best:
                        continue
                    u, v = ext.Point(i).Parameter()
                    if fd.inside(u, v):
                        best = d2
            # not done: e.g. the centre of a sphere (every point is extremal); the
            # boundary distance below is then the distance (all surface points tie)
            for k in fd.edge_ids:
                d2 = edge_memo.get(k)
                if d2 is None:
                    d2 = self._edges[k].distance2(p, best)
                    if d2 < best:  # exact (not merely a cull bound): reusable
                        edge_memo[k] = d2
                if d2 < best:
                    best = d2
            if not math.isfinite(best):
                raise RuntimeError("no extremum found")
            return best
        except Exception:
            return self._fallback2(p, pa, f)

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

    def distance(self, points, *, chunk: int = 2048) -> tuple[np.ndarray, np.ndarray]:
        """Exact distance from each point to the union of the faces.

        ``points`` (N, 3) -> ``(dist (N,), face_index (N,) int64)``: the distance and the
        index of a nearest face.  Faces are culled by their bounding boxes (exact: a box
        distance never exceeds the face distance)."""
        P = _as_points(points)
        N = len(P)
        dist = np.empty(N)
        face = np.zeros(N, dtype=np.int64)
        for s in range(0, N, chunk):
            Pc = P[s : s + chunk]
            lb = self.box_lower_bounds(Pc)
            order = np.argsort(lb, axis=1, kind="stable")
            lbs = np.take_along_axis(lb, order, axis=1)
            for i in range(len(Pc)):
                pa = Pc[i]
                p = gp_Pnt(float(pa[0]), float(pa[1]), float(pa[2]))
                best2, bestf = math.inf, int(order[i, 0])
                memo: dict = {}
                row, rowlb = order[i], lbs[i]
                for j in range(len(row)):
                    lbj = rowlb[j]
                    if lbj * lbj >= best2:
                        break
                    f = int(row[j])
                    d2 = self._face_distance2(p, pa, f, memo)
                    if d2 < best2:
                        best2, bestf = d2, f
                dist[s + i] = math.sqrt(best2)
                face[s + i] = bestf
        return dist, face

    def distance_to_face_set_reference(self, points) -> tuple[np.ndarray, np.ndarray]:
        """Naive reference for tests: ``BRepExtrema_DistShapeShape`` from each point (a
        vertex) to every face, no culling, no caching.  (N, 3) -> (dist (N,), face (N,))."""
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
        the spacing, classified with ``IntTools_FClass2d`` (only IN kept), evaluated on
        the surface; plus points along every edge of the face, evaluated as
        ``surface(pcurve(t))`` (so every sample lies on the face's own surface).  A face
        whose grid yields fewer than ``min_per_face`` interior points has its grid
        refined (up to 4 times); every face gets at least its edge points.

        Returns ``(points (M, 3), face_index (M,) int64, uv (M, 2))``."""
        if (spacing is None) == (count is None):
            raise InvalidInputError("give exactly one of spacing and count")
        if count is not None:
            if not isinstance(count, (int, np.integer)) or count <= 0:
                raise InvalidInputError(f"count must be a positive integer; got {count!r}")
            area = float(self.face_areas().sum())
            if not area > 0:
                raise InvalidInputError("the faces have no area; give a spacing")
            spacing = math.sqrt(area / count)
        spacing = float(spacing)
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
        # 3D extent of the uv box along u and v from a coarse grid of surface points
        m = 9
        us, vs = np.linspace(u0, u1, m), np.linspace(v0, v1, m)
        G = np.array([[fd.value(u, v) for v in vs] for u in us])  # (m, m, 3)
        Lu = float(np.max(np.sum(np.linalg.norm(np.diff(G, axis=0), axis=2), axis=0)))
        Lv = float(np.max(np.sum(np.linalg.norm(np.diff(G, axis=1), axis=2), axis=1)))
        nu = max(1, math.ceil(Lu / spacing))
        nv = max(1, math.ceil(Lv / spacing))
        while nu * nv > max_per_face:
            nu, nv = max(1, nu // 2), max(1, nv // 2)
        cls = fd.class2d()
        inner_uv = np.zeros((0, 2))
        for _ in range(5):
            uu = u0 + (np.arange(nu) + 0.5) * ((u1 - u0) / nu)
            vv = v0 + (np.arange(nv) + 0.5) * ((v1 - v0) / nv)
            UU, VV = np.meshgrid(uu, vv, indexing="ij")
            cand = np.stack([UU.ravel(), VV.ravel()], axis=1)
            keep = np.array(
                [cls.Perform(gp_Pnt2d(float(a), float(b)), True) == TopAbs_IN for a, b in cand],
                dtype=bool,
            )
            inner_uv = cand[keep]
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
                    n = max(3, math.ceil(L / spacing) + 1)
                    n = min(n, max_per_face)
                for t in np.linspace(t0, t1, n):
                    q = c2.Value(float(t))
                    # a pcurve may leave the surface's domain by a hair: stay on it
                    edge_uv.append((min(max(q.X(), u0), u1), min(max(q.Y(), v0), v1)))
            except Exception:
                continue
        UV = np.concatenate([inner_uv, np.array(edge_uv, dtype=np.float64).reshape(-1, 2)])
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
    each face of ``faces`` (a list of faces, or a shape: all its faces), meshed on a
    copy; triangles gathered from ``BRep_Tool.Triangulation`` with their locations and
    wound by the face orientation.  See :class:`Triangulation`."""
    if not (isinstance(deflection, (int, float)) and math.isfinite(deflection) and deflection > 0):
        raise InvalidInputError(f"deflection must be positive; got {deflection!r}")
    if isinstance(faces, TopoDS_Shape) or hasattr(faces, "wrapped"):
        faces = _unique_faces(getattr(faces, "wrapped", faces))
    V, T, TF = [], [], []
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
                continue
            trsf = loc.Transformation()
            nodes = np.empty((poly.NbNodes(), 3))
            for i in range(1, poly.NbNodes() + 1):
                q = poly.Node(i).Transformed(trsf)
                nodes[i - 1] = (q.X(), q.Y(), q.Z())
            tris = np.empty((poly.NbTriangles(), 3), dtype=np.int64)
            for i in range(1, poly.NbTriangles() + 1):
                t = poly.Triangle(i)
                tris[i - 1] = (t.Value(1), t.Value(2), t.Value(3))
            tris -= 1
            if face.Orientation() == TopAbs_REVERSED:
                tris = tris[:, [0, 2, 1]]
            V.append(nodes)
            T.append(tris + offset)
            TF.append(np.full(len(tris), f, dtype=np.int64))
            offset += len(nodes)
            defl = max(defl, float(poly.Deflection()))
            ftol = float(BRep_Tool.Tolerance_s(face))
            etol = _max_edge_tolerance(face)
            ntol = max(ntol, ftol, etol)
        except Exception:
            continue
    if not V:
        return Triangulation(np.zeros((0, 3)), np.zeros((0, 3), np.int64), np.zeros(0, np.int64), defl, ntol)
    return Triangulation(np.concatenate(V), np.concatenate(T), np.concatenate(TF), defl, ntol)


def _max_edge_tolerance(face) -> float:
    fe = _ShapeMap()
    TopExp.MapShapes_s(face, TopAbs_EDGE, fe)
    t = 0.0
    for i in range(1, fe.Extent() + 1):
        t = max(t, float(BRep_Tool.Tolerance_s(TopoDS.Edge(fe.FindKey(i)))))
    return t
