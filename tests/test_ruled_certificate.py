"""The ruled-patch certificate (``ratess.steps.extrusion``, ``ratess.meshing._ruled_ratio_tri``)
and boundary intervals across pcurve breaks (``ratess.meshing._bulge``).  The
certificate is tried on random ruled rational patches (cylinder-like extrusions, cones,
general ruled patches, rows whose weights differ by rounding): the bound it certifies
is compared with the deviation of the surface from the triangle's *linear* interpolant,
measured densely.  The bulge bound is compared with the arc's measured distance to the
chord and its box with the arc's extent."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from ratess.bezier import surface_eval_h
from ratess.brep import BezierCurvePiece, Patch, PiecewiseCurve, to_local
from ratess.edges import evaluate
from ratess.errors import ConversionError
from ratess.meshing import _bulge, _jump_breaks, _ruled_ratio_tri
from ratess.steps.extrusion import ruled_axis, ruled_axis_many


def _ruled_patch(seed: int, n: int, kind: str, u_range=(2.0, 5.0), v_range=(-1.0, 0.5), axis: int = 1) -> Patch:
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n + 1, 3)) * 10.0
    if kind == "extrusion":
        B = A + rng.normal(size=3) * 20.0
    elif kind == "cone":
        apex = rng.normal(size=3) * 10.0
        B = apex + rng.uniform(0.05, 0.9) * (A - apex)
    else:
        B = rng.normal(size=(n + 1, 3)) * 10.0
    w = rng.uniform(0.3, 3.0, size=n + 1)
    w1 = w * (1.0 + rng.uniform(-1e-12, 1e-12, size=n + 1)) if kind == "rounded" else w
    P = np.stack([A, B], axis=1)  # (n+1, 2, 3)
    W = np.stack([w, w1], axis=1)
    net = np.concatenate([P * W[..., None], W[..., None]], axis=-1)
    if axis == 0:
        net = np.ascontiguousarray(np.swapaxes(net, 0, 1))
    return Patch(net=net, u_range=u_range, v_range=v_range, span=(0, 0))


def _plan(p: Patch):
    return SimpleNamespace(patches=[p], ruled={0: ruled_axis(p.net)})


def _triangles(rng, p: Patch, T: int, size: float) -> np.ndarray:
    (a, b), (c, d) = p.u_range, p.v_range
    s = size * rng.uniform(0.2, 1.0, size=(T, 1, 1))
    base = rng.uniform(0.0, 1.0 - size, size=(T, 1, 2))
    tri = base + s * rng.uniform(0.0, 1.0, size=(T, 3, 2))
    return np.stack([a + (b - a) * tri[..., 0], c + (d - c) * tri[..., 1]], axis=-1)


def _max_linear_deviation(p: Patch, tri: np.ndarray, k: int = 20) -> np.ndarray:
    """Dense max over each triangle of |S(x) - sum l_i S(p_i)| (the linear interpolant)."""
    i, j = np.meshgrid(np.arange(k + 1), np.arange(k + 1), indexing="ij")
    keep = i + j <= k
    l1, l2 = i[keep] / k, j[keep] / k
    lam = np.concatenate([np.stack([1.0 - l1 - l2, l1, l2], axis=1),
                          np.random.default_rng(0).dirichlet(np.ones(3), size=64)])
    out = np.empty(len(tri))
    for t in range(len(tri)):
        x = lam @ tri[t]
        S = surface_eval_h(p.net, to_local(x[:, 0], *p.u_range), to_local(x[:, 1], *p.v_range))
        V = surface_eval_h(p.net, to_local(tri[t, :, 0], *p.u_range), to_local(tri[t, :, 1], *p.v_range))
        L = lam @ (V[:, :-1] / V[:, -1:])
        out[t] = np.linalg.norm(S[:, :-1] / S[:, -1:] - L, axis=1).max()
    return out


@given(seed=st.integers(0, 10_000), n=st.integers(1, 4),
       kind=st.sampled_from(["extrusion", "cone", "general", "rounded"]),
       axis=st.sampled_from([0, 1]), size=st.sampled_from([0.05, 0.3, 0.9]))
def test_ruled_certificate_bounds_the_linear_interpolant(seed, n, kind, axis, size):
    p = _ruled_patch(seed, n, kind, axis=axis)
    assert ruled_axis(p.net) is not None and ruled_axis(p.net)[0] == axis
    rng = np.random.default_rng(seed + 1)
    tri = _triangles(rng, p, 12, size)
    eps = np.ones(len(tri))
    r = _ruled_ratio_tri(_plan(p), np.zeros(len(tri), dtype=np.int64), tri, eps)
    # the ratio is linear in 1 / eps (up to the 2 zeta term): ratio * eps is the bound
    bound = r * eps + 1e-9
    dev = _max_linear_deviation(p, tri)
    assert np.all(np.isfinite(r))
    assert np.all(dev <= bound * (1.0 + 1e-9)), (dev / bound).max()


def test_ruled_certificate_is_tight_on_a_cylinder():
    """On a quarter-circle extrusion the certified bound of thin slices spanning the whole
    height approaches the sagitta (the linear interpolant's true error)."""
    s2 = np.sqrt(0.5)
    A = np.array([[1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]])
    w = np.array([1.0, s2, 1.0])
    P = np.stack([A, A + [0.0, 0.0, 50.0]], axis=1)
    W = np.stack([w, w], axis=1)
    p = Patch(net=np.concatenate([P * W[..., None], W[..., None]], axis=-1), u_range=(0.0, 1.0),
              v_range=(0.0, 1.0), span=(0, 0))
    du = 1.0 / 16
    tri = np.array([[[0.5, 0.0], [0.5 + du, 0.0], [0.5 + du, 1.0]]])
    r = _ruled_ratio_tri(_plan(p), np.zeros(1, dtype=np.int64), tri, np.ones(1))
    dev = _max_linear_deviation(p, tri, k=60)
    assert dev[0] <= r[0]
    assert r[0] <= 1.6 * dev[0]  # measured 1.3x here; the homogeneous bound is far looser


def test_non_ruled_nets_are_refused():
    rng = np.random.default_rng(3)
    P = rng.normal(size=(3, 3, 3))
    w = rng.uniform(0.5, 2.0, size=(3, 3))
    assert ruled_axis(np.concatenate([P * w[..., None], w[..., None]], axis=-1)) is None  # degree 2 both ways
    P = rng.normal(size=(3, 2, 3))
    w = rng.uniform(0.5, 2.0, size=(3, 2))  # rows with different weights
    assert ruled_axis(np.concatenate([P * w[..., None], w[..., None]], axis=-1)) is None


def _pcurve(seed: int, pieces: int, deg: int, jump: bool = False) -> PiecewiseCurve:
    rng = np.random.default_rng(seed)
    pts = [rng.normal(size=2)]
    out = []
    t = 0.0
    for k in range(pieces):
        ctrl = [pts[-1]] + [pts[-1] + rng.normal(size=2) * 0.5 for _ in range(deg)]
        ctrl = np.cumsum(np.concatenate([[ctrl[0]], np.diff(ctrl, axis=0)]), axis=0)
        if jump and k == pieces // 2:
            ctrl = ctrl + 0.3
        w = rng.uniform(0.5, 2.0, size=deg + 1)
        net = np.concatenate([ctrl * w[:, None], w[:, None]], axis=1)
        dt = rng.uniform(0.5, 2.0)
        out.append(BezierCurvePiece(t0=t, t1=t + dt, net=net))
        t += dt
        pts.append(ctrl[-1])
    return PiecewiseCurve(pieces=out)


def _seg_dist(x, a, b):
    ab = b - a
    s = np.clip(((x - a) @ ab) / max(ab @ ab, 1e-300), 0.0, 1.0)
    return np.linalg.norm(x - (a + s[:, None] * ab), axis=1)


@given(seed=st.integers(0, 10_000), pieces=st.integers(2, 6), deg=st.integers(1, 3), K=st.integers(1, 4))
def test_bulge_across_breaks_bounds_the_arc(seed, pieces, deg, K):
    pc = _pcurve(seed, pieces, deg)
    assert len(_jump_breaks(pc)) == 0
    t = np.linspace(pc.pieces[0].t0, pc.pieces[-1].t1, K + 1)
    h, box = _bulge(pc, t)
    for k in range(K):
        s = np.linspace(t[k], t[k + 1], 400)
        arc = evaluate(pc, s)
        a, b = evaluate(pc, t[k:k + 1])[0], evaluate(pc, t[k + 1:k + 2])[0]
        assert _seg_dist(arc, a, b).max() <= h[k] * (1 + 1e-9) + 1e-12
        assert np.all(arc[:, 0] >= box[k, 0] - 1e-12) and np.all(arc[:, 0] <= box[k, 1] + 1e-12)
        assert np.all(arc[:, 1] >= box[k, 2] - 1e-12) and np.all(arc[:, 1] <= box[k, 3] + 1e-12)


def test_jumps_are_found_and_refused():
    pc = _pcurve(7, 4, 2, jump=True)
    j = _jump_breaks(pc)
    assert len(j) == 1
    t = np.array([pc.pieces[0].t0, pc.pieces[-1].t1])
    with pytest.raises(ConversionError, match="jump"):
        _bulge(pc, t)


@given(seed=st.integers(0, 10_000), n=st.integers(1, 4),
       kind=st.sampled_from(["extrusion", "cone", "general", "rounded"]))
def test_ruled_ratio_sets_equals_ruled_ratio_per_set(seed, n, kind):
    """The batched form (bounds once, all triangle sets in one triangle_ratio call) gives
    the per-set certificate (bounds, then triangle_ratio of that set alone) bit for bit,
    with broadcast and per-net triangle sets, and with rows whose eps leaves no room
    (+inf)."""
    from ratess.bezier import surface_restrict
    from ratess.steps.extrusion import ruled_bounds, ruled_ratio, ruled_ratio_sets
    from ratess.steps.triangles import triangle_ratio

    def naive(nets, tri, eps, zeta):
        D = ruled_bounds(nets)
        room = eps - 2.0 * zeta
        out = np.full(len(nets), np.inf)
        ok = np.isfinite(D).all(axis=1) & (room > 0)
        out[ok] = triangle_ratio(D[ok], 8.0 * room[ok], tri[ok], iterations=4)
        return out

    p = _ruled_patch(seed, n, kind)
    zeta = ruled_axis(p.net)[1]
    rng = np.random.default_rng(seed)
    K = 7
    lo = np.sort(rng.uniform(0.0, 1.0, size=(K, 2)), axis=1)
    nets = np.stack([surface_restrict(p.net, a, max(b, a + 1e-3), 0.0, 1.0) for a, b in lo])
    eps = rng.uniform(0.01, 1.0, size=K)
    eps[0] = zeta  # no room: +inf
    per_net = rng.uniform(0.0, 1.0, size=(3, K, 3, 2))
    shared = rng.uniform(0.0, 1.0, size=(4, 1, 3, 2))
    for sets in (per_net, shared):
        got = ruled_ratio_sets(nets, sets, eps, zeta)
        want = np.stack([naive(nets, np.broadcast_to(t, (K, 3, 2)).copy(), eps, zeta) for t in sets])
        assert got.shape == want.shape == (len(sets), K)
        assert np.isinf(got[:, 0]).all() and np.isfinite(got[:, 1:]).all()
        assert np.array_equal(got, want)
        assert np.array_equal(ruled_ratio(nets, np.broadcast_to(sets[0], (K, 3, 2)).copy(), eps, zeta), want[0])


@given(seed=st.integers(0, 10_000), n=st.integers(1, 3))
def test_ruled_ratio_tri_batched_over_patches_equals_patch_alone(seed, n):
    """Patches of one shape and axis are certified in one batch: each triangle's ratio
    equals the one its patch gives alone, bit for bit (mixed axes and a non-ruled patch
    included)."""
    rng = np.random.default_rng(seed)
    kinds = ["extrusion", "cone", "general", "rounded"]
    patches = [_ruled_patch(seed + j, n, kinds[j % 4], u_range=(float(j), j + 1.0), axis=(0 if j == 3 else 1))
               for j in range(5)]
    plan = SimpleNamespace(patches=patches, ruled={j: ruled_axis(p.net) for j, p in enumerate(patches) if j != 2})
    tris = [_triangles(rng, p, 6, 0.3) for p in patches]
    patch = np.repeat(np.arange(5), 6)
    order = rng.permutation(len(patch))
    tri = np.concatenate(tris)[order]
    patch = patch[order]
    eps = rng.uniform(0.05, 2.0, size=len(patch))
    got = _ruled_ratio_tri(plan, patch, tri, eps)
    assert np.isinf(got[patch == 2]).all()
    for j in (0, 1, 3, 4):
        m = patch == j
        alone = _ruled_ratio_tri(_plan(patches[j]), np.zeros(int(m.sum()), dtype=np.int64), tri[m], eps[m])
        assert np.array_equal(got[m], alone)


@given(seed=st.integers(0, 10_000), pieces=st.integers(2, 8), n=st.integers(1, 4), jumps=st.integers(0, 3))
def test_jump_breaks_stacked_equals_piece_by_piece(seed, pieces, n, jumps):
    """_jump_breaks on equal-shape nets (one stacked quotient) equals the piece-by-piece
    form it replaced, bit for bit (pieces share end points except at the shifted breaks,
    where a gap opens)."""
    rng = np.random.default_rng(seed)
    P = rng.normal(size=(pieces * n + 1, 2)) * 5.0
    jump_at = set(rng.choice(np.arange(1, pieces), size=min(jumps, pieces - 1), replace=False).tolist())
    offset = np.zeros(2)
    out = []
    for k in range(pieces):
        if k in jump_at:
            offset = offset + 1.0 + rng.uniform(size=2)  # a gap at break k
        Q = P[k * n:(k + 1) * n + 1] + offset
        w = rng.uniform(0.5, 2.0, size=(n + 1, 1))
        out.append((float(k), float(k + 1), Q, w))
    curve = PiecewiseCurve([BezierCurvePiece(a, b, np.concatenate([Q * w, w], axis=1)) for a, b, Q, w in out],
                           [0] * (pieces - 1))
    pcs = curve.pieces
    ends = np.array([p.net[-1, :-1] / p.net[-1, -1] for p in pcs[:-1]])
    starts = np.array([p.net[0, :-1] / p.net[0, -1] for p in pcs[1:]])
    allp = np.concatenate([p.net[:, :-1] / p.net[:, -1:] for p in pcs])
    ext = float(np.ptp(allp, axis=0).max())
    gap = np.sqrt(((ends - starts) ** 2).sum(axis=1))
    want = np.array([p.t0 for p in pcs[1:]])[~(gap <= 1e-9 * max(ext, 1e-300))]
    assert len(want) == len(jump_at)
    assert np.array_equal(_jump_breaks(curve), want)


@given(st.lists(st.tuples(st.integers(0, 10_000), st.integers(1, 4),
                          st.sampled_from(["extrusion", "cone", "general", "rounded", "curved", "bad weight"]),
                          st.integers(0, 1)), min_size=1, max_size=10))
def test_ruled_axis_many_equals_ruled_axis_net_by_net(items):
    """The batched ruled test (all faces' patches at once, by shape) gives each net what
    :func:`ruled_axis` gives it alone: the same axis and the same zeta, bit for bit;
    nets ruled along u or v, rows with rounded weights, nets curved both ways, a
    non-positive weight."""
    nets = []
    for seed, n, kind, axis in items:
        if kind in ("curved", "bad weight"):
            rng = np.random.default_rng(seed)
            w = rng.uniform(0.3, 3.0, size=(n + 1, n + 2))
            if kind == "bad weight":
                w[0, 0] = -w[0, 0]
            net = np.concatenate([rng.normal(size=(n + 1, n + 2, 3)) * w[..., None], w[..., None]], axis=-1)
            if kind == "bad weight":  # (an otherwise ruled net: two rows)
                net = net[:, :2]
        else:
            net = _ruled_patch(seed, n, kind, axis=axis).net
        nets.append(net)
    assert ruled_axis_many(nets) == [ruled_axis(net) for net in nets]
