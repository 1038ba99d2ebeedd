"""STEP -> certified watertight mesh, end to end, on the bundled samples and the shared
corpus.  Geometry is checked against OCC's exact B-rep properties and the deviation is
measured independently of the mesher (ratess.verify: OCC distances to the faces)."""
from __future__ import annotations

import csv
import math

import numpy as np
import pytest

import ratess
from ratess.errors import ConversionError, ReadError
from ratess.meshing import _topology_checks

pytestmark = pytest.mark.occ

SAMPLES = ["bracket", "torus", "sphere", "freeform", "vase", "assembly"]


def brep_properties(shape):
    from OCP.BRepGProp import BRepGProp
    from OCP.GProp import GProp_GProps

    a = GProp_GProps()
    BRepGProp.SurfaceProperties_s(shape, a)
    v = GProp_GProps()
    BRepGProp.VolumeProperties_s(shape, v)
    return a.Mass(), v.Mass()


@pytest.fixture(scope="module")
def sample_conversions(samples_dir):
    out = {}
    for name in SAMPLES:
        out[name] = ratess.convert(samples_dir / f"{name}.step", tol_rel=2e-3)
    return out


@pytest.mark.parametrize("name", SAMPLES)
def test_sample_meshes_certified_and_watertight(sample_conversions, name):
    conv = sample_conversions[name]
    res = conv.result
    assert not res.problems
    assert res.certified
    assert res.bound <= res.tol * (1 + 1e-12)
    for body in res.bodies:
        chk = _topology_checks(body.triangles, len(body.vertices))
        assert body.kind == "solid"
        assert chk["watertight"], (name, body.name, chk)
        assert chk["winding_consistent"], (name, body.name, chk)
        tm = body.to_trimesh()
        assert tm.volume > 0  # outward normals


@pytest.mark.parametrize("name", SAMPLES)
def test_sample_area_and_volume_match_occ(sample_conversions, name):
    conv = sample_conversions[name]
    res = conv.result
    ext = conv.extraction
    area, volume = brep_properties(ext.original_shape)
    tm = res.to_trimesh()
    # every point of the boundary moves by at most tol, so the enclosed volume changes by
    # at most about tol * area (first order); area converges as the mesh refines
    assert abs(tm.volume - volume) <= 1.05 * res.tol * area, (tm.volume, volume, res.tol * area)
    assert abs(tm.area - area) / area <= 0.01, (tm.area, area)


@pytest.mark.parametrize("name", SAMPLES)
def test_sample_deviation_measured_independently(sample_conversions, name):
    from ratess.verify import measure

    conv = sample_conversions[name]
    res = conv.result
    v, t, _, _ = res.combined()
    dev = measure(conv.extraction.original_faces, v, t, tol=res.tol)
    assert dev.mesh_to_brep_max <= res.tol, dev.to_dict()
    assert dev.brep_to_mesh_max <= res.tol, dev.to_dict()


def test_fine_absolute_tolerance_on_the_bracket(samples_dir):
    """``tol = 0.01`` mm on the bracket (about 1e-4 of its size): through session 10 the
    boundary-crossing check took the longest chord as its search radius and ran out of
    memory (every pair of chords a candidate).  The job must finish, certified and
    watertight."""
    res = ratess.convert(samples_dir / "bracket.step", 0.01).result
    assert not res.problems and res.certified and res.bound <= 0.01 * (1 + 1e-12)
    for body in res.bodies:
        assert _topology_checks(body.triangles, len(body.vertices))["watertight"]


def test_library_call_returns_trimesh(samples_dir):
    import trimesh

    tm = ratess.mesh(samples_dir / "sphere.step", tol=0.5)
    assert isinstance(tm, trimesh.Trimesh)
    assert tm.is_watertight and tm.is_winding_consistent


def test_build123d_object_in_memory():
    import build123d as bd

    box = bd.Box(10, 20, 30) - bd.Cylinder(3, 40)
    conv = ratess.convert(box, 0.01)
    res = conv.result
    assert not res.problems
    tm = res.to_trimesh()
    assert tm.is_watertight
    area, volume = brep_properties(box.wrapped)
    assert abs(tm.volume - volume) <= 1.05 * 0.01 * area


def test_located_instances_keep_names_and_placement(sample_conversions):
    res = sample_conversions["assembly"].result
    names = sorted(b.name or "" for b in res.bodies)
    assert len(res.bodies) == 4
    assert sum(n.startswith("bolt") for n in names) == 3
    # the three bolt instances are congruent but placed apart
    bolts = [b for b in res.bodies if (b.name or "").startswith("bolt")]
    vols = [b.to_trimesh().volume for b in bolts]
    assert max(vols) - min(vols) <= 1e-6 * max(vols) + 3 * res.tol * bolts[0].to_trimesh().area
    centres = np.array([b.vertices.mean(axis=0) for b in bolts])
    assert np.min(np.linalg.norm(centres[:, None] - centres[None], axis=2) + np.eye(3) * 1e9) > 1.0


def test_moving_far_from_origin_keeps_the_guarantee():
    import build123d as bd

    part = bd.Pos(1e4, -2e4, 5e3) * bd.Sphere(10)
    res = ratess.convert(part, 0.01).result
    assert not res.problems and res.bound <= 0.01


# ------------------------------------------------------------------------ the corpus


def corpus_rows():
    from conftest import CORPUS

    with open(CORPUS / "MANIFEST.tsv", newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f, delimiter="\t"))


# Files whose failure is measured and understood, kept as strict expected failures so
# that a fix shows up (see the notes on issue 3 and docs/guarantee.md "Open points").
KNOWN_FAILURES: dict[str, str] = {}
NO_FACES = ("no faces",)


def corpus_params():
    out = []
    for row in corpus_rows():
        marks = []
        if row["file"] in KNOWN_FAILURES:
            marks.append(pytest.mark.xfail(strict=True, reason=KNOWN_FAILURES[row["file"]]))
        out.append(pytest.param(row, id=row["file"], marks=marks))
    return out


@pytest.mark.slow
@pytest.mark.parametrize("row", corpus_params())
def test_corpus_file(corpus_dir, row):
    path = corpus_dir / row["file"]
    note = row["note"]
    if any(k in note for k in NO_FACES):
        with pytest.raises(ReadError):
            ratess.convert(path, tol_rel=1e-2)
        return
    malformed = "invalid" in note or "syntax" in note or "tessellation" in note
    try:
        conv = ratess.convert(path, tol_rel=1e-2)
    except (ConversionError, ReadError) as exc:
        assert malformed, f"{row['file']}: {exc}"
        assert "\n" not in str(exc).strip()
        return
    res = conv.result
    assert len(conv.model.faces) == int(row["faces"])
    assert res.certified or malformed, res.problems[:5]
    solids = int(row["solids"] or 0)
    closed = [b for b in res.bodies if b.kind == "solid"]
    assert len(closed) == solids or malformed
    for b in closed:
        chk = _topology_checks(b.triangles, len(b.vertices))
        assert chk["winding_consistent"], (b.name, chk)
        if b.free_brep_edges == 0:
            # watertight exactly when the B-rep is closed: edges are shared, never merged
            assert chk["watertight"], (b.name, chk)
        else:
            assert not chk["watertight"] and chk["boundary_edges"] > 0
    assert math.isfinite(res.bound) and res.bound <= res.tol * (1 + 1e-12)
