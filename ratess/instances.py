"""Placed copies of one part (``ratess.instances``): mesh the part once, place the mesh.

A STEP assembly places one part several times (screws, bolts, repeated brackets): the
bodies are *located instances* of one prototype shape, each with its own rigid placement.
OCC's BRepMesh stores one triangulation on the shared shape and meshes it once; ratess did
mesh every copy anew.  Here the copies are found in the plain-data model, the model is
reduced to one representative body per part, and each copy's mesh is the
representative's, moved by the rigid motion ``M = P_copy P_rep^-1``.

Why the moved mesh keeps the guarantee (``docs/guarantee.md``, section "Placed copies"):
the copy's surfaces are the representative's moved by ``M`` (both are the prototype's
surfaces under a placement), a rigid motion keeps every distance, so the representative's
certified bound holds for the copy up to the rounding of ``M`` and of its application,
which is bounded (:func:`rounding_allowance`) and added to the copy's bound; the
representative meshes within ``tol`` minus that allowance (:func:`reserve`, kept aside
like a conversion error), so the copy's bound stays within ``tol``.

A body becomes a copy only when every check below holds; otherwise it is meshed on its
own, as before (never a silent change of what is meshed):

* its extraction recorded the same prototype as the representative's, and both
  placements are rigid (orthonormal rotation part, determinant +1: no scaling, no mirror);
* the two bodies have the same structure, face by face in order: surface type,
  orientation, loops, edge uses (orientation, degenerate edges); the edges and vertices
  correspond one to one; no face of either has an extraction problem (such a face's
  report speaks of its own edges and geometry);
* no edge or face of either body is used by another body (so the copy's mesh shares no
  sample with a mesh made elsewhere);
* geometry: the weights, parameter ranges and pcurves of the copy are exactly the
  representative's (a placement moves points only), and every vertex point and patch
  control point is the representative's moved by ``M`` to within :data:`_PLACEMENT_RTOL`
  of the coordinates' scale; the largest distance found is added to the copy's bound (a
  rational patch with the same weights is a convex combination of its control points, so
  the copy's surface is within that distance of the moved one).

Since session 22 the extraction makes a qualifying later placement's patches and edge
curves from its representative's, moved by ``M`` (:func:`place_net`;
``ratess.occ.topology._placed_copies``): on those, the control-point check measures the
rounding of the move, and the vertices, read from OCC for every placement, still check
``M`` against the file's geometry.

Pure numpy; no OCP.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from dataclasses import replace as dc_replace

import numpy as np

from .brep import Body, Edge, EdgeUse, Face, Loop, Model

__all__ = ["Copy", "find_copies", "reduce_model", "rounding_allowance", "place_points", "place_net",
           "relative_placement", "remap_loops", "reserve"]

# how far (relative to the coordinates' scale) the copy's vertices and control points may be
# from the representative's moved ones: far above rounding (1e-16), far below any real
# difference between two parts
_PLACEMENT_RTOL = 1e-9
_RIGID_TOL = 1e-12  # |R^T R - I| and |det R - 1| for a placement to count as rigid


@dataclass(frozen=True)
class Copy:
    """Body ``body`` is body ``rep`` moved by ``matrix (3, 4)`` (``x -> R x + t``).

    ``faces``: ``(rep face, copy face)`` pairs, in body order; ``edges`` / ``vertices``:
    dicts rep index -> copy index.  ``discrepancy``: the largest distance between a
    control point or vertex of the copy and the representative's moved by ``matrix``
    (rounding, ~1e-13 of the coordinates); added to the copy's bound."""

    rep: int
    body: int
    matrix: np.ndarray
    faces: tuple
    edges: dict
    vertices: dict
    discrepancy: float = 0.0


def place_points(matrix: np.ndarray, points: np.ndarray) -> np.ndarray:
    """``points (N, 3)`` moved by ``matrix (3, 4)``: ``(N, 3)``."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    return p @ matrix[:, :3].T + matrix[:, 3]


def place_net(matrix: np.ndarray, net: np.ndarray) -> np.ndarray:
    """A homogeneous net ``(..., 4)`` (rows ``(w x, w y, w z, w)``) moved by ``matrix
    (3, 4)``: ``(..., 4)``, the net of the moved curve or patch.  A rigid motion is affine,
    so the moved rational curve's net is ``(R (w x) + w t, w)`` with the weights kept."""
    net = np.asarray(net, dtype=np.float64)
    out = np.empty_like(net)
    out[..., :3] = net[..., :3] @ matrix[:, :3].T + net[..., 3:4] * matrix[:, 3]
    out[..., 3] = net[..., 3]
    return out


def relative_placement(Pa, Pb) -> np.ndarray | None:
    """``M = Pb Pa^-1 (3, 4)`` of two placements ``(3, 4)``, or None unless both are rigid
    (orthonormal rotation part, determinant +1: no scaling, no mirror)."""
    Pa = np.asarray(Pa, dtype=np.float64)
    Pb = np.asarray(Pb, dtype=np.float64)
    if Pa.shape != (3, 4) or Pb.shape != (3, 4) or not (_is_rigid(Pa) and _is_rigid(Pb)):
        return None
    return _relative(Pa, Pb)


def rounding_allowance(matrix: np.ndarray, points: np.ndarray) -> float:
    """A bound on how far ``place_points(matrix, points)`` can be from the exact placement
    of the exact points (the rounding of the relative placement ``M = P_copy P_rep^-1``,
    computed from two rounded placements, and of its application).

    Each coordinate of ``R x + t`` is a sum of four products: rounded, it is within
    ``4 u (|R| |x| + |t|)`` of the exact sum (``u`` the unit roundoff, ``|.|``
    componentwise); the entries of the computed ``M`` are within ``c u`` of the exact
    ones relative to the placements' magnitudes (``c`` about 10 for a 3x3 inverse and
    product of orthonormal matrices).  We take ``64 u`` relative to
    ``3 max|x| + max|t|`` per coordinate, times ``sqrt 3`` for the Euclidean norm: a
    generous over-estimate, still about ``1e-14`` of the part's distance from the origin."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if not len(p):
        return 0.0
    u = np.finfo(np.float64).eps / 2
    scale = 3.0 * float(np.abs(p).max()) + float(np.abs(matrix[:, 3]).max())
    return 64.0 * u * scale * math.sqrt(3.0)


def _is_rigid(P: np.ndarray) -> bool:
    R = P[:, :3]
    if not np.all(np.isfinite(P)):
        return False
    return bool(np.abs(R.T @ R - np.eye(3)).max() <= _RIGID_TOL and abs(np.linalg.det(R) - 1.0) <= _RIGID_TOL)


def _relative(Pa: np.ndarray, Pb: np.ndarray) -> np.ndarray:
    """``M = Pb Pa^-1`` of two rigid placements ``(3, 4)``: ``(3, 4)``."""
    Ra, ta = Pa[:, :3], Pa[:, 3]
    Rb, tb = Pb[:, :3], Pb[:, 3]
    R = Rb @ Ra.T  # Ra is orthonormal: Ra^-1 = Ra^T (to rounding; checked by _is_rigid)
    return np.concatenate([R, (tb - R @ ta)[:, None]], axis=1)


def _structure(model: Model, rep: Body, body: Body):
    """The face/edge/vertex correspondence of two bodies of equal structure, else None."""
    if len(rep.faces) != len(body.faces) or rep.kind != body.kind:
        return None
    edges: dict[int, int] = {}
    vertices: dict[int, int] = {}

    def pair(d: dict, a: int, b: int) -> bool:
        return d.setdefault(a, b) == b

    for fa, fb in zip(rep.faces, body.faces):
        A, B = model.faces[fa], model.faces[fb]
        if (A.surface_type != B.surface_type or A.reversed != B.reversed or len(A.loops) != len(B.loops)
                or len(A.patches) != len(B.patches) or A.problems or B.problems):
            return None
        for la, lb in zip(A.loops, B.loops):
            if la.outer != lb.outer or len(la.uses) != len(lb.uses):
                return None
            for ua, ub in zip(la.uses, lb.uses):
                if ua.reversed != ub.reversed or not pair(edges, ua.edge, ub.edge):
                    return None
                ea, eb = model.edges[ua.edge], model.edges[ub.edge]
                if ea.degenerate != eb.degenerate or (ea.curve is None) != (eb.curve is None):
                    return None
                for va, vb in zip(ea.vertices, eb.vertices):
                    if not pair(vertices, va, vb):
                        return None
    # one to one
    if len(set(edges.values())) != len(edges) or len(set(vertices.values())) != len(vertices):
        return None
    return edges, vertices


def _discrepancy(model: Model, copy_faces, edges: dict, vertices: dict, M: np.ndarray) -> float | None:
    """The largest distance between a control point (and a vertex) of the copy and the
    representative's moved by ``M``; None when the two differ in anything else (weights,
    parameter ranges, pcurves: these a placement leaves exactly as they are) or by more
    than :data:`_PLACEMENT_RTOL` of the coordinates' scale."""
    pa = [model.vertices[a].point for a in vertices]
    pb = [model.vertices[b].point for b in vertices.values()]
    chunks_a, chunks_b = [np.reshape(pa, (-1, 3))], [np.reshape(pb, (-1, 3))]
    for fa, fb in copy_faces:
        A, B = model.faces[fa], model.faces[fb]
        for pA, pB in zip(A.patches, B.patches):
            if pA.net.shape != pB.net.shape or pA.u_range != pB.u_range or pA.v_range != pB.v_range:
                return None
            wa, wb = pA.net[..., 3], pB.net[..., 3]
            if not np.all(wa > 0) or not np.array_equal(wa, wb):
                return None
            chunks_a.append((pA.net[..., :3] / wa[..., None]).reshape(-1, 3))
            chunks_b.append((pB.net[..., :3] / wb[..., None]).reshape(-1, 3))
        for la, lb in zip(A.loops, B.loops):
            for ua, ub in zip(la.uses, lb.uses):
                if ua.pcurve is ub.pcurve:  # (the extraction's uses of one pcurve share it)
                    continue
                qa, qb = ua.pcurve.pieces, ub.pcurve.pieces
                if len(qa) != len(qb) or any(
                        x.t0 != y.t0 or x.t1 != y.t1 or not np.array_equal(x.net, y.net) for x, y in zip(qa, qb)):
                    return None
    for ea, eb in edges.items():
        if model.edges[ea].t_range != model.edges[eb].t_range:
            return None
    a = np.concatenate(chunks_a)
    b = np.concatenate(chunks_b)
    if not len(a):
        return None
    d = float(np.sqrt(((place_points(M, a) - b) ** 2).sum(axis=1)).max())
    scale = max(float(np.abs(a).max()), float(np.abs(b).max()), 1e-300)
    return d if d <= _PLACEMENT_RTOL * scale else None


def find_copies(model: Model) -> list[Copy]:
    """The bodies of ``model`` that are placed copies of an earlier body (see the module
    docstring for every check); the first body of each part that passes is the
    representative."""
    groups: dict[int, list[Body]] = {}
    for b in model.bodies:
        if b.prototype is not None and b.placement is not None and b.faces:
            groups.setdefault(b.prototype, []).append(b)
    if not any(len(g) > 1 for g in groups.values()):
        return []
    face_bodies: dict[int, int] = {}
    edge_bodies: dict[int, set] = {}
    for b in model.bodies:
        for f in b.faces:
            face_bodies[f] = face_bodies.get(f, 0) + 1
            for lp in model.faces[f].loops:
                for u in lp.uses:
                    edge_bodies.setdefault(u.edge, set()).add(b.index)

    def private(b: Body) -> bool:
        return all(face_bodies[f] == 1 for f in b.faces) and all(
            edge_bodies[u.edge] == {b.index} for f in b.faces for lp in model.faces[f].loops for u in lp.uses)

    out: list[Copy] = []
    for bodies in groups.values():
        reps: list[Body] = []  # representatives of this part (a copy that fails one is tried on the next)
        for b in bodies:
            Pb = np.asarray(b.placement, dtype=np.float64)
            if Pb.shape != (3, 4) or not _is_rigid(Pb) or not private(b):
                continue
            found = None
            for r in reps:
                M = _relative(np.asarray(r.placement, dtype=np.float64), Pb)
                st = _structure(model, r, b)
                if st is None:
                    continue
                pairs = tuple(zip(r.faces, b.faces))
                d = _discrepancy(model, pairs, st[0], st[1], M)
                if d is not None:
                    found = Copy(rep=r.index, body=b.index, matrix=M, faces=pairs, edges=st[0], vertices=st[1],
                                 discrepancy=d)
                    break
            if found is None:
                reps.append(b)
            else:
                out.append(found)
    return out


def remap_loops(loops: list[Loop], edges: dict) -> list[Loop]:
    """``loops`` with each use on edge ``edges[use.edge]`` instead (orientation and pcurve,
    shared, the same)."""
    return [Loop(uses=[EdgeUse(edge=edges[u.edge], reversed=u.reversed, pcurve=u.pcurve) for u in lp.uses],
                 outer=lp.outer) for lp in loops]


def reduce_model(model: Model, drop: set[int]) -> tuple[Model, np.ndarray]:
    """``model`` without the bodies whose positions are in ``drop``, their faces and the
    edges only they use: ``(sub model, face_ids)``, where ``face_ids[k]`` is the index in
    ``model`` of the sub model's face ``k`` (faces and edges renumbered in their original
    order; vertices kept as they are)."""
    gone_faces = {f for b in model.bodies if b.index in drop for f in b.faces}
    keep_f = [f for f in range(len(model.faces)) if f not in gone_faces]
    used_by_kept: set[int] = set()
    used_by_gone: set[int] = set()
    for f in range(len(model.faces)):
        target = used_by_gone if f in gone_faces else used_by_kept
        for lp in model.faces[f].loops:
            for u in lp.uses:
                target.add(u.edge)
    keep_e = [e for e in range(len(model.edges)) if e in used_by_kept or e not in used_by_gone]
    fmap = {f: k for k, f in enumerate(keep_f)}
    emap = {e: k for k, e in enumerate(keep_e)}
    edges: list[Edge] = [dc_replace(model.edges[e], index=emap[e]) for e in keep_e]
    faces: list[Face] = []
    for f in keep_f:
        F = model.faces[f]
        faces.append(dc_replace(F, index=fmap[f], loops=remap_loops(F.loops, emap)))
    bodies = [dc_replace(b, faces=[fmap[f] for f in b.faces]) for b in model.bodies if b.index not in drop]
    sub = Model(vertices=model.vertices, edges=edges, faces=faces, bodies=bodies, unit=model.unit,
                source=model.source, problems=list(model.problems))
    return sub, np.asarray(keep_f, dtype=np.int64)


def reserve(model: Model, copy: Copy) -> float:
    """The part of the tolerance the representative of ``copy`` leaves for the move:
    twice :func:`rounding_allowance` over every point its mesh can have (the patch and
    edge-curve control points and the vertices of the representative's faces bound them:
    a mesh point is a surface or edge-curve point, inside the control hull) plus the
    copy's :attr:`Copy.discrepancy`."""
    pts = [np.reshape([model.vertices[v].point for v in copy.vertices], (-1, 3))]
    for fa, _ in copy.faces:
        for p in model.faces[fa].patches:
            pts.append((p.net[..., :3] / p.net[..., 3:]).reshape(-1, 3))
    for e in copy.edges:
        c = model.edges[e].curve
        if c is not None:
            for piece in c.pieces:
                pts.append(piece.net[:, :3] / piece.net[:, 3:])
    return 2.0 * rounding_allowance(copy.matrix, np.concatenate(pts)) + copy.discrepancy
