"""End to end: the colours of a STEP file come out of ``ratess mesh`` in PLY, GLB and OBJ.

The expected colours are the model's face colours as the reader computes them (linear
RGB from XCAF), never hard-coded; the triangles per colour come from the report."""
from __future__ import annotations

import json
from collections import Counter

import numpy as np
import pytest
import trimesh

from ratess.export import srgb8
from ratess_cli.main import main

COLOURED = "asitus/0084_P10_grabcad-high-koncept_colored.step"  # 78 faces, 4 colours


@pytest.fixture(scope="module")
def expected(corpus_dir):
    from ratess.occ.read import load
    from ratess.occ.topology import extract

    model = extract(load(corpus_dir / COLOURED)).model
    return model


def expected_counts(model, report, encode):
    """Colour (as ``encode(linear rgb)``) -> number of triangles, from the report's
    per-face triangle counts and the model's face (else body) colours."""
    body_color = {f: b.color for b in model.bodies for f in b.faces}
    out = Counter()
    for fr in report["faces"]:
        face = model.faces[fr["index"]]
        c = face.color if face.color is not None else body_color[face.index]
        out[encode(c)] += fr["triangles"]
    return out


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore:All-NaN slice:RuntimeWarning", "ignore:invalid value:RuntimeWarning")
def test_step_colours_survive_into_ply_glb_obj(tmp_path, corpus_dir, expected, capsys):
    src = str(corpus_dir / COLOURED)
    assert len({f.color for f in expected.faces}) >= 3  # the test needs several colours
    rep = tmp_path / "r.json"
    assert main(["mesh", src, "-o", str(tmp_path / "m.ply"), "--tol-rel", "1e-2", "--report", str(rep)]) == 0
    report = json.loads(rep.read_text())
    srgb = lambda c: tuple(srgb8(np.asarray(c)).tolist())  # noqa: E731

    # PLY: 8-bit sRGB per face
    ply = trimesh.load(tmp_path / "m.ply", process=False)
    got = Counter(tuple(row) for row in ply.visual.face_colors[:, :3].tolist())
    assert got == expected_counts(expected, report, srgb)

    # OBJ + MTL: one material per colour, Kd in sRGB
    assert main(["mesh", src, "-o", str(tmp_path / "m.obj"), "--tol-rel", "1e-2"]) == 0
    assert (tmp_path / "m.mtl").exists()
    scene = trimesh.load(tmp_path / "m.obj", process=False)
    got = Counter()
    for g in scene.geometry.values():
        got[tuple(g.visual.material.diffuse[:3].tolist())] += len(g.faces)
    assert got == expected_counts(expected, report, srgb)

    # GLB: materials with linear baseColorFactor (trimesh reads them as 8 bits)
    capsys.readouterr()
    assert main(["mesh", src, "-o", str(tmp_path / "m.glb"), "--tol-rel", "1e-2"]) == 0
    collapsed = "identified before writing" in capsys.readouterr().err
    scene = trimesh.load(tmp_path / "m.glb", process=False)
    got = Counter()
    for g in scene.geometry.values():
        got[tuple(g.visual.material.baseColorFactor[:3].tolist())] += len(g.faces)
    lin8 = lambda c: tuple(np.rint(np.asarray(c) * 255).astype(int).tolist())  # noqa: E731
    want = expected_counts(expected, report, lin8)
    if collapsed:  # float32 identification may drop a few triangles; the colours stay
        assert set(got) == set(want) and sum(got.values()) <= sum(want.values())
    else:
        assert got == want


def test_body_colours_when_faces_have_none(tmp_path, samples_dir):
    """assembly.step colours its bodies, not its faces: every triangle gets its body's."""
    from ratess.occ.read import load
    from ratess.occ.topology import extract

    src = samples_dir / "assembly.step"
    model = extract(load(src)).model
    assert all(f.color is None for f in model.faces) and all(b.color is not None for b in model.bodies)
    rep = tmp_path / "r.json"
    assert main(["mesh", str(src), "-o", str(tmp_path / "m.ply"), "--tol-rel", "1e-2", "--report", str(rep)]) == 0
    report = json.loads(rep.read_text())
    ply = trimesh.load(tmp_path / "m.ply", process=False)
    got = Counter(tuple(row) for row in ply.visual.face_colors[:, :3].tolist())
    assert got == expected_counts(model, report, lambda c: tuple(srgb8(np.asarray(c)).tolist()))


def test_uncoloured_model_writes_no_colour(tmp_path, samples_dir):
    src = str(samples_dir / "sphere.step")
    assert main(["mesh", src, "-o", str(tmp_path / "m.ply"), "--tol-rel", "1e-2"]) == 0
    header = (tmp_path / "m.ply").read_bytes().split(b"end_header")[0]
    assert b"red" not in header
    assert main(["mesh", src, "-o", str(tmp_path / "m.obj"), "--tol-rel", "1e-2"]) == 0
    assert not (tmp_path / "m.mtl").exists()
    assert b"usemtl" not in (tmp_path / "m.obj").read_bytes()
