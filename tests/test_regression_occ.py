"""Regression against OpenCASCADE's own mesher (BRepMesh) and its exact B-rep properties.

For each model: ratess at ``tol = 1e-2`` of the bounding-box diagonal, and BRepMesh at
deflection ``tol`` (angular 0.5).  Asserted for ratess: the verified deviation is within
``tol`` both ways, the mesh is watertight where the B-rep is a closed solid, and
``|volume error| <= tol * area``.  BRepMesh's figures (deviation, watertightness,
area/volume errors, triangle counts) are recorded (``record_property`` and printed),
never asserted: they describe the baseline, not a contract.

Also here: ``ratess.occ.brepmesh`` itself (joining faces along edges against a naive
coordinate merge, the caller's shape left untouched, the deflection search).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

pytestmark = pytest.mark.occ

REL_TOL = 1e-2

# (location, file, closed solid?) -- closedness from the sample scripts / corpus MANIFEST
CASES = [
    ("samples", "sphere.step", True, False),
    ("samples", "torus.step", True, False),
    ("samples", "bracket.step", True, False),
    ("samples", "assembly.step", True, False),
    ("samples", "freeform.step", True, True),
    ("samples", "vase.step", True, True),
    ("corpus", "occt/bug24283_spheres.stp", True, False),
    ("corpus", "occt/bug28414_bug_toroidal_surface.stp", False, False),
    ("corpus", "occt/bug25169_box-openshell.stp", False, False),
    ("corpus", "occt/bug28366_fuselage.stp", False, False),
    ("corpus", "asitus/ubend2.stp", False, False),
    ("corpus", "asitus/bolt-colored-faces.stp", True, False),
]


def _params():
    out = []
    for where, name, closed, slow in CASES:
        marks = [pytest.mark.slow] if slow else []
        out.append(pytest.param(where, name, closed, id=name.split("/")[-1], marks=marks))
    return out


def mesh_area(V, T) -> float:
    """Total area of triangles ``T`` (F, 3) over ``V`` (V, 3)."""
    A, B, C = V[T[:, 0]], V[T[:, 1]], V[T[:, 2]]
    return float(np.linalg.norm(np.cross(B - A, C - A), axis=1).sum() / 2)


def mesh_volume(V, T) -> float:
    """Signed volume enclosed by the triangles (divergence theorem)."""
    A, B, C = V[T[:, 0]], V[T[:, 1]], V[T[:, 2]]
    return float(np.einsum("ij,ij->i", A, np.cross(B, C)).sum() / 6)


def naive_area_volume(V, T) -> tuple[float, float]:
    a = v = 0.0
    for i, j, k in T:
        p, q, r = V[i], V[j], V[k]
        a += 0.5 * math.sqrt(sum(x * x for x in np.cross(q - p, r - p)))
        v += float(np.dot(p, np.cross(q, r))) / 6
    return a, v


def is_watertight(T) -> bool:
    """Every undirected edge used by exactly two triangles, once each way."""
    d = np.concatenate([T[:, [0, 1]], T[:, [1, 2]], T[:, [2, 0]]])
    _, cnt = np.unique(np.sort(d, axis=1), axis=0, return_counts=True)
    _, dcnt = np.unique(d, axis=0, return_counts=True)
    return bool(len(T) and np.all(cnt == 2) and np.all(dcnt == 1))


def test_area_volume_kernels_match_naive():
    rng = np.random.default_rng(3)
    V = rng.normal(size=(20, 3))
    T = rng.integers(0, 20, size=(40, 3))
    a, v = naive_area_volume(V, T)
    assert mesh_area(V, T) == pytest.approx(a, rel=1e-12)
    assert mesh_volume(V, T) == pytest.approx(v, rel=1e-10, abs=1e-12)


def test_watertight_kernel_on_a_tetrahedron():
    T = np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]])
    assert is_watertight(T)
    assert not is_watertight(T[:3])
    flipped = T.copy()
    flipped[0] = flipped[0, [0, 2, 1]]
    assert not is_watertight(flipped)


@pytest.mark.parametrize("where,name,closed", _params())
def test_ratess_vs_brepmesh(where, name, closed, samples_dir, corpus_dir, record_property):
    import ratess
    from ratess.occ.brepmesh import brepmesh_mesh, exact_properties
    from ratess.verify import measure

    path = (samples_dir if where == "samples" else corpus_dir) / name
    conv = ratess.convert(path, tol_rel=REL_TOL)
    tol = conv.result.tol
    faces = conv.extraction.original_faces
    shape = conv.extraction.original_shape
    exact = exact_properties(shape)
    V, T, _, _ = conv.result.combined()
    dev = measure(faces, V, T, tol=tol)
    occ = brepmesh_mesh(shape, tol, angular=0.5)
    odev = measure(faces, occ.vertices, occ.triangles, tol=tol)

    rows = {}
    for who, (v, t), d, wt in (
        ("ratess", (V, T), dev, is_watertight(T)),
        ("brepmesh", (occ.vertices, occ.triangles), odev, occ.watertight),
    ):
        area, vol = mesh_area(v, t), mesh_volume(v, t)
        rows[who] = {
            "triangles": int(len(t)),
            "m2b_over_tol": d.mesh_to_brep_max / tol,
            "b2m_over_tol": d.brep_to_mesh_max / tol,
            "watertight": bool(wt),
            "area_err_rel": (area - exact["area"]) / exact["area"],
            "volume_err_over_tol_area": None if exact["volume"] is None
            else (vol - exact["volume"]) / (tol * exact["area"]),
        }
        for k, x in rows[who].items():
            record_property(f"{who}_{k}", x)
    print(f"\n{name} tol={tol:.4g} exact area={exact['area']:.6g} volume={exact['volume']}")
    for who, r in rows.items():
        print(f"  {who:9s} " + " ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in r.items()))

    assert not conv.result.problems
    assert dev.mesh_to_brep_max <= tol and dev.brep_to_mesh_max <= tol, rows["ratess"]
    if closed:
        assert rows["ratess"]["watertight"]
        assert exact["volume"] is not None
        assert abs(rows["ratess"]["volume_err_over_tol_area"]) <= 1.0, rows["ratess"]
    # BRepMesh sanity only (it is the baseline, not under test): it produced a mesh
    assert rows["brepmesh"]["triangles"] > 0


@pytest.fixture(scope="module")
def sample_shapes(samples_dir):
    from ratess.occ.read import load
    from ratess.occ.topology import extract

    return {n: extract(load(samples_dir / f"{n}.step")).original_shape
            for n in ("sphere", "torus", "bracket", "assembly", "freeform", "vase")}


def naive_coordinate_merge(V, T):
    """Reference join: vertices with bit-equal coordinates are one vertex (dict walk)."""
    seen, out, remap = {}, [], []
    for p in V:
        k = tuple(p.tolist())
        if k not in seen:
            seen[k] = len(out)
            out.append(p)
        remap.append(seen[k])
    T2 = np.array(remap)[T]
    good = (T2[:, 0] != T2[:, 1]) & (T2[:, 1] != T2[:, 2]) & (T2[:, 2] != T2[:, 0])
    return np.array(out), T2[good]


@pytest.mark.parametrize("name", ["sphere", "torus", "bracket", "assembly", "freeform", "vase"])
def test_brepmesh_joins_faces_like_a_coordinate_merge(name, sample_shapes):
    from ratess.occ.brepmesh import brepmesh_mesh

    m = brepmesh_mesh(sample_shapes[name], 0.3)
    assert m.watertight, (m.boundary_edges, m.nonmanifold_edges)
    assert not m.failed_faces and m.unmatched_edges == 0
    assert m.merged_nodes > 0
    # BRepMesh puts the same 3D points on both sides of an edge: the polygon-based join
    # and a naive exact-coordinate merge must give the same triangles
    Vn, Tn = naive_coordinate_merge(m.vertices, m.triangles)
    assert len(Vn) == len(m.vertices)
    a = np.sort(m.vertices[m.triangles].reshape(len(m.triangles), -1), axis=0)
    b = np.sort(Vn[Tn].reshape(len(Tn), -1), axis=0)
    assert np.array_equal(a, b)
    # outward: positive enclosed volume
    assert mesh_volume(m.vertices, m.triangles) > 0


def test_brepmesh_leaves_the_shape_untouched(sample_shapes):
    from OCP.BRep import BRep_Tool
    from OCP.TopLoc import TopLoc_Location

    from ratess.occ.brepmesh import brepmesh
    from ratess.occ.distance import _unique_faces

    shape = sample_shapes["torus"]
    V1, T1 = brepmesh(shape, 0.5)
    for f in _unique_faces(shape):
        assert BRep_Tool.Triangulation_s(f, TopLoc_Location()) is None
    V2, T2 = brepmesh(shape, 0.5)  # and meshing again gives the same mesh
    assert np.array_equal(V1, V2) and np.array_equal(T1, T2)


def test_brepmesh_vertices_lie_on_the_faces(sample_shapes):
    from ratess.occ.brepmesh import brepmesh
    from ratess.occ.distance import FaceSet

    shape = sample_shapes["sphere"]
    V, _ = brepmesh(shape, 1.0)
    d, _ = FaceSet.from_shape(shape).distance(V)
    assert d.max() < 1e-6


def test_brepmesh_rejects_bad_arguments(sample_shapes):
    from ratess.errors import InvalidInputError
    from ratess.occ.brepmesh import brepmesh, brepmesh_tuned

    shape = sample_shapes["sphere"]
    for bad in (0.0, -1.0, math.nan, math.inf, "1", True):
        with pytest.raises(InvalidInputError):
            brepmesh(shape, bad)
    with pytest.raises(InvalidInputError):
        brepmesh(object(), 1.0)
    with pytest.raises(InvalidInputError):
        brepmesh_tuned(shape, 1.0, verify=None)
    with pytest.raises(InvalidInputError):
        brepmesh_tuned(shape, 1.0, verify=lambda v, t: None, max_iter=0)


class _CountDeviation:
    """A fake verifier result: 'within' iff the mesh has at least ``need`` triangles."""

    def __init__(self, n, need):
        self.n, self.need = n, need

    def within(self, tol):
        return self.n >= self.need


def test_tuned_search_logic_with_a_fake_verifier(sample_shapes):
    from ratess.occ.brepmesh import brepmesh, brepmesh_tuned

    shape = sample_shapes["torus"]
    need = len(brepmesh(shape, 0.05)[1])
    hist = []
    d, V, T, dev = brepmesh_tuned(shape, 1.0, lambda v, t: _CountDeviation(len(t), need), history=hist)
    assert dev.within(1.0) and len(T) >= need
    assert 1 <= len(hist) <= 12
    assert hist[0].deflection == 1.0 and not hist[0].ok  # at tol: too coarse for this fake
    passing = [h for h in hist if h.ok]
    assert passing and len(T) == min(h.triangles for h in passing)
    # the search brackets the boundary: a failing deflection within 5% above the returned one,
    # or the iteration budget ran out
    failing_above = [h.deflection for h in hist if not h.ok and h.deflection > d]
    assert len(hist) == 12 or (failing_above and min(failing_above) / d <= 1.05 + 1e-12)


def test_tuned_on_the_sphere_is_verified(sample_shapes):
    from ratess.occ.brepmesh import brepmesh_tuned
    from ratess.verify import measure

    shape = sample_shapes["sphere"]
    tol = 0.5
    hist = []
    d, V, T, dev = brepmesh_tuned(shape, tol, lambda v, t: measure(shape, v, t, tol=tol), max_iter=6, history=hist)
    assert dev.within(tol)
    assert dev.mesh_to_brep_max <= tol and dev.brep_to_mesh_max <= tol
    print(f"\nsphere tol={tol}: tuned deflection {d:.4g}, {len(T)} triangles, "
          f"deviation {dev.max():.4g}; steps {[(round(h.deflection, 4), h.triangles, h.ok) for h in hist]}")


def test_plain_occ_read_gives_the_same_shape_as_load(samples_dir, tmp_path):
    # the benchmark times BRepMesh on OCC's plain reader (without ratess's input screens):
    # it must mesh the same geometry as ratess's reader does
    from ratess.errors import InvalidInputError
    from ratess.occ.brepmesh import brepmesh_mesh, read_step_plain
    from ratess.occ.read import load

    for name in ("assembly", "bracket"):
        p = samples_dir / f"{name}.step"
        a, b = brepmesh_mesh(read_step_plain(p), 0.5), brepmesh_mesh(load(p), 0.5)
        assert len(a.triangles) == len(b.triangles)
        np.testing.assert_allclose(np.sort(a.vertices, axis=0), np.sort(b.vertices, axis=0), atol=1e-9)
    bad = tmp_path / "bad.step"
    bad.write_text("not a step file\n")
    with pytest.raises(InvalidInputError):
        read_step_plain(bad)
