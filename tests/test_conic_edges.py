"""Session 4 of lever 3 (fewer edge samples): the exact chord distance of conic pieces
(``ratess.conics``), its use in the sliver bulge (``ratess.meshing._bulge``), the seed
fill between mandatory samples (``ratess.meshing._fill_gaps``), and a mesh measured
within tol after the change.

The conic bound is tried on random rational quadratics (random weights, random
sub-intervals, circles at NurbsConvert's weights): the claimed distance must hold the
arc's measured distance to its chord *segment* (dense sampling) and be nearly reached
(it is exact, so the dense maximum comes within a small fraction of it)."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from ratess.bezier import _blossom_restrict_many
from ratess.brep import BezierCurvePiece, PiecewiseCurve
from ratess.conics import conic_bulge, conic_chord_distance
from ratess.edges import _max_distances_to_segments, chord_bulge, evaluate
from ratess.meshing import _bulge, _conic_count, _fill_gaps


def _conic(rng, d: int, circle: bool) -> np.ndarray:
    if circle:
        half = rng.uniform(0.05, 0.5 * math.pi * 0.999)  # NurbsConvert: arcs up to 180 degrees
        r = rng.uniform(0.1, 50.0)
        P = np.array([[r * math.cos(-half), r * math.sin(-half)], [r / math.cos(half), 0.0],
                      [r * math.cos(half), r * math.sin(half)]])
        if d == 3:
            P = np.concatenate([P, rng.normal(size=(1, 1)).repeat(3, axis=0)], axis=1)
        w = np.array([1.0, math.cos(half), 1.0]) * rng.uniform(0.2, 5.0)
    else:
        P = rng.normal(size=(3, d)) * rng.uniform(0.1, 30.0)
        w = rng.uniform(0.05, 5.0, size=3)
    return np.concatenate([P * w[:, None], w[:, None]], axis=1)


def _dense_segment_distance(net: np.ndarray, k: int = 4001) -> float:
    s = np.linspace(0.0, 1.0, k)
    B = np.stack([(1 - s) ** 2, 2 * s * (1 - s), s * s], axis=1)
    H = B @ net
    X = H[:, :-1] / H[:, -1:]
    return float(_max_distances_to_segments(X[None], X[None, 0], X[None, -1])[0])


@given(seed=st.integers(0, 2**31 - 1), d=st.sampled_from([2, 3]), circle=st.booleans(),
       sub=st.booleans())
def test_conic_chord_distance_bounds_and_is_reached(seed, d, circle, sub):
    rng = np.random.default_rng(seed)
    net = _conic(rng, d, circle)
    if sub:  # a random restriction, as the sampler makes them
        a, b = np.sort(rng.uniform(0.0, 1.0, size=2))
        if b - a < 1e-3:
            b = min(1.0, a + 1e-3)
        net = _blossom_restrict_many(net[None], np.array([a]), np.array([b]))[0]
    h = float(conic_chord_distance(net[None])[0])
    dense = _dense_segment_distance(net)
    if math.isfinite(h):
        assert dense <= h * (1 + 1e-9) + 1e-12
        # exact: the dense sampling (4001 points) comes close to it
        assert dense >= 0.995 * h - 1e-12
        # never worse than the control hull
        P = net[:, :-1] / net[:, -1:]
        hull = float(_max_distances_to_segments(P[None], P[None, 0], P[None, -1])[0])
        assert h <= hull * (1 + 1e-9) + 1e-12
    else:
        # only where the exact form does not apply: the foot of P1 off the chord
        P = net[:, :-1] / net[:, -1:]
        ab, rel = P[2] - P[0], P[1] - P[0]
        s = float(rel @ ab / (ab @ ab))
        assert not (0.0 <= s <= 1.0)
    if circle and not sub:
        # a circular arc of half-angle a and radius r: sagitta r (1 - cos a)
        P = net[:, :-1] / net[:, -1:]
        r = float(np.hypot(*P[0, :2]))
        half = math.atan2(P[2, 1], P[2, 0])
        assert h == pytest.approx(r * (1 - math.cos(half)), rel=1e-7, abs=1e-12)


def _pcurve(rng, pieces: int, circle: bool) -> PiecewiseCurve:
    out = []
    t = 0.0
    for _ in range(pieces):
        net = _conic(rng, 2, circle)
        L = rng.uniform(0.2, 2.0)
        out.append(BezierCurvePiece(net=net, t0=t, t1=t + L))
        t += L
    return PiecewiseCurve(pieces=out)


@given(seed=st.integers(0, 2**31 - 1), pieces=st.integers(1, 3), circle=st.booleans(), K=st.integers(2, 9))
def test_bulge_with_conics_bounds_the_arc(seed, pieces, circle, K):
    """``_bulge`` (conic-tightened, intervals across breaks included) bounds the measured
    distance of the arc of every interval to its chord, and its box holds the arc."""
    rng = np.random.default_rng(seed)
    pc = _pcurve(rng, pieces, circle)
    t0, t1 = pc.pieces[0].t0, pc.pieces[-1].t1
    if pieces > 1:  # pieces that do not meet would be jumps: make them meet
        for a, b in zip(pc.pieces[:-1], pc.pieces[1:]):
            end = a.net[-1, :-1] / a.net[-1, -1]
            b.net[0, :-1] = end * b.net[0, -1]
    t = np.sort(np.concatenate([[t0, t1], rng.uniform(t0, t1, size=K - 2)]))
    t = np.unique(t)
    h, box = _bulge(pc, t)
    h0, _ = _bulge(pc, t, conic=False)
    assert np.all(h <= h0 * (1 + 1e-12) + 1e-15)
    for k in range(len(t) - 1):
        s = np.linspace(t[k], t[k + 1], 3001)
        X = evaluate(pc, s)
        dist = float(_max_distances_to_segments(X[None], X[None, 0], X[None, -1])[0])
        assert dist <= h[k] * (1 + 1e-9) + 1e-12
        assert X[:, 0].min() >= box[k, 0] - 1e-9 and X[:, 0].max() <= box[k, 1] + 1e-9
        assert X[:, 1].min() >= box[k, 2] - 1e-9 and X[:, 1].max() <= box[k, 3] + 1e-9


def test_conic_bulge_is_inf_off_quadratics():
    net = np.array([[0.0, 0.0, 1.0], [1.0, 2.0, 1.0], [2.0, -1.0, 1.0], [3.0, 0.0, 1.0]])
    pc = PiecewiseCurve(pieces=[BezierCurvePiece(net=net, t0=0.0, t1=1.0)])
    assert np.all(np.isinf(conic_bulge(pc, np.array([0.0, 0.5, 1.0]))))
    h, _ = chord_bulge(pc, np.array([0.0, 0.5, 1.0]))
    h2, _ = _bulge(pc, np.array([0.0, 0.5, 1.0]))
    assert np.array_equal(h, h2)


@given(seed=st.integers(0, 2**31 - 1))
def test_conic_count_meets_its_bound(seed):
    rng = np.random.default_rng(seed)
    net = _conic(rng, 3, True)
    h1 = _dense_segment_distance(net)
    eps = h1 * rng.uniform(0.001, 0.5)
    n = _conic_count(net, eps, 10000)
    k = np.arange(n, dtype=np.float64)
    sub = _blossom_restrict_many(net[None], k / n, (k + 1) / n)
    assert max(_dense_segment_distance(s) for s in sub) <= eps * (1 + 1e-9)


@given(seed=st.integers(0, 2**31 - 1), n_seed=st.integers(1, 30), n_must=st.integers(0, 8))
def test_fill_gaps_keeps_every_mandatory_sample(seed, n_seed, n_must):
    rng = np.random.default_rng(seed)
    seed_t = np.sort(np.concatenate([[0.0, 3.0], rng.uniform(0.0, 3.0, size=n_seed - 1)]))
    seed_t = np.unique(seed_t)
    must = rng.uniform(0.0, 3.0, size=n_must)
    out = _fill_gaps(seed_t, must)
    assert out[0] == 0.0 and out[-1] == 3.0 and np.all(np.diff(out) > 0)
    for m in must:
        assert np.min(np.abs(out - m)) <= 1e-9 * 3.0
    if n_must == 0:
        assert np.array_equal(out, seed_t)
    # never more segments than seed + mandatory samples would give merged
    assert len(out) - 1 <= (len(seed_t) - 1) + n_must


@pytest.mark.parametrize("name,tol_rel", [("bracket.step", 1e-2), ("assembly.step", 1e-2)])
def test_mesh_within_tol_after_sparser_edges(samples_dir, name, tol_rel):
    """A model's mesh, sampled with the session-4 edge sampling, is within tol by the
    independent measurement (``ratess.verify.measure``) and fully certified."""
    import ratess
    from ratess.verify import measure

    conv = ratess.convert(str(samples_dir / name), tol_rel=tol_rel)
    assert not conv.result.problems and conv.result.certified
    V, T, N, TF = conv.result.combined()
    dev = measure(conv.extraction.original_faces, V, T, tol=conv.result.tol).to_dict()
    assert dev["mesh_to_brep_max"] <= conv.result.tol
    assert dev["brep_to_mesh_max"] <= conv.result.tol


@pytest.mark.slow
def test_sparse_edge_fallback_keeps_occ22459_certified(corpus_dir):
    """OCC22459-TEST2 at 1e-3: without the grid-spacing requirement its ruled B-spline
    faces failed to triangulate (a refinement point on a long boundary chord); the
    fallback gives them the grid spacing back, and every face is certified and measured
    within tol."""
    from ratess.api import resolve_tolerance
    from ratess.meshing import tessellate
    from ratess.occ.read import load
    from ratess.occ.topology import extract
    from ratess.verify import measure

    ext = extract(load(str(corpus_dir / "occt" / "OCC22459-TEST2.stp")))
    tol = resolve_tolerance(ext.model, None, 1e-3)
    res = tessellate(ext.model, tol)
    assert not res.problems and res.certified
    V, T, N, TF = res.combined()
    dev = measure(ext.original_faces, V, T, tol=tol).to_dict()
    assert dev["mesh_to_brep_max"] <= tol and dev["brep_to_mesh_max"] <= tol
