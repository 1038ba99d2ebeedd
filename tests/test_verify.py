"""The independent deviation check: ratess.occ.distance (OCC oracle) and ratess.verify.

Oracles used here, independent of the code under test:
* analytic distances to a sphere, a closed cylinder and a box surface;
* ``BRepExtrema_DistShapeShape`` point-vs-face, every face, no culling
  (``FaceSet.distance_reference``);
* Ericson's closest-point-on-triangle (Voronoi regions), written out below with Python
  scalars, brute force over all triangles.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ratess.errors import InvalidInputError
from ratess.verify import (
    Deviation,
    TriangleIndex,
    closest_points_on_triangles,
    measure,
    mesh_sample_points,
)

build123d = pytest.importorskip("build123d")
from build123d import Box, Cylinder, Sphere  # noqa: E402

from ratess.occ.distance import FaceSet, occ_triangulation  # noqa: E402

try:
    import igl  # noqa: F401

    HAVE_IGL = True
except ImportError:  # pragma: no cover
    HAVE_IGL = False

pytestmark = pytest.mark.occ

R_SPHERE = 10.0
CYL_R, CYL_H = 5.0, 20.0
BOX = (10.0, 20.0, 30.0)


# --------------------------------------------------------------------------- oracles


def sphere_distance(P):
    return np.abs(np.linalg.norm(P, axis=1) - R_SPHERE)


def cylinder_distance(P):
    """Distance to the surface of the closed cylinder radius CYL_R, z in [-h/2, h/2]."""
    r = np.hypot(P[:, 0], P[:, 1])
    z = P[:, 2]
    h2 = CYL_H / 2
    side = np.hypot(r - CYL_R, np.maximum(0.0, np.abs(z) - h2))
    caps = []
    for zc in (h2, -h2):
        caps.append(np.where(r <= CYL_R, np.abs(z - zc), np.hypot(r - CYL_R, z - zc)))
    return np.minimum(side, np.minimum(*caps))


def box_distance(P, half=np.array(BOX) / 2):
    q = np.abs(P) - half
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
    inside = -np.max(q, axis=1)
    return np.where(np.all(q <= 0, axis=1), inside, outside)


def ericson_closest(p, a, b, c):
    """Closest point on triangle abc to p (Ericson, Real-Time Collision Detection 5.1.5),
    scalar Python; degenerate triangles fall back to the three segments."""
    p, a, b, c = (np.asarray(x, dtype=float) for x in (p, a, b, c))
    if np.linalg.norm(np.cross(b - a, c - a)) <= 1e-14 * max(1.0, np.linalg.norm(b - a) * np.linalg.norm(c - a)):
        best = None
        for x, y in ((a, b), (b, c), (c, a)):
            d = y - x
            t = 0.0 if d @ d == 0 else min(1.0, max(0.0, (p - x) @ d / (d @ d)))
            q = x + t * d
            if best is None or (p - q) @ (p - q) < (p - best) @ (p - best):
                best = q
        return best
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = ab @ ap, ac @ ap
    if d1 <= 0 and d2 <= 0:
        return a
    bp = p - b
    d3, d4 = ab @ bp, ac @ bp
    if d3 >= 0 and d4 <= d3:
        return b
    vc = d1 * d4 - d3 * d2
    if vc <= 0 and d1 >= 0 and d3 <= 0:
        return a + d1 / (d1 - d3) * ab
    cp = p - c
    d5, d6 = ab @ cp, ac @ cp
    if d6 >= 0 and d5 <= d6:
        return c
    vb = d5 * d2 - d1 * d6
    if vb <= 0 and d2 >= 0 and d6 <= 0:
        return a + d2 / (d2 - d6) * ac
    va = d3 * d6 - d5 * d4
    if va <= 0 and (d4 - d3) >= 0 and (d5 - d6) >= 0:
        return b + (d4 - d3) / ((d4 - d3) + (d5 - d6)) * (c - b)
    denom = 1.0 / (va + vb + vc)
    return a + ab * (vb * denom) + ac * (vc * denom)


def ericson_mesh_distance(P, V, T):
    """Brute force over every triangle with the scalar Ericson routine (small cases)."""
    out = np.empty(len(P))
    for i, p in enumerate(P):
        out[i] = min(np.linalg.norm(p - ericson_closest(p, *V[t])) for t in T)
    return out


def brute_mesh_distance(P, V, T):
    """Brute force over every triangle with the vectorized kernel (itself checked
    against Ericson in test_closest_point_kernel_matches_ericson)."""
    out = np.empty(len(P))
    A, B, C = V[T[:, 0]], V[T[:, 1]], V[T[:, 2]]
    for i, p in enumerate(P):
        d2, _ = closest_points_on_triangles(np.broadcast_to(p, A.shape), A, B, C)
        out[i] = math.sqrt(d2.min())
    return out


def box_grid_mesh(n=6, half=np.array(BOX) / 2):
    """A watertight-looking mesh of the box surface: an n x n grid on each face, with
    vertices inside the faces.  Returns V, T and for each triangle its face's
    (axis, sign)."""
    V, T, key = [], [], []
    g = np.linspace(-1, 1, n + 1)
    for axis in range(3):
        for sign in (-1.0, 1.0):
            o = [i for i in range(3) if i != axis]
            base = len(V)
            for a in g:
                for b in g:
                    p = np.zeros(3)
                    p[axis] = sign * half[axis]
                    p[o[0]], p[o[1]] = a * half[o[0]], b * half[o[1]]
                    V.append(p)
            for i in range(n):
                for j in range(n):
                    v00 = base + i * (n + 1) + j
                    v01, v10, v11 = v00 + 1, v00 + n + 1, v00 + n + 2
                    T += [(v00, v10, v11), (v00, v11, v01)]
                    key += [(axis, sign)] * 2
    return np.array(V), np.array(T), key


def face_of_box_side(fs: FaceSet, axis: int, sign: float) -> int:
    """FaceSet index of the planar box face at ``axis`` = sign * half, from the faces'
    exact boxes (not from any distance computation)."""
    half = BOX[axis] / 2
    for f in range(fs.n_faces):
        lo, hi = fs.boxes[f]
        if abs(lo[axis] - sign * half) < 1e-6 and abs(hi[axis] - sign * half) < 1e-6:
            return f
    raise AssertionError("face not found")


@pytest.fixture(scope="module")
def sphere():
    s = Sphere(R_SPHERE)
    return s, FaceSet.from_shape(s)


@pytest.fixture(scope="module")
def cylinder():
    s = Cylinder(CYL_R, CYL_H)
    return s, FaceSet.from_shape(s)


@pytest.fixture(scope="module")
def box():
    s = Box(*BOX)
    return s, FaceSet.from_shape(s)


@pytest.fixture(scope="module")
def holed():
    s = Box(20, 20, 10) - Cylinder(4, 10)
    return s, FaceSet.from_shape(s)


# --------------------------------------------------------------------------- FaceSet.distance


@pytest.mark.parametrize(
    "name, oracle", [("sphere", sphere_distance), ("cylinder", cylinder_distance), ("box", box_distance)]
)
def test_distance_matches_analytic(name, oracle, request):
    _, fs = request.getfixturevalue(name)
    rng = np.random.default_rng(7)
    P = np.concatenate(
        [
            rng.uniform(-20, 20, (300, 3)),  # inside and outside
            rng.normal(size=(100, 3)) * 0.01 + rng.uniform(-12, 12, (100, 3)),
        ]
    )
    d, f = fs.distance(P)
    assert np.max(np.abs(d - oracle(P))) < 1e-9
    assert d.shape == (len(P),) and f.shape == (len(P),) and f.dtype == np.int64
    assert np.all((0 <= f) & (f < fs.n_faces))


def test_distance_is_to_the_surface_not_the_solid(sphere, box):
    """The solid trap: a point inside a solid is at its distance from the boundary."""
    _, fs = sphere
    d, _ = fs.distance(np.array([[0.0, 0.0, 0.0], [1.0, 2.0, 3.0]]))
    assert d[0] == pytest.approx(R_SPHERE, abs=1e-9)
    assert d[1] == pytest.approx(R_SPHERE - math.sqrt(14.0), abs=1e-9)
    _, fb = box
    d, f = fb.distance(np.array([[0.0, 0.0, 14.0]]))
    assert d[0] == pytest.approx(1.0, abs=1e-12)
    assert f[0] == face_of_box_side(fb, 2, 1.0)


def test_distance_respects_trims(holed):
    """Points above the hole of a holed plate: the untrimmed plane would say 0.5, the
    trimmed top face says the distance to the hole's rim (or the hole's wall)."""
    _, fs = holed
    # top face at z = 5, hole radius 4 through the plate; a point over the hole centre
    d, _ = fs.distance(np.array([[0.0, 0.0, 5.5], [1.0, 0.0, 5.0]]))
    assert d[0] == pytest.approx(math.hypot(4.0, 0.5), abs=1e-9)
    assert d[1] == pytest.approx(3.0, abs=1e-9)  # to the hole's cylindrical wall


def test_distance_matches_occ_reference_on_trimmed_faces(holed, cylinder):
    """Fast path (extrema + trim classification + edges, box-culled) against
    BRepExtrema_DistShapeShape to every face."""
    rng = np.random.default_rng(3)
    for _, fs in (holed, cylinder):
        S, _, _ = fs.sample(1.5)
        P = np.concatenate(
            [S[rng.choice(len(S), 40)] + rng.normal(size=(40, 3)) * 0.3, rng.uniform(-15, 15, (40, 3))]
        )
        d, f = fs.distance(P)
        dr, fr = fs.distance_reference(P)
        assert np.max(np.abs(d - dr)) < 1e-7
        # the reported face really is at that distance
        for i in range(0, len(P), 7):
            assert fs.face_distance(P[i : i + 1], int(f[i]))[0] == pytest.approx(d[i], abs=1e-7)


def test_distance_on_a_step_model_matches_reference():
    """A 99-face STEP model (planes, cylinders, cones, surfaces of revolution, B-splines)
    against the unculled OCC reference, at mesh vertices, triangle centroids and points
    near the faces (points on symmetry rows of periodic faces once broke the uv
    classifier's ray casting)."""
    read = pytest.importorskip("ratess.occ.read")
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "shared/corpus/occt/bug32596_abc_0_13.step"
    if not path.exists():
        pytest.skip("corpus not present")
    doc = read.load(path)
    fs = FaceSet.from_shape(doc.parts[0].shape)
    assert fs.n_faces == 99
    tri = occ_triangulation(fs.faces, 0.05)
    rng = np.random.default_rng(0)
    P = np.concatenate(
        [
            tri.vertices[rng.choice(len(tri.vertices), 15)],
            tri.vertices[tri.triangles[rng.choice(len(tri.triangles), 15)]].mean(axis=1),
            np.array([[-4.32779108432028, 49.76335758246286, 7.328641743573147e-12]]),
        ]
    )
    d, _ = fs.distance(P)
    dr, _ = fs.distance_reference(P)
    assert np.max(np.abs(d - dr)) < 1e-7


def test_distance_on_strongly_rational_bspline(samples_dir):
    """The top face of samples/freeform.step (rational B-spline, weights 0.1 to 3):
    OCC's sampled-grid Extrema alone (and BRepExtrema_DistShapeShape) returned 1.27 for
    this point; a brute-force search over a shrinking uv window around the nearest of
    many samples finds a surface point within 1e-3, which bounds the true distance."""
    read = pytest.importorskip("ratess.occ.read")
    doc = read.load(samples_dir / "freeform.step")
    fs = FaceSet.from_shape(doc.parts[0].shape)
    q = np.array([[11.11984574, 1.0846412, 12.14521307]])
    d, f = fs.distance(q)
    # independent upper bound: surface points evaluated on uv grids
    S, fi, uv = fs.sample(0.3)
    k = int(np.argmin(np.linalg.norm(S - q, axis=1)))
    fd = fs._faces[int(fi[k])]
    u, v = uv[k]
    bound = np.inf
    for w in (0.1, 0.04, 0.016, 0.006, 0.0025, 0.001, 0.0004, 0.00015):
        us = np.clip(np.linspace(u - w, u + w, 61), fd.uv[0], fd.uv[1])
        vs = np.clip(np.linspace(v - w, v + w, 61), fd.uv[2], fd.uv[3])
        G = np.array([[fd.value(a, b) for b in vs] for a in us])
        D = np.linalg.norm(G - q[0], axis=2)
        i, j = np.unravel_index(np.argmin(D), D.shape)
        u, v, bound = us[i], vs[j], min(bound, float(D[i, j]))
    assert fd.classify(np.array([[u, v]]))[0]
    assert bound < 1e-3
    assert d[0] <= bound + 1e-12


def test_occ_failures_fall_back_and_are_counted(box, monkeypatch):
    """A face whose Extrema machinery fails is measured by BRepExtrema_DistShapeShape
    instead (counted), never a crash and never a silent 0."""
    shape, _ = box
    fs = FaceSet.from_shape(shape)
    for fd in fs._faces:
        monkeypatch.setattr(fd, "extps", lambda: None)
        monkeypatch.setattr(fd, "extps_min", lambda: None)
    P = np.array([[0.0, 0.0, 14.0], [6.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    d, _ = fs.distance(P)
    assert np.allclose(d, box_distance(P), atol=1e-9)
    assert fs.stats["dss_fallback"] > 0


# --------------------------------------------------------------------------- FaceSet.sample


def test_sample_on_every_face_inside_trim(holed):
    _, fs = holed
    S, fi, uv = fs.sample(0.5)
    assert S.shape == (len(fi), 3) and uv.shape == (len(fi), 2)
    counts = np.bincount(fi, minlength=fs.n_faces)
    assert np.all(counts >= 4)
    d, _ = fs.distance(S)
    assert d.max() < 1e-7  # every sample lies on the faces
    # none in the hole: on the top/bottom planes, nothing strictly inside radius 4
    flat = np.abs(np.abs(S[:, 2]) - 5.0) < 1e-9
    assert np.all(np.hypot(S[flat, 0], S[flat, 1]) >= 4.0 - 1e-9)
    # interior samples, not only edge points: plenty strictly inside the top face
    top = flat & (S[:, 2] > 0)
    inner = top & (np.hypot(S[:, 0], S[:, 1]) > 4.2) & (np.max(np.abs(S[:, :2]), axis=1) < 9.8)
    assert inner.sum() > 500


def test_sample_count_and_tiny_faces():
    tiny = Box(10, 10, 10) + Box(0.01, 0.01, 0.01).translate((5.0, 0.0, 0.0))
    fs = FaceSet.from_shape(tiny)
    S, fi, _ = fs.sample(count=3000)
    assert np.all(np.bincount(fi, minlength=fs.n_faces) >= 4)
    assert 1500 < len(S) < 9000
    with pytest.raises(InvalidInputError):
        fs.sample()
    with pytest.raises(InvalidInputError):
        fs.sample(0.1, count=10)
    with pytest.raises(InvalidInputError):
        fs.sample(-1.0)


def test_faceset_input_validation(box):
    with pytest.raises(InvalidInputError):
        FaceSet([])
    with pytest.raises(InvalidInputError):
        FaceSet.from_shape("not a shape")
    _, fs = box
    for bad in (np.zeros((3, 2)), np.array([[np.nan, 0, 0]]), "x"):
        with pytest.raises(InvalidInputError):
            fs.distance(bad)
    with pytest.raises(InvalidInputError):
        occ_triangulation(box[0], -1.0)


# --------------------------------------------------------------------------- point-triangle


finite = st.floats(-10, 10, allow_nan=False, allow_infinity=False)
vec = st.tuples(finite, finite, finite)


@given(p=vec, a=vec, b=vec, c=vec, degenerate=st.sampled_from([None, "ab", "abc", "collinear"]))
def test_closest_point_kernel_matches_ericson(p, a, b, c, degenerate):
    a, b, c = np.array(a), np.array(b), np.array(c)
    if degenerate == "ab":
        b = a.copy()
    elif degenerate == "abc":
        b, c = a.copy(), a.copy()
    elif degenerate == "collinear":
        c = a + 0.3 * (b - a)
    p = np.array(p)
    d2, q = closest_points_on_triangles(p[None], a[None], b[None], c[None])
    ref = ericson_closest(p, a, b, c)
    assert math.sqrt(d2[0]) == pytest.approx(np.linalg.norm(p - ref), abs=1e-9)
    assert np.linalg.norm(q[0] - p) == pytest.approx(math.sqrt(d2[0]), abs=1e-9)


@pytest.mark.parametrize("backend", ["numpy"] + (["igl"] if HAVE_IGL else []))
def test_triangle_index_matches_brute_force(backend):
    rng = np.random.default_rng(5)
    V = rng.uniform(-5, 5, (60, 3))
    T = rng.integers(0, 60, (80, 3))
    P = rng.uniform(-8, 8, (150, 3))
    d, t, q = TriangleIndex(V, T, backend=backend).query(P)
    ref = ericson_mesh_distance(P, V, T)
    assert np.max(np.abs(d - ref)) < 1e-9
    # the reported triangle and point are consistent with the distance
    d2, _ = closest_points_on_triangles(P, V[T[t, 0]], V[T[t, 1]], V[T[t, 2]])
    assert np.allclose(np.sqrt(d2), d, atol=1e-9)
    assert np.allclose(np.linalg.norm(q - P, axis=1), d, atol=1e-9)


@pytest.mark.parametrize("backend", ["numpy"] + (["igl"] if HAVE_IGL else []))
def test_triangle_index_few_huge_triangles(backend):
    """A few huge triangles among many small ones: bounded memory, exact answers
    (trimesh's closest_point can run out of memory here)."""
    rng = np.random.default_rng(1)
    huge = np.array([[-1e4, -1e4, 0.0], [1e4, -1e4, 0.0], [0.0, 1e4, 0.0], [0.0, 0.0, 1e4]])
    # many small triangles: a bumpy 50 x 50 grid patch above the huge ones
    g = np.linspace(-5, 5, 51)
    X, Y = np.meshgrid(g, g, indexing="ij")
    grid = np.stack([X.ravel(), Y.ravel(), 5 + 0.3 * np.sin(X.ravel() * Y.ravel())], axis=1)
    quads = np.array([(i * 51 + j, (i + 1) * 51 + j, (i + 1) * 51 + j + 1, i * 51 + j + 1) for i in range(50) for j in range(50)])
    small_T = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
    V = np.concatenate([huge, grid])
    T = np.concatenate([np.array([[0, 1, 2], [0, 1, 3], [1, 2, 3]]), 4 + small_T])
    P = rng.uniform(-50, 50, (8000, 3))
    d, _, _ = TriangleIndex(V, T, backend=backend).query(P)
    sel = rng.choice(len(P), 200, replace=False)
    assert np.max(np.abs(d[sel] - brute_mesh_distance(P[sel], V, T))) < 1e-9


def test_triangle_index_validation():
    V = np.zeros((3, 3))
    for bad_T in (np.array([[0, 1, 3]]), np.array([[0, 1]]), np.zeros((0, 3), int), np.array([[0.5, 1, 2]])):
        with pytest.raises(InvalidInputError):
            TriangleIndex(V, bad_T)
    with pytest.raises(InvalidInputError):
        TriangleIndex(np.array([[np.inf, 0, 0], [0, 0, 0], [1, 0, 0]]), np.array([[0, 1, 2]]))
    with pytest.raises(InvalidInputError):
        TriangleIndex(np.eye(3), np.array([[0, 1, 2]]), backend="nope")


# --------------------------------------------------------------------------- mesh samples


def test_mesh_sample_points_cover_triangles():
    rng = np.random.default_rng(2)
    V = rng.uniform(-1, 1, (30, 3))
    T = rng.integers(0, 30, (40, 3))
    P, owner, gap = mesh_sample_points(V, T, scale=0.01, max_subdiv=6)
    # every sample lies on its owner triangle
    d2, _ = closest_points_on_triangles(P, V[T[owner, 0]], V[T[owner, 1]], V[T[owner, 2]])
    assert np.sqrt(d2).max() < 1e-12
    # vertices, edge midpoints and centroids are all there
    need = np.concatenate([V[np.unique(T)], (V[T[:, 0]] + V[T[:, 1]]) / 2, V[T].mean(axis=1)])
    from scipy.spatial import cKDTree

    assert cKDTree(P).query(need)[0].max() < 1e-12
    # the Lipschitz gap: random points of each triangle are within gap of a sample
    w = rng.dirichlet([1, 1, 1], size=(len(T), 20))
    X = np.einsum("tkw,twd->tkd", w, V[T]).reshape(-1, 3)
    assert cKDTree(P).query(X)[0].max() <= gap + 1e-12
    # more points for bigger triangles relative to scale
    P2, _, _ = mesh_sample_points(V, T, scale=10.0, max_subdiv=6)
    assert len(P2) < len(P)


# --------------------------------------------------------------------------- measure


@pytest.mark.parametrize(
    "name, oracle, defl",
    [("sphere", sphere_distance, 0.02), ("cylinder", cylinder_distance, 0.02), ("box", box_distance, 0.02)],
)
def test_fine_brepmesh_small_both_ways(name, oracle, defl, request):
    shape, fs = request.getfixturevalue(name)
    tol = 0.05
    tri = occ_triangulation(shape, defl)
    dev = measure(fs, tri.vertices, tri.triangles, tol=tol, fast=False)
    assert dev.screened == 0 and dev.measured_exactly == dev.n_mesh_points
    assert dev.mesh_to_brep_max_exact
    # the fast path (upper bounds for every point, exact queries on the worst) finds the
    # same maximum with far fewer exact queries
    fdev = measure(fs, tri.vertices, tri.triangles, tol=tol, exact_all=0, top_k=100)
    assert fdev.mesh_to_brep_max_exact and fdev.screened == 0
    assert fdev.fast_measured > 0 and fdev.measured_exactly + fdev.fast_measured == dev.n_mesh_points
    assert fdev.mesh_to_brep_max == pytest.approx(dev.mesh_to_brep_max, abs=1e-9)
    assert fdev.mesh_to_brep_p99 >= dev.mesh_to_brep_p99 - 1e-9
    assert fdev.brep_to_mesh_max == dev.brep_to_mesh_max
    assert dev.within(tol)
    # mesh -> B-rep equals the analytic maximum over the same sample points
    Pm, _, _ = mesh_sample_points(tri.vertices, tri.triangles, tol, 4)
    assert dev.mesh_to_brep_max == pytest.approx(float(oracle(Pm).max()), abs=1e-9)
    if name == "box":
        assert dev.max() < 1e-9
    else:
        # ~ the deflection BRepMesh was asked for (measured: 0.76 for the sphere,
        # 0.49 for the cylinder, whose rims BRepMesh samples finer)
        assert 0.3 * defl < dev.mesh_to_brep_max < 1.5 * defl
        assert 0.3 * defl < dev.brep_to_mesh_max < 1.5 * defl
    assert dev.mesh_to_brep_p99 <= dev.mesh_to_brep_max
    assert dev.brep_to_mesh_p99 <= dev.brep_to_mesh_max
    assert set(dev.per_face_max) == set(range(fs.n_faces))
    assert max(dev.per_face_max.values()) == pytest.approx(dev.max())


def test_coarse_brepmesh_is_reported_above_tol(sphere):
    shape, fs = sphere
    tol = 0.01
    tri = occ_triangulation(shape, 10 * tol)
    dev = measure(fs, tri.vertices, tri.triangles, tol=tol)
    assert dev.mesh_to_brep_max > tol and dev.brep_to_mesh_max > tol
    assert not dev.within(tol)
    assert dev.faces_over(tol) == [0]


def test_one_vertex_moved_is_caught_with_its_face(box):
    _, fs = box
    tol = 0.01
    V, T, key = box_grid_mesh(6)
    clean = measure(fs, V, T, tol=tol)
    assert clean.max() < 1e-9
    # move an interior vertex of the +y face outwards by 3 tol
    half = np.array(BOX) / 2
    target = np.array([0.0, half[1], 0.0])
    i = int(np.argmin(np.linalg.norm(V - target, axis=1)))
    assert np.linalg.norm(V[i] - target) < 1e-9
    V2 = V.copy()
    V2[i, 1] += 3 * tol
    dev = measure(fs, V2, T, tol=tol)
    face = face_of_box_side(fs, 1, 1.0)
    assert dev.mesh_to_brep_max == pytest.approx(3 * tol, abs=1e-9)
    assert dev.mesh_to_brep_worst_face == face
    assert np.allclose(dev.mesh_to_brep_worst_point, V2[i])
    assert dev.faces_over(tol) == [face]
    assert not dev.within(tol) and dev.within(4 * tol)


def test_shrunk_sphere_fails_the_solid_trap(sphere):
    """A sphere mesh pushed 2 % inwards lies inside the solid: distance-to-solid would
    call it perfect; distance to the faces must not."""
    shape, fs = sphere
    tol = 0.05
    tri = occ_triangulation(shape, 0.02)
    dev = measure(fs, 0.98 * tri.vertices, tri.triangles, tol=tol)
    assert dev.mesh_to_brep_max > 0.02 * R_SPHERE * 0.99
    assert dev.brep_to_mesh_max > 0.02 * R_SPHERE * 0.99
    assert not dev.within(tol)


def test_mesh_of_another_model_is_far(sphere, box):
    shape, _ = sphere
    _, fb = box
    tri = occ_triangulation(shape, 0.05)
    dev = measure(fb, tri.vertices, tri.triangles, tol=0.05)
    assert dev.mesh_to_brep_max > 4.0  # the sphere pokes out of the 10-wide box by 5
    assert dev.brep_to_mesh_max > 4.0


def test_half_the_faces_missing_fails_brep_to_mesh(box):
    _, fs = box
    tol = 0.01
    V, T, key = box_grid_mesh(4)
    keep = np.array([k[1] > 0 for k in key])  # only the three + faces
    dev = measure(fs, V, T[keep], tol=tol)
    assert dev.mesh_to_brep_max < 1e-9  # what is there is on the faces
    assert dev.brep_to_mesh_max > 5.0
    missing = {face_of_box_side(fs, a, -1.0) for a in range(3)}
    assert set(dev.faces_over(tol)) == missing
    assert dev.brep_to_mesh_worst_face in missing


def test_measure_matches_naive_reference(holed):
    """Fast measure (culled OCC queries, indexed point-triangle distances) against the
    naive one: every mesh sample by BRepExtrema_DistShapeShape to every face, every B-rep
    sample by brute-force Ericson over every triangle."""
    shape, fs = holed
    tol = 1.0
    tri = occ_triangulation(shape, 0.5)
    dev = measure(fs, tri.vertices, tri.triangles, tol=tol, spacing=2.0, max_subdiv=2)
    Pm, _, _ = mesh_sample_points(tri.vertices, tri.triangles, tol, 2)
    dm, _ = fs.distance_reference(Pm)
    S, _, _ = fs.sample(2.0)
    ds = brute_mesh_distance(S, tri.vertices, tri.triangles)
    assert dev.mesh_to_brep_max == pytest.approx(dm.max(), abs=1e-7)
    assert dev.mesh_to_brep_p99 == pytest.approx(np.quantile(dm, 0.99), abs=1e-7)
    assert dev.brep_to_mesh_max == pytest.approx(ds.max(), abs=1e-9)
    assert dev.brep_to_mesh_p99 == pytest.approx(np.quantile(ds, 0.99), abs=1e-9)


def test_screened_measure_agrees_with_all_exact(sphere):
    """With a small exact budget the screened path must find the same (exact) maximum,
    and its p99 can only be higher."""
    shape, fs = sphere
    tol = 0.05
    tri = occ_triangulation(shape, 0.03)
    full = measure(fs, tri.vertices, tri.triangles, tol=tol)
    scr = measure(fs, tri.vertices, tri.triangles, tol=tol, exact_budget=3000, top_k=200, fast=False)
    assert scr.screened > 0 and scr.measured_exactly <= 3000
    assert scr.measured_exactly + scr.screened == scr.n_mesh_points == full.n_mesh_points
    assert scr.screening_margin is not None
    if scr.mesh_to_brep_max_exact:
        assert scr.mesh_to_brep_max == pytest.approx(full.mesh_to_brep_max, abs=1e-12)
    else:
        assert scr.mesh_to_brep_max >= full.mesh_to_brep_max - 1e-12
    assert scr.mesh_to_brep_p99 >= full.mesh_to_brep_p99 - 1e-12
    assert scr.mesh_to_brep_bound >= full.mesh_to_brep_max - 1e-12
    assert scr.brep_to_mesh_max == pytest.approx(full.brep_to_mesh_max)


def test_screening_catches_a_bump_the_reference_mesh_cannot_see(sphere):
    """A bump is found exactly even when most points are only screened."""
    shape, fs = sphere
    tol = 0.05
    tri = occ_triangulation(shape, 0.03)
    V = tri.vertices.copy()
    i = len(V) // 2
    V[i] *= 1 + 0.2 / R_SPHERE  # one vertex 0.2 outwards
    dev = measure(fs, V, tri.triangles, tol=tol, exact_budget=3000, top_k=200, fast=False)
    assert dev.screened > 0
    assert dev.mesh_to_brep_max_exact
    assert dev.mesh_to_brep_max == pytest.approx(abs(np.linalg.norm(V[i]) - R_SPHERE), abs=1e-9)
    assert np.allclose(dev.mesh_to_brep_worst_point, V[i])
    # the fast path finds it too, exactly, with a few hundred exact queries
    fdev = measure(fs, V, tri.triangles, tol=tol, exact_all=0, top_k=200)
    assert fdev.mesh_to_brep_max_exact and fdev.fast_measured > 0 and fdev.measured_exactly < 5000
    assert fdev.mesh_to_brep_max == pytest.approx(abs(np.linalg.norm(V[i]) - R_SPHERE), abs=1e-9)
    assert np.allclose(fdev.mesh_to_brep_worst_point, V[i])


class _LyingFaceSet:
    """A FaceSet-like wrapper whose distance oracle overstates every 10th answer."""

    def __init__(self, fs):
        self.fs = fs
        self.n_faces = fs.n_faces

    def sample(self, spacing):
        return self.fs.sample(spacing)

    def distance(self, P):
        d, f = self.fs.distance(P)
        d = d.copy()
        d[::10] += 1.0
        return d, f


def test_wrong_oracle_answers_are_caught(box):
    _, fs = box
    V, T, _ = box_grid_mesh(4)
    dev = measure(_LyingFaceSet(fs), V, T, tol=0.01)
    assert dev.oracle_inconsistencies > 0
    assert dev.mesh_to_brep_max < 0.6  # replaced by the distance to a B-rep sample
    honest = measure(fs, V, T, tol=0.01)
    assert honest.oracle_inconsistencies == 0


def test_measure_accepts_shapes_and_face_lists(box):
    shape, fs = box
    V, T, _ = box_grid_mesh(2)
    a = measure(shape, V, T, tol=0.1)
    b = measure(fs.faces, V, T, tol=0.1)
    assert a.max() < 1e-9 and b.max() < 1e-9


def test_face_ids_relabel_faces(box):
    _, fs = box
    tol = 0.01
    V, T, key = box_grid_mesh(4)
    keep = np.array([k[1] > 0 for k in key])
    ids = [100 + 3 * f for f in range(fs.n_faces)]
    dev = measure(fs, V, T[keep], tol=tol, face_ids=ids)
    assert set(dev.per_face_max) == set(ids)
    assert set(dev.faces_over(tol)) == {100 + 3 * face_of_box_side(fs, a, -1.0) for a in range(3)}
    with pytest.raises(InvalidInputError):
        measure(fs, V, T, face_ids=[0] * fs.n_faces)


def test_measure_validation(box):
    _, fs = box
    V, T, _ = box_grid_mesh(2)
    with pytest.raises(InvalidInputError):
        measure(fs, V, T, tol=-1.0)
    with pytest.raises(InvalidInputError):
        measure(fs, V, T + len(V))
    with pytest.raises(InvalidInputError):
        measure(fs, V[:, :2], T)
    with pytest.raises(InvalidInputError):
        measure(fs, V, T, exact_budget=0)
    dev = measure(fs, V, T)
    with pytest.raises(InvalidInputError):
        dev.within(0.0)


def test_deviation_to_dict_is_json(box):
    _, fs = box
    V, T, _ = box_grid_mesh(2)
    dev = measure(fs, V, T, tol=0.1)
    assert isinstance(dev, Deviation)
    d = json.loads(json.dumps(dev.to_dict()))
    assert d["max"] == dev.max()
    assert len(d["mesh_to_brep_worst_point"]) == 3
    assert set(d["per_face_max"]) == {str(f) for f in range(fs.n_faces)}


# --------------------------------------------------------------------------- fast path

from scipy.spatial import cKDTree  # noqa: E402

from ratess import bezier  # noqa: E402
from ratess.occ.distance import BezierPatches, HermiteGrid  # noqa: E402

_coef = st.floats(-2.0, 2.0, allow_nan=False, allow_infinity=False)


def _bicubic(C):
    """A polynomial surface x_k(u, v) = sum C[k, i, j] u^i v^j (C (3, 4, 4)) and its
    partials, the naive way."""

    def f(u, v):
        pu = np.stack([u**i for i in range(4)], axis=-1)
        pv = np.stack([v**j for j in range(4)], axis=-1)
        dpu = np.stack([i * u ** max(i - 1, 0) for i in range(4)], axis=-1)
        dpv = np.stack([j * v ** max(j - 1, 0) for j in range(4)], axis=-1)
        X = np.einsum("kij,ni,nj->nk", C, pu, pv)
        Xu = np.einsum("kij,ni,nj->nk", C, dpu, pv)
        Xv = np.einsum("kij,ni,nj->nk", C, pu, dpv)
        Xuv = np.einsum("kij,ni,nj->nk", C, dpu, dpv)
        return X, Xu, Xv, Xuv

    return f


@settings(max_examples=30)
@given(
    C=st.lists(_coef, min_size=48, max_size=48),
    cuts=st.lists(st.floats(0.05, 0.95), min_size=0, max_size=4),
    q=st.lists(st.tuples(st.floats(0.0, 1.0), st.floats(0.0, 1.0)), min_size=1, max_size=20),
)
def test_hermite_grid_is_exact_on_bicubic_polynomials(C, cuts, q):
    """Cell nets from corner points, tangents and twists reproduce a bicubic polynomial
    exactly (values and first partials), on any non-uniform grid."""
    C = np.array(C).reshape(3, 4, 4)
    f = _bicubic(C)
    uu = np.unique(np.concatenate([[0.0, 1.0], np.round(cuts, 6)]))
    vv = np.unique(np.concatenate([[0.0, 1.0], 1.0 - np.round(cuts, 6)]))
    U, W = np.meshgrid(uu, vv, indexing="ij")
    X, Xu, Xv, Xuv = (a.reshape(len(uu), len(vv), 3) for a in f(U.ravel(), W.ravel()))
    g = HermiteGrid(uu, vv, X, Xu, Xv, Xuv)
    q = np.array(q)
    Y, Yu, Yv = g.evaluate(q)
    Z, Zu, Zv, _ = f(q[:, 0], q[:, 1])
    assert np.allclose(Y, Z, atol=1e-9) and np.allclose(Yu, Zu, atol=1e-8) and np.allclose(Yv, Zv, atol=1e-8)


@settings(max_examples=30)
@given(
    data=st.data(),
    deg=st.tuples(st.integers(1, 4), st.integers(1, 4)),
    spans=st.tuples(st.integers(1, 3), st.integers(1, 3)),
)
def test_bezier_patches_match_the_bezier_module(data, deg, spans):
    """BezierPatches.evaluate (gathered nets, one patch per point) against
    ratess.bezier.surface_derivs patch by patch (the naive reference)."""
    (n, m), (a, b) = deg, spans
    k = a * b * (n + 1) * (m + 1)
    xyz = np.array(data.draw(st.lists(_coef, min_size=3 * k, max_size=3 * k))).reshape(a, b, n + 1, m + 1, 3)
    w = np.array(data.draw(st.lists(st.floats(0.3, 3.0), min_size=k, max_size=k))).reshape(a, b, n + 1, m + 1, 1)
    nets = np.concatenate([xyz * w, w], axis=-1)
    uk = np.cumsum([0.0] + [1.0 + i for i in range(a)])
    vk = np.cumsum([0.0] + [0.5 + 0.25 * j for j in range(b)])
    bp = BezierPatches(nets, uk, vk)
    q = np.array(data.draw(st.lists(st.tuples(st.floats(0, 1), st.floats(0, 1)), min_size=1, max_size=10)))
    uv = np.stack([uk[0] + q[:, 0] * (uk[-1] - uk[0]), vk[0] + q[:, 1] * (vk[-1] - vk[0])], axis=1)
    X, Xu, Xv = bp.evaluate(uv)
    for t, (u, v) in enumerate(uv):
        i = min(int(np.searchsorted(uk, u, side="right") - 1), a - 1)
        j = min(int(np.searchsorted(vk, v, side="right") - 1), b - 1)
        hu, hv = uk[i + 1] - uk[i], vk[j + 1] - vk[j]
        D = bezier.surface_derivs(nets[i, j], np.array([(u - uk[i]) / hu]), np.array([(v - vk[j]) / hv]))
        assert np.allclose(X[t], D[0, 0], atol=1e-9)
        assert np.allclose(Xu[t], D[1, 0] / hu, atol=1e-7)
        assert np.allclose(Xv[t], D[2, 0] / hv, atol=1e-7)


def test_gauss_newton_finds_the_foot_like_brute_force():
    """Projection onto a curved bicubic patch against the minimum over a dense grid
    (the naive reference): never below it by more than the grid can resolve, and at
    most a hair above."""
    rng = np.random.default_rng(7)
    C = np.zeros((3, 4, 4))
    C[0, 1, 0] = C[1, 0, 1] = 10.0  # x = 10 u, y = 10 v
    C[2, 2, 0], C[2, 0, 2], C[2, 1, 1], C[2, 3, 0] = 3.0, -2.0, 1.0, 1.5
    f = _bicubic(C)
    uu = np.linspace(0, 1, 5)
    U, W = np.meshgrid(uu, uu, indexing="ij")
    X, Xu, Xv, Xuv = (a.reshape(5, 5, 3) for a in f(U.ravel(), W.ravel()))
    g = HermiteGrid(uu, uu, X, Xu, Xv, Xuv)
    s = np.linspace(0, 1, 801)
    A, B = np.meshgrid(s, s, indexing="ij")
    dense, _, _, _ = f(A.ravel(), B.ravel())
    tree = cKDTree(dense)
    base, _, _, _ = f(rng.uniform(0.1, 0.9, 300), rng.uniform(0.1, 0.9, 300))
    P = base + rng.normal(scale=0.3, size=base.shape)
    uv, d2 = g.project(P)
    brute, _ = tree.query(P)
    d = np.sqrt(d2)
    Y, _, _ = g.evaluate(uv)
    assert np.allclose(np.linalg.norm(Y - P, axis=1), d, atol=1e-12)
    assert np.all(d <= brute + 1e-9)
    assert np.all(d >= brute - 0.02)  # grid spacing 0.0125 u -> at most ~0.01 in 3D


@pytest.mark.parametrize(
    "name, oracle", [("sphere", sphere_distance), ("cylinder", cylinder_distance), ("box", box_distance)]
)
def test_fast_distance_is_a_tight_upper_bound(name, oracle, request):
    """Points near and far from the surface: the fast value is never below the analytic
    distance (it is the distance to an actual face point) and at most 1e-6 above it."""
    shape, fs = request.getfixturevalue(name)
    rng = np.random.default_rng(3)
    tri = occ_triangulation(shape, 0.05)
    P = np.concatenate([tri.vertices + rng.normal(scale=0.05, size=tri.vertices.shape),
                        rng.uniform(-12, 12, size=(300, 3))])
    d, _ = fs.fast_distance(P, eps=1e-5)
    ref = oracle(P)
    assert np.all(d >= ref - 1e-9)
    near = ref < 1.0  # far points may keep a looser bound; near ones must be tight
    assert np.max(d[near] - ref[near]) < 1e-6
    assert np.median(d - ref) < 1e-9


def test_fast_distance_on_the_freeform_sample_matches_occ(samples_dir):
    """The strongly rational B-spline faces of samples/freeform.step (Bézier patches
    path): fast values against the OCC path, never more than 1e-9 below a value OCC can
    confirm on the face (both are distances to face points) and within 1e-6 above."""
    from ratess.occ.read import load
    from ratess.occ.topology import extract

    ext = extract(load(str(samples_dir / "freeform.step")))
    fs = FaceSet(ext.original_faces)
    tri = occ_triangulation(fs.faces, 0.5)
    rng = np.random.default_rng(5)
    P = tri.vertices[rng.choice(len(tri.vertices), 400, replace=False)]
    P = P + rng.normal(scale=0.2, size=P.shape)
    d, _ = fs.fast_distance(P, eps=1e-4)
    e, _ = fs.distance(P)
    assert any(type(fs._faces[f].fast_grid(1e-4)).__name__ == "BezierPatches" for f in range(fs.n_faces))
    assert np.max(d - e) < 1e-6
    # where the fast value is lower, it is a real distance to the face (OCC missed that foot)
    lower = np.nonzero(d < e - 1e-9)[0]
    for i in lower[:5]:
        r, _ = fs.distance_reference(P[i : i + 1])
        assert d[i] >= r[0] - 1e-7


@pytest.mark.parametrize("case", ["shrunk", "moved", "other"])
def test_traps_caught_by_the_fast_path_alone(case, sphere, box):
    """The traps with exact queries only for the top-ranked points (exact_all=0)."""
    if case == "shrunk":
        shape, fs = sphere
        tri = occ_triangulation(shape, 0.02)
        dev = measure(fs, 0.98 * tri.vertices, tri.triangles, tol=0.05, exact_all=0, top_k=50)
        assert dev.fast_measured > 0
        assert dev.mesh_to_brep_max > 0.02 * R_SPHERE * 0.99 and not dev.within(0.05)
    elif case == "moved":
        _, fs = box
        V, T, _ = box_grid_mesh(6)
        half = np.array(BOX) / 2
        i = int(np.argmin(np.linalg.norm(V - np.array([0.0, half[1], 0.0]), axis=1)))
        V2 = V.copy()
        V2[i, 1] += 0.03
        dev = measure(fs, V2, T, tol=0.01, exact_all=0, top_k=10)
        assert dev.fast_measured > 0
        assert dev.mesh_to_brep_max == pytest.approx(0.03, abs=1e-9)
        assert np.allclose(dev.mesh_to_brep_worst_point, V2[i])
        assert dev.faces_over(0.01) == [face_of_box_side(fs, 1, 1.0)]
    else:
        shape, _ = sphere
        _, fb = box
        tri = occ_triangulation(shape, 0.05)
        dev = measure(fb, tri.vertices, tri.triangles, tol=0.05, exact_all=0, top_k=50)
        assert dev.fast_measured > 0
        assert dev.mesh_to_brep_max > 4.0 and dev.brep_to_mesh_max > 4.0
