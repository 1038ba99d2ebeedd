"""The per-face shortcuts of the mesher (session 20) against the plain computations they
replace: equal bit for bit, since the meshes must not change."""
from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from ratess.meshing import _chain_orientations, _chain_orientations_reference


def _loop_ends(seed: int, n: int, flipped: float, noise: float, repeat: float) -> tuple[np.ndarray, list[bool]]:
    """``(E (n, 2, 2), declared)`` of a loop of ``n`` uses: use k runs from corner k to
    corner k+1 of a closed chain; a share ``flipped`` of the uses is stored against the
    walk (their flag then says so, or, for about half of them, wrongly not), the end
    points are moved by up to ``noise``, and a share ``repeat`` of the corners repeats
    the previous one (zero-length uses, as degenerate edges give)."""
    rng = np.random.default_rng(seed)
    P = rng.normal(size=(n, 2)) * rng.uniform(0.01, 100.0)
    for k in range(1, n):
        if rng.uniform() < repeat:
            P[k] = P[k - 1]
    E = np.empty((n, 2, 2))
    declared = []
    for k in range(n):
        a, b = P[k], P[(k + 1) % n]
        if rng.uniform() < flipped:
            E[k] = (b, a)
            declared.append(bool(rng.uniform() < 0.5))
        else:
            E[k] = (a, b)
            declared.append(bool(rng.uniform() < 0.1))
    if noise:
        E = E + rng.normal(size=E.shape) * noise
    return E, declared


@given(seed=st.integers(0, 10**6), n=st.integers(2, 40), flipped=st.sampled_from([0.0, 0.2, 0.6, 1.0]),
       noise=st.sampled_from([0.0, 1e-12, 1e-3, 1.0]), repeat=st.sampled_from([0.0, 0.3]))
def test_chain_orientations_equal_the_reference(seed, n, flipped, noise, repeat):
    E, declared = _loop_ends(seed, n, flipped, noise, repeat)
    got = _chain_orientations(E, list(declared))
    assert got == _chain_orientations_reference(E, list(declared))
    assert len(got) == n and all(isinstance(x, bool) for x in got)


def test_chain_orientations_keep_a_closed_chain_and_mend_a_broken_one():
    E, _ = _loop_ends(7, 6, 0.0, 0.0, 0.0)
    ok = [False] * 6
    assert _chain_orientations(E, ok) == ok  # the chain closes exactly: the flags stay
    wrong = list(ok)
    wrong[3] = True  # one use walked backwards: the greedy flip puts it back
    assert _chain_orientations(E, wrong) == ok


def _star_domain(seed: int, n_bnd: int, n_knots: int, holes: bool):
    """A star-shaped boundary polygon (and, with ``holes``, a small square hole) in
    [0, 1]^2, interior knots, and points on the knot lines: ``(plan, pts, buv, bsegs)``
    as the mesher hands them to :func:`_knot_constraints` (boundary samples first)."""
    from types import SimpleNamespace

    rng = np.random.default_rng(seed)
    ang = np.sort(rng.uniform(0.0, 2 * np.pi, size=n_bnd))
    r = rng.uniform(0.2, 0.5, size=n_bnd)
    buv = np.stack([0.5 + r * np.cos(ang), 0.5 + r * np.sin(ang)], axis=1)
    segs = [np.stack([np.arange(n_bnd), (np.arange(n_bnd) + 1) % n_bnd], axis=1)]
    if holes:
        h = np.array([[0.45, 0.45], [0.55, 0.45], [0.55, 0.55], [0.45, 0.55]])
        segs.append(np.stack([n_bnd + np.arange(4), n_bnd + (np.arange(4) + 1) % 4], axis=1))
        buv = np.concatenate([buv, h])
    uk = np.concatenate([[0.0], np.sort(rng.uniform(0.05, 0.95, size=n_knots)), [1.0]])
    vk = np.concatenate([[0.0], np.sort(rng.uniform(0.05, 0.95, size=max(n_knots - 1, 0))), [1.0]])
    if n_knots and rng.uniform() < 0.5:
        uk[1] = 0.45  # a knot line along the hole's side
    extra = []
    for k in uk[1:-1]:
        extra.append(np.stack([np.full(7, k), rng.uniform(0.0, 1.0, size=7)], axis=1))
    for k in vk[1:-1]:
        extra.append(np.stack([rng.uniform(0.0, 1.0, size=7), np.full(7, k)], axis=1))
    pts = np.concatenate([buv] + extra) if extra else buv
    return SimpleNamespace(u_knots=uk, v_knots=vk), pts, buv, np.concatenate(segs)


@given(seed=st.integers(0, 10**6), n_bnd=st.integers(3, 60), n_knots=st.integers(0, 6), holes=st.booleans())
def test_knot_constraints_equal_the_line_by_line_reference(seed, n_bnd, n_knots, holes):
    from ratess.meshing import _knot_constraints, _knot_constraints_reference

    plan, pts, buv, bsegs = _star_domain(seed, n_bnd, n_knots, holes)
    got = _knot_constraints(plan, pts, buv, bsegs)
    ref = _knot_constraints_reference(plan, pts, buv, bsegs)
    assert len(got) == len(ref)
    for a, b in zip(got, ref):
        assert a.dtype == b.dtype and np.array_equal(a, b)


def _pcurve(seed: int, pieces: int, degrees, jumps: float):
    """A 2-D piecewise rational curve whose pieces meet except, with probability
    ``jumps``, at a break where the next piece starts elsewhere."""
    from ratess.brep import BezierCurvePiece, PiecewiseCurve

    rng = np.random.default_rng(seed)
    br = np.concatenate([[0.0], np.cumsum(rng.uniform(0.1, 2.0, size=pieces))])
    out, start = [], rng.normal(size=2)
    for k in range(pieces):
        n = degrees[k % len(degrees)]
        P = rng.normal(size=(n + 1, 2))
        if rng.uniform() >= jumps:
            P[0] = start
        w = rng.uniform(0.3, 3.0, size=(n + 1, 1))
        start = P[-1]
        out.append(BezierCurvePiece(float(br[k]), float(br[k + 1]), np.concatenate([P * w, w], axis=1)))
    return PiecewiseCurve(out, [int(rng.integers(0, 3)) for _ in range(pieces - 1)])


@given(seed=st.integers(0, 10**6), pieces=st.integers(2, 12),
       degrees=st.sampled_from([(1,), (2,), (3,), (2, 3), (1, 4)]), jumps=st.sampled_from([0.0, 0.3, 1.0]))
def test_jumps_from_the_curves_tables_equal_the_stacked_pieces(seed, pieces, degrees, jumps):
    from ratess.meshing import _jumps_between

    pc = _pcurve(seed, pieces, degrees, jumps)
    got = _jumps_between(pc.pieces, pc)
    assert got.dtype == bool and np.array_equal(got, _jumps_between(pc.pieces))
    if jumps == 0.0:
        assert not got.any()


def test_breaks_on_knots_of_a_face_without_interior_knots_are_none():
    from types import SimpleNamespace

    from ratess.meshing import _breaks_on_knots

    pc = _pcurve(3, 5, (2,), 0.0)
    plain = SimpleNamespace(u_knots=np.array([0.0, 1.0]), v_knots=np.array([0.0, 1.0]))
    got = _breaks_on_knots(plain, pc)
    assert got.dtype == np.float64 and got.shape == (0,) and got.flags.writeable
    # a knot line through a break point: found
    x = float(pc.pieces[2].net[0, 0] / pc.pieces[2].net[0, 2])
    knotted = SimpleNamespace(u_knots=np.array([x - 5.0, x, x + 5.0]), v_knots=np.array([0.0, 1.0]))
    assert _breaks_on_knots(knotted, pc).tolist() == [pc.pieces[2].t0]


@given(seed=st.integers(0, 10**6), k=st.integers(2, 30))
def test_fill_gaps_without_mandatory_samples_is_the_seed(seed, k):
    """No mandatory sample: the seed itself (the shortcut skips ``merge_params``, whose
    union would be just the two ends), and with one: what the merge path gives."""
    from ratess.edges import merge_params
    from ratess.meshing import _fill_gaps

    rng = np.random.default_rng(seed)
    t = np.sort(rng.uniform(-3.0, 5.0, size=k))
    t = np.unique(t)
    if len(t) < 2:
        return
    assert _fill_gaps(t, np.zeros(0)) is t
    assert merge_params([np.zeros(0)], float(t[0]), float(t[-1])).tolist() == [t[0], t[-1]]
    mid = np.array([0.5 * (t[0] + t[-1])])
    out = _fill_gaps(t, mid)
    assert out[0] == t[0] and out[-1] == t[-1] and np.all(np.diff(out) > 0) and mid[0] in out
