"""The mesher on single rational Bézier patches (no OCC): the certified mesh stays within
tol of the surface in both directions, measured independently of the mesher."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree

from ratess.bezier import surface_derivs, surface_eval
from ratess.errors import InvalidInputError
from ratess.meshing import _topology_checks, tessellate
from ratess.testing import patch_model
from ratess.verify import TriangleIndex


def _net(P, W):
    P = np.asarray(P, float)
    W = np.asarray(W, float)
    return np.concatenate([P * W[..., None], W[..., None]], axis=-1)


def quarter_cylinder(radius=1.0, height=2.0):
    w = np.sqrt(0.5)
    P = [[[radius, 0, 0], [radius, 0, height]], [[radius, radius, 0], [radius, radius, height]],
         [[0, radius, 0], [0, radius, height]]]
    W = [[1, 1], [w, w], [1, 1]]
    return _net(P, W)


def surface_distance_upper(net, points, grid=100, iterations=30):
    """An upper bound of each point's distance to the patch (any surface point found
    bounds the true distance from above): the nearest point of a dense grid, then
    damped Gauss-Newton steps on (u, v), clipped to the unit square, keeping the best."""
    s = np.linspace(0, 1, grid)
    uu, vv = np.meshgrid(s, s, indexing="ij")
    uv0 = np.stack([uu.ravel(), vv.ravel()], axis=1)
    S = surface_eval(net, uv0[:, 0], uv0[:, 1])
    best, idx = cKDTree(S).query(points)
    uv = uv0[idx].copy()
    for _ in range(iterations):
        d = surface_derivs(net, uv[:, 0], uv[:, 1])
        r = d[0] - points
        J = np.stack([d[1], d[2]], axis=2)  # (N, 3, 2)
        JTJ = np.einsum("nki,nkj->nij", J, J) + 1e-12 * np.eye(2)
        g = np.einsum("nki,nk->ni", J, r)
        step = np.linalg.solve(JTJ, g[..., None])[..., 0]
        uv = np.clip(uv - step, 0.0, 1.0)
        dist = np.linalg.norm(surface_eval(net, uv[:, 0], uv[:, 1]) - points, axis=1)
        best = np.minimum(best, dist)
    return best


def mesh_points(vertices, triangles, per_triangle=6, seed=0):
    rng = np.random.default_rng(seed)
    T = vertices[triangles]
    b = rng.dirichlet([1, 1, 1], size=(len(T), per_triangle))
    inner = np.einsum("tkj,tjd->tkd", b, T).reshape(-1, 3)
    mids = 0.5 * (T + T[:, [1, 2, 0]])
    return np.concatenate([vertices, mids.reshape(-1, 3), inner])


def check_two_sided(net, result, tol):
    body = result.bodies[0]
    V, F = body.vertices, body.triangles
    d_ms = surface_distance_upper(net, mesh_points(V, F))
    s = np.linspace(0, 1, 90)
    uu, vv = np.meshgrid(s, s, indexing="ij")
    S = surface_eval(net, uu.ravel(), vv.ravel())
    d_sm, _, _ = TriangleIndex(V, F).query(S)
    return float(d_ms.max()), float(d_sm.max())


def test_quarter_cylinder_within_tol_both_ways():
    net = quarter_cylinder()
    tol = 1e-3
    res = tessellate(patch_model(net), tol)
    assert not res.problems
    assert res.faces[0].certified
    assert res.bound <= tol
    ms, sm = check_two_sided(net, res, tol)
    assert ms <= tol
    assert sm <= tol
    # the exact radial distance of every mesh vertex and sample is below tol too
    body = res.bodies[0]
    pts = mesh_points(body.vertices, body.triangles)
    assert np.abs(np.hypot(pts[:, 0], pts[:, 1]) - 1).max() <= tol


def test_plane_patch_gives_two_triangles():
    P = [[[0, 0, 0], [0, 1, 0]], [[1, 0, 0], [1, 1, 0]]]
    res = tessellate(patch_model(_net(P, np.ones((2, 2)))), 1e-3)
    assert len(res.bodies[0].triangles) == 2
    assert res.faces[0].certified


def test_open_patch_has_boundary_and_consistent_winding():
    res = tessellate(patch_model(quarter_cylinder()), 1e-2)
    chk = _topology_checks(res.bodies[0].triangles, len(res.bodies[0].vertices))
    assert chk["winding_consistent"]
    assert not chk["watertight"] and chk["boundary_edges"] > 0


def test_reversed_face_flips_winding():
    net = quarter_cylinder()
    a = tessellate(patch_model(net), 1e-2).bodies[0]
    b = tessellate(patch_model(net, reversed=True), 1e-2).bodies[0]
    na = np.cross(*(a.vertices[a.triangles[:, 1:]] - a.vertices[a.triangles[:, :1]]).transpose(1, 0, 2))
    nb = np.cross(*(b.vertices[b.triangles[:, 1:]] - b.vertices[b.triangles[:, :1]]).transpose(1, 0, 2))
    # the quarter cylinder's natural normal S_u x S_v points away from the axis
    ca = a.vertices[a.triangles].mean(axis=1)
    cb = b.vertices[b.triangles].mean(axis=1)
    radial_a = np.sum(na[:, :2] * ca[:, :2], axis=1)
    radial_b = np.sum(nb[:, :2] * cb[:, :2], axis=1)
    assert np.all(radial_a > 0) and np.all(radial_b < 0)


@pytest.mark.parametrize("tol", [0.0, -1.0, float("nan"), float("inf")])
def test_bad_tolerance(tol):
    with pytest.raises(InvalidInputError):
        tessellate(patch_model(quarter_cylinder()), tol)


def test_bad_method():
    with pytest.raises(InvalidInputError):
        tessellate(patch_model(quarter_cylinder()), 1e-2, method="magic")


@st.composite
def rational_patches(draw):
    n = draw(st.integers(1, 3))
    m = draw(st.integers(1, 3))
    base = np.stack(np.meshgrid(np.linspace(0, 10, n + 1), np.linspace(0, 10, m + 1), indexing="ij"), axis=-1)
    z = np.array(draw(st.lists(st.floats(-4, 4), min_size=(n + 1) * (m + 1), max_size=(n + 1) * (m + 1))))
    jitter = np.array(draw(st.lists(st.floats(-1.5, 1.5), min_size=2 * (n + 1) * (m + 1), max_size=2 * (n + 1) * (m + 1))))
    P = np.concatenate([base + jitter.reshape(n + 1, m + 1, 2), z.reshape(n + 1, m + 1, 1)], axis=-1)
    logw = np.array(draw(st.lists(st.floats(-1.0, 1.0), min_size=(n + 1) * (m + 1), max_size=(n + 1) * (m + 1))))
    W = np.exp(logw).reshape(n + 1, m + 1)
    offset = np.array(draw(st.sampled_from([[0, 0, 0], [100, -50, 20], [1e3, 1e3, 0]])), float)
    return _net(P + offset, W)


@pytest.mark.slow
@settings(max_examples=12)
@given(net=rational_patches(), rel=st.sampled_from([0.02, 0.005]))
def test_random_patches_two_sided(net, rel):
    pts = (net[..., :3] / net[..., 3:]).reshape(-1, 3)
    size = float(np.linalg.norm(pts.max(0) - pts.min(0)))
    tol = rel * size
    res = tessellate(patch_model(net), tol)
    assert res.faces[0].certified, res.problems
    ms, sm = check_two_sided(net, res, tol)
    assert ms <= tol * (1 + 1e-9), (ms, tol)
    assert sm <= tol * (1 + 1e-9), (sm, tol)


def test_median_matches_numpy():
    from hypothesis import given
    from hypothesis import strategies as st

    from ratess.meshing import _median

    @given(st.lists(st.floats(1e-12, 1e12, allow_nan=False), min_size=1, max_size=40))
    def check(xs):
        x = np.array(xs)
        assert _median(x) == float(np.median(x))

    check()
