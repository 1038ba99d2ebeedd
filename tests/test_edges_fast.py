"""The fast paths of ``ratess.edges`` (one Bernstein call per degree, single-piece curves,
np.clip's ufunc) against the plain per-piece computations they replace: equal bit for bit,
since the meshes must not change.  (The compiled loop of the chord bulges is checked
against these numpy paths in tests/test_compiled_kernels.py.)"""
from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from ratess.bezier import _uclip, curve_eval
from ratess.brep import BezierCurvePiece, PiecewiseCurve, to_local
from ratess.edges import _chord_bulge_parts, _evaluate_numpy, chord_bulge, evaluate, piece_index


def _curve(seed: int, pieces: int, degrees, d: int = 2) -> PiecewiseCurve:
    rng = np.random.default_rng(seed)
    br = np.concatenate([[0.0], np.cumsum(rng.uniform(0.1, 2.0, size=pieces))]) - 0.7
    out = []
    for k in range(pieces):
        n = degrees[k % len(degrees)]
        w = rng.uniform(0.3, 3.0, size=(n + 1, 1))
        P = rng.normal(size=(n + 1, d)) * 5.0
        out.append(BezierCurvePiece(float(br[k]), float(br[k + 1]), np.concatenate([P * w, w], axis=1)))
    return PiecewiseCurve(out, [0] * (pieces - 1))


def _naive_evaluate(curve: PiecewiseCurve, t: np.ndarray) -> np.ndarray:
    t = np.atleast_1d(np.asarray(t, dtype=np.float64))
    k = np.clip(np.searchsorted(curve.breaks, t, side="right") - 1, 0, len(curve.pieces) - 1)
    out = np.empty((len(t), curve.pieces[0].net.shape[1] - 1))
    for j in np.unique(k):
        p = curve.pieces[j]
        out[k == j] = curve_eval(p.net, to_local(t[k == j], p.t0, p.t1))
    return out


def _naive_low_degree_box(curve: PiecewiseCurve, t: np.ndarray) -> np.ndarray:
    """chord_bulge's box for pieces of degree <= 1 (the interval's end points), in the
    form it replaced: per piece, one curve_eval of the starts and ends of its intervals
    (the same row groups, so the same products)."""
    mids = 0.5 * (t[:-1] + t[1:])
    k = np.clip(np.searchsorted(curve.breaks, mids, side="right") - 1, 0, len(curve.pieces) - 1)
    t0 = np.array([p.t0 for p in curve.pieces])[k]
    t1 = np.array([p.t1 for p in curve.pieces])[k]
    a = np.clip(to_local(t[:-1], t0, t1), 0.0, 1.0)
    b = np.clip(to_local(t[1:], t0, t1), 0.0, 1.0)
    box = np.empty((len(t) - 1, 4))
    for j in np.unique(k):
        s_ = k == j
        m = int(s_.sum())
        e = curve_eval(curve.pieces[j].net, np.concatenate([a[s_], b[s_]]))
        pts = np.stack([e[:m], e[m:]], axis=1)
        box[s_] = np.stack([pts[..., 0].min(1), pts[..., 0].max(1), pts[..., 1].min(1), pts[..., 1].max(1)], axis=1)
    return box


@given(seed=st.integers(0, 10_000), pieces=st.integers(1, 6),
       degrees=st.sampled_from([(1,), (2,), (3,), (1, 3), (2, 1, 4)]))
def test_evaluate_equals_per_piece_curve_eval(seed, pieces, degrees):
    c = _curve(seed, pieces, degrees)
    rng = np.random.default_rng(seed + 1)
    t0, t1 = c.t_range
    t = np.concatenate([rng.uniform(t0 - 0.5, t1 + 0.5, size=40), c.breaks, [t0, t1]])
    rng.shuffle(t)
    # the numpy path bit for bit (the compiled loop: tests/test_compiled_kernels.py)
    assert np.array_equal(_evaluate_numpy(c, t), _naive_evaluate(c, t))
    assert np.array_equal(_evaluate_numpy(c, t[:1]), _naive_evaluate(c, t[:1]))
    assert evaluate(c, np.zeros(0)).shape == (0, 2)
    np.testing.assert_allclose(evaluate(c, t), _naive_evaluate(c, t), rtol=0, atol=1e-13 * np.abs(_naive_evaluate(c, t)).max())
    k = np.clip(np.searchsorted(c.breaks, t, side="right") - 1, 0, pieces - 1)
    assert np.array_equal(piece_index(c, t), k)


@given(seed=st.integers(0, 10_000), pieces=st.integers(1, 5))
def test_chord_bulge_low_degree_equals_per_piece(seed, pieces):
    c = _curve(seed, pieces, (1,))
    rng = np.random.default_rng(seed + 2)
    t0, t1 = c.t_range
    t = np.unique(np.concatenate([rng.uniform(t0, t1, size=12), c.breaks]))
    h, box, _ = _chord_bulge_parts(c, t)  # the numpy path (the compiled one: to a few ulps)
    assert np.array_equal(h, np.zeros(len(t) - 1))
    assert np.array_equal(box, _naive_low_degree_box(c, t))
    hc, boxc = chord_bulge(c, t)
    assert np.array_equal(hc, h)
    np.testing.assert_allclose(boxc, box, rtol=0, atol=1e-14 * np.abs(box).max())


def test_uclip_is_np_clip():
    x = np.array([-0.0, 0.0, np.nan, -1.0, 2.0, 0.5, 1.0, -np.inf, np.inf, 1e-320])
    for lo, hi in ((0.0, 1.0), (-0.5, 0.25)):
        a, b = np.clip(x, lo, hi), _uclip(x, lo, hi)
        assert np.array_equal(a, b, equal_nan=True) and np.array_equal(np.signbit(a), np.signbit(b))
    k = np.array([-3, 0, 2, 9])
    assert np.array_equal(np.clip(k, 0, 4), _uclip(k, 0, 4))


@given(seed=st.integers(0, 10_000), degree=st.integers(1, 4))
def test_chord_bulge_one_piece_equals_general_path(seed, degree):
    """The one-piece shortcut of chord_bulge gives what the general (piece lookup) path
    gives on the same piece, bit for bit, with and without moved ends."""
    c2 = _curve(seed, 2, (degree,))
    c1 = PiecewiseCurve([c2.pieces[0]], [])
    p = c2.pieces[0]
    rng = np.random.default_rng(seed + 3)
    t = np.unique(np.concatenate([rng.uniform(p.t0, p.t1, size=9), [p.t0, p.t1]]))
    h1, b1 = chord_bulge(c1, t)
    h2, b2 = chord_bulge(c2, t)
    assert np.array_equal(h1, h2) and np.array_equal(b1, b2)
    t = t[t < p.t1]  # (evaluate takes the next piece at the break; _curve's pieces need not meet)
    ends = evaluate(c1, t) + rng.normal(size=(len(t), 2)) * 1e-3
    h1, b1 = chord_bulge(c1, t, ends)
    h2, b2 = chord_bulge(c2, t, ends)
    assert np.array_equal(h1, h2) and np.array_equal(b1, b2)
    assert chord_bulge(c1, t[:1])[0].shape == (0,)


@given(seed=st.integers(0, 10_000), pieces=st.integers(2, 6), degrees=st.sampled_from([(2,), (3,), (2, 3), (1, 4)]))
def test_chord_bulge_many_pieces_equals_interval_by_interval(seed, pieces, degrees):
    """chord_bulge on a many-piece pcurve (batched over intervals and pieces) equals the
    hull of each interval's own restricted net, computed one interval at a time."""
    from ratess.bezier import _blossom_restrict_many
    from ratess.edges import _max_distances_to_segments

    c = _curve(seed, pieces, degrees)
    rng = np.random.default_rng(seed + 4)
    t0, t1 = c.t_range
    t = np.unique(np.concatenate([rng.uniform(t0, t1, size=15), c.breaks]))
    h, box = chord_bulge(c, t)
    mids = 0.5 * (t[:-1] + t[1:])
    k = np.clip(np.searchsorted(c.breaks, mids, side="right") - 1, 0, pieces - 1)
    for i in range(len(t) - 1):
        p = c.pieces[k[i]]
        a, b = np.clip(to_local(t[i:i + 2], p.t0, p.t1), 0.0, 1.0)
        if p.net.shape[0] <= 2:
            # (a matrix product's rounding may depend on its row count: close, not equal)
            e = curve_eval(p.net, np.array([a, b]))
            assert h[i] == 0.0
            assert np.allclose(box[i], [e[:, 0].min(), e[:, 0].max(), e[:, 1].min(), e[:, 1].max()],
                               rtol=1e-14, atol=1e-14)
        else:
            # the restriction is element-wise: exactly the interval's own net
            sub = _blossom_restrict_many(p.net[None], np.array([a]), np.array([b]))
            e = sub[0, :, :2] / sub[0, :, 2:3]
            assert h[i] == _max_distances_to_segments(e[None], e[None, 0], e[None, -1])[0]
            assert np.array_equal(box[i], [e[:, 0].min(), e[:, 0].max(), e[:, 1].min(), e[:, 1].max()])


def test_bernstein_equals_reference():
    """bezier._bernstein (level 1 written down, last level into the result's columns)
    against the plain recursion it replaced, bit for bit (signed zeros, extrapolation)."""
    from ratess.bezier import _bernstein, _bernstein_reference

    rng = np.random.default_rng(7)
    for n in range(0, 9):
        for T in (0, 1, 2, 5, 33):
            t = rng.uniform(-0.5, 1.5, size=T)
            t[:3] = [0.0, -0.0, 1.0][:T]
            a, b = _bernstein(n, t), _bernstein_reference(n, t)
            assert a.shape == b.shape == (T, n + 1) and a.flags.c_contiguous
            assert a.tobytes() == b.tobytes()


@given(seed=st.integers(0, 10_000), pieces=st.integers(1, 6),
       degrees=st.sampled_from([(2,), (1,), (3,), (2, 3), (1, 2, 4), (2, 2, 1)]))
def test_chord_and_conic_bulge_equals_both_calls(seed, pieces, degrees):
    """conics.chord_and_conic_bulge (one restriction for both) equals chord_bulge and
    conic_bulge called separately, bit for bit."""
    from ratess.conics import chord_and_conic_bulge, conic_bulge

    c = _curve(seed, pieces, degrees)
    rng = np.random.default_rng(seed + 5)
    t0, t1 = c.t_range
    t = np.unique(np.concatenate([rng.uniform(t0, t1, size=11), c.breaks]))
    h, box, hc = chord_and_conic_bulge(c, t)
    h2, box2 = chord_bulge(c, t)
    assert h.tobytes() == h2.tobytes() and box.tobytes() == box2.tobytes()
    assert hc.tobytes() == conic_bulge(c, t).tobytes()
    h, box, hc = chord_and_conic_bulge(c, t[:1])
    assert h.shape == hc.shape == (0,) and box.shape == (0, 4)


def test_piece_table_matches_pieces_and_follows_a_new_list():
    """PiecewiseCurve.piece_table (cached) equals the pieces' own values; breaks stays a
    fresh writable array; a replaced or resized pieces list is noticed."""
    c = _curve(3, 4, (2, 3))
    br, t1, n1 = c.piece_table()
    assert np.array_equal(br, [p.t0 for p in c.pieces] + [c.pieces[-1].t1])
    assert np.array_equal(t1, [p.t1 for p in c.pieces]) and n1 is None
    b = c.breaks
    b[0] = 123.0
    assert c.breaks[0] == c.pieces[0].t0
    c.pieces = c.pieces[:1]
    assert len(c.breaks) == 2 and c.piece_table()[2] == 3
    c.pieces.append(_curve(4, 1, (3,)).pieces[0])
    assert len(c.breaks) == 3 and c.piece_table()[2] is None


@given(st.integers(0, 2**32 - 1), st.integers(1, 4), st.sampled_from(["C", "F", "float32", "view"]))
def test_net_table_is_the_concatenation(seed, pieces, layout):
    """PiecewiseCurve.net_table equals its construction before session 27 (np.cumsum of
    the row counts, the nets concatenated into a C-contiguous float64 copy), bit for bit,
    one piece or several, whatever the nets' layout and dtype; its nets are a copy."""
    rng = np.random.default_rng(seed)
    width = int(rng.integers(3, 5))
    pcs = []
    for k in range(pieces):
        net = rng.normal(size=(int(rng.integers(1, 6)), width)) * 10.0 ** rng.integers(-5, 5)
        if layout == "F":
            net = np.asfortranarray(net)
        elif layout == "float32":
            net = net.astype(np.float32)
        elif layout == "view":
            net = np.repeat(net, 2, axis=0)[::2]
        pcs.append(BezierCurvePiece(float(k), float(k + 1), net))
    offs, nets, rows = PiecewiseCurve(pcs, [0] * (pieces - 1)).net_table()
    want_offs = np.cumsum([0] + [p.net.shape[0] for p in pcs]).astype(np.int64)
    want = np.ascontiguousarray(np.concatenate([p.net for p in pcs]), dtype=np.float64)
    assert offs.dtype == want_offs.dtype and offs.tobytes() == want_offs.tobytes()
    assert nets.dtype == want.dtype and nets.shape == want.shape and nets.tobytes() == want.tobytes()
    assert nets.flags.c_contiguous and not nets.flags.writeable and not offs.flags.writeable
    assert rows == max(p.net.shape[0] for p in pcs)
    assert not any(np.shares_memory(nets, p.net) for p in pcs) and all(p.net.flags.writeable for p in pcs)


def _same_tables(a: PiecewiseCurve, b: PiecewiseCurve) -> None:
    for x, y in zip(a.net_table() + a.piece_table(), b.net_table() + b.piece_table()):
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes()
            assert not x.flags.writeable and x.flags.c_contiguous
        else:
            assert x == y


@given(st.integers(0, 2**32 - 1), st.integers(1, 6), st.lists(st.integers(1, 4), min_size=1, max_size=3),
       st.integers(2, 3))
def test_from_blocks_gives_the_tables_the_pieces_give(seed, pieces, degrees, d):
    """PiecewiseCurve.from_blocks (a decoded curve: pieces as row blocks of one array,
    its tables read from the blocks) has the pieces, and the net and piece tables, that
    building them from those pieces gives; its pieces' nets share the array; a replaced
    pieces list is still noticed."""
    c = _curve(seed, pieces, degrees, d)
    nets = np.concatenate([p.net for p in c.pieces])
    offs = np.cumsum([0] + [p.net.shape[0] for p in c.pieces]).astype(np.int64)
    t0 = np.array([p.t0 for p in c.pieces])
    t1 = np.array([p.t1 for p in c.pieces])
    got = PiecewiseCurve.from_blocks(t0, t1, offs, nets, list(c.continuity), error=0.25, arc=None)
    assert [(p.t0, p.t1) for p in got.pieces] == [(p.t0, p.t1) for p in c.pieces]
    assert all(type(p.t0) is float and p.net.tobytes() == q.net.tobytes() and np.shares_memory(p.net, nets)
               for p, q in zip(got.pieces, c.pieces))
    assert (got.continuity, got.error, got.arc) == (c.continuity, 0.25, None)
    _same_tables(got, PiecewiseCurve(list(got.pieces), list(got.continuity)))
    got.pieces = got.pieces[:1]
    assert len(got.breaks) == 2 and got.net_table()[1].shape == c.pieces[0].net.shape


def test_diff_equals_np_diff():
    """bezier._diff (slicing) is np.diff, bit for bit, along every axis and order."""
    from ratess.bezier import _diff

    rng = np.random.default_rng(11)
    P = rng.normal(size=(5, 4, 3)) * 10.0 ** rng.integers(-5, 5, size=(5, 4, 3))
    for axis in (0, 1, 2, -1):
        for k in (0, 1, 2, 3):
            assert _diff(P, k, axis).tobytes() == np.diff(P, n=k, axis=axis).tobytes()
            assert _diff(P, k, axis).shape == np.diff(P, n=k, axis=axis).shape
