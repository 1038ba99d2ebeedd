"""``ratess info``: the description, the tolerance echo, exact STL sizes, errors, and the
measured accuracy of the a-priori triangle prediction (docs/cli.md, "ratess info")."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from ratess.info import _cell_areas, _split_at_knots, describe
from ratess_cli.main import main

# --------------------------------------------------------------------------- the area kernel


def polygon_segments(pts):
    return pts, np.roll(pts, -1, axis=0)


def shoelace(pts):
    x, y = pts[:, 0], pts[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


@given(
    st.lists(st.floats(0.05, 0.95), min_size=0, max_size=4, unique=True),
    st.lists(st.floats(0.05, 0.95), min_size=0, max_size=4, unique=True),
    st.floats(0.0, 0.45), st.floats(0.55, 1.0), st.floats(0.0, 0.45), st.floats(0.55, 1.0),
)
def test_cell_areas_of_a_rectangle_are_the_clipped_rectangles(ku, kv, a, b, c, d):
    uk = np.array([0.0] + sorted(ku) + [1.0])
    vk = np.array([0.0] + sorted(kv) + [1.0])
    rect = np.array([[a, c], [b, c], [b, d], [a, d]])
    pa, pb, _, _ = _split_at_knots(*polygon_segments(rect), uk[1:-1], vk[1:-1])
    got = _cell_areas(pa, pb, uk, vk)
    wu = np.clip(np.minimum(uk[1:], b) - np.maximum(uk[:-1], a), 0, None)
    wv = np.clip(np.minimum(vk[1:], d) - np.maximum(vk[:-1], c), 0, None)
    np.testing.assert_allclose(got, wu[:, None] * wv[None, :], atol=1e-12)


@given(st.lists(st.floats(0.2, 1.0), min_size=5, max_size=40), st.integers(1, 6), st.integers(1, 6),
       st.booleans())
def test_cell_areas_of_a_star_polygon_sum_to_its_area(radii, nu, nv, clockwise):
    ang = np.linspace(0, 2 * math.pi, len(radii), endpoint=False)
    pts = 0.5 + 0.45 * np.array(radii)[:, None] * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    if clockwise:
        pts = pts[::-1]
    uk, vk = np.linspace(0, 1, nu + 1), np.linspace(0, 1, nv + 1)
    pa, pb, _, _ = _split_at_knots(*polygon_segments(pts), uk[1:-1], vk[1:-1])
    got = _cell_areas(pa, pb, uk, vk)
    assert got.sum() == pytest.approx(shoelace(pts), abs=1e-12)
    cell = np.diff(uk)[:, None] * np.diff(vk)[None, :]
    sign = 1.0 if not clockwise else -1.0
    assert np.all(sign * got >= -1e-12) and np.all(sign * got <= cell + 1e-12)


# --------------------------------------------------------------------------- the command


def test_info_text_without_tolerance(samples_dir, capsys):
    assert main(["info", str(samples_dir / "bracket.step")]) == 0
    out = capsys.readouterr().out
    assert "bodies      1 (1 solid)" in out
    assert "faces       23: 11 cylinder, 8 plane, 4 torus" in out
    assert "rational" in out and "diagonal" in out and "predicted   " not in out


def test_info_json_echoes_the_tolerance_and_stl_size_is_exact(samples_dir, capsys):
    src = str(samples_dir / "bracket.step")
    assert main(["info", src, "--tol-rel", "1e-2", "--format", "json"]) == 0
    d = json.loads(capsys.readouterr().out)
    t = d["tolerance"]
    assert t["tol_rel"] == 1e-2 and t["diagonal"] == d["bbox"]["diagonal"]
    assert t["tol"] == pytest.approx(1e-2 * t["diagonal"], rel=1e-12)
    lo, hi = np.array(d["bbox"]["min"]), np.array(d["bbox"]["max"])
    assert t["diagonal"] == pytest.approx(float(np.linalg.norm(hi - lo)))
    T = d["prediction"]["triangles"]
    assert T == sum(f["predicted_triangles"] for f in d["face_list"])
    assert d["prediction"]["sizes"]["stl"] == {"bytes": 84 + 50 * T, "exact": True}
    assert all(not s["exact"] for k, s in d["prediction"]["sizes"].items() if k != "stl")
    assert all(f["predicted_stl_bytes"] == 50 * f["predicted_triangles"] for f in d["face_list"])
    assert d["surface_types"] == {"cylinder": 11, "plane": 8, "torus": 4}
    assert d["body_kinds"] == {"solid": 1} and d["faces"] == 23
    assert sum(d["degrees"].values()) == d["patches"] >= d["rational_patches"]
    # the bracket is kept in its own parameters (session 12): polynomial pieces only
    assert d["rational_patches"] == 0 and d["patches"] > 0
    # absolute tolerance: echoed as given, no diagonal factor
    assert main(["info", src, "--tol", "0.25", "--format", "json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["tolerance"] == {"tol": 0.25, "tol_rel": None, "diagonal": None}
    assert main(["info", src, "--tol", "0.25"]) == 0
    assert "tolerance   0.25 mm (absolute)" in capsys.readouterr().out
    assert main(["info", src, "--tol-rel", "0.01"]) == 0
    assert "= 0.01 x diagonal 102.47" in capsys.readouterr().out


@pytest.mark.parametrize("args", [["--tol", "-1"], ["--tol-rel", "nan"], ["--method", "nope", "--tol", "1"]])
def test_info_bad_arguments_one_line_exit_2(samples_dir, capsys, args):
    assert main(["info", str(samples_dir / "sphere.step"), *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("ratess: error:") and err.count("\n") == 1


@pytest.mark.parametrize("name", ["missing.step", "occt/bug27333_simple.stp"])
def test_info_bad_input_one_line_exit_2(corpus_dir, capsys, name):
    assert main(["info", str(corpus_dir / name), "--tol", "1"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("ratess: error:") and err.count("\n") == 1


# --------------------------------------------------------------------------- the prediction, measured

# docs/cli.md, "ratess info": the prediction is the a-priori count (Theorem-4 steps, no
# a-posteriori savings); on the six samples at tol_rel 1e-2 and 2e-3 it is 1.25..1.82 x the
# mesh the mesher makes, and 1.0..2.32 x per face; asserted here with a margin: an upper
# estimate that stays within about 2x.  Session 5: the exact second derivatives of tori,
# spheres, cylinders and cones certify larger triangles than the a-priori count assumes;
# measured at 1e-2: 1.10 (torus) .. 2.25 (bracket) in total, 1.00..3.50 per face; asserted
# with a margin as an upper estimate within about 2.5x in total.
TOTAL_RATIO = (1.0, 2.6)
FACE_RATIO = (0.9, 4.0)


def _ratios(path, rel):
    import ratess.meshing as M
    from ratess.occ.read import load
    from ratess.occ.topology import extract

    model = extract(load(path)).model
    planned = []  # faces handed to the planner, by describe and by tessellate
    real = M._plan_faces_seeded

    def counting(faces, *args, **kwargs):
        planned[-1] += len(faces)
        return real(faces, *args, **kwargs)

    M._plan_faces_seeded = counting
    try:
        planned.append(0)
        info = describe(model, tol_rel=rel)
        planned.append(0)
        res = M.tessellate(model, info.tolerance["tol"])
    finally:
        M._plan_faces_seeded = real
    pred = np.array([f.triangles or 0 for f in info.faces])
    act = np.array([f.triangles for f in res.faces])
    ok = act > 0
    return pred[ok].sum() / act[ok].sum(), pred[ok] / act[ok], planned[0], planned[1]


@pytest.mark.slow
@pytest.mark.parametrize("name", ["assembly", "bracket", "freeform", "sphere", "torus", "vase"])
def test_prediction_total_within_documented_bounds(samples_dir, name):
    total, per_face, n_info, n_mesh = _ratios(samples_dir / f"{name}.step", 1e-2)
    assert TOTAL_RATIO[0] <= total <= TOTAL_RATIO[1], f"{name}: predicted/actual {total:.3f}"
    assert np.all((per_face >= FACE_RATIO[0]) & (per_face <= FACE_RATIO[1])), per_face
    # the plan is a part of the meshing work: describe plans no face more than meshing
    # does (a placed copy is planned once by both).  Counted, not timed: the compiled
    # loops made meshing fast enough that the two times came within noise of each other
    # under a loaded test run (session 9), where the earlier form `t_info < t_mesh` was
    # meant to catch describe re-planning every placement (session 7, assembly.step).
    assert 0 < n_info <= n_mesh, (n_info, n_mesh)


def test_info_on_faces_without_surfaces(corpus_dir, capsys):
    """nist_ftc_08 carries only tessellations: described (no box, notes), but a relative
    tolerance has no diagonal to multiply: one line, exit 2."""
    src = str(corpus_dir / "occt/nist_ftc_08_asme1_ap242-2.stp")
    assert main(["info", src]) == 0
    out = capsys.readouterr().out
    assert "bbox        none" in out and "notes       273 faces" in out
    assert main(["info", src, "--tol-rel", "1e-2"]) == 2
    assert capsys.readouterr().err.count("\n") == 1


def test_info_into_a_closed_pipe_is_quiet(samples_dir):
    """`ratess info ... | head -1`: the reader has gone when the command writes; no
    traceback, exit 0."""
    import os
    import subprocess
    import sys

    r, w = os.pipe()
    os.close(r)  # the reader left before the first write
    try:
        proc = subprocess.run([sys.executable, "-m", "ratess_cli.main", "info", str(samples_dir / "bracket.step")],
                              stdout=w, stderr=subprocess.PIPE, timeout=120)
    finally:
        os.close(w)
    err = proc.stderr.decode()
    assert "Traceback" not in err, err
    assert proc.returncode == 0, err
