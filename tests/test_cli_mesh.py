"""`ratess mesh`: outputs, reports, and bad input (one line, exit 2, nothing written)."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest
import numpy as np
import trimesh

from ratess_cli.main import main

pytestmark = pytest.mark.occ


def run(args, capsys):
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def test_mesh_stl_with_report(tmp_path, samples_dir, capsys):
    out = tmp_path / "sphere.stl"
    rep = tmp_path / "report.json"
    code, stdout, err = run(["mesh", samples_dir / "sphere.step", "-o", out, "--tol", "0.5", "--report", rep], capsys)
    assert code == 0, err
    assert stdout == ""
    tm = trimesh.load(out)
    assert tm.is_watertight and tm.is_winding_consistent and tm.volume > 0
    report = json.loads(rep.read_text())
    assert report["tol"] == 0.5 and report["certified"]
    assert report["bound"] <= 0.5
    face = report["faces"][0]
    assert face["surface_type"] == "sphere" and face["patches"] >= 1 and face["triangles"] == len(tm.faces)
    assert report["bodies"][0]["watertight"]


def test_mesh_obj_groups_per_face_and_names(tmp_path, samples_dir, capsys):
    out = tmp_path / "assembly.obj"
    code, _, err = run(["mesh", samples_dir / "assembly.step", "-o", out, "--tol-rel", "5e-3"], capsys)
    assert code == 0, err
    text = out.read_text(encoding="utf-8")
    groups = [ln for ln in text.splitlines() if ln.startswith("g ")]
    assert len(groups) == 42  # one group per face
    assert any("bolt" in g for g in groups)
    assert "vn " in text  # vertex normals from the exact surface


def test_mesh_obj_groups_per_solid(tmp_path, samples_dir, capsys):
    out = tmp_path / "assembly.obj"
    code, _, err = run(["mesh", samples_dir / "assembly.step", "-o", out, "--tol-rel", "5e-3", "--group", "solid"], capsys)
    assert code == 0, err
    groups = [ln for ln in out.read_text(encoding="utf-8").splitlines() if ln.startswith("g ")]
    assert len(groups) == 4


def test_same_input_gives_identical_bytes(tmp_path, samples_dir, capsys):
    a, b = tmp_path / "a.stl", tmp_path / "b.stl"
    for out in (a, b):
        code, _, err = run(["mesh", samples_dir / "bracket.step", "-o", out, "--tol", "0.2"], capsys)
        assert code == 0, err
    assert a.read_bytes() == b.read_bytes()


def bad_inputs(tmp_path):
    not_step = tmp_path / "notes.step"
    not_step.write_text("hello, I am not a STEP file\n")
    empty = tmp_path / "empty.step"
    empty.write_bytes(b"")
    return {"missing": tmp_path / "nope.step", "not-step": not_step, "empty": empty}


@pytest.mark.parametrize("kind", ["missing", "not-step", "empty", "truncated", "no-faces"])
def test_bad_input_one_line_exit_2_no_output(tmp_path, samples_dir, corpus_dir, capsys, kind):
    cases = bad_inputs(tmp_path)
    if kind == "truncated":
        src = (samples_dir / "bracket.step").read_bytes()
        path = tmp_path / "truncated.step"
        path.write_bytes(src[: len(src) // 3])
    elif kind == "no-faces":
        path = corpus_dir / "occt" / "bug27333_simple.stp"
    else:
        path = cases[kind]
    out = tmp_path / "out.stl"
    code, stdout, err = run(["mesh", path, "-o", out, "--tol", "0.1"], capsys)
    assert code == 2
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("ratess: error:")
    assert path.name in lines[0]
    assert not out.exists()
    assert list(tmp_path.glob("*.stl")) == [] and list(tmp_path.glob(".*tmp*")) == []


@pytest.mark.parametrize("args", [["--tol", "0"], ["--tol", "-1"], ["--tol", "nan"], ["--tol-rel", "0"]])
def test_bad_tolerance(tmp_path, samples_dir, capsys, args):
    out = tmp_path / "o.stl"
    code, _, err = run(["mesh", samples_dir / "sphere.step", "-o", out, *args], capsys)
    assert code == 2
    assert len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_output_equal_to_input_refused(tmp_path, samples_dir, capsys):
    src = tmp_path / "in.step"
    src.write_bytes((samples_dir / "sphere.step").read_bytes())
    before = src.read_bytes()
    code, _, err = run(["mesh", src, "-o", src, "--tol", "0.5"], capsys)
    assert code == 2 and "input" in err
    assert src.read_bytes() == before


def test_console_script_runs(tmp_path, samples_dir):
    out = tmp_path / "s.stl"
    proc = subprocess.run(
        [sys.executable, "-m", "ratess_cli", "mesh", str(samples_dir / "sphere.step"), "-o", str(out), "--tol", "1"],
        capture_output=True, text=True, timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == ""
    assert out.exists()


def test_mesh_with_check_reports_measured_deviation(tmp_path, samples_dir, capsys):
    out = tmp_path / "sphere.stl"
    rep = tmp_path / "r.json"
    code, _, err = run(["mesh", samples_dir / "sphere.step", "-o", out, "--tol", "0.2", "--check", "--report", rep], capsys)
    assert code == 0, err
    report = json.loads(rep.read_text())
    chk = report["check"]
    assert chk["mesh_to_brep_max"] <= 0.2 and chk["brep_to_mesh_max"] <= 0.2
    assert "check:" in err


def test_binary_stl_stays_watertight_after_float32_round_trip(tmp_path, corpus_dir, capsys):
    # this part has two B-rep vertices 7e-8 mm apart: float32 cannot tell them apart
    out = tmp_path / "bolt.stl"
    code, _, err = run(["mesh", corpus_dir / "asitus" / "bolt-colored-faces.stp", "-o", out, "--tol-rel", "1e-2"], capsys)
    assert code == 0, err
    tm = trimesh.load(out)
    assert tm.is_watertight and tm.is_winding_consistent


@pytest.mark.slow
def test_codepage_gives_cyrillic_names(tmp_path, corpus_dir, capsys):
    out = tmp_path / "ru.obj"
    code, _, err = run(["mesh", corpus_dir / "occt" / "bug31670_russian.stp", "-o", out, "--tol-rel", "1e-2",
                        "--codepage", "CP1251", "--group", "solid"], capsys)
    assert code == 0, err
    groups = [ln[2:] for ln in out.read_text(encoding="utf-8").splitlines() if ln.startswith("g ")]
    assert len(groups) == 17
    assert all(g.startswith("Дет") for g in groups), groups[:5]


def test_touching_bodies_keep_both_faces_in_binary_stl(tmp_path, capsys):
    # Two boxes sharing a face (as in an assembly: occt/as1_motor, where 194 triangles
    # went missing).  Their coincident vertices must not be identified across bodies
    # before writing float32, or the two touching faces become an opposite pair and
    # both are deleted as a fin.
    bd = pytest.importorskip("build123d")
    step = tmp_path / "two.step"
    bd.export_step(bd.Compound([bd.Box(2, 2, 2), bd.Pos(2, 0, 0) * bd.Box(2, 2, 2)]), str(step))
    for fmt in ("stl", "glb"):
        out = tmp_path / f"two.{fmt}"
        code, _, err = run(["mesh", step, "-o", out, "--tol", "0.01"], capsys)
        assert code == 0, err
        if fmt == "stl":
            tm = trimesh.load(out, process=False)
            assert len(tm.faces) == 24, err
            # the touching faces are both there, facing opposite ways
            on_plane = tm.faces[np.all(np.abs(tm.vertices[tm.faces][:, :, 0] - 1.0) < 1e-6, axis=1)]
            n = trimesh.triangles.normals(tm.vertices[on_plane])[0]
            assert len(on_plane) == 4 and sorted(np.round(n[:, 0]).tolist()) == [-1, -1, 1, 1]
        else:
            scene = trimesh.load(out, process=False)
            assert sum(len(g.faces) for g in scene.geometry.values()) == 24, err
