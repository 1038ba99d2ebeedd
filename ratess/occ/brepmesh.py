"""OpenCASCADE's own mesher, ``BRepMesh_IncrementalMesh``, as plain arrays: the baseline
ratess is compared against (``tests/test_regression_occ.py``, ``benchmarks/run.py``).

:func:`brepmesh` meshes a *copy* of the shape (BRepMesh stores its triangulations in the
shape's faces and edges; the caller's shape is never touched), gathers every face's
``Poly_Triangulation`` with its location, winds the triangles by the face orientation
and joins the faces exactly as BRepMesh does: every edge of the copy carries one
``Poly_PolygonOnTriangulation`` per face using it (two on a seam), listing the nodes of
that face's triangulation along the edge in the same order, so node ``k`` of the
polygon in one face is node ``k`` in the other.  Those nodes are merged (no coordinate
tolerance is involved); the nodes of a degenerated edge (a pole) are merged into one
and the triangles that collapse are dropped.  :class:`OccMesh` reports whether the
result is watertight (every edge used exactly twice, once each way).

:func:`brepmesh_tuned` bisects the deflection until a caller-supplied verifier
(normally :func:`ratess.verify.measure`) finds both one-sided deviations within ``tol``.

:func:`exact_properties` gives OCC's exact B-rep area and volume (``BRepGProp``), the
reference for the area/volume errors of either mesh.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from OCP.BRep import BRep_Builder, BRep_Tool
from OCP.BRepBuilderAPI import BRepBuilderAPI_Copy
from OCP.BRepGProp import BRepGProp
from OCP.BRepMesh import BRepMesh_IncrementalMesh
from OCP.BRepTools import BRepTools
from OCP.GProp import GProp_GProps
from OCP.TopAbs import TopAbs_EDGE, TopAbs_FACE, TopAbs_REVERSED, TopAbs_SOLID
from OCP.TopExp import TopExp, TopExp_Explorer
from OCP.TopLoc import TopLoc_Location
from OCP.TopoDS import TopoDS, TopoDS_Compound, TopoDS_Shape
from OCP.collections import IndexedMap_TopoDS_Shape_TopTools_ShapeMapHasher as TopTools_IndexedMapOfShape

from ..errors import InvalidInputError

__all__ = ["OccMesh", "Tuning", "brepmesh", "brepmesh_mesh", "brepmesh_tuned", "exact_properties"]


@dataclass
class OccMesh:
    """A BRepMesh triangulation as arrays.

    ``vertices`` (V, 3) float64, ``triangles`` (F, 3) int64 (outward for solids, wound
    by the face orientation), ``triangle_face`` (F,) the 0-based face (order of
    ``TopExp.MapShapes(shape, FACE)``) of each triangle; ``failed_faces`` faces without
    a triangulation; ``merged_nodes`` how many face nodes were merged away along edges;
    ``dropped_triangles`` triangles collapsed by the merge; ``unmatched_edges`` edges
    whose polygons in two faces did not have the same node count (left unjoined);
    ``boundary_edges`` / ``nonmanifold_edges`` mesh edges used once / more than twice
    or twice the same way; ``watertight`` when both are zero and there are triangles."""

    vertices: np.ndarray
    triangles: np.ndarray
    triangle_face: np.ndarray
    deflection: float
    angular: float
    failed_faces: list[int] = field(default_factory=list)
    merged_nodes: int = 0
    dropped_triangles: int = 0
    unmatched_edges: int = 0
    boundary_edges: int = 0
    nonmanifold_edges: int = 0

    @property
    def watertight(self) -> bool:
        return len(self.triangles) > 0 and self.boundary_edges == 0 and self.nonmanifold_edges == 0


@dataclass
class Tuning:
    """One step of :func:`brepmesh_tuned`: the deflection tried, the triangle count and
    the verified deviation (the verifier's result object) and whether it was within tol."""

    deflection: float
    triangles: int
    deviation: object
    ok: bool



def triangulation_arrays(poly, loc, reversed_face: bool) -> tuple[np.ndarray, np.ndarray]:
    """A face's ``Poly_Triangulation`` as arrays: ``nodes (n, 3)`` placed by ``loc`` and
    0-based ``triangles (t, 3)``, wound outward when the face is REVERSED."""
    trsf = loc.Transformation()
    n = poly.NbNodes()
    nodes = np.empty((n, 3))
    for i in range(1, n + 1):
        q = poly.Node(i).Transformed(trsf)
        nodes[i - 1] = (q.X(), q.Y(), q.Z())
    tris = np.empty((poly.NbTriangles(), 3), dtype=np.int64)
    for i in range(1, poly.NbTriangles() + 1):
        t = poly.Triangle(i)
        tris[i - 1] = (t.Value(1), t.Value(2), t.Value(3))
    tris -= 1
    if reversed_face:
        tris = tris[:, [0, 2, 1]]
    return nodes, tris

def _check_positive(x, what: str) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float, np.floating, np.integer)):
        raise InvalidInputError(f"{what} must be a number; got {x!r}")
    x = float(x)
    if not (math.isfinite(x) and x > 0):
        raise InvalidInputError(f"{what} must be positive and finite; got {x!r}")
    return x


def _as_shape(shape) -> TopoDS_Shape:
    """An OCC shape from ``shape``: a ``TopoDS_Shape``, an object with ``.wrapped``
    (build123d, cadquery), or a :class:`ratess.occ.read.Document` (its parts, located,
    as one compound)."""
    parts = getattr(shape, "parts", None)
    if isinstance(parts, list):
        comp = TopoDS_Compound()
        builder = BRep_Builder()
        builder.MakeCompound(comp)
        for part in parts:
            builder.Add(comp, part.shape)
        return comp
    obj = getattr(shape, "wrapped", shape)
    if not isinstance(obj, TopoDS_Shape) or obj.IsNull():
        raise InvalidInputError(f"expected a non-null OCC shape; got {type(shape).__name__}")
    return obj


def read_step_plain(path) -> TopoDS_Shape:
    """The shape of a STEP file as a plain OCC user reads it (``STEPControl_Reader``:
    ``ReadFile``, ``TransferRoots``, ``OneShape``, as cadquery's ``importStep`` does), in
    millimetres, without ratess's input screens (``ratess.occ.read.load`` checks entity
    numbers, reference cycles, huge numbers and unusable geometry before and after the
    transfer: about 40% of its time on the corpus).  For timing OCC's own pipeline in the
    benchmark.  Raises :class:`InvalidInputError` when OCC cannot read the file."""
    from OCP.IFSelect import IFSelect_RetDone
    from OCP.Interface import Interface_Static
    from OCP.STEPControl import STEPControl_Reader

    Interface_Static.SetCVal_s("xstep.cascade.unit", "MM")
    reader = STEPControl_Reader()
    if reader.ReadFile(str(path)) != IFSelect_RetDone:
        raise InvalidInputError(f"{path}: OCC's STEP reader failed")
    reader.TransferRoots()
    shape = reader.OneShape()
    if shape is None or shape.IsNull():
        raise InvalidInputError(f"{path}: no shape transferred")
    return shape


def _map(shape: TopoDS_Shape, kind) -> TopTools_IndexedMapOfShape:
    m = TopTools_IndexedMapOfShape()
    TopExp.MapShapes_s(shape, kind, m)
    return m


def _edge_stats(T: np.ndarray) -> tuple[int, int]:
    """Boundary and non-manifold edge counts of triangles ``T`` (F, 3)."""
    if len(T) == 0:
        return 0, 0
    d = np.concatenate([T[:, [0, 1]], T[:, [1, 2]], T[:, [2, 0]]])
    und = np.sort(d, axis=1)
    _, inv, cnt = np.unique(und, axis=0, return_inverse=True, return_counts=True)
    inv = inv.ravel()
    _, dcnt = np.unique(d, axis=0, return_counts=True)
    same_way = int(np.sum(dcnt > 1))
    boundary = int(np.sum(cnt == 1))
    nonmanifold = int(np.sum(cnt > 2)) + same_way
    return boundary, nonmanifold


def brepmesh_mesh(shape, deflection: float, angular: float = 0.5, relative: bool = False,
                  parallel: bool = False) -> OccMesh:
    """Mesh a copy of ``shape`` with ``BRepMesh_IncrementalMesh(deflection, relative,
    angular, parallel)`` and return the joined triangulation (module docstring)."""
    deflection = _check_positive(deflection, "deflection")
    angular = _check_positive(angular, "angular")
    src = _as_shape(shape)
    cp = BRepBuilderAPI_Copy(src, False, False).Shape()
    BRepTools.Clean_s(cp)
    try:
        BRepMesh_IncrementalMesh(cp, deflection, bool(relative), angular, bool(parallel))
        return _gather(cp, deflection, angular)
    finally:
        BRepTools.Clean_s(cp)


def _gather(cp: TopoDS_Shape, deflection: float, angular: float) -> OccMesh:
    fmap = _map(cp, TopAbs_FACE)
    emap = _map(cp, TopAbs_EDGE)
    V, T, TF, failed = [], [], [], []
    polys: dict[int, list[np.ndarray]] = {}
    degenerate: set[int] = set()
    offset = 0
    for fi in range(1, fmap.Extent() + 1):
        face = TopoDS.Face(fmap.FindKey(fi))
        loc = TopLoc_Location()
        poly = BRep_Tool.Triangulation_s(face, loc)
        if poly is None or poly.NbTriangles() == 0:
            failed.append(fi - 1)
            continue
        nodes, tris = triangulation_arrays(poly, loc, face.Orientation() == TopAbs_REVERSED)
        exp = TopExp_Explorer(face, TopAbs_EDGE)
        while exp.More():
            edge = TopoDS.Edge(exp.Current())
            exp.Next()
            ei = emap.FindIndex(edge)
            pot = BRep_Tool.PolygonOnTriangulation_s(edge, poly, loc)
            if pot is None:
                continue
            arr = pot.Nodes()
            idx = np.array([arr.Value(k) for k in range(arr.Lower(), arr.Upper() + 1)], dtype=np.int64)
            polys.setdefault(ei, []).append(idx - 1 + offset)
            if BRep_Tool.Degenerated_s(edge):
                degenerate.add(ei)
        V.append(nodes)
        T.append(tris + offset)
        TF.append(np.full(len(tris), fi - 1, dtype=np.int64))
        offset += len(nodes)
    if not V:
        return OccMesh(np.zeros((0, 3)), np.zeros((0, 3), np.int64), np.zeros(0, np.int64),
                       deflection, angular, failed)
    Vall, Tall, TFall = np.concatenate(V), np.concatenate(T), np.concatenate(TF)
    # pairs of node indices to join
    a, b = [], []
    unmatched = 0
    for ei, lst in polys.items():
        if ei in degenerate:
            allnodes = np.concatenate(lst)
            a.append(np.full(len(allnodes), allnodes[0]))
            b.append(allnodes)
            continue
        first = lst[0]
        for other in lst[1:]:
            if len(other) != len(first):
                unmatched += 1
                continue
            a.append(first)
            b.append(other)
    nv = len(Vall)
    if a:
        a, b = np.concatenate(a), np.concatenate(b)
        g = coo_matrix((np.ones(len(a)), (a, b)), shape=(nv, nv))
        ncomp, label = connected_components(g, directed=False)
    else:
        ncomp, label = nv, np.arange(nv)
    # representative: the first node of each component, keeping the node order
    first_of = np.full(ncomp, nv, dtype=np.int64)
    np.minimum.at(first_of, label, np.arange(nv))
    keep = np.sort(first_of)
    new_index = np.empty(ncomp, dtype=np.int64)
    new_index[label[keep]] = np.arange(ncomp)
    Tm = new_index[label[Tall]]
    good = (Tm[:, 0] != Tm[:, 1]) & (Tm[:, 1] != Tm[:, 2]) & (Tm[:, 2] != Tm[:, 0])
    Tm, TFm = Tm[good], TFall[good]
    boundary, nonmanifold = _edge_stats(Tm)
    return OccMesh(
        vertices=Vall[keep],
        triangles=Tm,
        triangle_face=TFm,
        deflection=deflection,
        angular=angular,
        failed_faces=failed,
        merged_nodes=int(nv - ncomp),
        dropped_triangles=int(np.sum(~good)),
        unmatched_edges=unmatched,
        boundary_edges=boundary,
        nonmanifold_edges=nonmanifold,
    )


def brepmesh(shape, deflection: float, angular: float = 0.5, relative: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """``(vertices (V, 3), triangles (F, 3))`` of OCC's ``BRepMesh_IncrementalMesh`` of a
    copy of ``shape`` at ``deflection`` (absolute unless ``relative``) and ``angular``
    (radians), faces joined along their edges.  See :func:`brepmesh_mesh` for the
    report (watertightness, failed faces)."""
    m = brepmesh_mesh(shape, deflection, angular, relative)
    return m.vertices, m.triangles


def brepmesh_tuned(
    shape,
    tol: float,
    verify: Callable[[np.ndarray, np.ndarray], object],
    *,
    angular: float = 0.5,
    max_iter: int = 12,
    ratio: float = 1.05,
    history: list | None = None,
) -> tuple[float, np.ndarray, np.ndarray, object]:
    """Search the BRepMesh deflection whose *verified* deviation is within ``tol``
    with the fewest triangles.

    ``verify(vertices, triangles)`` returns a deviation object with ``within(tol)``
    (a :class:`ratess.verify.Deviation`).  Starting at ``deflection = tol``: while the
    mesh passes, the deflection doubles; while it fails, it halves; once a passing and
    a failing deflection bracket the boundary, geometric bisection until their ratio is
    below ``ratio``.  At most ``max_iter`` meshes are made and verified.  Returns
    ``(deflection, vertices, triangles, deviation)`` of the passing mesh with the fewest
    triangles (ties: the larger deflection), or of the last (smallest-deflection) mesh
    tried when none passed (check ``deviation.within(tol)``).  Each step is appended to
    ``history`` (a list of :class:`Tuning`) when given.

    Only the verdict of a failing mesh is used, so ``verify`` may stop early on one
    (``measure(..., stop_above=tol)``: its deviation is then a lower bound, above
    ``tol``); a passing mesh must be measured in full, its deviation is reported.
    """
    tol = _check_positive(tol, "tol")
    if isinstance(max_iter, bool) or not isinstance(max_iter, (int, np.integer)) or max_iter < 1:
        raise InvalidInputError(f"max_iter must be a positive integer; got {max_iter!r}")
    ratio = _check_positive(ratio, "ratio")
    if ratio <= 1:
        raise InvalidInputError(f"ratio must exceed 1; got {ratio!r}")
    if not callable(verify):
        raise InvalidInputError("verify must be callable(vertices, triangles) -> deviation")
    src = _as_shape(shape)
    lo = hi = None  # lo: largest passing deflection, hi: smallest failing one
    best = None
    last = None
    d = tol
    for _ in range(int(max_iter)):
        V, T = brepmesh(src, d, angular)
        dev = verify(V, T)
        ok = bool(len(T) > 0 and dev.within(tol))
        if history is not None:
            history.append(Tuning(d, int(len(T)), dev, ok))
        last = (d, V, T, dev)
        if ok:
            if best is None or len(T) < len(best[2]) or (len(T) == len(best[2]) and d > best[0]):
                best = (d, V, T, dev)
            lo = d if lo is None else max(lo, d)
        else:
            hi = d if hi is None else min(hi, d)
        if lo is None:
            d = hi / 2.0
        elif hi is None:
            d = lo * 2.0
        else:
            if hi / lo <= ratio:
                break
            d = math.sqrt(lo * hi)
    return best if best is not None else last


def exact_properties(shape) -> dict:
    """OCC's exact B-rep properties of ``shape`` (``BRepGProp``): ``area`` (sum over the
    faces), ``volume`` (over the solids, None when there is none) and ``n_solids``."""
    src = _as_shape(shape)
    gs = GProp_GProps()
    BRepGProp.SurfaceProperties_s(src, gs)
    smap = _map(src, TopAbs_SOLID)
    vol = None
    if smap.Extent():
        vol = 0.0
        for i in range(1, smap.Extent() + 1):
            gv = GProp_GProps()
            BRepGProp.VolumeProperties_s(smap.FindKey(i), gv)
            vol += float(gv.Mass())
    return {"area": float(gs.Mass()), "volume": vol, "n_solids": int(smap.Extent())}
