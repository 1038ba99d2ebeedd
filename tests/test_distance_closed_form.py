"""The closed forms of the fast path (ratess.occ.distance): elementary-surface feet and
line / circle edge distances, against OCC (``BRepExtrema_DistShapeShape`` per face, and
``Extrema_ExtPC`` per edge)."""
from __future__ import annotations

import numpy as np
import pytest

build123d = pytest.importorskip("build123d")
from build123d import Box, Cone, Cylinder, Pos, Rot, Sphere, Torus  # noqa: E402

from ratess.occ.distance import FaceSet, gp_Pnt  # noqa: E402

pytestmark = pytest.mark.occ


def _shapes():
    return {
        "cone": Cone(6, 2, 8),
        "torus": Rot(20, 10, 0) * Torus(8, 2),
        "sphere_cut": Sphere(5) & Pos(2, 1, 0) * Box(8, 8, 8),
        "arcs": (Box(20, 20, 10) - Pos(10, 10, 0) * Cylinder(6, 10)) & Pos(1, 1, 0) * Rot(0, 0, 15) * Box(18, 18, 12),
    }


@pytest.fixture(scope="module", params=list(_shapes()))
def shape_fs(request):
    s = _shapes()[request.param]
    return request.param, FaceSet.from_shape(s)


def _near_points(fs, n, rng):
    S, _, _ = fs.sample(count=400)
    base = S[rng.integers(0, len(S), n)]
    return base + rng.normal(scale=0.3, size=(n, 3))


def test_every_face_has_a_checked_closed_form(shape_fs):
    _, fs = shape_fs
    for fd in fs._faces:
        el = fd.closed_form()
        assert el is not None
        u0, u1, v0, v1 = fd.uv
        uv = np.array([[0.3 * u0 + 0.7 * u1, 0.6 * v0 + 0.4 * v1]])
        assert np.allclose(el.point(uv)[0], fd.value(*uv[0]), atol=1e-9)


def test_fast_distance_matches_the_reference(shape_fs):
    name, fs = shape_fs
    rng = np.random.default_rng(3)
    P = _near_points(fs, 60, rng)
    ref, _ = fs.distance_reference(P)
    fast, _ = fs.fast_distance(P, eps=1e-6)
    assert fs.stats["fast_closed_form_pairs"] > 0
    # an upper bound (a distance to a face point), and tight
    assert np.all(fast >= ref - 1e-9)
    assert np.max(fast - ref) < 1e-7, name


def test_line_and_circle_edges_match_occ(shape_fs):
    _, fs = shape_fs
    rng = np.random.default_rng(5)
    kinds = set()
    P = _near_points(fs, 40, rng)
    for e in fs._edges:
        if e.closed is None:
            continue
        kinds.add(e.closed[0])
        mine = e.distance2_closed(P)
        occ = np.array([e.distance2(gp_Pnt(*map(float, p))) for p in P])
        assert mine == pytest.approx(occ, rel=1e-9, abs=1e-12)
    assert kinds
