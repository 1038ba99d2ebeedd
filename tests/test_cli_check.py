"""`ratess check`: a ratess mesh passes, coarse or perturbed or foreign meshes fail,
bad input exits 2 with one line naming the file."""
from __future__ import annotations

import argparse
import json

import numpy as np
import pytest

from ratess.errors import RatessError
from ratess.export import write_mesh
from ratess_cli import check

pytestmark = pytest.mark.occ


def _main(argv):
    """``ratess_cli.main.main`` when it registers ``check``; else the same contract (errors
    -> one line, exit 2) on a local parser built with :func:`check.register`."""
    from ratess_cli import main as cli_main

    parser = cli_main.build_parser()
    registered = any(isinstance(a, argparse._SubParsersAction) and "check" in a.choices for a in parser._actions)
    if registered:
        return cli_main.main(argv)
    import sys

    parser = argparse.ArgumentParser(prog="ratess")
    sub = parser.add_subparsers(dest="command")
    check.register(sub)
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except RatessError as exc:
        print(f"ratess: error: {exc}", file=sys.stderr)
        return 2


def run(args, capsys):
    code = _main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def sphere_mesh(samples_dir):
    """A ratess mesh of the sphere sample at tol 0.5, as arrays."""
    import ratess

    conv = ratess.convert(samples_dir / "sphere.step", 0.5)
    V, T, _, _ = conv.result.combined()
    return 0.5, V, T


def test_merge_equal_vertices_matches_naive():
    rng = np.random.default_rng(0)
    base = rng.normal(size=(7, 3))
    V = base[rng.integers(0, 7, size=30)]
    T = rng.integers(0, 30, size=(12, 3))
    Vm, Tm = check.merge_equal_vertices(V, T)
    # naive: a dict of coordinate tuples, first occurrence first
    seen, Vn, remap = {}, [], []
    for p in V:
        k = tuple(p.tolist())
        if k not in seen:
            seen[k] = len(Vn)
            Vn.append(p)
        remap.append(seen[k])
    assert np.array_equal(Vm, np.array(Vn))
    assert np.array_equal(Tm, np.array(remap)[T])
    assert np.array_equal(Vm[Tm], V[T])


def test_ratess_mesh_passes_with_report(tmp_path, samples_dir, sphere_mesh, capsys):
    tol, V, T = sphere_mesh
    stl = tmp_path / "sphere.stl"
    write_mesh(stl, V, T)
    rep = tmp_path / "check.json"
    code, out, err = run(["check", samples_dir / "sphere.step", stl, "--tol", tol, "--report", rep], capsys)
    assert code == 0, err
    assert out == ""
    assert "PASS" in err and "mesh -> B-rep" in err and "B-rep -> mesh" in err
    report = json.loads(rep.read_text())
    assert report["passed"] is True and report["tol"] == tol
    assert report["triangles"] == len(T)
    assert report["vertices"] == len(V)  # the STL's corners merged back to the shared vertices
    d = report["deviation"]
    assert 0 < d["mesh_to_brep_max"] <= tol and 0 < d["brep_to_mesh_max"] <= tol
    # how the mesh points were measured is in the text and the report
    assert f"points: {d['n_mesh_points']} on the mesh ({d['measured_exactly']} exact OCC queries" in err
    assert d["measured_exactly"] + d["fast_measured"] + d["screened"] == d["n_mesh_points"]


def test_tol_rel_matches_the_mesh_command(tmp_path, samples_dir, sphere_mesh, capsys):
    from ratess.api import model_diagonal
    from ratess.occ.read import load
    from ratess.occ.topology import extract

    _, V, T = sphere_mesh
    ply = tmp_path / "sphere.ply"
    write_mesh(ply, V, T)
    rep = tmp_path / "check.json"
    code, _, err = run(["check", samples_dir / "sphere.step", ply, "--tol-rel", "1e-3", "--report", rep], capsys)
    diag = model_diagonal(extract(load(samples_dir / "sphere.step")).model)
    report = json.loads(rep.read_text())
    assert report["tol"] == pytest.approx(1e-3 * diag, rel=1e-12)
    # the 0.5 mesh is certified to 0.5 only; 1e-3 of the diagonal (~0.35) may or may not hold
    assert code == (0 if report["deviation"]["max"] <= report["tol"] else 1), err


def test_coarse_occ_mesh_fails(tmp_path, samples_dir, capsys):
    from ratess.occ.brepmesh import brepmesh
    from ratess.occ.read import load
    from ratess.occ.topology import extract

    shape = extract(load(samples_dir / "sphere.step")).original_shape
    V, T = brepmesh(shape, 10.0, angular=1.0)
    obj = tmp_path / "coarse.obj"
    write_mesh(obj, V, T)
    rep = tmp_path / "check.json"
    code, _, err = run(["check", samples_dir / "sphere.step", obj, "--tol", "0.5", "--report", rep], capsys)
    assert code == 1, err
    assert "FAIL" in err and "faces over tol" in err
    assert json.loads(rep.read_text())["passed"] is False


def test_one_vertex_moved_fails(tmp_path, samples_dir, sphere_mesh, capsys):
    tol, V, T = sphere_mesh
    V = V.copy()
    # move an interior-ish vertex outward along its radius (the sphere is centred at
    # the centroid of the vertices) by 3 tol
    c = V.mean(axis=0)
    i = len(V) // 2
    r = V[i] - c
    V[i] = V[i] + 3 * tol * r / np.linalg.norm(r)
    stl = tmp_path / "moved.stl"
    write_mesh(stl, V, T)
    rep = tmp_path / "check.json"
    code, _, err = run(["check", samples_dir / "sphere.step", stl, "--tol", tol, "--report", rep], capsys)
    assert code == 1, err
    d = json.loads(rep.read_text())["deviation"]
    assert d["mesh_to_brep_max"] == pytest.approx(3 * tol, rel=0.1)
    # binary STL stores float32 coordinates
    assert np.linalg.norm(np.array(d["mesh_to_brep_worst_point"]) - V[i]) < 1e-5 * np.linalg.norm(V[i])


def test_other_model_gives_a_large_deviation(tmp_path, samples_dir, sphere_mesh, capsys):
    tol, V, T = sphere_mesh
    stl = tmp_path / "sphere.stl"
    write_mesh(stl, V, T)
    rep = tmp_path / "check.json"
    code, _, err = run(["check", samples_dir / "torus.step", stl, "--tol", tol, "--report", rep], capsys)
    assert code == 1, err
    d = json.loads(rep.read_text())["deviation"]
    assert d["mesh_to_brep_max"] > 20 * tol and d["brep_to_mesh_max"] > 20 * tol


@pytest.mark.parametrize(
    "case",
    ["missing_step", "missing_mesh", "bad_mesh", "empty_mesh", "bad_suffix", "bad_tol", "report_is_input"],
)
def test_bad_input_exits_2(tmp_path, samples_dir, sphere_mesh, capsys, case):
    tol, V, T = sphere_mesh
    step = samples_dir / "sphere.step"
    stl = tmp_path / "ok.stl"
    write_mesh(stl, V, T)
    args = [step, stl, "--tol", tol]
    named = None
    if case == "missing_step":
        args[0] = named = tmp_path / "nope.step"
    elif case == "missing_mesh":
        args[1] = named = tmp_path / "nope.stl"
    elif case == "bad_mesh":
        bad = named = tmp_path / "bad.ply"
        bad.write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 9\nend_header\n\x00\x01")
        args[1] = bad
    elif case == "empty_mesh":
        empty = named = tmp_path / "empty.obj"
        empty.write_text("# nothing\n")
        args[1] = empty
    elif case == "bad_suffix":
        args[1] = named = tmp_path / "mesh.xyz"
        args[1].write_text("0 0 0\n")
    elif case == "bad_tol":
        args[3] = "-1"
    elif case == "report_is_input":
        args += ["--report", stl]
        named = stl
    code, out, err = run(["check", *args], capsys)
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("ratess: error:"), err
    if named is not None:
        assert named.name in lines[0]
    assert "Traceback" not in err


def test_check_against_faces_without_surfaces_is_one_line(tmp_path, corpus_dir, capsys):
    # occt/nist_ftc_08's 273 faces carry no surface geometry; OCC segfaulted when the
    # verifier evaluated them
    mesh = tmp_path / "t.stl"
    write_mesh(mesh, np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0.0]]), np.array([[0, 1, 2]]))
    code, out, err = run(["check", corpus_dir / "occt" / "nist_ftc_08_asme1_ap242-2.stp", mesh, "--tol", "1"], capsys)
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and "no surface geometry" in err


def test_tol_rel_is_the_conversions_where_the_tolerance_keeps_a_part(tmp_path, corpus_dir, capsys):
    """Corpus bug32596: ``convert`` with ``tol_rel`` keeps its part in its own parameters
    (its pcurves miss within the tolerance's share, session 23), whose box is tighter than
    NurbsConvert's; ``ratess check --tol-rel`` extracts the same model, so it measures
    the mesh against the same absolute tolerance, and the mesh passes."""
    import ratess

    path = corpus_dir / "occt" / "bug32596_abc_0_13.step"
    conv = ratess.convert(path, tol_rel=1e-2)
    assert any(f.native for f in conv.model.faces if f.surface_type == "revolution")
    V, T, _, _ = conv.result.combined()
    ply = tmp_path / "part.ply"
    write_mesh(ply, V, T)
    rep = tmp_path / "check.json"
    code, _, err = run(["check", path, ply, "--tol-rel", "1e-2", "--report", rep], capsys)
    assert json.loads(rep.read_text())["tol"] == pytest.approx(conv.result.tol, rel=1e-12)
    assert code == 0, err
