"""Tests of ratess.occ.topology: the plain-data B-rep extracted from OCC shapes.

Geometry is checked through the extracted data alone (Bézier nets evaluated with a naive
de Casteljau written here, and with ratess.bezier), against OCC's own answers: its
evaluation of the original curves and surfaces, its solid classifier for the outward
normal, its bounding boxes for located instances.  On the shared corpus every file either
extracts with the MANIFEST's face/solid counts or fails with ReadError as its note says.
"""
from __future__ import annotations

import csv
import functools
import math
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.occ

OCP = pytest.importorskip("OCP")
bd = pytest.importorskip("build123d")

from OCP.Bnd import Bnd_Box  # noqa: E402
from OCP.BRep import BRep_Tool  # noqa: E402
from OCP.BRepBndLib import BRepBndLib  # noqa: E402
from OCP.BRepClass import BRepClass_FaceClassifier  # noqa: E402
from OCP.BRepClass3d import BRepClass3d_SolidClassifier  # noqa: E402
from OCP.gp import gp_Pnt, gp_Pnt2d, gp_Trsf, gp_Vec  # noqa: E402
from OCP.TopAbs import TopAbs_EDGE, TopAbs_FACE, TopAbs_IN, TopAbs_OUT  # noqa: E402
from OCP.TopExp import TopExp_Explorer  # noqa: E402
from OCP.TopLoc import TopLoc_Location  # noqa: E402
from OCP.TopoDS import TopoDS  # noqa: E402

from ratess import bezier  # noqa: E402
from ratess.brep import BezierCurvePiece, EdgeUse, PiecewiseCurve, from_local, to_local  # noqa: E402
from ratess.errors import InvalidInputError, ReadError  # noqa: E402
from ratess.occ import topology as topo  # noqa: E402
from ratess.occ.read import Document, Part, from_object, load  # noqa: E402

CORPUS = Path(__file__).resolve().parent.parent.parent / "shared" / "corpus"

# ----------------------------------------------------------------------------------------
# naive references
# ----------------------------------------------------------------------------------------


def naive_decasteljau(net, s: float) -> np.ndarray:
    """Homogeneous point of a Bézier net (n+1, d+1) at s, by explicit de Casteljau loops."""
    pts = [np.array(p, dtype=float) for p in net]
    while len(pts) > 1:
        pts = [(1.0 - s) * pts[i] + s * pts[i + 1] for i in range(len(pts) - 1)]
    return pts[0]


def naive_curve_point(pc: PiecewiseCurve, t: float) -> np.ndarray:
    """Projected point of a piecewise curve at owner parameter t (piece by linear search)."""
    piece = pc.pieces[-1]
    for p in pc.pieces:
        if t <= p.t1:
            piece = p
            break
    h = naive_decasteljau(piece.net, (t - piece.t0) / (piece.t1 - piece.t0))
    return h[:-1] / h[-1]


def naive_surface_point(net, s: float, t: float) -> np.ndarray:
    rows = [naive_decasteljau(net[i], t) for i in range(net.shape[0])]
    h = naive_decasteljau(rows, s)
    return h[:-1] / h[-1]


def face_point(face, u: float, v: float) -> np.ndarray:
    """Point of a face's patches at face parameters (u, v): the patch whose rectangle is
    nearest (containing it, or the nearest one for points just outside)."""

    def dist(p):
        du = max(p.u_range[0] - u, 0.0, u - p.u_range[1])
        dv = max(p.v_range[0] - v, 0.0, v - p.v_range[1])
        return du + dv

    p = min(face.patches, key=dist)
    s = float(to_local(u, *p.u_range))
    t = float(to_local(v, *p.v_range))
    return bezier.surface_eval(p.net, np.array([s]), np.array([t]))[0]


def curve_points(pc: PiecewiseCurve, t: np.ndarray) -> np.ndarray:
    return topo._eval_pieces(pc, np.asarray(t, dtype=float))


def use_ends(use: EdgeUse):
    return topo._use_ends(use)


def signed_area(loop) -> float:
    """Signed UV area enclosed by a loop (shoelace on dense pcurve samples)."""
    pts = []
    for use in loop.uses:
        t0, t1 = use.pcurve.t_range
        t = np.linspace(t0, t1, 33)
        if use.reversed:
            t = t[::-1]
        pts.append(curve_points(use.pcurve, t)[:-1])
    P = np.concatenate(pts)
    x, y = P[:, 0], P[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def bbox_of(shape, edges_only: bool = False) -> np.ndarray:
    box = Bnd_Box()
    if edges_only:
        exp = TopExp_Explorer(shape, TopAbs_EDGE)
        while exp.More():
            BRepBndLib.AddOptimal_s(exp.Current(), box, False, False)
            exp.Next()
    else:
        BRepBndLib.AddOptimal_s(shape, box, False, False)
    a, b = box.CornerMin(), box.CornerMax()
    return np.array([[a.X(), a.Y(), a.Z()], [b.X(), b.Y(), b.Z()]])


# ----------------------------------------------------------------------------------------
# checks shared by the synthetic and the corpus tests
# ----------------------------------------------------------------------------------------


def edge_use_ratios(model, samples: int = 5) -> tuple[float, list]:
    """Worst |edge(t) - surface(pcurve(t))| / edge tolerance over every use of faces
    without problems; also the list of (ratio, face, edge) above 1."""
    worst, bad = 0.0, []
    for f in model.faces:
        if f.problems or not f.patches:
            continue
        for loop in f.loops:
            for use in loop.uses:
                e = model.edges[use.edge]
                if e.degenerate or e.curve is None:
                    continue
                t = np.linspace(*e.t_range, samples)
                xyz = curve_points(e.curve, t)
                uv = curve_points(use.pcurve, t)
                on_surface = np.array([face_point(f, a, b) for a, b in uv])
                d = float(np.max(np.linalg.norm(xyz - on_surface, axis=1)))
                r = d / max(e.tolerance, 1e-7)
                worst = max(worst, r)
                if r > 1:
                    bad.append((r, f.index, use.edge))
    return worst, bad


def check_patch_cover(face) -> None:
    """The kept patches form a full grid over u_knots x v_knots covering the UV box."""
    umin, umax, vmin, vmax = face.uv_bounds
    assert len(face.patches) == (len(face.u_knots) - 1) * (len(face.v_knots) - 1)
    eps_u = 1e-9 * max(1.0, abs(umin), abs(umax))
    eps_v = 1e-9 * max(1.0, abs(vmin), abs(vmax))
    extrapolates = any("extrapolate" in p for p in face.problems)
    if not extrapolates:
        assert face.u_knots[0] <= umin + eps_u and face.u_knots[-1] >= umax - eps_u
        assert face.v_knots[0] <= vmin + eps_v and face.v_knots[-1] >= vmax - eps_v
    cells = {(p.u_range, p.v_range) for p in face.patches}
    for a, b in zip(face.u_knots[:-1], face.u_knots[1:]):
        for c, d in zip(face.v_knots[:-1], face.v_knots[1:]):
            assert ((float(a), float(b)), (float(c), float(d))) in cells
    assert len(face.u_continuity) == len(face.u_knots) - 2
    assert len(face.v_continuity) == len(face.v_knots) - 2
    for p in face.patches:
        assert p.net.ndim == 3 and p.net.shape[2] == 4
        assert np.all(p.net[..., 3] > 0)


def edge_usage(model, body) -> tuple[Counter, dict]:
    """Uses per edge over a body's faces, and for each edge the faces using it."""
    uses: Counter = Counter()
    faces_of: dict = {}
    for fi in body.faces:
        for loop in model.faces[fi].loops:
            for use in loop.uses:
                uses[use.edge] += 1
                faces_of.setdefault(use.edge, []).append((fi, use.reversed))
    return uses, faces_of


def closed_solid_violations(model, body) -> list:
    """Edges of a solid not used exactly twice, or a seam (two uses by one face) whose two
    uses do not run opposite ways."""
    uses, faces_of = edge_usage(model, body)
    bad = []
    for e, n in uses.items():
        if model.edges[e].degenerate:
            continue
        if n != 2:
            bad.append((e, n))
            continue
        (f1, r1), (f2, r2) = faces_of[e]
        if f1 == f2 and r1 == r2:
            bad.append((e, "seam uses run the same way"))
        if f1 != f2 and model.faces[f1].reversed == model.faces[f2].reversed and r1 == r2:
            # two faces sharing an edge traverse it in opposite directions once the face
            # orientations are accounted for
            bad.append((e, "same direction in both faces"))
        if f1 != f2 and model.faces[f1].reversed != model.faces[f2].reversed and r1 != r2:
            bad.append((e, "same direction in both faces"))
    return bad


def check_loop_closure(model, rel: float = 1e-6) -> float:
    """Largest UV closure gap of any loop, relative to its face's UV box size."""
    worst = 0.0
    for f in model.faces:
        if f.problems:
            continue
        umin, umax, vmin, vmax = f.uv_bounds
        size = max(umax - umin, vmax - vmin, 1e-300)
        for loop in f.loops:
            worst = max(worst, topo._loop_gap(loop.uses) / size)
    return worst


def loop_polygon(loop, n: int = 17) -> np.ndarray:
    pts = []
    for use in loop.uses:
        t = np.linspace(*use.pcurve.t_range, n)
        if use.reversed:
            t = t[::-1]
        pts.append(curve_points(use.pcurve, t)[:-1])
    return np.concatenate(pts)


def inside_polygons(polys, q) -> bool:
    """Even-odd rule over all loops (naive ray casting)."""
    inside = False
    x, y = q
    for P in polys:
        for (x1, y1), (x2, y2) in zip(P, np.roll(P, -1, axis=0)):
            if (y1 > y) != (y2 > y):
                xc = x1 + (y - y1) * (x2 - x1) / (y2 - y1)
                if xc > x:
                    inside = not inside
    return inside


def interior_uv(face):
    """A UV point inside the trimmed face and away from its boundary (our loops only)."""
    polys = [loop_polygon(lp) for lp in face.loops]
    allp = np.concatenate(polys)
    umin, umax, vmin, vmax = face.uv_bounds
    size = max(umax - umin, vmax - vmin)
    for a in np.linspace(0.13, 0.87, 9):
        for b in np.linspace(0.17, 0.83, 9):
            q = (umin + a * (umax - umin), vmin + b * (vmax - vmin))
            if np.min(np.linalg.norm(allp - q, axis=1)) < 0.02 * size:
                continue
            if inside_polygons(polys, q):
                return q
    return None


def check_outward_normals(model, solid_shape, size: float) -> int:
    """For every face: the normal -(S_u x S_v) if reversed else S_u x S_v, from our
    patches at an interior point, points out of the solid (OCC's solid classifier)."""
    checked = 0
    for f in model.faces:
        uv = interior_uv(f)
        assert uv is not None, (f.index, "no interior point found")
        patch = min(
            f.patches,
            key=lambda q: max(q.u_range[0] - uv[0], 0, uv[0] - q.u_range[1])
            + max(q.v_range[0] - uv[1], 0, uv[1] - q.v_range[1]),
        )
        s = np.array([to_local(uv[0], *patch.u_range)])
        t = np.array([to_local(uv[1], *patch.v_range)])
        D = bezier.surface_derivs(patch.net, s, t)
        p = D[0, 0]
        n = np.cross(D[1, 0], D[2, 0])
        n = n / np.linalg.norm(n)
        if f.reversed:
            n = -n
        delta = 1e-3 * size
        c_out = BRepClass3d_SolidClassifier(solid_shape, gp_Pnt(*(p + delta * n)), 1e-9 * size)
        c_in = BRepClass3d_SolidClassifier(solid_shape, gp_Pnt(*(p - delta * n)), 1e-9 * size)
        assert c_out.State() == TopAbs_OUT, (f.index, f.surface_type, "outward point not OUT")
        assert c_in.State() == TopAbs_IN, (f.index, f.surface_type, "inward point not IN")
        checked += 1
    return checked
