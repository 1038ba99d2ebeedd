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
from OCP.BRepClass3d import BRepClass3d_SolidClassifier  # noqa: E402
from OCP.gp import gp_Pnt, gp_Pnt2d, gp_Trsf, gp_Vec  # noqa: E402
from OCP.TopAbs import TopAbs_EDGE, TopAbs_IN, TopAbs_OUT  # noqa: E402
from OCP.TopExp import TopExp_Explorer  # noqa: E402
from OCP.TopLoc import TopLoc_Location  # noqa: E402
from OCP.TopoDS import TopoDS  # noqa: E402

from ratess import bezier  # noqa: E402
from ratess.brep import BezierCurvePiece, EdgeUse, PiecewiseCurve, from_local, to_local  # noqa: E402
from ratess.errors import InvalidInputError, ReadError  # noqa: E402
from ratess.occ import topology as topo  # noqa: E402
from ratess.occ.read import from_object, load  # noqa: E402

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


# ----------------------------------------------------------------------------------------
# fast paths against naive references
# ----------------------------------------------------------------------------------------


def random_piecewise(rng, pieces: int, degree: int, dim: int) -> PiecewiseCurve:
    breaks = np.cumsum(rng.uniform(0.1, 2.0, pieces + 1)) - 3.0
    out = []
    for k in range(pieces):
        net = np.empty((degree + 1, dim + 1))
        w = rng.uniform(0.3, 3.0, degree + 1)
        net[:, :dim] = rng.normal(size=(degree + 1, dim)) * w[:, None]
        net[:, dim] = w
        out.append(BezierCurvePiece(float(breaks[k]), float(breaks[k + 1]), net))
    return PiecewiseCurve(out, [0] * (pieces - 1))


@pytest.mark.parametrize("seed", range(5))
def test_eval_pieces_matches_naive(seed):
    rng = np.random.default_rng(seed)
    pc = random_piecewise(rng, pieces=1 + seed, degree=1 + seed % 4, dim=2 + seed % 2)
    # random pieces do not join up, so stay off the interior breaks (either side is
    # right there); the two ends are included
    t = np.concatenate([rng.uniform(*pc.t_range, 30), pc.breaks[[0, -1]]])
    fast = curve_points(pc, t)
    naive = np.array([naive_curve_point(pc, x) for x in t])
    np.testing.assert_allclose(fast, naive, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("a, b", [(0.2, 0.7), (-0.5, 1.0), (0.0, 1.6), (-0.3, 1.4), (0.9, 0.1)])
def test_reparam_net_is_the_same_polynomial(a, b):
    rng = np.random.default_rng(7)
    for shape in [(4, 3), (5, 4), (3, 4, 4)]:
        net = rng.normal(size=shape)
        out = topo._reparam_net(net, a, b)
        for s in np.linspace(0, 1, 7):
            x = a + s * (b - a)
            np.testing.assert_allclose(naive_decasteljau(out, s), naive_decasteljau(net, x), atol=1e-12)


def test_spans_repeat_over_periods():
    knots = np.array([0.0, 1.0, 3.0])  # period 3
    # a face sitting in the next period and straddling the next seam
    spans = topo._spans_1d(knots, 3.0, 4.5, 6.5, 1e-12)
    assert [(i, n) for i, n, _, _ in spans] == [(1, 1), (0, 2)]
    assert [(a, b) for _, _, a, b in spans] == [(4.0, 6.0), (6.0, 7.0)]
    # naive enumeration: every shifted span meeting the face range
    naive = [
        (i, n) for n in range(-3, 4) for i in range(2)
        if knots[i] + 3 * n < 6.5 and knots[i + 1] + 3 * n > 4.5
    ]
    assert sorted(naive, key=lambda x: (x[1], x[0])) == [(i, n) for i, n, _, _ in spans]
    # continuity across the seam uses the periodic seam multiplicity
    assert topo._continuity_1d(spans, 3, [4, 1, 4], seam_mult=2) == [1]
    # non-periodic: only the spans meeting the range
    assert [i for i, *_ in topo._spans_1d(knots, None, 0.5, 0.9, 1e-12)] == [0]


@pytest.mark.parametrize("t0, t1", [(7.0, 9.0), (5.0, 8.0), (-1.0, 1.0), (0.0, 2 * np.pi), (13.0, 13.0 + 2 * np.pi)])
def test_periodic_curve_pieces_keep_the_parameter(t0, t1):
    """A periodic B-spline circle on ranges in other periods and across the seam."""
    from OCP.Geom import Geom_Circle
    from OCP.GeomConvert import GeomConvert
    from OCP.gp import gp_Ax2

    bs = GeomConvert.CurveToBSplineCurve_s(Geom_Circle(gp_Ax2(), 2.0))
    assert bs.IsPeriodic()
    pc, problems = topo.curve_to_pieces(bs, t0, t1, 3, 1e-9, 1e-9)
    assert problems == []
    assert pc.t_range == (t0, t1)
    t = np.linspace(t0, t1, 23)
    occ = np.array([[bs.Value(float(x)).X(), bs.Value(float(x)).Y(), bs.Value(float(x)).Z()] for x in t])
    np.testing.assert_allclose(curve_points(pc, t), occ, atol=1e-12)
    np.testing.assert_allclose([naive_curve_point(pc, x) for x in t], occ, atol=1e-12)
    assert len(pc.continuity) == len(pc.pieces) - 1


def test_reparameterizing_conversions_are_reported():
    """An offset circle converts to a B-spline whose parameter is not the curve's: the
    mismatch is detected and reported, never passed on silently.  Circles, ellipses
    (ratess.native, session 12) and hyperbolas (session 14; before, the example of this
    test) keep their own parameter: the pieces meet OCC's curve at equal parameters within
    their proven bound, reported as ``error``."""
    from OCP.Geom import Geom_Circle, Geom_Ellipse, Geom_Hyperbola, Geom_OffsetCurve
    from OCP.Geom2d import Geom2d_Circle, Geom2d_Ellipse, Geom2d_Hyperbola
    from OCP.gp import gp_Ax2, gp_Ax2d, gp_Ax22d, gp_Dir, gp_Dir2d

    offset = Geom_OffsetCurve(Geom_Circle(gp_Ax2(), 2.0), 0.5, gp_Dir(0, 0, 1))
    _, problems = topo.curve_to_pieces(offset, 0.0, 3.0, 3, 1e-9, 1e-9)
    assert any("parameterization" in p for p in problems)
    for curve, dim, (t0, t1) in ((Geom_Hyperbola(gp_Ax2(), 3.0, 2.0), 3, (-1.0, 1.5)),
                                 (Geom2d_Hyperbola(gp_Ax2d(gp_Pnt2d(1, -2), gp_Dir2d(0.6, 0.8)), 2.0, 5.0), 2,
                                  (-2.5, 0.5)),
                                 (Geom_Circle(gp_Ax2(), 2.0), 3, (0.0, 3.0)),
                                 (Geom_Ellipse(gp_Ax2(), 3.0, 1.0), 3, (-4.0, 5.0)),
                                 (Geom2d_Circle(gp_Ax2d(gp_Pnt2d(0, 0), gp_Dir2d(1, 0)), 1.0), 2, (0.5, 2.0)),
                                 (Geom2d_Ellipse(gp_Ax22d(gp_Pnt2d(1, 2), gp_Dir2d(0, 1), gp_Dir2d(-1, 0)), 4.0, 2.0), 2,
                                  (1.0, 9.0))):
        pc, problems = topo.curve_to_pieces(curve, t0, t1, dim, 1e-9, 1e-9)
        assert problems == [] and pc.t_range == (t0, t1)
        assert 0.0 < pc.error < 1e-12 * (1.0 + abs(np.asarray(curve_points(pc, np.array([t0, t1])))).max())
        t = np.linspace(t0, t1, 41)
        occ = np.array([curve.Value(float(x)).Coord() for x in t])
        assert np.abs(curve_points(pc, t) - occ).max() <= pc.error
    # a line stays exact: one degree-1 piece with the same parameter
    from OCP.Geom2d import Geom2d_Line

    line = Geom2d_Line(gp_Pnt2d(1, 2), gp_Dir2d(0.6, 0.8))
    pc, problems = topo.curve_to_pieces(line, -1.0, 4.0, 2, 1e-12, 1e-9)
    assert problems == [] and len(pc.pieces) == 1 and pc.pieces[0].net.shape == (2, 3)
    np.testing.assert_allclose(curve_points(pc, np.array([0.0, 2.5])), [[1, 2], [2.5, 4]], atol=1e-14)


def test_chain_uses_restores_a_shuffled_loop():
    m = topo.extract(load(bd.Box(2, 3, 4))).model
    loop = m.faces[0].loops[0]
    assert topo._loop_gap(loop.uses) < 1e-12
    shuffled = [loop.uses[k] for k in (2, 0, 3, 1)]
    chained = topo._chain_uses(shuffled)
    assert topo._loop_gap(chained) < 1e-12
    start = [u.edge for u in loop.uses].index(chained[0].edge)
    rotated = loop.uses[start:] + loop.uses[:start]
    assert [u.edge for u in chained] == [u.edge for u in rotated]


# ----------------------------------------------------------------------------------------
# synthetic shapes (build123d)
# ----------------------------------------------------------------------------------------


def extract_obj(obj):
    return topo.extract(load(obj))


def common_checks(ex, closed: bool = True):
    m = ex.model
    for f in m.faces:
        assert not f.problems, (f.index, f.problems)
        check_patch_cover(f)
        assert sum(lp.outer for lp in f.loops) == 1
        # exact conversions, or the proven bound of a face kept in its own parameters
        # (session 12; a plane's with its circle pcurves)
        assert f.conversion_error == 0.0 or ((f.native or f.surface_type == "plane") and f.conversion_error < 1e-9)
    worst, bad = edge_use_ratios(m, samples=9)
    assert worst <= 1.0, bad
    if closed:
        for b in m.bodies:
            assert closed_solid_violations(m, b) == []
    for e in m.edges:
        assert (e.curve is None) == e.degenerate
        if e.curve is not None:
            assert e.curve.t_range == pytest.approx(e.t_range, abs=0)
            # the 3D curve runs from its first vertex to its last
            ends = curve_points(e.curve, np.array(e.t_range))
            v0, v1 = (m.vertices[i] for i in e.vertices)
            assert np.linalg.norm(ends[0] - v0.point) <= max(v0.tolerance, e.tolerance) * 1.01
            assert np.linalg.norm(ends[1] - v1.point) <= max(v1.tolerance, e.tolerance) * 1.01
            assert len(e.curve.continuity) == len(e.curve.pieces) - 1
    assert ex.original_shape is not None and len(ex.original_faces) == len(m.faces)
    return m


def test_sphere_seam_and_poles():
    sphere = bd.Sphere(5)
    ex = extract_obj(sphere)
    m = common_checks(ex)
    (f,) = m.faces
    assert f.surface_type == "sphere"
    degenerate = [e for e in m.edges if e.degenerate]
    assert len(degenerate) == 2  # the poles
    uses = Counter((u.edge, u.reversed) for lp in f.loops for u in lp.uses)
    seam = [e.index for e in m.edges if not e.degenerate]
    assert len(seam) == 1
    assert uses[(seam[0], False)] == 1 and uses[(seam[0], True)] == 1
    # the two seam pcurves are the two sides u = umin and u = umax
    us = sorted(
        float(curve_points(u.pcurve, np.array([np.mean(u.pcurve.t_range)]))[0, 0])
        for lp in f.loops for u in lp.uses if u.edge == seam[0]
    )
    assert us == pytest.approx([f.uv_bounds[0], f.uv_bounds[1]])
    assert check_outward_normals(m, sphere.wrapped, 10.0) == 1
    assert signed_area(f.loops[0]) > 0
    # every patch point lies on the sphere
    for p in f.patches:
        pts = bezier.surface_eval(p.net, np.linspace(0, 1, 5), np.linspace(1, 0, 5))
        np.testing.assert_allclose(np.linalg.norm(pts, axis=1), 5.0, rtol=1e-12)


def test_torus_two_seams():
    torus = bd.Torus(10, 2)
    m = common_checks(extract_obj(torus))
    (f,) = m.faces
    assert f.surface_type == "torus"
    uses = Counter(u.edge for lp in f.loops for u in lp.uses)
    assert sorted(uses.values()) == [2, 2]
    assert check_outward_normals(m, torus.wrapped, 24.0) == 1


def test_box_with_hole_loops_wind_correctly():
    part = bd.Box(10, 10, 10) - bd.Cylinder(2, 20)
    m = common_checks(extract_obj(part))
    assert Counter(f.surface_type for f in m.faces) == {"plane": 6, "cylinder": 1}
    holed = [f for f in m.faces if len(f.loops) == 2]
    assert len(holed) == 2
    for f in holed:
        outer = [lp for lp in f.loops if lp.outer][0]
        hole = [lp for lp in f.loops if not lp.outer][0]
        assert signed_area(outer) == pytest.approx(100.0, rel=1e-9)  # counter-clockwise
        assert signed_area(hole) == pytest.approx(-np.pi * 4, rel=2e-2)  # clockwise (polygon)
    assert check_outward_normals(m, part.wrapped, 17.0) == 7
    # the cylinder's normal points into the hole: the face is REVERSED on its surface
    cyl = [f for f in m.faces if f.surface_type == "cylinder"][0]
    assert cyl.reversed


def test_reversed_loose_face():
    """A face used REVERSED: Face.reversed is set and -(S_u x S_v) is OCC's own normal."""
    from OCP.BRepGProp import BRepGProp_Face
    from OCP.gp import gp_Vec

    plate = bd.Face.make_rect(4, 3)
    rev = plate.wrapped.Reversed()
    for shape, expect in ((plate.wrapped, False), (rev, True)):
        m = topo.extract(from_object(shape)).model
        (f,) = m.faces
        assert f.reversed == expect
        (p,) = f.patches
        D = bezier.surface_derivs(p.net, np.array([0.5]), np.array([0.5]))
        n = np.cross(D[1, 0], D[2, 0])
        n = -n if f.reversed else n
        u = float(from_local(0.5, *p.u_range))
        v = float(from_local(0.5, *p.v_range))
        pnt, nrm = gp_Pnt(), gp_Vec()
        BRepGProp_Face(TopoDS.Face(shape)).Normal(u, v, pnt, nrm)  # orientation-aware
        assert np.dot(n / np.linalg.norm(n), [nrm.X(), nrm.Y(), nrm.Z()]) / nrm.Magnitude() > 0.999
        np.testing.assert_allclose(D[0, 0], [pnt.X(), pnt.Y(), pnt.Z()], atol=1e-9)


def test_located_instances_are_distinct_and_placed():
    from OCP.BRep import BRep_Builder
    from OCP.TopoDS import TopoDS_Compound

    cone = bd.Cone(3, 1, 4).wrapped
    t = gp_Trsf()
    t.SetRotation(OCP.gp.gp_Ax1(gp_Pnt(0, 0, 0), OCP.gp.gp_Dir(1, 0, 0)), 0.7)
    t.SetTranslationPart(gp_Vec(100, -20, 5))
    moved = cone.Moved(TopLoc_Location(t))
    comp = TopoDS_Compound()
    builder = BRep_Builder()
    builder.MakeCompound(comp)
    builder.Add(comp, cone)
    builder.Add(comp, moved)
    m = common_checks(topo.extract(from_object(comp)))
    single = topo.extract(from_object(cone)).model
    assert len(m.bodies) == 2
    assert len(m.faces) == 2 * len(single.faces)
    assert len(m.edges) == 2 * len(single.edges)
    assert not set(m.bodies[0].faces) & set(m.bodies[1].faces)
    for body, shape in zip(m.bodies, (cone, moved)):
        ours = body_edge_bbox(m, body)
        # sampled edges (201 points each) reach the box within their sagitta
        np.testing.assert_allclose(ours, bbox_of(shape, edges_only=True), atol=1e-3)


def body_edge_bbox(model, body) -> np.ndarray:
    pts = []
    for fi in body.faces:
        for lp in model.faces[fi].loops:
            for u in lp.uses:
                e = model.edges[u.edge]
                if e.curve is not None:
                    pts.append(curve_points(e.curve, np.linspace(*e.t_range, 201)))
                else:
                    pts.append(model.vertices[e.vertices[0]].point[None])
    P = np.concatenate(pts)
    return np.array([P.min(0), P.max(0)])


def face_on_surface(surf, u0, u1, v0, v1):
    """A face bounded by the UV rectangle [u0, u1] x [v0, v1] of ``surf`` exactly as given
    (MakeFace from bounds would move a periodic range back into the first period)."""
    from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeEdge, BRepBuilderAPI_MakeFace, BRepBuilderAPI_MakeWire
    from OCP.BRepLib import BRepLib
    from OCP.Geom2d import Geom2d_Line
    from OCP.gp import gp_Dir2d

    pts = [(u0, v0), (u1, v0), (u1, v1), (u0, v1)]
    wire = BRepBuilderAPI_MakeWire()
    for a, b in zip(pts, pts[1:] + pts[:1]):
        d = np.subtract(b, a)
        length = float(np.hypot(*d))
        line = Geom2d_Line(gp_Pnt2d(*a), gp_Dir2d(*(d / length)))
        wire.Add(BRepBuilderAPI_MakeEdge(line, surf, 0.0, length).Edge())
    face = BRepBuilderAPI_MakeFace(surf, wire.Wire(), True).Face()
    BRepLib.BuildCurves3d_s(face)
    return face


@pytest.mark.parametrize("u0, u1", [(7.0, 9.5), (13.0, 14.0), (5.0, 8.0), (-1.0, 1.0)])
def test_periodic_bspline_face_in_another_period_and_across_the_seam(u0, u1):
    """A periodic B-spline surface (NurbsConvert leaves it alone) trimmed past 2*pi, two
    periods on, across the seam and across u = 0.  The patches cover the face in the
    face's own parameters and agree with OCC's surface there."""
    from OCP.BRepCheck import BRepCheck_Analyzer
    from OCP.Geom import Geom_CylindricalSurface, Geom_RectangularTrimmedSurface
    from OCP.GeomConvert import GeomConvert
    from OCP.BRepTools import BRepTools
    from OCP.gp import gp_Ax3

    cyl = Geom_CylindricalSurface(gp_Ax3(), 3.0)
    bs = GeomConvert.SurfaceToBSplineSurface_s(Geom_RectangularTrimmedSurface(cyl, 0.0, 2 * np.pi, 0.0, 4.0))
    bs.SetUPeriodic()
    assert bs.IsUPeriodic()
    face = face_on_surface(bs, u0, u1, 0.5, 3.5)
    assert BRepCheck_Analyzer(face).IsValid()
    assert BRepTools.UVBounds_s(face)[:2] == pytest.approx((u0, u1))
    m = topo.extract(from_object(face)).model
    (f,) = m.faces
    assert not f.problems, f.problems
    check_patch_cover(f)
    assert f.u_knots[0] <= u0 + 1e-12 and f.u_knots[-1] >= u1 - 1e-12
    assert f.u_knots[0] > u0 - 2 * np.pi / 3  # only the spans the face needs
    worst, bad = edge_use_ratios(m, samples=9)
    assert worst <= 1.0, bad
    surf = BRep_Tool.Surface_s(TopoDS.Face(face))
    for u in np.linspace(u0, u1, 13):
        for v in (0.5, 2.0, 3.5):
            q = surf.Value(float(u), v)
            np.testing.assert_allclose(face_point(f, u, v), [q.X(), q.Y(), q.Z()], atol=1e-9)
    # span indices are consecutive, across the period boundary too
    us = sorted({p.span[0] for p in f.patches})
    assert us == list(range(us[0], us[0] + len(us)))
    # the cylinder's knots are double (C0 in parameter) everywhere, the seam included
    assert f.u_continuity == [0] * (len(f.u_knots) - 2)


def test_offset_surface_conversion_error_is_measured():
    """NurbsConvert approximates an offset surface: conversion_error is a measured,
    positive estimate, consistent with an independent sampling of our patches."""
    import OCP.collections as coll
    from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeFace
    from OCP.Geom import Geom_BezierSurface, Geom_OffsetSurface
    from OCP.GeomAPI import GeomAPI_ProjectPointOnSurf

    poles = coll.Array2_gp_Pnt(1, 3, 1, 3)
    for i in range(3):
        for j in range(3):
            poles.SetValue(i + 1, j + 1, gp_Pnt(i * 5.0, j * 5.0, 3.0 * np.sin(i + j)))
    off = Geom_OffsetSurface(Geom_BezierSurface(poles), 1.5)
    face = BRepBuilderAPI_MakeFace(off, 0.0, 1.0, 0.0, 1.0, 1e-7).Face()
    (f,) = topo.extract(from_object(face)).model.faces
    assert f.surface_type == "offset"
    assert 0.0 < f.conversion_error < 1e-3
    worst = 0.0
    for u in np.linspace(0.05, 0.95, 7):
        for v in np.linspace(0.05, 0.95, 7):
            proj = GeomAPI_ProjectPointOnSurf(gp_Pnt(*face_point(f, u, v)), off)
            worst = max(worst, proj.LowerDistance())
    assert worst <= 3 * f.conversion_error
    assert f.conversion_error <= 3 * worst


def test_extract_validates_its_arguments():
    with pytest.raises(InvalidInputError):
        topo.extract("not a document")
    doc = load(bd.Box(1, 1, 1))
    for bad in (0.0, -1.0, float("nan"), True):
        with pytest.raises(InvalidInputError):
            topo.extract(doc, check_rtol=bad)
        with pytest.raises(InvalidInputError):
            topo.extract(doc, use_tol_factor=bad)
        with pytest.raises(InvalidInputError, match="mesh_tol"):
            topo.extract(doc, mesh_tol=bad)
    assert topo.extract(doc, mesh_tol=None).model.faces  # (None: not known)


def test_names_colours_and_units_reach_the_model():
    box = bd.Box(1, 2, 3)
    box.label, box.color = "b", bd.Color(0, 0, 1)
    doc = load(box, unit="cm")
    m = topo.extract(doc).model
    (body,) = m.bodies
    assert (body.kind, body.name) == ("solid", "b")
    np.testing.assert_allclose(body.color, (0, 0, 1), atol=1e-6)
    assert m.unit == "cm" and m.source == doc.source
    assert m.max_tolerance == max(
        [e.tolerance for e in m.edges] + [v.tolerance for v in m.vertices]
    )


# ----------------------------------------------------------------------------------------
# the shared corpus
# ----------------------------------------------------------------------------------------


def manifest():
    with open(CORPUS / "MANIFEST.tsv", newline="") as fh:
        return list(csv.DictReader(fh, delimiter="\t"))


SLOW = {
    "asitus/ANC101-ill.stp",
    "asitus/0081_model_mania_2004-Phase2_colored.stp",
    "asitus/repatch-hpdc.stp",
    "asitus/nist_ctc_04_colored.stp",
    "asitus/0083_nist_ctc_01_asme1_ap242_colored.stp",
    "asitus/0043_204211_grabcad-traceparts.stp",
    "occt/as1_motor.step",
    "occt/bug31670_russian.stp",
    "occt/r103ec.stp",
    "occt/trj7_k1-id-214.stp",
}
# files whose B-rep is known to be broken (MANIFEST notes): closed-solid checks skipped
INVALID = {
    "asitus/0043_204211_grabcad-traceparts.stp",
    "occt/bug32314_corrupted.stp",
    "occt/bug25169_box-openshell.stp",
}


def corpus_params():
    out = []
    for row in manifest():
        marks = [pytest.mark.slow] if row["file"] in SLOW else []
        out.append(pytest.param(row, id=row["file"], marks=marks))
    return out


@functools.lru_cache(maxsize=4)
def corpus_extraction(name: str):
    """(document, extraction) of a corpus file, cached per test process."""
    doc = load(CORPUS / name)
    return doc, topo.extract(doc)


@pytest.mark.parametrize("row", corpus_params())
def test_corpus_file(row, record_property):
    name = row["file"]
    if "no faces" in row["note"]:
        with pytest.raises(ReadError, match="no faces"):
            load(CORPUS / name)
        return
    _, ex = corpus_extraction(name)
    m = ex.model
    assert len(m.faces) == int(row["faces"])
    assert sum(b.kind == "solid" for b in m.bodies) == int(row["solids"])
    assert sorted(i for b in m.bodies for i in b.faces) == list(range(len(m.faces)))
    for f in m.faces:
        if not f.patches or not f.loops:
            assert f.problems, f"face {f.index} is empty without a recorded problem"
        if f.patches:
            check_patch_cover(f)
    if "only a tessellation" in row["note"]:
        assert all("no surface geometry" in " ".join(f.problems) for f in m.faces)
    worst, bad = edge_use_ratios(m)
    record_property("worst_edge_use_ratio", worst)
    print(f"{name}: worst |edge - surface(pcurve)| / tolerance = {worst:.3g}; "
          f"faces with problems: {sum(bool(f.problems) for f in m.faces)}")
    # faces without problems have passed extract's own check (17 samples, factor 10);
    # this one evaluates our Bézier data independently
    assert worst <= 10.0, sorted(bad)[-3:]
    if name not in INVALID:
        for b in m.bodies:
            if b.kind == "solid":
                assert closed_solid_violations(m, b) == [], (b.index, b.name)


@pytest.mark.parametrize(
    "name",
    [
        "asitus/bolt-colored-faces.stp",
        "asitus/0084_P10_grabcad-high-koncept_colored.step",
        pytest.param("asitus/0081_model_mania_2004-Phase2_colored.stp", marks=pytest.mark.slow),
    ],
)
def test_corpus_face_colours_reach_the_faces(name):
    from ratess.occ.read import face_key

    doc, ex = corpus_extraction(name)
    m = ex.model
    expected = [doc.face_colors.get(face_key(of)) for of in ex.original_faces]
    assert any(c is not None for c in expected)
    assert [f.color for f in m.faces] == expected


@pytest.mark.parametrize(
    "name, n_solids",
    [("asitus/as1-oc-214.stp", 18), pytest.param("occt/as1_motor.step", 35, marks=pytest.mark.slow)],
)
def test_corpus_instances_are_distinct_and_placed(name, n_solids):
    doc, ex = corpus_extraction(name)
    m = ex.model
    solids = [b for b in m.bodies if b.kind == "solid"]
    assert len(solids) == n_solids
    assert all(b.name for b in solids)
    edge_sets = [frozenset(u.edge for fi in b.faces for lp in m.faces[fi].loops for u in lp.uses) for b in solids]
    assert all(not (a & b) for i, a in enumerate(edge_sets) for b in edge_sets[i + 1:])
    for body, part in zip(m.bodies, doc.parts):
        assert (body.name, body.color, body.kind) == (part.name, part.color, part.kind)
        ours = body_edge_bbox(m, body)
        theirs = bbox_of(part.shape, edges_only=True)
        size = np.linalg.norm(theirs[1] - theirs[0])
        np.testing.assert_allclose(ours, theirs, atol=1e-3 * size + 10 * m.max_tolerance)
