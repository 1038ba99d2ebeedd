"""Tests of ratess.domain: point queries against naive loops, the triangulation's
invariants on hand-made and random domains, and the refinement loop."""
from __future__ import annotations

import math
import time

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from ratess import domain as D
from ratess.errors import ConversionError, InvalidInputError

# ----------------------------------------------------------------------------- helpers


def loop_segments(start: int, n: int) -> np.ndarray:
    """(n, 2) segments closing the loop of points start .. start+n-1."""
    i = np.arange(n)
    return np.stack([start + i, start + (i + 1) % n], axis=1)


def shoelace(poly: np.ndarray) -> float:
    """Signed area of a closed polygon (n, 2), exact formula in Python floats."""
    s = 0.0
    n = len(poly)
    for k in range(n):
        x0, y0 = poly[k]
        x1, y1 = poly[(k + 1) % n]
        s += x0 * y1 - x1 * y0
    return 0.5 * s


def sample_polyline(corners, counts) -> np.ndarray:
    """Closed polyline through ``corners`` with ``counts[k]`` points on side k (the
    corner included, the next corner excluded)."""
    out = []
    for k, c in enumerate(counts):
        a = np.asarray(corners[k], float)
        b = np.asarray(corners[(k + 1) % len(corners)], float)
        t = np.arange(c) / c
        out.append(a + t[:, None] * (b - a))
    return np.concatenate(out)


def naive_inside(uv, pts, segs, on_boundary=False):
    """Point-by-point, segment-by-segment even-odd test with the module's convention."""
    out = []
    for px, py in uv:
        crossings = 0
        on = False
        for i, j in segs:
            ax, ay = pts[i]
            bx, by = pts[j]
            if ay > by:
                ax, ay, bx, by = bx, by, ax, ay
            cross = (bx - ax) * (py - ay) - (by - ay) * (px - ax)
            if ay <= py <= by and cross == 0 and min(ax, bx) <= px <= max(ax, bx):
                on = True
            if ay <= py < by and cross > 0:
                crossings += 1
        out.append(on_boundary if on else crossings % 2 == 1)
    return np.array(out, dtype=bool)


def naive_distance(uv, pts, segs, scale=(1.0, 1.0)):
    su, sv = scale
    out = []
    for px, py in uv:
        px, py = px * su, py * sv
        best = math.inf
        for i, j in segs:
            ax, ay = pts[i][0] * su, pts[i][1] * sv
            bx, by = pts[j][0] * su, pts[j][1] * sv
            dx, dy = bx - ax, by - ay
            den = dx * dx + dy * dy
            t = 0.0 if den == 0 else max(0.0, min(1.0, ((px - ax) * dx + (py - ay) * dy) / den))
            best = min(best, math.hypot(px - ax - t * dx, py - ay - t * dy))
        out.append(best)
    return np.array(out)


def signed_areas(P, T):
    p = P[T]
    return 0.5 * (
        (p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1])
        - (p[:, 1, 1] - p[:, 0, 1]) * (p[:, 2, 0] - p[:, 0, 0])
    )


def on_segment_chain(P, i, j, candidates, n_in):
    """Indices of points among ``candidates`` lying on segment (i, j), sorted from i to
    j, endpoints included: input points exactly on it; Steiner points (index >= n_in,
    computed intersections) within 1e-12 of it."""
    a, b = P[i], P[j]
    d = b - a
    c = P[candidates]
    cross = d[0] * (c[:, 1] - a[1]) - d[1] * (c[:, 0] - a[0])
    t = ((c - a) @ d) / (d @ d)
    cand = np.asarray(candidates)
    on = np.where(cand < n_in, cross == 0, np.abs(cross) <= 1e-12 * (d @ d))
    sel = on & (t > 0) & (t < 1) & (cand != i) & (cand != j)
    inner = np.asarray(candidates)[sel]
    inner = inner[np.argsort(t[sel])]
    return [i, *inner.tolist(), j]


def proper_crossings(P, segs, edges):
    """Number of (segment, edge) pairs crossing properly (interiors intersect at one
    point, no shared endpoint)."""
    a = P[segs[:, 0]][:, None]
    b = P[segs[:, 1]][:, None]
    c = P[edges[:, 0]][None]
    d = P[edges[:, 1]][None]

    def orient(p, q, r):
        return np.sign((q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1]) - (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0]))

    o1, o2 = orient(a, b, c), orient(a, b, d)
    o3, o4 = orient(c, d, a), orient(c, d, b)
    return int(np.sum((o1 * o2 < 0) & (o3 * o4 < 0)))


def check_mesh(res, pts, segs, boundary_count, area, *, boundary_segs=None, merged_within=0.0):
    """The invariants every triangulation must satisfy (independently of the function's
    own bookkeeping, except ``vertex_map`` for which points are expected)."""
    P, T = res.points, res.triangles
    n_in = len(pts)
    assert P.shape[1] == 2 and T.shape[1] == 2 + 1
    assert np.array_equal(P[:n_in], pts)  # input indices stay valid
    assert T.min() >= 0 and T.max() < len(P)
    ar = signed_areas(P, T)
    assert np.all(ar > 0), "triangles must be counter-clockwise and non-degenerate"
    assert abs(ar.sum() - area) <= 1e-12 * abs(area)
    # a valid triangulation: every directed edge once; an undirected edge twice at most
    he = np.concatenate([T[:, [0, 1]], T[:, [1, 2]], T[:, [2, 0]]])
    assert len(np.unique(he, axis=0)) == len(he)
    und = np.sort(he, axis=1)
    _, counts = np.unique(und, axis=0, return_counts=True)
    assert counts.max() <= 2
    edge_set = {tuple(e) for e in und.tolist()}
    rep = res.vertex_map
    used = np.unique(T)
    reps = np.unique(rep)
    assert set(reps.tolist()) <= set(used.tolist()), "every input point is used"
    assert np.all(rep <= np.arange(n_in)) and np.all(rep[rep] == rep)
    assert np.all(np.hypot(*(pts[rep] - pts).T) <= merged_within)
    # every constraint segment is a chain of triangle edges (through the used points
    # lying exactly on it)
    pieces = []
    for i, j in segs:
        i, j = rep[i], rep[j]
        if i == j:
            continue
        chain = on_segment_chain(P, i, j, used, n_in)
        for a, b in zip(chain[:-1], chain[1:]):
            assert (min(a, b), max(a, b)) in edge_set, f"constraint ({i}, {j}) is not a chain of edges"
            pieces.append((a, b))
    # no triangle edge crosses a constraint
    assert proper_crossings(P, np.array(pieces), np.array(sorted(edge_set))) == 0
    # boundary edges: each lies on exactly one triangle
    if boundary_segs is None:
        boundary_segs = np.asarray(segs)[np.all(np.asarray(segs) < boundary_count, axis=1)]
    bset = {(min(rep[a], rep[b]), max(rep[a], rep[b])) for a, b in np.asarray(boundary_segs).tolist()}
    cnt = dict(zip(map(tuple, np.unique(und, axis=0).tolist()), counts.tolist()))
    for e in bset:
        if e in cnt:
            assert cnt[e] == 1
    # triangle centroids inside (independent check of the classification)
    cen = P[T].mean(axis=1)
    assert np.all(D.inside_domain(cen, pts, boundary_segs))


# --------------------------------------------------------------------- point queries


def test_inside_domain_matches_naive_on_random_and_boundary_points():
    rng = np.random.default_rng(1)
    outer = sample_polyline([(0, 0), (2, 0), (2, 1), (1, 1), (1, 2), (0, 2)], [3, 2, 2, 2, 2, 3])
    hole = np.array([[0.25, 0.25], [0.25, 0.75], [0.5, 0.6], [0.75, 0.25]])
    pts = np.vstack([outer, hole])
    segs = np.vstack([loop_segments(0, len(outer)), loop_segments(len(outer), 4)])
    uv = np.vstack(
        [
            rng.uniform(-0.5, 2.5, size=(400, 2)),
            pts,  # the vertices themselves
            0.5 * (pts[segs[:, 0]] + pts[segs[:, 1]]),  # midpoints (axis-aligned exact)
            np.stack(np.meshgrid(np.linspace(0, 2, 9), np.linspace(0, 2, 9)), -1).reshape(-1, 2),
        ]
    )
    for ob in (False, True):
        fast = D.inside_domain(uv, pts, segs, on_boundary=ob)
        assert np.array_equal(fast, naive_inside(uv, pts, segs, on_boundary=ob))
    # the vertices and midpoints of axis-aligned segments are "on" the boundary
    assert not D.inside_domain(pts[:len(outer)], pts, segs).any()
    assert D.inside_domain(pts[:len(outer)], pts, segs, on_boundary=True).all()


@given(st.integers(3, 40), st.integers(0, 2**31 - 1))
def test_inside_domain_random_polygons_vs_naive(n, seed):
    rng = np.random.default_rng(seed)
    poly = star_polygon(rng, n)
    segs = loop_segments(0, n)
    uv = np.vstack([rng.uniform(-1.5, 1.5, (60, 2)), poly[rng.integers(0, n, 5)]])
    assert np.array_equal(D.inside_domain(uv, poly, segs), naive_inside(uv, poly, segs))


def test_inside_domain_empty_and_invalid():
    pts = np.array([[0.0, 0], [1, 0], [0, 1]])
    assert D.inside_domain(np.zeros((0, 2)), pts, loop_segments(0, 3)).shape == (0,)
    with pytest.raises(InvalidInputError):
        D.inside_domain(np.zeros((3,)), pts, loop_segments(0, 3))
    with pytest.raises(InvalidInputError):
        D.inside_domain(np.zeros((1, 2)), pts, [[0, 3]])
    with pytest.raises(InvalidInputError):
        D.inside_domain([[np.nan, 0.0]], pts, loop_segments(0, 3))


@pytest.mark.parametrize("scale", [None, (1.0, 1.0), (3.0, 0.25)])
def test_distance_to_segments_matches_naive(scale):
    rng = np.random.default_rng(2)
    # mixed segment lengths: long sides and a finely sampled hole, plus a zero-length one
    outer = sample_polyline([(0, 0), (3, 0), (3, 1), (0, 1)], [1, 1, 1, 1])
    th = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    hole = np.c_[1.5 + 0.3 * np.cos(th), 0.5 - 0.3 * np.sin(th)]
    pts = np.vstack([outer, hole, [[2.5, 0.5]]])
    segs = np.vstack([loop_segments(0, 4), loop_segments(4, 200), [[204, 204]]])
    uv = np.vstack([rng.uniform(-1, 4, size=(300, 2)), [[1.5, 0.5]], pts[:6]])
    sc = (1.0, 1.0) if scale is None else scale
    ref = naive_distance(uv, pts, segs, sc)
    got = D.distance_to_segments(uv, pts, segs, scale=scale)
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-15)
    cap = 0.2
    capped = D.distance_to_segments(uv, pts, segs, scale=scale, max_distance=cap)
    near = ref <= cap
    np.testing.assert_allclose(capped[near], ref[near], rtol=1e-12, atol=1e-15)
    assert np.all(np.isinf(capped[~near]))


def test_distance_to_segments_edge_cases():
    pts = np.array([[0.0, 0.0], [1.0, 0.0]])
    assert np.isinf(D.distance_to_segments([[0.0, 1.0]], pts, np.zeros((0, 2), int))).all()
    assert D.distance_to_segments(np.zeros((0, 2)), pts, [[0, 1]]).shape == (0,)
    np.testing.assert_allclose(D.distance_to_segments([[0.5, 2.0], [3.0, 0.0]], pts, [[0, 1]]), [2.0, 2.0])
    with pytest.raises(InvalidInputError):
        D.distance_to_segments([[0.0, 0.0]], pts, [[0, 1]], scale=(1.0, 0.0))
    with pytest.raises(InvalidInputError):
        D.distance_to_segments([[0.0, 0.0]], pts, [[0, 1]], max_distance=-1.0)


def test_grid_points_matches_naive():
    outer = sample_polyline([(0, 0), (2, 0), (2, 1), (1, 1), (1, 2), (0, 2)], [7, 4, 4, 4, 4, 7])
    hole = np.array([[0.3, 0.3], [0.3, 0.7], [0.7, 0.7], [0.7, 0.3]])
    pts = np.vstack([outer, hole])
    segs = np.vstack([loop_segments(0, len(outer)), loop_segments(len(outer), 4)])
    u = np.linspace(0, 2, 21)
    v = np.linspace(0, 2, 17)
    scale = (2.0, 0.5)
    gap = 0.1
    got = D.grid_points(u, v, pts, segs, gap, scale=scale)
    uu, vv = np.meshgrid(u, v, indexing="ij")
    cand = np.c_[uu.ravel(), vv.ravel()]
    ins = naive_inside(cand, pts, segs)
    dist = naive_distance(cand, pts, segs, scale)
    want = cand[ins & (dist >= gap)]
    assert np.array_equal(got, want)
    assert len(got) > 0
    # min_gap 0 still excludes points on the boundary (grid lines along the sides)
    g0 = D.grid_points(u, v, pts, segs, 0.0)
    assert np.array_equal(g0, cand[ins])
    assert not np.any(g0[:, 0] == 0.0)
    with pytest.raises(InvalidInputError):
        D.grid_points(u, v, pts, segs, -0.1)


@pytest.mark.skipif(not D.COMPILED, reason="ratess._cdomain is not built")
@given(seed=st.integers(0, 10**6), G=st.integers(1, 4), gap=st.sampled_from([0.0, 0.05, 0.1, 0.25]),
       on_lines=st.booleans(), scaled=st.booleans())
def test_compiled_grid_points_equal_numpy(seed, G, gap, on_lines, scaled):
    """grid_points_many's compiled loop against its numpy path (the sorted sweep and the
    k-d tree), array for array: an L-shaped domain with a hole, its corners on grid
    lines or at exactly ``gap`` from them (``on_lines``: the points on the boundary and
    the distances equal to the gap that the compiled loop leaves to numpy's distance),
    a metric per grid."""
    rng = np.random.default_rng(seed)
    q = 0.125 * rng.integers(1, 5)  # the L's notch, a multiple of the grid spacing below
    outer = sample_polyline([(0, 0), (2, 0), (2, q), (q, q), (q, 2), (0, 2)], list(rng.integers(1, 8, 6)))
    c = rng.uniform(0.3, 0.6) if not on_lines else 0.5
    hole = np.array([[c, c], [c, c + 0.2], [c + 0.2, c + 0.2], [c + 0.2, c]])
    pts = np.vstack([outer, hole])
    segs = np.vstack([loop_segments(0, len(outer)), loop_segments(len(outer), 4)])
    grids = []
    for _ in range(G):
        if on_lines:  # lines through the corners, and at exactly gap (times the metric) off them
            sc = (1.0, 1.0) if not scaled else (2.0, 0.5)
            base = np.arange(0.0, 2.01, 0.125)
            u = np.unique(np.concatenate([base, base + gap / sc[0], base - gap / sc[0]]))
            v = np.unique(np.concatenate([base, base + gap / sc[1], base - gap / sc[1]]))
        else:
            sc = tuple(rng.uniform(0.5, 20.0, 2)) if scaled else (1.0, 1.0)
            u = np.linspace(*np.sort(rng.uniform(-0.2, 2.2, 2)), int(rng.integers(2, 30)))
            v = np.linspace(*np.sort(rng.uniform(-0.2, 2.2, 2)), int(rng.integers(2, 30)))
        grids.append((u, v, sc))
    cand = [D._grid_candidates(u, v) for u, v, _ in grids]
    scales = [D._as_scale(sc) for _, _, sc in grids]
    pts = D._as_points(pts, "points")
    got = D._grid_points_many_compiled(cand, scales, pts, segs, gap)
    ref = D._grid_points_many_numpy(cand, scales, pts, segs, gap)
    assert len(got) == len(ref) == G
    for a, b in zip(got, ref):
        assert a.shape == b.shape and a.tobytes() == b.tobytes()


@pytest.mark.skipif(not D.COMPILED, reason="ratess._cdomain is not built")
def test_compiled_grid_points_leave_the_gap_itself_to_numpy(monkeypatch):
    """A grid point at exactly ``gap`` from the boundary is kept (``>= gap``), by numpy's
    distance: the compiled loop's hypot is the C library's, so it hands such points
    over instead of deciding them."""
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    segs = loop_segments(0, 4)
    u = np.array([0.25, 0.5])  # 0.25: exactly the gap from the side u = 0
    v = np.array([0.5])
    asked = []
    real = D.distance_to_segments

    def spy(uv, *a, **k):
        asked.append(np.array(uv))
        return real(uv, *a, **k)

    monkeypatch.setattr(D, "distance_to_segments", spy)
    got = D.grid_points_many([(u, v, 1.0)], pts, segs, 0.25)
    assert np.array_equal(got[0], [[0.25, 0.5], [0.5, 0.5]])
    assert len(asked) == 1 and np.array_equal(asked[0], [[0.25, 0.5]])


# ------------------------------------------------------------------------ triangulate


def test_unit_square():
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    segs = loop_segments(0, 4)
    res = D.triangulate(pts, segs, 4)
    check_mesh(res, pts, segs, 4, 1.0)
    assert len(res.triangles) == 2 and res.steiner_count == 0
    assert res.edge_boundary.all() and len(res.edges) == 4


def test_clockwise_outer_loop_is_accepted():
    pts = np.array([[0.0, 0.0], [0.0, 1.0], [1.0, 1.0], [1.0, 0.0]])
    segs = loop_segments(0, 4)
    res = D.triangulate(pts, segs, 4)
    check_mesh(res, pts, segs, 4, 1.0)


def test_square_with_holes_and_grid():
    outer = sample_polyline([(0, 0), (1, 0), (1, 1), (0, 1)], [10, 10, 10, 10])
    h1 = np.array([[0.2, 0.2], [0.2, 0.4], [0.4, 0.4], [0.4, 0.2]])  # clockwise
    th = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    h2 = np.c_[0.65 + 0.15 * np.cos(-th), 0.65 + 0.15 * np.sin(-th)]
    bnd = np.vstack([outer, h1, h2])
    segs = np.vstack([loop_segments(0, 40), loop_segments(40, 4), loop_segments(44, 24)])
    grid = D.grid_points(np.linspace(0, 1, 23), np.linspace(0, 1, 23), bnd, segs, 0.02)
    pts = np.vstack([bnd, grid])
    res = D.triangulate(pts, segs, len(bnd))
    area = shoelace(outer) + shoelace(h1) + shoelace(h2)
    check_mesh(res, pts, segs, len(bnd), area)
    assert res.steiner_count == 0


def test_annulus_from_polylines():
    n_out, n_in = 96, 40
    t = np.linspace(0, 2 * np.pi, n_out, endpoint=False)
    s = np.linspace(0, 2 * np.pi, n_in, endpoint=False)
    outer = np.c_[np.cos(t), np.sin(t)]
    inner = np.c_[0.5 * np.cos(-s), 0.5 * np.sin(-s)]
    bnd = np.vstack([outer, inner])
    segs = np.vstack([loop_segments(0, n_out), loop_segments(n_out, n_in)])
    r = np.linspace(0.55, 0.95, 5)
    a = np.linspace(0, 2 * np.pi, 30, endpoint=False) + 0.01
    rr, aa = np.meshgrid(r, a)
    interior = np.c_[(rr * np.cos(aa)).ravel(), (rr * np.sin(aa)).ravel()]
    pts = np.vstack([bnd, interior])
    res = D.triangulate(pts, segs, len(bnd))
    check_mesh(res, pts, segs, len(bnd), shoelace(outer) + shoelace(inner))
    # no triangle inside the hole
    cen = res.points[res.triangles].mean(axis=1)
    assert np.all(np.hypot(*cen.T) > 0.45)


def test_concave_l():
    corners = [(0, 0), (2, 0), (2, 1), (1, 1), (1, 2), (0, 2)]
    bnd = sample_polyline(corners, [4, 2, 2, 2, 2, 4])
    segs = loop_segments(0, len(bnd))
    pts = np.vstack([bnd, [[0.5, 0.5], [1.5, 0.5], [0.5, 1.5]]])
    res = D.triangulate(pts, segs, len(bnd))
    check_mesh(res, pts, segs, len(bnd), 3.0)
    cen = res.points[res.triangles].mean(axis=1)
    assert not np.any((cen[:, 0] > 1) & (cen[:, 1] > 1))


def test_cylinder_seam_rectangle_with_knot_lines():
    """An unrolled cylinder: [0, 2 pi] x [0, 3], the seam sides u = 0 and u = 2 pi sampled
    (few points), the circular edges densely; knot lines at u = pi/2, pi, 3pi/2 join
    boundary samples of the bottom and the top edge."""
    two_pi = 2 * np.pi
    nb = 32
    bottom = np.c_[np.arange(nb) * two_pi / nb, np.zeros(nb)]
    right = np.c_[np.full(3, two_pi), np.arange(3) * 1.0]
    top = np.c_[np.arange(nb, 0, -1) * two_pi / nb, np.full(nb, 3.0)]
    left = np.c_[np.zeros(3), 3.0 - np.arange(3)]
    bnd = np.vstack([bottom, right, top, left])
    nbnd = len(bnd)
    loop = loop_segments(0, nbnd)
    knots = []
    interior = []
    for k in (8, 16, 24):  # bottom sample k is at u = k * 2pi/32
        u = bottom[k, 0]
        j_top = nb + 3 + (nb - k)  # top runs backwards
        assert top[nb - k, 0] == u
        ids = [nbnd + len(interior) + i for i in range(5)]
        interior += [[u, 0.5 * (i + 1)] for i in range(5)]
        chain = [k, *ids, j_top]
        knots += list(zip(chain[:-1], chain[1:]))
    pts = np.vstack([bnd, interior])
    segs = np.vstack([loop, knots])
    res = D.triangulate(pts, segs, nbnd, n_boundary_segments=len(loop))
    check_mesh(res, pts, segs, nbnd, two_pi * 3.0, boundary_segs=loop)
    # knot lines: no triangle straddles them
    cen = res.points[res.triangles]
    for k in (8, 16, 24):
        u = bottom[k, 0]
        side = np.sign(cen[:, :, 0] - u)
        assert not np.any((side.max(axis=1) > 0) & (side.min(axis=1) < 0))
    assert (~res.edge_boundary).sum() == 18


def test_sphere_like_domain_with_pole_edges():
    """[0, 2 pi] x [-pi/2, pi/2]: the sides v = +-pi/2 are poles (one 3D vertex each),
    distinct points in uv; grid inside."""
    two_pi, hp = 2 * np.pi, np.pi / 2
    bnd = sample_polyline([(0, -hp), (two_pi, -hp), (two_pi, hp), (0, hp)], [6, 16, 6, 16])
    segs = loop_segments(0, len(bnd))
    grid = D.grid_points(np.linspace(0, two_pi, 13), np.linspace(-hp, hp, 9), bnd, segs, 0.05)
    pts = np.vstack([bnd, grid])
    res = D.triangulate(pts, segs, len(bnd))
    check_mesh(res, pts, segs, len(bnd), two_pi * np.pi)
    # the pole sides keep all their distinct samples as vertices
    assert set(range(len(bnd))) <= set(res.triangles.ravel().tolist())


def test_interior_constraint_with_points_on_it():
    bnd = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    on_line = np.array([[0.25, 0.5], [0.5, 0.5], [0.75, 0.5]])
    others = np.array([[0.1, 0.5], [0.9, 0.5], [0.5, 0.2], [0.5, 0.8]])
    pts = np.vstack([bnd, on_line, others])
    segs = np.vstack([loop_segments(0, 4), [[7, 8]], [[9, 10]]])  # 2 lines crossing at (0.5, 0.5)
    res = D.triangulate(pts, segs, 4)
    check_mesh(res, pts, segs, 4, 1.0)
    # the constraint (0.1, .5)-(0.9, .5) is split at the three points on it
    pieces = res.edges[res.edge_origin == 4]
    assert len(pieces) == 4
    # the crossing happens at an existing vertex: no Steiner point
    assert res.steiner_count == 0


def test_crossing_constraints_add_reported_steiner_point():
    bnd = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    pts = np.vstack([bnd, [[0.2, 0.3], [0.8, 0.7], [0.2, 0.7], [0.8, 0.3]]])
    segs = np.vstack([loop_segments(0, 4), [[4, 5], [6, 7]]])
    res = D.triangulate(pts, segs, 4)
    assert res.steiner_count == 1
    np.testing.assert_allclose(res.points[8], [0.5, 0.5], atol=1e-15)
    check_mesh(res, pts, segs, 4, 1.0)
    assert 8 in res.triangles


def test_duplicates_are_merged_and_reported():
    bnd = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [1.0, 0.0]])
    # boundary point 4 repeats boundary point 1 (a loop passing twice through a vertex
    # is not the case here: 4 sits in the loop as a zero-length step)
    interior = np.array([[0.5, 0.5], [0.5, 0.5], [0.0, 0.0], [0.25, 0.25]])
    pts = np.vstack([bnd, interior])
    segs = np.array([[0, 1], [1, 4], [4, 2], [2, 3], [3, 0]])
    res = D.triangulate(pts, segs, 5)
    assert res.vertex_map.tolist() == [0, 1, 2, 3, 1, 5, 5, 0, 8]
    check_mesh(res, pts, segs, 5, 1.0)
    assert 4 not in res.triangles and 6 not in res.triangles and 7 not in res.triangles


def test_two_loops_touching_at_a_shared_point():
    """A figure eight: two squares sharing a corner, given twice (once per loop)."""
    a = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    b = np.array([[1.0, 1.0], [2.0, 1.0], [2.0, 2.0], [1.0, 2.0]])
    pts = np.vstack([a, b])
    segs = np.vstack([loop_segments(0, 4), loop_segments(4, 4)])
    res = D.triangulate(pts, segs, 8)
    assert res.vertex_map[4] == 2
    check_mesh(res, pts, segs, 8, 2.0)


def test_merge_tol():
    bnd = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    pts = np.vstack([bnd, [[0.5, 0.5], [0.5 + 1e-13, 0.5], [1e-14, 1.0]]])
    segs = loop_segments(0, 4)
    res = D.triangulate(pts, segs, 4, merge_tol=1e-12)
    assert res.vertex_map.tolist() == [0, 1, 2, 3, 4, 4, 3]
    check_mesh(res, pts, segs, 4, 1.0, merged_within=1e-12)


def test_near_degenerate_loops():
    # a sliver hole of height 1e-9 and a boundary with long collinear runs
    outer = sample_polyline([(0, 0), (1, 0), (1, 1), (0, 1)], [50, 3, 50, 3])
    hole = np.array([[0.3, 0.5], [0.7, 0.5 - 1e-9], [0.5, 0.5]])  # a sliver triangle
    pts = np.vstack([outer, hole, [[0.5, 0.25], [0.5, 0.75], [0.5, 0.5 + 1e-15]]])
    segs = np.vstack([loop_segments(0, len(outer)), loop_segments(len(outer), 3)])
    res = D.triangulate(pts, segs, len(outer) + 3)
    check_mesh(res, pts, segs, len(outer) + 3, 1.0 - abs(shoelace(hole)))


def test_point_extremely_close_to_constraint():
    bnd = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    pts = np.vstack([bnd, [[0.1, 0.5], [0.9, 0.5], [0.5, 0.5 + 1e-16], [0.3, 0.5]]])
    segs = np.vstack([loop_segments(0, 4), [[4, 5]]])
    res = D.triangulate(pts, segs, 4)
    check_mesh(res, pts, segs, 4, 1.0)


@pytest.mark.parametrize(
    "case",
    ["open_loop", "interior_on_boundary", "interior_outside", "constraint_crosses_boundary", "self_crossing"],
)
def test_conversion_errors(case):
    sq = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    if case == "open_loop":
        pts, segs, bc = sq, [[0, 1], [1, 2], [2, 3]], 4
    elif case == "interior_on_boundary":
        pts, segs, bc = np.vstack([sq, [[0.5, 0.0]]]), loop_segments(0, 4), 4
    elif case == "interior_outside":
        pts, segs, bc = np.vstack([sq, [[1.5, 0.5]]]), loop_segments(0, 4), 4
    elif case == "constraint_crosses_boundary":
        pts, segs, bc = np.vstack([sq, [[0.5, 0.5], [1.5, 0.5]]]), np.vstack([loop_segments(0, 4), [[4, 5]]]), 4
    else:  # a bow tie: the loop crosses itself
        pts, segs, bc = np.array([[0.0, 0.0], [1.0, 1.0], [1.0, 0.0], [0.0, 1.0]]), loop_segments(0, 4), 4
    with pytest.raises(ConversionError):
        D.triangulate(pts, segs, bc)


def test_invalid_inputs():
    sq = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    segs = loop_segments(0, 4)
    for args in [
        (np.vstack([sq, [[np.nan, 0.0]]]), segs, 4),
        (sq[:, :1], segs, 4),
        (sq, [[0, 4]], 4),
        (sq, [[0, -1]], 4),
        (sq, segs, 5),
        (sq, segs, 2),
        (sq, segs, 4.0),
        (sq, [[0.5, 1.0]], 4),
    ]:
        with pytest.raises(InvalidInputError):
            D.triangulate(*args)
    with pytest.raises(InvalidInputError):
        D.triangulate(np.vstack([sq, [[0.5, 0.5]]]), np.vstack([[[0, 4]], segs]), 4, n_boundary_segments=1)


# -------------------------------------------------------------- random star polygons


def star_polygon(rng, n: int) -> np.ndarray:
    """A random polygon star-shaped around the origin (origin strictly in its kernel),
    counter-clockwise, radii in [0.3, 1]."""
    gaps = rng.uniform(0.55, 1.0, n)  # every angular gap < pi: origin strictly inside
    ang = np.cumsum(gaps) / gaps.sum() * 2 * np.pi
    r = rng.uniform(0.3, 1.0, n)
    return np.c_[r * np.cos(ang), r * np.sin(ang)]


@given(
    n=st.integers(3, 60),
    n_inner=st.integers(0, 40),
    seed=st.integers(0, 2**31 - 1),
    clockwise=st.booleans(),
    duplicate=st.booleans(),
    radial=st.booleans(),
)
def test_random_star_polygons(n, n_inner, seed, clockwise, duplicate, radial):
    rng = np.random.default_rng(seed)
    poly = star_polygon(rng, n)
    if clockwise:
        poly = poly[::-1].copy()
    segs = loop_segments(0, n)
    # interior points: s * q, q on the boundary, 0 < s < 1 (inside a star-shaped domain)
    k = rng.integers(0, n, n_inner)
    t = rng.uniform(0, 1, n_inner)
    q = poly[k] + t[:, None] * (poly[(k + 1) % n] - poly[k])
    s = rng.uniform(0.05, 0.95, n_inner)
    inner = s[:, None] * q
    extra_segs = []
    if radial:  # a constraint along the +u axis with a point exactly on it
        a, b = poly, np.roll(poly, -1, axis=0)
        cross = np.abs(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])
        rho = 0.9 * np.min(cross / np.linalg.norm(b - a, axis=1))  # inscribed radius
        inner = np.vstack([inner, [[0.2 * rho, 0.0], [0.8 * rho, 0.0], [0.5 * rho, 0.0]]])
        base = n + len(inner) - 3
        extra_segs = [[base, base + 1]]
    if duplicate and len(inner):
        inner = np.vstack([inner, inner[:1], poly[:1]])
    pts = np.vstack([poly, inner])
    all_segs = np.vstack([segs, np.array(extra_segs, dtype=np.int64).reshape(-1, 2)])
    res = D.triangulate(pts, all_segs, n)
    check_mesh(res, pts, all_segs, n, abs(shoelace(poly)))
    if duplicate and len(inner):
        assert res.vertex_map[-1] == 0


# ------------------------------------------------------------------------------ refine


def circumradius(t):
    a = np.linalg.norm(t[:, 1] - t[:, 2], axis=1)
    b = np.linalg.norm(t[:, 2] - t[:, 0], axis=1)
    c = np.linalg.norm(t[:, 0] - t[:, 1], axis=1)
    d = t[:, 1] - t[:, 0]
    e = t[:, 2] - t[:, 0]
    area = 0.5 * np.abs(d[:, 0] * e[:, 1] - d[:, 1] * e[:, 0])
    return a * b * c / (4 * area)


def unit_metric(c):
    return np.ones_like(c)


def square_with_knot_line(m):
    s = np.arange(m) / m
    bnd = np.concatenate([np.c_[s, 0 * s], np.c_[1 + 0 * s, s], np.c_[1 - s, 1 + 0 * s], np.c_[0 * s, 1 - s]])
    loop = loop_segments(0, len(bnd))
    assert m % 2 == 0
    knot = [[m // 2, 3 * m - m // 2]]  # u = 0.5 from bottom to top
    return bnd, np.vstack([loop, knot]), len(loop)


def check_refinement(r, pts, segs, nbs):
    bc = len(pts)
    res = D.DomainMesh(r.points, r.triangles, r.vertex_map, r.segments, r.segment_origin, None)
    check_mesh(res, pts, segs[:nbs], bc, 1.0, boundary_segs=segs[:nbs])
    # the knot line (input segment nbs) is a chain of edges along u = 0.5, no straddling
    pieces = r.segments[r.segment_origin == nbs]
    assert np.all(r.points[pieces][:, :, 0] == 0.5)
    tri = r.points[r.triangles]
    side = np.sign(tri[:, :, 0] - 0.5)
    assert not np.any((side.max(axis=1) > 0) & (side.min(axis=1) < 0))
    # ratios are the ones of the final triangles (the cache is consistent)
    assert r.ratio.shape == (len(r.triangles),)


def test_refine_terminates_certified():
    bnd, segs, nbs = square_with_knot_line(40)
    h = 0.03

    def ratio(t):
        return (circumradius(t) / h) ** 2

    r = D.refine(bnd, segs, len(bnd), ratio, unit_metric, n_boundary_segments=nbs)
    assert r.certified and r.ratio.max() <= 1 and r.rounds > 0
    assert r.boundary_splits.shape == (0,) and r.boundary_splits.dtype == np.int64
    np.testing.assert_array_equal(r.ratio, ratio(r.points[r.triangles]))
    check_refinement(r, bnd, segs, nbs)


def test_refine_reports_boundary_splits_and_caller_loop_converges():
    """A coarse boundary: the caller splits the reported segments and calls again."""
    bnd, segs, nbs = square_with_knot_line(4)
    h = 0.08

    def ratio(t):
        return (circumradius(t) / h) ** 2

    r = D.refine(bnd, segs, len(bnd), ratio, unit_metric, n_boundary_segments=nbs)
    assert not r.certified
    seglen = np.linalg.norm(bnd[segs[:nbs, 1]] - bnd[segs[:nbs, 0]], axis=1)
    must = set(np.flatnonzero(seglen > 2 * h).tolist())  # R >= |edge|/2 on any triangle
    assert must <= set(r.boundary_splits.tolist())
    assert np.all(np.diff(r.boundary_splits) > 0) and r.boundary_splits.max() < nbs
    # caller: bisect the reported boundary segments (re-sampling the shared edge)
    loop = bnd
    for it in range(10):
        n = len(loop)
        segs_it = np.vstack([loop_segments(0, n), knot_for(loop)])
        r = D.refine(loop, segs_it, n, ratio, unit_metric, n_boundary_segments=n)
        if r.certified:
            break
        split = set(r.boundary_splits.tolist())
        new = []
        for k in range(n):
            new.append(loop[k])
            if k in split:
                new.append(0.5 * (loop[k] + loop[(k + 1) % n]))
        loop = np.array(new)
    assert r.certified, f"not certified after {it + 1} caller rounds"
    check_refinement(r, loop, segs_it, len(loop))


def knot_for(loop):
    """The knot segment u = 0.5 between the bottom and the top boundary samples."""
    bottom = np.flatnonzero((loop[:, 0] == 0.5) & (loop[:, 1] == 0.0))
    top = np.flatnonzero((loop[:, 0] == 0.5) & (loop[:, 1] == 1.0))
    return [[bottom[0], top[0]]]


def test_refine_anisotropic_metric():
    """Ratio from edge lengths in the metric (1, 8): refinement splits mostly along v."""
    bnd = sample_polyline([(0, 0), (1, 0), (1, 1), (0, 1)], [8, 64, 8, 64])
    segs = loop_segments(0, len(bnd))
    scale = np.array([1.0, 8.0])
    h = 0.2

    def metric(c):
        return np.broadcast_to(scale, c.shape).copy()

    def ratio(t):
        d = (t[:, [1, 2, 0]] - t) * scale
        return np.hypot(d[..., 0], d[..., 1]).max(axis=1) / h

    r = D.refine(bnd, segs, len(bnd), ratio, metric)
    assert r.certified
    res = D.DomainMesh(r.points, r.triangles, r.vertex_map, r.segments, r.segment_origin, None)
    check_mesh(res, bnd, segs, len(bnd), 1.0)
    # triangles are short in v: every edge's |dv| <= h / 8
    t = r.points[r.triangles]
    dv = np.abs(t[:, [1, 2, 0], 1] - t[:, :, 1])
    assert dv.max() <= h / 8 + 1e-15


def test_refine_max_rounds_and_errors():
    bnd, segs, nbs = square_with_knot_line(4)

    def ratio(t):
        return (circumradius(t) / 0.05) ** 2

    r = D.refine(bnd, segs, len(bnd), ratio, unit_metric, max_rounds=0, n_boundary_segments=nbs)
    assert r.rounds == 0 and not r.certified
    assert len(r.points) == len(bnd)
    with pytest.raises(InvalidInputError):
        D.refine(bnd, segs, len(bnd), lambda t: np.ones(3), unit_metric, n_boundary_segments=nbs)
    with pytest.raises(ConversionError):
        D.refine(bnd, segs, len(bnd), lambda t: np.full(len(t), np.nan), unit_metric, n_boundary_segments=nbs)
    with pytest.raises(InvalidInputError):
        D.refine(bnd, segs, len(bnd), ratio, lambda c: -np.ones_like(c), n_boundary_segments=nbs)
    with pytest.raises(InvalidInputError):
        D.refine(bnd, segs, len(bnd), ratio, unit_metric, max_rounds=-1, n_boundary_segments=nbs)



@given(st.integers(4, 12), st.floats(0.02, 0.2), st.integers(0, 2**31 - 1))
@settings(max_examples=25, deadline=None)
def test_refine_boundary_flags_are_corners_on_boundary_points(m, h, seed):
    """refine's ``boundary_flags``: each triangle's flag, from its vertex indices, is
    whether one of its corners equals a boundary point (what the mesher had asked a
    KD-tree before session 18), with interior points that duplicate boundary points
    and each other; and the refinement is the one a ratio computed from coordinates
    gives, round for round."""
    bnd, segs, nbs = square_with_knot_line(2 * m)
    rng = np.random.default_rng(seed)
    inner = rng.uniform(0.05, 0.95, size=(rng.integers(0, 30), 2))
    dups = bnd[rng.integers(0, len(bnd), size=3)]  # interior rows equal to boundary points
    pts = np.concatenate([bnd, inner, inner[:2], dups])
    seen = []

    def by_coords(t):
        eq = (t[:, :, None, :] == bnd[None, None, :, :]).all(axis=3).any(axis=2)  # (T, 3)
        return eq.any(axis=1)

    def ratio_flags(t, on_boundary):
        seen.append((t.copy(), on_boundary.copy()))
        return (circumradius(t) / h) ** 2 * np.where(on_boundary, 0.5, 1.0)

    def ratio_coords(t):
        return (circumradius(t) / h) ** 2 * np.where(by_coords(t), 0.5, 1.0)

    try:
        r1 = D.refine(pts, segs, len(bnd), ratio_flags, unit_metric, n_boundary_segments=nbs, boundary_flags=True)
    except ConversionError:  # a random interior point on the knot line or too close: not this test's subject
        return
    r2 = D.refine(pts, segs, len(bnd), ratio_coords, unit_metric, n_boundary_segments=nbs)
    assert seen
    for t, flags in seen:
        np.testing.assert_array_equal(flags, by_coords(t))
    np.testing.assert_array_equal(r1.points, r2.points)
    np.testing.assert_array_equal(r1.triangles, r2.triangles)
    np.testing.assert_array_equal(r1.ratio, r2.ratio)
    with pytest.raises(InvalidInputError):
        D.refine(pts, segs, len(bnd), ratio_flags, unit_metric, n_boundary_segments=nbs, boundary_flags=1)


# ------------------------------------------------------------------------------ speed


@pytest.mark.slow
def test_speed_1e5_points(capsys):
    m = 10000
    th = np.linspace(0, 2 * np.pi, m, endpoint=False)
    r = 1 + 0.1 * np.sin(7 * th)
    outer = np.c_[r * np.cos(th), r * np.sin(th)]
    h = 2000
    th2 = np.linspace(0, 2 * np.pi, h, endpoint=False)
    hole = np.c_[0.3 * np.cos(-th2) + 0.2, 0.3 * np.sin(-th2)]
    bnd = np.vstack([outer, hole])
    segs = np.vstack([loop_segments(0, m), loop_segments(m, h)])
    g = np.linspace(-1.1, 1.1, 400)
    t0 = time.perf_counter()
    grid = D.grid_points(g, g, bnd, segs, 0.5 * (g[1] - g[0]))
    t1 = time.perf_counter()
    pts = np.vstack([bnd, grid])
    res = D.triangulate(pts, segs, len(bnd))
    t2 = time.perf_counter()
    area = shoelace(outer) + shoelace(hole)
    ar = signed_areas(res.points, res.triangles)
    assert np.all(ar > 0) and abs(ar.sum() - area) <= 1e-12 * area
    assert len(np.unique(res.triangles)) == len(pts)
    with capsys.disabled():
        print(
            f"\n[domain speed] grid_points {len(grid)} of 160000 candidates vs {len(segs)}"
            f" segments: {t1 - t0:.2f} s; triangulate {len(pts)} points -> {len(res.triangles)}"
            f" triangles: {t2 - t1:.2f} s"
        )


def _same_partition(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two label arrays group the nodes alike (labels themselves may differ)."""
    return bool(np.array_equal(a[:, None] == a[None, :], b[:, None] == b[None, :]))


@given(n=st.integers(1, 60), m=st.integers(0, 120), seed=st.integers(0, 10_000))
def test_components_equals_scipy_partition(n, m, seed):
    """domain._components (numpy hooking and pointer jumping) groups the nodes as scipy's
    connected_components does, on random graphs (self-loops, repeated edges, isolated
    nodes, long paths in shuffled order)."""
    rng = np.random.default_rng(seed)
    src = rng.integers(0, n, size=m)
    dst = rng.integers(0, n, size=m)
    if seed % 3 == 0:  # a long path through a random permutation (many hooking rounds)
        perm = rng.permutation(n)
        src, dst = np.concatenate([src, perm[:-1]]), np.concatenate([dst, perm[1:]])
    a = D._components(n, src, dst)
    b = D._components_reference(n, src, dst)
    assert a.shape == (n,) and _same_partition(a, b)
    # with too few rounds allowed it answers through the reference, still correctly
    assert _same_partition(D._components(n, src, dst, max_rounds=1), b)


@given(seed=st.integers(0, 10_000), q=st.integers(0, 30))
def test_piece_incidences_equal_reference(seed, q):
    """domain._piece_incidences (one key search) equals the piece-by-piece reference, and
    both reject a piece that is no input pair."""
    rng = np.random.default_rng(seed)
    nv = 40
    pairs = {tuple(sorted(rng.choice(np.arange(3, nv), size=2, replace=False).tolist())) for _ in range(q)}
    pairs = sorted(pairs)
    lo = np.array([p[0] for p in pairs], dtype=np.int64)
    hi = np.array([p[1] for p in pairs], dtype=np.int64)
    piece = np.array(pairs, dtype=np.int64).reshape(-1, 2)[rng.permutation(len(pairs))]
    a = D._piece_incidences(piece, lo, hi, nv, {})
    b = D._piece_incidences_reference(piece, lo, hi, {})
    assert all(x.dtype == np.int64 and np.array_equal(x, y) for x, y in zip(a, b))
    bad = np.concatenate([piece, [[1, 2]]])
    for fn in (lambda: D._piece_incidences(bad, lo, hi, nv, {}), lambda: D._piece_incidences_reference(bad, lo, hi, {})):
        with pytest.raises(ConversionError, match=r"unknown constraint edge \(1, 2\)"):
            fn()


# ------------------------------------------------------------------ crossing segments


@given(
    n_pts=st.integers(2, 30),
    n_segs=st.integers(2, 200),
    n_long=st.integers(0, 3),
    scale=st.sampled_from([1.0, 1e-3, 1e3, 1e-9]),
    offset=st.sampled_from([0.0, 1e4]),
    seed=st.integers(0, 2**31 - 1),
)
def test_crossing_segments_equal_every_pair_tested(n_pts, n_segs, n_long, scale, offset, seed):
    """The broad phase (short pieces of each segment in a kd-tree) misses no crossing the
    all-pairs reference finds, on grid points (exact touchings, collinear overlaps,
    shared end points, zero-length segments) with a few long chords across them."""
    rng = np.random.default_rng(seed)
    pts = offset + scale * rng.integers(0, 7, size=(n_pts, 2)).astype(float)
    far = offset + scale * np.array([[-50.0, -3.0], [60.0, 9.0], [3.0, -40.0], [4.0, 70.0]])
    pts = np.concatenate([pts, far])
    segs = rng.integers(0, n_pts, size=(n_segs, 2))
    longs = np.array([[n_pts, n_pts + 1], [n_pts + 2, n_pts + 3], [n_pts, n_pts + 3]])[:n_long]
    segs = np.concatenate([segs, longs]).astype(np.int64)
    got = D.crossing_segments(pts, segs)
    ref = D._crossing_segments_naive(pts, segs)
    assert got.dtype == np.int64 and got.shape[1:] == (2,)
    np.testing.assert_array_equal(got, ref)
    # the broad phase alone (crossing_segments uses it above _ALL_PAIRS_MAX segments):
    # its candidates hold every crossing pair
    i, j = D._near_segment_pairs(pts[segs[:, 0]], pts[segs[:, 1]])
    assert np.all(i < j)
    cand = set(zip(i.tolist(), j.tolist()))
    assert set(map(tuple, ref.tolist())) <= cand


def test_crossing_segments_one_long_chord_among_many_short_ones():
    """One chord across a fine polyline of 200,000 segments (a long straight pcurve on a
    plane next to a finely sampled curved one): sessions 1-10 took the longest segment as
    the kd-tree radius, so every pair was a candidate (2e10 pairs, MemoryError at
    tol = 0.01 mm on samples/bracket.step).  The candidates must stay near linear."""
    n = 200_000
    t = np.linspace(0.0, 1.0, n)
    pts = np.concatenate([np.stack([t, 0.5 + 0.01 * np.sin(50.0 * t)], axis=1), [[0.0, 0.0], [1.0, 1.0]]])
    segs = np.concatenate([np.stack([np.arange(n - 1), np.arange(1, n)], axis=1), [[n, n + 1]]])
    i, _ = D._near_segment_pairs(pts[segs[:, 0]], pts[segs[:, 1]])
    assert len(i) <= 10 * len(segs)
    got = D.crossing_segments(pts, segs)
    # the chord y = x crosses the wavy line y = 0.5 + 0.01 sin(50 x) once, near x = 0.5
    assert len(got) == 1 and got[0, 1] == n - 1
    k = int(got[0, 0])
    assert abs(pts[k, 0] - 0.5) < 0.02


def test_refine_waits_for_a_boundary_split_instead_of_crowding_the_boundary():
    """A square whose bottom side is one boundary segment (a long chord) that no triangle
    containing it can certify: the triangle on it is boundary-limited, and so are the
    walks of its failing neighbours that end there.  Through session 10 each such walk
    split the shared interior edge, making a thinner copy of the same triangle every
    round (points converging on the chord, y = 1e-20 after 60 rounds: corpus
    bm2_ec_t4-A at 1e-4, a face never certified).  Now the refinement stops early and
    asks for that segment's split."""
    n = 20
    t = np.linspace(0.0, 1.0, n + 1)
    right = np.stack([np.ones(n), t[:-1]], axis=1)[1:]
    top = np.stack([t[::-1], np.ones(n + 1)], axis=1)[:-1]
    left = np.stack([np.zeros(n), t[::-1][:-1]], axis=1)
    pts = np.concatenate([[[0.0, 0.0], [1.0, 0.0]], right, top, left])
    B = len(pts)
    segs = loop_segments(0, B)
    h = 0.2

    def ratio_fn(tri):
        return (np.max(np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=2), axis=1) / h) ** 2

    ref = D.refine(pts, segs, B, ratio_fn, lambda c: np.ones((len(c), 2)), max_rounds=60)
    assert ref.rounds < 60
    # boundary_tail: the same split asked for, after fewer rounds, fewer points
    short = D.refine(pts, segs, B, ratio_fn, lambda c: np.ones((len(c), 2)), max_rounds=60, boundary_tail=0.5)
    assert short.boundary_splits.tolist() == [0] and not short.certified
    assert short.rounds < ref.rounds and len(short.points) < len(ref.points)
    for bad in (-0.1, 1.5, True, "0.1", float("nan")):
        with pytest.raises(InvalidInputError):
            D.refine(pts, segs, B, ratio_fn, lambda c: np.ones((len(c), 2)), boundary_tail=bad)
    assert ref.boundary_splits.tolist() == [0]  # the bottom segment, (0, 0) - (1, 0)
    inner = ref.points[B:]
    assert len(inner) and inner[:, 1].min() > 1e-3
    # the caller's loop (the edge sampler's part): split the bottom side while asked
    for k in (2, 4, 8, 16):
        bottom = np.stack([t[:: n // k], np.zeros(len(t[:: n // k]))], axis=1)
        pts_k = np.concatenate([bottom[:-1], [[1.0, 0.0]], right, top, left])
        ref = D.refine(pts_k, loop_segments(0, len(pts_k)), len(pts_k), ratio_fn,
                       lambda c: np.ones((len(c), 2)), max_rounds=60)
        if not len(ref.boundary_splits):
            break
    assert ref.certified and ref.rounds < 60


def _point_trap(p0):
    """A ratio no refinement can lower: 1.5 for every triangle whose closure holds
    ``p0``, else 0 (the insertions around ``p0`` only re-make such triangles)."""
    def ratio_fn(tri):
        a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]

        def cross(u, v, w):
            return (v[:, 0] - u[:, 0]) * (w[:, 1] - u[:, 1]) - (v[:, 1] - u[:, 1]) * (w[:, 0] - u[:, 0])

        P = np.broadcast_to(np.asarray(p0, dtype=float), a.shape)
        s = np.stack([cross(a, b, P), cross(b, c, P), cross(c, a, P)], axis=1)
        inside = np.all(s >= 0, axis=1) | np.all(s <= 0, axis=1)
        return np.where(inside, 1.5, 0.0)
    return ratio_fn


def test_refine_stops_when_rounds_make_no_progress(monkeypatch):
    """Rounds that only re-make failing triangles at the same ratios end the refinement
    after _STALL_ROUNDS of them, uncertified (session 15: a face of bm2_ec_t4-A at 1e-3
    spent 80 rounds so); with the guard off the same input runs far longer."""
    bnd, segs, nbs = square_with_knot_line(8)
    fn = _point_trap((0.3141, 0.2718))
    r = D.refine(bnd, segs, len(bnd), fn, unit_metric, max_rounds=200, n_boundary_segments=nbs)
    assert not r.certified and r.rounds <= D._STALL_ROUNDS + 2
    check_refinement(r, bnd, segs, nbs)
    stall = D._STALL_ROUNDS
    monkeypatch.setattr(D, "_STALL_ROUNDS", 10 ** 9)
    r_off = D.refine(bnd, segs, len(bnd), fn, unit_metric, max_rounds=200, n_boundary_segments=nbs)
    assert not r_off.certified and r_off.rounds > 3 * stall


@given(h=st.floats(0.02, 0.2), cx=st.floats(0.0, 1.0), cy=st.floats(0.0, 1.0))
def test_the_stall_guard_leaves_converging_refinements_alone(h, cx, cy):
    """A graded size field (small near a random point) needs many rounds, and near the
    boundary asks for boundary splits; the result is the same with the stall guard off,
    bit for bit."""
    bnd, segs, nbs = square_with_knot_line(12)

    def ratio(t):
        c = t.mean(axis=1)
        size = h * (0.15 + np.hypot(c[:, 0] - cx, c[:, 1] - cy))
        return (circumradius(t) / size) ** 2

    r = D.refine(bnd, segs, len(bnd), ratio, unit_metric, max_rounds=80, n_boundary_segments=nbs)
    old = D._STALL_ROUNDS
    D._STALL_ROUNDS = 10 ** 9
    try:
        r_off = D.refine(bnd, segs, len(bnd), ratio, unit_metric, max_rounds=80, n_boundary_segments=nbs)
    finally:
        D._STALL_ROUNDS = old
    assert (r.certified, r.rounds) == (r_off.certified, r_off.rounds)
    assert r.boundary_splits.tolist() == r_off.boundary_splits.tolist()
    np.testing.assert_array_equal(r.points, r_off.points)
    np.testing.assert_array_equal(r.triangles, r_off.triangles)
