"""Parts kept in their own parameters (ratess.native, session 12) through the whole
pipeline: not NurbsConverted, the analytic faces marked native with their proven bound as
conversion error, the meshes certified, watertight and within tol by OCC's distances;
and the same models NurbsConverted (the switch off) for comparison."""
from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("OCP")

import ratess  # noqa: E402
from ratess.meshing import _topology_checks  # noqa: E402
from ratess.occ import topology as T  # noqa: E402

pytestmark = pytest.mark.occ


def _primitives(offset=(0.0, 0.0, 0.0)):
    """A compound of a cylinder, a cone, a sphere and a torus (and a box with a hole),
    moved by ``offset``."""
    from OCP.BRep import BRep_Builder
    from OCP.BRepAlgoAPI import BRepAlgoAPI_Cut
    from OCP.BRepBuilderAPI import BRepBuilderAPI_Transform
    from OCP.BRepPrimAPI import (BRepPrimAPI_MakeBox, BRepPrimAPI_MakeCone, BRepPrimAPI_MakeCylinder,
                                 BRepPrimAPI_MakeSphere, BRepPrimAPI_MakeTorus)
    from OCP.gp import gp_Ax2, gp_Dir, gp_Pnt, gp_Trsf, gp_Vec
    from OCP.TopoDS import TopoDS_Compound

    def at(x, y, z):
        return gp_Ax2(gp_Pnt(x, y, z), gp_Dir(0.3, -0.2, 0.93))

    box = BRepPrimAPI_MakeBox(gp_Pnt(60, 0, 0), 20, 20, 10).Shape()
    hole = BRepPrimAPI_MakeCylinder(gp_Ax2(gp_Pnt(70, 10, -1), gp_Dir(0, 0, 1)), 4.0, 12.0).Shape()
    shapes = [
        BRepPrimAPI_MakeCylinder(at(0, 0, 0), 5.0, 12.0).Shape(),
        BRepPrimAPI_MakeCone(at(20, 0, 0), 6.0, 2.0, 10.0).Shape(),
        BRepPrimAPI_MakeSphere(gp_Pnt(0, 25, 0), 7.0).Shape(),
        BRepPrimAPI_MakeTorus(at(25, 25, 0), 8.0, 2.5).Shape(),
        BRepAlgoAPI_Cut(box, hole).Shape(),
    ]
    comp = TopoDS_Compound()
    b = BRep_Builder()
    b.MakeCompound(comp)
    for s in shapes:
        b.Add(comp, s)
    tr = gp_Trsf()
    tr.SetTranslation(gp_Vec(*offset))
    return BRepBuilderAPI_Transform(comp, tr, True).Shape()


def _check(conv, tol):
    from ratess.verify import measure

    res = conv.result
    assert not res.problems and res.certified and res.bound <= tol * (1 + 1e-12)
    for body in res.bodies:
        chk = _topology_checks(body.triangles, len(body.vertices))
        assert chk["watertight"] and chk["winding_consistent"], chk
    v, t, _, _ = res.combined()
    dev = measure(conv.extraction.original_faces, v, t, tol=tol)
    assert dev.mesh_to_brep_max <= tol and dev.brep_to_mesh_max <= tol, dev.to_dict()
    return res


@pytest.mark.parametrize("offset", [(0.0, 0.0, 0.0), (3e5, -2e5, 1e5)])
def test_primitives_kept_in_their_own_parameters(offset):
    shape = _primitives(offset)
    conv = ratess.convert(shape, tol_rel=1e-3)
    model = conv.model
    assert not model.problems
    kinds = {f.surface_type for f in model.faces}
    assert {"cylinder", "cone", "sphere", "torus", "plane"} <= kinds
    size = ratess.api.model_diagonal(model)
    for f in model.faces:
        if f.surface_type in ("cylinder", "cone", "sphere", "torus"):
            assert f.native
            # a proven bound, tiny against the model but not zero (an approximation)
            assert 0.0 < f.conversion_error <= 1e-10 * (size + np.abs(offset).max())
            assert all(not np.any(p.net[..., 3] != 1.0) for p in f.patches)  # polynomial pieces
        else:
            assert not f.native
    # the circles of the edges too, in their own parameter
    assert any(e.curve is not None and e.curve.error > 0.0 for e in model.edges)
    res = _check(conv, conv.result.tol)
    # the exact-derivative certificate took every analytic face: its reports say so via
    # a bound within tol with the conversion error counted
    for rep in res.faces:
        assert rep.bound >= rep.conversion_error


def test_the_switch_off_converts_as_before(monkeypatch):
    shape = _primitives()
    monkeypatch.setattr(T, "NATIVE", False)
    conv = ratess.convert(shape, tol_rel=1e-3)
    assert not any(f.native for f in conv.model.faces)
    assert all(f.conversion_error == 0.0 for f in conv.model.faces)
    off = _check(conv, conv.result.tol)
    monkeypatch.setattr(T, "NATIVE", True)
    on = _check(ratess.convert(shape, conv.result.tol), conv.result.tol)
    # the same tolerance, meshed both ways: neither wins by much on triangles
    n_off = sum(len(b.triangles) for b in off.bodies)
    n_on = sum(len(b.triangles) for b in on.bodies)
    assert 0.5 <= n_on / n_off <= 1.5, (n_on, n_off)


def test_a_surface_of_revolution_is_kept_in_its_own_parameters(samples_dir):
    """The vase (a B-spline profile revolved; session 14): its revolution faces are kept,
    trig pieces in ``u`` and the profile's own pieces in ``v``, with a proven bound as
    conversion error; the mesh is certified, watertight and within tol by OCC."""
    conv = ratess.convert(samples_dir / "vase.step", tol_rel=2e-3)
    rev = [f for f in conv.model.faces if f.surface_type == "revolution"]
    assert rev and all(f.native for f in rev)
    size = ratess.api.model_diagonal(conv.model)
    assert all(0.0 < f.conversion_error <= 1e-10 * size for f in rev)
    assert any(np.any(p.net[..., 3] != 1.0) for f in rev for p in f.patches)  # the profile is rational
    _check(conv, conv.result.tol)


def _swept_misses(doc) -> float:
    """The largest OCC deviation (``use_deviation``, 17 points) of a pcurve from its edge
    over the swept faces of ``doc``'s parts that exceeds 10 times the edge tolerance
    (what ``_uses_meet`` gates on; 0.0 if none does)."""
    from OCP.BRep import BRep_Tool
    from OCP.BRepAdaptor import BRepAdaptor_Surface
    from OCP.GeomAbs import GeomAbs_SurfaceType as S
    from OCP.TopAbs import TopAbs_EDGE, TopAbs_FACE, TopAbs_FORWARD
    from OCP.TopoDS import TopoDS

    worst = 0.0
    for part in doc.parts:
        for f in T._explore(part.shape, TopAbs_FACE):
            face = TopoDS.Face(f)
            if BRepAdaptor_Surface(face).GetType() not in (S.GeomAbs_SurfaceOfRevolution, S.GeomAbs_SurfaceOfExtrusion):
                continue
            fwd = TopoDS.Face(face.Oriented(TopAbs_FORWARD))
            surface = BRep_Tool.Surface_s(fwd)
            for e in T._explore(fwd, TopAbs_EDGE):
                edge = TopoDS.Edge(e)
                dev, etol = T.use_deviation(edge, fwd, surface, BRep_Tool.CurveOnSurface_s(edge, fwd, 0.0, 0.0))
                if dev > 10.0 * etol:
                    worst = max(worst, dev)
    return worst


def test_a_revolution_whose_pcurves_miss_their_edges_is_converted_without_a_tolerance(corpus_dir):
    """Corpus bug32596: the file's pcurves on its surfaces of revolution are off their
    edges by up to 0.0028 (OCC's 17 points; hundreds of times the edge tolerances).
    Extracted without a meshing tolerance, its part is NurbsConverted (which re-projects
    them), as before session 14, and no face reports a mismatch."""
    from ratess.occ.read import load

    model = T.extract(load(corpus_dir / "occt" / "bug32596_abc_0_13.step"), workers=1).model
    assert any(f.surface_type == "revolution" for f in model.faces)
    assert not any(f.native for f in model.faces)
    assert not any("surface(pcurve(t))" in p for f in model.faces for p in f.problems)


def test_pcurves_that_miss_within_the_tolerance_keep_their_part(corpus_dir):
    """The same part with the meshing tolerance known (session 23): kept in its own
    parameters exactly when the largest miss is within ``KEPT_MISS_SHARE`` of the
    tolerance, NurbsConverted above; kept, the revolutions note their misses, and
    ``convert`` (which passes its tolerance) meshes it certified and within tol by OCC,
    the mismatch counted in the faces' bounds."""
    from ratess.occ.read import load

    doc = load(corpus_dir / "occt" / "bug32596_abc_0_13.step")
    miss = _swept_misses(doc)
    assert 1e-3 < miss < 1e-2  # (what the gate is about on this file)
    edge = miss / T.KEPT_MISS_SHARE
    below = T.extract(doc, mesh_tol=0.98 * edge, workers=1).model
    assert not any(f.native for f in below.faces)
    kept = T.extract(doc, mesh_tol=1.02 * edge, workers=1).model
    rev = [f for f in kept.faces if f.surface_type == "revolution"]
    assert rev and all(f.native for f in rev)
    assert any("surface(pcurve(t))" in p for f in rev for p in f.problems)
    conv = ratess.convert(corpus_dir / "occt" / "bug32596_abc_0_13.step", tol_rel=1e-2)
    assert all(f.native for f in conv.model.faces if f.surface_type == "revolution")
    assert max(rep.mismatch for rep in conv.result.faces) >= miss  # counted, not hidden
    _check(conv, conv.result.tol)


def test_the_bracket_pcurves_still_meet_their_edges(samples_dir):
    """Kept in their own parameters, the file's pcurves and the edges' curves still meet:
    the measured mismatch stays at the model's own tolerance level."""
    conv = ratess.convert(samples_dir / "bracket.step", tol_rel=1e-3)
    assert any(f.native for f in conv.model.faces)
    tol_model = conv.model.max_tolerance
    assert max(rep.mismatch for rep in conv.result.faces) <= 10.0 * tol_model + 1e-9
    assert math.isfinite(conv.result.bound) and conv.result.certified


def test_a_part_with_hyperbolas_is_kept(corpus_dir, monkeypatch):
    """Corpus repatch-hpdc: two hyperbola edges (one with a hyperbola pcurve on a plane)
    had sent its whole part through NurbsConvert (1.5 s of its 2.6 s extraction); kept
    in its own parameters since session 14, the hyperbolas as pieces in their own ``t``
    within a proven bound, and the mesh certified and within tol by OCC."""
    calls = []
    real = T.BRepBuilderAPI_NurbsConvert
    monkeypatch.setattr(T, "BRepBuilderAPI_NurbsConvert", lambda *a: calls.append(a) or real(*a))
    conv = ratess.convert(corpus_dir / "asitus" / "repatch-hpdc.stp", tol_rel=1e-2, allow_partial=True)
    assert calls == []
    hyp = [e for e in conv.model.edges if e.curve is not None and e.curve.error > 0.0 and e.curve.arc is None]
    assert hyp and all(e.curve.error <= 1e-9 for e in hyp)
    _check(conv, conv.result.tol)
