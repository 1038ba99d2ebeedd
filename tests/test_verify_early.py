"""measure(..., stop_above=...): the early stop for failing meshes.

Every case is measured twice, with and without ``stop_above``: the verdict must agree;
an early stop's maximum is a confirmed value above the threshold and at most the full
measurement's maximum; a passing mesh gets the full measurement."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from ratess.errors import InvalidInputError
from ratess.verify import measure

build123d = pytest.importorskip("build123d")
from build123d import Box, Cylinder, Sphere  # noqa: E402

from ratess.occ.distance import FaceSet, occ_triangulation  # noqa: E402

pytestmark = pytest.mark.occ


@pytest.fixture(scope="module")
def sphere():
    s = Sphere(10.0)
    return s, FaceSet.from_shape(s)


@pytest.fixture(scope="module")
def holed():
    s = Box(20, 20, 10) - Cylinder(4, 10)
    return s, FaceSet.from_shape(s)


@pytest.fixture(scope="module")
def holed_ratess():
    """A ratess mesh of the holed box at tol 0.02 (vertices, triangles, normals, tol)."""
    import ratess

    s = Box(20, 20, 10) - Cylinder(4, 10)
    tol = 0.02
    V, T, N, _ = ratess.convert(s, tol).result.combined()
    return V, T, N, tol


def _compare(fs, V, T, tol, **kw):
    full = measure(fs, V, T, tol=tol, **kw)
    early = measure(fs, V, T, tol=tol, stop_above=tol, **kw)
    return full, early


def _check_failing(full, early, tol):
    assert not full.within(tol)
    assert early.stopped_early and early.stop_above == tol
    assert not early.within(tol)
    assert tol < early.max() <= full.max() + 1e-12
    # each one-sided value is a lower bound of the full one
    assert early.mesh_to_brep_max <= full.mesh_to_brep_max + 1e-12
    assert early.brep_to_mesh_max <= full.brep_to_mesh_max + 1e-12
    with pytest.raises(InvalidInputError, match="undecided"):
        early.within(early.max())
    d = early.to_dict()
    assert d["max_is_lower_bound"] is True and d["stopped_early"] is True
    json.dumps(d, allow_nan=True)


@pytest.mark.parametrize("fast", [True, False])
def test_coarse_brepmesh_stops_early(sphere, holed, fast):
    for shape, fs in (sphere, holed):
        tol = 0.01
        tri = occ_triangulation(shape, 20 * tol)
        full, early = _compare(fs, tri.vertices, tri.triangles, tol, fast=fast)
        _check_failing(full, early, tol)


def test_ratess_mesh_with_a_vertex_moved_stops_early(holed, holed_ratess):
    _, fs = holed
    V, T, N, tol = holed_ratess
    # the passing mesh first: the full measurement, whatever stop_above says
    full, early = _compare(fs, V, T, tol)
    assert full.within(tol) and not early.stopped_early and early.within(tol)
    assert early.mesh_to_brep_max == full.mesh_to_brep_max
    assert early.brep_to_mesh_max == full.brep_to_mesh_max
    assert early.to_dict()["max_is_lower_bound"] is False
    # a vertex of the hole's wall (the ruled certificate may leave vertices on its rims
    # only) pushed 3 tol towards the axis, into the hole: 3 tol from the wall and, on a
    # rim, from the rim circle
    r = np.hypot(V[:, 0], V[:, 1])
    i = int(np.nonzero(np.abs(r - 4.0) < 1e-6)[0][0])
    V2 = V.copy()
    V2[i, :2] -= 3 * tol * V[i, :2] / r[i]
    full, early = _compare(fs, V2, T, tol)
    _check_failing(full, early, tol)
    assert full.mesh_to_brep_max == pytest.approx(3 * tol, rel=0.05)


def test_stray_triangle_seen_only_mesh_to_brep(holed, holed_ratess):
    """A small triangle floating 3 tol above the top face: the B-rep -> mesh side is
    clean, so the stop must come from an exact mesh -> B-rep query."""
    _, fs = holed
    V, T, _, tol = holed_ratess
    z = 5.0 + 3 * tol
    extra = np.array([[7.0, 7.0, z], [7.0 + 4 * tol, 7.0, z], [7.0, 7.0 + 4 * tol, z]])
    V2 = np.concatenate([V, extra])
    T2 = np.concatenate([T, [[len(V), len(V) + 1, len(V) + 2]]])
    # batches of 256 exact queries, so that stopping can save some (the mesh of this part
    # has ~1900 sample points since session 4's sparser edges: one default batch of 4096)
    full, early = _compare(fs, V2, T2, tol, batch=256)
    assert full.brep_to_mesh_max <= tol
    _check_failing(full, early, tol)
    assert early.mesh_to_brep_max == pytest.approx(3 * tol, abs=1e-9)
    assert early.measured_exactly < full.measured_exactly


def test_fine_brepmesh_gets_the_full_measurement(sphere):
    shape, fs = sphere
    tol = 0.05
    tri = occ_triangulation(shape, tol / 4)
    full, early = _compare(fs, tri.vertices, tri.triangles, tol)
    assert full.within(tol) and early.within(tol) and not early.stopped_early
    assert early.mesh_to_brep_max == full.mesh_to_brep_max
    assert early.brep_to_mesh_max == full.brep_to_mesh_max
    assert not math.isnan(early.mesh_to_brep_p99)


def test_stop_above_validation(sphere):
    shape, fs = sphere
    tri = occ_triangulation(shape, 0.5)
    for bad in (0, -1.0, math.nan, "x"):
        with pytest.raises(InvalidInputError):
            measure(fs, tri.vertices, tri.triangles, tol=0.1, stop_above=bad)
