"""Placed copies of one part (ratess.instances): meshed once, moved, still within tol.

The reference is ``tessellate(..., instances=False)``, which meshes every placement from
its own (located) geometry; the independent oracle is OCC's distance (ratess.verify)."""
from __future__ import annotations

import math
from dataclasses import replace
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ratess.instances import _relative, place_points, rounding_allowance


def _rotation(a: float, b: float, c: float) -> np.ndarray:
    """A rotation matrix from three angles (z-y-x)."""
    ca, sa, cb, sb, cc, sc = math.cos(a), math.sin(a), math.cos(b), math.sin(b), math.cos(c), math.sin(c)
    Rz = np.array([[ca, -sa, 0], [sa, ca, 0], [0, 0, 1.0]])
    Ry = np.array([[cb, 0, sb], [0, 1.0, 0], [-sb, 0, cb]])
    Rx = np.array([[1.0, 0, 0], [0, cc, -sc], [0, sc, cc]])
    return Rz @ Ry @ Rx


def _exact_relative(Pa: np.ndarray, Pb: np.ndarray):
    """``Pb Pa^-1`` in rationals (the exact inverse of the rounded ``Pa``)."""
    A = [[Fraction(float(Pa[i, j])) for j in range(3)] for i in range(3)]
    ta = [Fraction(float(Pa[i, 3])) for i in range(3)]
    det = (A[0][0] * (A[1][1] * A[2][2] - A[1][2] * A[2][1]) - A[0][1] * (A[1][0] * A[2][2] - A[1][2] * A[2][0])
           + A[0][2] * (A[1][0] * A[2][1] - A[1][1] * A[2][0]))
    inv = [[(A[(j + 1) % 3][(i + 1) % 3] * A[(j + 2) % 3][(i + 2) % 3]
             - A[(j + 1) % 3][(i + 2) % 3] * A[(j + 2) % 3][(i + 1) % 3]) / det for j in range(3)] for i in range(3)]
    B = [[Fraction(float(Pb[i, j])) for j in range(3)] for i in range(3)]
    tb = [Fraction(float(Pb[i, 3])) for i in range(3)]
    R = [[sum(B[i][k] * inv[k][j] for k in range(3)) for j in range(3)] for i in range(3)]
    t = [tb[i] - sum(R[i][k] * ta[k] for k in range(3)) for i in range(3)]
    return R, t


angle = st.floats(-math.pi, math.pi, allow_nan=False)
coord = st.floats(-1e6, 1e6, allow_nan=False)


@given(angle, angle, angle, angle, angle, angle, st.tuples(coord, coord, coord), st.tuples(coord, coord, coord),
       st.lists(st.tuples(coord, coord, coord), min_size=1, max_size=6))
def test_rounding_allowance_bounds_the_placement_error(a1, b1, c1, a2, b2, c2, ta, tb, pts):
    """The moved points are within ``rounding_allowance`` of the exact placement (the
    exact ``Pb Pa^-1`` of the two rounded placements, applied in rationals) -- the
    rounding of the relative placement and of its application, both."""
    Pa = np.concatenate([_rotation(a1, b1, c1), np.array(ta)[:, None]], axis=1)
    Pb = np.concatenate([_rotation(a2, b2, c2), np.array(tb)[:, None]], axis=1)
    x = np.array(pts, dtype=np.float64)
    M = _relative(Pa, Pb)
    got = place_points(M, x)
    R, t = _exact_relative(Pa, Pb)
    worst = 0.0
    for p, g in zip(x, got):
        ex = [sum(R[i][k] * Fraction(float(p[k])) for k in range(3)) + t[i] for i in range(3)]
        worst = max(worst, math.sqrt(sum(float(Fraction(float(g[i])) - ex[i]) ** 2 for i in range(3))))
    assert worst <= rounding_allowance(M, x)


def test_place_points_shapes():
    M = np.concatenate([np.eye(3), np.array([[1.0], [2.0], [3.0]])], axis=1)
    assert place_points(M, np.zeros((0, 3))).shape == (0, 3)
    assert np.array_equal(place_points(M, np.zeros((2, 3))), np.array([[1.0, 2, 3], [1, 2, 3]]))
    assert rounding_allowance(M, np.zeros((0, 3))) == 0.0


# ---------------------------------------------------------------- with OCC (real assemblies)

occ = pytest.importorskip("OCP")

from OCP.gp import gp_Ax1, gp_Dir, gp_Pnt, gp_Trsf, gp_Vec  # noqa: E402
from OCP.TopLoc import TopLoc_Location  # noqa: E402

from ratess.api import resolve_tolerance  # noqa: E402
from ratess.instances import find_copies  # noqa: E402
from ratess.meshing import tessellate  # noqa: E402
from ratess.occ.brepmesh import read_step_plain  # noqa: E402
from ratess.occ.read import from_object, load  # noqa: E402
from ratess.occ.topology import extract  # noqa: E402


def _compare(model, tol):
    """Meshes with and without reuse: the same triangles, vertices within rounding, the
    copies' reports their representatives' with the allowance added, every bound within
    tol."""
    ref = tessellate(model, tol, instances=False, workers=1)
    got = tessellate(model, tol, workers=1)
    copies = find_copies(model)
    assert copies
    assert got.certified and ref.certified and not got.problems
    scale = max(float(np.abs(b.vertices).max()) for b in ref.bodies if len(b.vertices))
    for a, b in zip(ref.bodies, got.bodies):
        assert (a.index, a.kind, a.name, a.color) == (b.index, b.kind, b.name, b.color)
        assert np.array_equal(a.triangles, b.triangles) and np.array_equal(a.triangle_face, b.triangle_face)
        assert np.abs(a.vertices - b.vertices).max(initial=0.0) <= 1e-12 * scale
        assert np.abs(a.normals - b.normals).max(initial=0.0) <= 1e-9
    copied = {fb: fa for c in copies for fa, fb in c.faces}
    for ra, rb in zip(ref.faces, got.faces):
        assert ra.index == rb.index and ra.triangles == rb.triangles and ra.name == rb.name
        if rb.index in copied:
            src = got.faces[copied[rb.index]]
            assert any("moved to this placement" in n for n in rb.notes)
            assert src.bound < rb.bound <= src.bound + 1e-9 * scale
        else:  # a representative meshes within tol minus what it keeps aside for its copies
            assert abs(rb.bound - ra.bound) <= 1e-9 * scale
        assert rb.bound <= tol
    return got, copies


def test_as1_assembly_copies_match_meshing_each_placement(corpus_dir):
    ext = extract(load(str(corpus_dir / "asitus" / "as1-oc-214.stp")))
    tol = resolve_tolerance(ext.model, None, 1e-2)
    got, copies = _compare(ext.model, tol)
    # 18 bodies placing 5 parts: 13 are copies, 107 of the 160 faces
    assert len(copies) == 13 and sum(len(c.faces) for c in copies) == 107


@pytest.mark.slow
def test_as1_copies_within_tol_by_occ_distance(corpus_dir):
    """The moved meshes, measured against their own placements' faces (OCC, both
    directions): within tol."""
    from ratess.verify import measure

    ext = extract(load(str(corpus_dir / "asitus" / "as1-oc-214.stp")))
    tol = resolve_tolerance(ext.model, None, 1e-2)
    res = tessellate(ext.model, tol)
    copied = {c.body for c in find_copies(ext.model)}
    faces, V, T = [], [], []
    off = 0
    for body, bm in zip(ext.model.bodies, res.bodies):
        if body.index not in copied:
            continue
        faces.extend(ext.original_faces[f] for f in body.faces)
        V.append(bm.vertices)
        T.append(bm.triangles + off)
        off += len(bm.vertices)
    dev = measure(faces, np.concatenate(V), np.concatenate(T), tol=tol).to_dict()
    assert dev["mesh_to_brep_max"] <= tol and dev["brep_to_mesh_max"] <= tol


def _placed(shape, trsfs):
    from OCP.BRep import BRep_Builder
    from OCP.TopoDS import TopoDS_Compound

    comp = TopoDS_Compound()
    bld = BRep_Builder()
    bld.MakeCompound(comp)
    for t in trsfs:
        bld.Add(comp, shape.Moved(TopLoc_Location(t)))
    return comp


def _rigid(angle_rad: float, shift) -> gp_Trsf:
    r = gp_Trsf()
    r.SetRotation(gp_Ax1(gp_Pnt(0, 0, 0), gp_Dir(0.3, -0.5, 0.8)), angle_rad)
    t = gp_Trsf()
    t.SetTranslation(gp_Vec(*shift))
    return t * r


def test_rotated_placements_of_the_bracket(samples_dir):
    shape = read_step_plain(str(samples_dir / "bracket.step"))
    ext = extract(from_object(_placed(shape, [gp_Trsf(), _rigid(0.7, (500.0, -20.0, 3.0)),
                                              _rigid(-2.1, (1e5, 4e4, -7e4))])))
    tol = resolve_tolerance(extract(from_object(shape)).model, None, 1e-2)
    got, copies = _compare(ext.model, tol)
    assert [c.body for c in copies] == [1, 2]


def test_mirrored_or_scaled_placements_are_meshed_on_their_own(samples_dir):
    shape = read_step_plain(str(samples_dir / "bracket.step"))
    mirror = gp_Trsf()
    mirror.SetMirror(gp_Ax1(gp_Pnt(0, 0, 0), gp_Dir(1, 0, 0)).Location())  # point mirror: det -1
    scaled = gp_Trsf()
    scaled.SetScale(gp_Pnt(0, 0, 0), 2.0)
    ext = extract(from_object(_placed(shape, [gp_Trsf(), mirror, scaled])))
    assert find_copies(ext.model) == []


def test_a_copy_that_differs_is_meshed_on_its_own(samples_dir):
    """The checks can fail: a copy whose control point moved by 1e-6 of the part, or whose
    recorded placement is wrong, is not a copy."""
    shape = read_step_plain(str(samples_dir / "bracket.step"))
    model = extract(from_object(_placed(shape, [gp_Trsf(), _rigid(0.7, (500.0, -20.0, 3.0))]))).model
    assert len(find_copies(model)) == 1
    # a wrong placement
    bad = replace(model, bodies=[model.bodies[0], replace(model.bodies[1], placement=model.bodies[0].placement)])
    assert find_copies(bad) == []
    # one control point of one face of the copy moved
    f = model.bodies[1].faces[3]
    face = model.faces[f]
    net = face.patches[0].net.copy()
    net[0, 0, :3] += 1e-6 * np.abs(net[..., :3]).max() * net[0, 0, 3]
    faces = list(model.faces)
    faces[f] = replace(face, patches=[replace(face.patches[0], net=net)] + face.patches[1:])
    assert find_copies(replace(model, faces=faces)) == []
    # a face with an extraction problem: its report would speak of its own edges
    faces = list(model.faces)
    faces[f] = replace(face, problems=["a pcurve off its edge"])
    assert find_copies(replace(model, faces=faces)) == []
    # a different prototype value: not the same part
    other = replace(model, bodies=[model.bodies[0], replace(model.bodies[1], prototype=99)])
    assert find_copies(other) == []


def test_api_assembly_same_triangles_either_way(samples_dir):
    """``ratess.mesh`` on the bundled assembly: two of its four bodies are copies."""
    import ratess

    m = ratess.mesh(str(samples_dir / "assembly.step"), tol_rel=1e-2)
    ext = extract(load(str(samples_dir / "assembly.step")))
    tol = resolve_tolerance(ext.model, None, 1e-2)
    ref = tessellate(ext.model, tol, instances=False)
    assert len(m.faces) == len(ref.combined()[1])
    got = tessellate(ext.model, tol)
    assert got.copies == {c.body: c.rep for c in find_copies(ext.model)} and len(got.copies) == 2
    assert [b["copy_of"] for b in got.to_dict()["bodies"]] == [got.copies.get(i) for i in range(4)]
    assert ref.copies == {}
    with pytest.raises(ratess.RatessError):
        tessellate(ext.model, tol, instances="yes")


def test_cli_summary_names_the_copies(samples_dir, tmp_path):
    from cli.main import main

    out = tmp_path / "a.stl"
    import contextlib
    import io

    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(err):
        code = main(["mesh", str(samples_dir / "assembly.step"), "-o", str(out), "--tol-rel", "1e-2"])
    assert code == 0 and out.exists()
    assert "4 bodies (2 placed copies of parts meshed once)" in err.getvalue()


def test_info_plans_each_part_once_with_the_same_prediction(samples_dir, monkeypatch):
    """``ratess info`` plans the representatives only and gives each copy its
    representative's plan and prediction.  Planning each placement on its own gives the
    same counts here, face by face, though not the same steps: the bounds are not
    invariant under rotation (the copies' steps are their representatives')."""
    import ratess.instances as inst
    from ratess.info import describe

    model = extract(load(str(samples_dir / "assembly.step"))).model
    got = describe(model, tol_rel=1e-2)
    monkeypatch.setattr(inst, "find_copies", lambda m: [])
    ref = describe(model, tol_rel=1e-2)

    def fields(info):
        return [(f.triangles, f.boundary_samples, f.grid_cells, f.sub_patches) for f in info.faces]

    assert fields(got) == fields(ref) and got.predicted_triangles == ref.predicted_triangles
    monkeypatch.undo()
    for c in inst.find_copies(model):
        for fa, fb in c.faces:
            assert got.faces[fb].steps == got.faces[fa].steps
    assert [b["copy_of"] for b in got.bodies].count(None) == 2 and "2 placed copies" in got.to_text()
    assert all(b["copy_of"] is None for b in ref.bodies)


# ------------------------------------- placed copies extracted from their representative

def _extract_both(doc, monkeypatch):
    """``(anew, moved, n_moved)``: the extraction of ``doc`` with every placement
    extracted from its own located shapes, and with the later placements moved from the
    first (``topology.MOVE_COPIES``), with the count of faces the latter moved."""
    import ratess.occ.topology as topo

    monkeypatch.setattr(topo, "MOVE_COPIES", False)
    anew = extract(doc, workers=1).model
    monkeypatch.setattr(topo, "MOVE_COPIES", True)
    moved_faces = []
    real = topo._moved_face

    def spy(rep, index, pc):
        moved_faces.append(index)
        return real(rep, index, pc)

    monkeypatch.setattr(topo, "_moved_face", spy)
    moved = extract(doc, workers=1).model
    return anew, moved, moved_faces


def _assert_models_agree(a, b, rtol: float):
    """Two extractions of one document agree: the same structure, parameters, weights,
    pcurves, ranges, tolerances and problems exactly; points (control points, vertices,
    analytic frames) within ``rtol`` of the coordinates' scale; conversion errors within
    ``rtol`` of it too (each is measured on its own placement)."""
    scale = max(float(np.abs(v.point).max()) for v in a.vertices)
    atol = rtol * scale
    assert (len(a.vertices), len(a.edges), len(a.faces)) == (len(b.vertices), len(b.edges), len(b.faces))
    assert a.problems == b.problems
    assert [(x.faces, x.prototype) for x in a.bodies] == [(x.faces, x.prototype) for x in b.bodies]
    for va, vb in zip(a.vertices, b.vertices):
        assert np.array_equal(va.point, vb.point) and va.tolerance == vb.tolerance
    for ea, eb in zip(a.edges, b.edges):
        assert (ea.t_range, ea.vertices, ea.tolerance, ea.degenerate) == (eb.t_range, eb.vertices, eb.tolerance,
                                                                          eb.degenerate)
        assert (ea.curve is None) == (eb.curve is None)
        if ea.curve is not None:
            assert ea.curve.continuity == eb.curve.continuity and ea.curve.arc == eb.curve.arc
            for pa, pb in zip(ea.curve.pieces, eb.curve.pieces, strict=True):
                assert (pa.t0, pa.t1) == (pb.t0, pb.t1) and np.array_equal(pa.net[:, 3], pb.net[:, 3])
                assert np.abs(pa.net[:, :3] / pa.net[:, 3:] - pb.net[:, :3] / pb.net[:, 3:]).max() <= atol
    for fa, fb in zip(a.faces, b.faces):
        assert (fa.surface_type, fa.reversed, fa.uv_bounds, fa.native, fa.name, fa.color, fa.problems) == (
            fb.surface_type, fb.reversed, fb.uv_bounds, fb.native, fb.name, fb.color, fb.problems)
        assert np.array_equal(fa.u_knots, fb.u_knots) and np.array_equal(fa.v_knots, fb.v_knots)
        assert (fa.u_continuity, fa.v_continuity) == (fb.u_continuity, fb.v_continuity)
        assert abs(fa.conversion_error - fb.conversion_error) <= atol
        assert (fa.analytic is None) == (fb.analytic is None)
        if fa.analytic is not None:
            assert fa.analytic[0] == fb.analytic[0] and fa.analytic[2:] == fb.analytic[2:]
            assert np.abs(fa.analytic[1][0] - fb.analytic[1][0]).max() <= atol
            assert np.abs(fa.analytic[1][1:] - fb.analytic[1][1:]).max() <= rtol
        for pa, pb in zip(fa.patches, fb.patches, strict=True):
            assert (pa.u_range, pa.v_range, pa.span) == (pb.u_range, pb.v_range, pb.span)
            assert np.array_equal(pa.net[..., 3], pb.net[..., 3])
            assert np.abs(pa.net[..., :3] / pa.net[..., 3:] - pb.net[..., :3] / pb.net[..., 3:]).max() <= atol
        for la, lb in zip(fa.loops, fb.loops, strict=True):
            assert la.outer == lb.outer
            for ua, ub in zip(la.uses, lb.uses, strict=True):
                assert (ua.edge, ua.reversed) == (ub.edge, ub.reversed)
                assert ua.pcurve.continuity == ub.pcurve.continuity and ua.pcurve.error == ub.pcurve.error
                for pa, pb in zip(ua.pcurve.pieces, ub.pcurve.pieces, strict=True):
                    assert (pa.t0, pa.t1) == (pb.t0, pb.t1) and np.array_equal(pa.net, pb.net)


@pytest.mark.parametrize("where,name,n_moved", [("samples", "assembly.step", 22),
                                                 ("corpus", "asitus/as1-oc-214.stp", 107),
                                                 ("corpus", "occt/as1_motor.step", 107)])
def test_moved_copies_are_their_extraction_anew(where, name, n_moved, samples_dir, corpus_dir, monkeypatch):
    """The faces and edges of a later placement, moved from the first placement's, are
    what extracting that placement anew gives (points within 1e-12 of the coordinates,
    the rest exactly); the same copies are found and the meshes are the same."""
    doc = load(str((samples_dir if where == "samples" else corpus_dir) / name))
    anew, moved, moved_faces = _extract_both(doc, monkeypatch)
    assert len(moved_faces) == n_moved
    _assert_models_agree(anew, moved, 1e-12)
    ca, cb = find_copies(anew), find_copies(moved)
    assert [(c.rep, c.body, c.faces) for c in ca] == [(c.rep, c.body, c.faces) for c in cb]
    assert sum(len(c.faces) for c in cb) == n_moved
    tol = resolve_tolerance(anew, None, 1e-2)
    ra, rb = tessellate(anew, tol, workers=1), tessellate(moved, tol, workers=1)
    for x, y in zip(ra.combined(), rb.combined()):
        assert np.array_equal(x, y)
    assert rb.certified and max(f.bound for f in rb.faces) <= tol


@settings(max_examples=12)
@given(a1=angle, a2=angle, shift=st.tuples(coord, coord, coord), far=st.sampled_from([1.0, 1e3, 1e6]))
def test_moved_copies_of_rotated_placements_property(samples_dir, a1, a2, shift, far):
    """Random rigid placements of the bracket, near and far from the origin: the moved
    copies agree with the extraction anew, and are found as copies."""
    shape = read_step_plain(str(samples_dir / "bracket.step"))
    doc = from_object(_placed(shape, [_rigid(a1, (far, 0.0, 0.0)), _rigid(a2, shift)]))
    with pytest.MonkeyPatch.context() as mp:  # (hypothesis: no function-scoped fixture)
        anew, moved, _ = _extract_both(doc, mp)
    _assert_models_agree(anew, moved, 1e-12)
    assert [c.body for c in find_copies(moved)] == [1] == [c.body for c in find_copies(anew)]


def test_a_copy_of_a_troubled_representative_is_extracted_anew(samples_dir, monkeypatch):
    """Where the representative's extraction recorded a problem (here: one put on its
    face 0), its copies are extracted anew from their own shapes, not moved; with every
    copy refused, the extraction is the one anew bit for bit."""
    import ratess.occ.topology as topo

    doc = load(str(samples_dir / "assembly.step"))
    monkeypatch.setattr(topo, "MOVE_COPIES", False)
    anew = extract(doc, workers=1).model
    monkeypatch.setattr(topo, "MOVE_COPIES", True)
    monkeypatch.setattr(topo, "_movable", lambda *a: False)
    refused = extract(doc, workers=1).model
    _assert_models_agree(anew, refused, 0.0)
    monkeypatch.undo()

    real = topo._extract_face
    rep_face = find_copies(anew)[0].faces[0][0]

    def troubled(index, *a, **k):
        face = real(index, *a, **k)
        if index == rep_face:
            face.problems.append("a problem put here by the test")
        return face

    monkeypatch.setattr(topo, "_extract_face", troubled)
    got = extract(doc, workers=1).model
    copy = next(c for c in find_copies(anew) if c.faces[0][0] == rep_face)
    assert got.faces[rep_face].problems == ["a problem put here by the test"]
    # the copy's faces came from its own extraction: as extracted anew, no problem
    for _, fb in copy.faces:
        assert got.faces[fb].problems == [] and np.array_equal(got.faces[fb].patches[0].net,
                                                               anew.faces[fb].patches[0].net)
    assert copy.body not in {c.body for c in find_copies(got)}


def test_movable_refuses_problems_and_unpaired_edges():
    from ratess.brep import Edge, EdgeUse, Loop, PiecewiseCurve
    from ratess.occ.topology import _movable, _PlacedCopy

    pc = _PlacedCopy(body=1, rep=0, matrix=np.eye(3, 4), faces=[(0, 1)], edges={0: 1}, vertices={0: 2, 1: 3})
    pcurve = PiecewiseCurve([])
    face = replace(_bare(0), loops=[Loop(uses=[EdgeUse(edge=0, reversed=False, pcurve=pcurve)], outer=True)])
    edge = Edge(index=0, t_range=(0.0, 1.0), vertices=(0, 1), tolerance=1e-7, degenerate=False, curve=None)
    assert _movable(pc, [face, None], [edge, None], {})
    assert not _movable(pc, [replace(face, problems=["x"]), None], [edge, None], {})
    assert not _movable(pc, [face, None], [edge, None], {0: ["edge 0: x"]})
    assert not _movable(pc, [None, None], [edge, None], {})
    assert not _movable(pc, [face, None], [replace(edge, vertices=(0, 5)), None], {})
    other = replace(face, loops=[Loop(uses=[EdgeUse(edge=7, reversed=False, pcurve=pcurve)], outer=True)])
    assert not _movable(pc, [other, None], [edge, None], {})


def _bare(index):
    from ratess.occ.topology import _bare_face

    return _bare_face(index, "plane", False)
