"""The compiled kernels against their numpy references (session 9).

ratess.steps._ctriangles runs triangles.triangle_ratio's loop in C.  Its values must be
certificates in their own right (a value of diam_a^2 at an a it reports, never below
the lower bound max_k q_k every diam_a^2 has), and agree with the numpy path to the
last bits (exp and log come from the C library there)."""
from __future__ import annotations

import shutil

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from ratess.steps import triangles as TR

needs_kernel = pytest.mark.skipif(not TR.COMPILED, reason="ratess.steps._ctriangles is not built")


@pytest.mark.parametrize("module", ["ratess.steps.triangles", "ratess.steps.surfaces", "ratess.steps.gradients",
                                    "ratess.steps.extrusion", "ratess.steps.revolution", "ratess.bezier", "ratess.edges",
                                    "ratess.domain", "ratess.stepfile"])
def test_the_kernels_are_built_where_a_compiler_is(module):
    """setup.py builds the extensions whenever the install finds a C compiler (the CI
    machine has gcc): a silent fallback to numpy there would hide a broken build."""
    import importlib

    if shutil.which("cc") is None and shutil.which("gcc") is None:
        pytest.skip("no C compiler on this machine: the numpy path is the documented fallback")
    assert importlib.import_module(module).COMPILED


def _triangles(seed: int, M: int):
    rng = np.random.default_rng(seed)
    tri = rng.normal(size=(M, 3, 2)) * 10.0 ** rng.uniform(-6, 3, size=(M, 1, 1))
    kind = rng.integers(0, 6, size=M)
    tri[kind == 1, 2] = 0.5 * (tri[kind == 1, 0] + tri[kind == 1, 1])  # collinear
    tri[kind == 2, 1, 1] = tri[kind == 2, 0, 1]  # a horizontal edge
    tri[kind == 3, 2, 0] = tri[kind == 3, 0, 0]  # a vertical edge
    tri[kind == 4, 2] = tri[kind == 4, 0]  # two vertices coincide
    tri[kind == 5] = tri[kind == 5, :1]  # all three coincide: ratio 0
    D = rng.uniform(0.0, 1.0, size=(M, 3)) * 10.0 ** rng.uniform(-8, 4, size=(M, 1))
    D[rng.random(M) < 0.3, 1] = 0.0
    D[rng.random(M) < 0.1, 0] = 0.0
    D[rng.random(M) < 0.05] = 0.0
    scale = rng.uniform(0.01, 10.0, size=M)
    return D, scale, tri


@needs_kernel
@given(seed=st.integers(0, 10_000), M=st.integers(1, 60), iterations=st.sampled_from([0, 1, 3, 16]))
def test_compiled_ratio_matches_numpy(seed, M, iterations):
    D, scale, tri = _triangles(seed, M)
    ref = TR._triangle_ratio_numpy(D, scale, tri, iterations)
    got, _ = TR._triangle_ratio_compiled(D, scale, tri, iterations)
    assert got.shape == ref.shape
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=0.0)
    # no search (iterations 0) uses no exp or log: the same operations, bit for bit
    if iterations == 0:
        assert got.tobytes() == ref.tobytes()


@needs_kernel
@given(seed=st.integers(0, 10_000), M=st.integers(1, 60), iterations=st.sampled_from([0, 1, 16]))
def test_compiled_ratio_is_a_certificate(seed, M, iterations):
    """Each compiled value is diam_a(T)^2 / scale at the a the kernel reports (recomputed
    here with the numpy metric, triangles._diam2): a value of the family every member of
    which certifies (docs/bounds.md).  And none is below max_k q_k, the bound under every
    member of the family (e_k(a) >= q_k by the AM-GM inequality)."""
    D, scale, tri = _triangles(seed, M)
    got, a = TR._triangle_ratio_compiled(D, scale, tri, iterations)
    e = tri[:, [2, 0, 1], :] - tri[:, [1, 2, 0], :]
    h = np.abs(e).max(axis=(1, 2))
    live = h > 0
    assert np.all(got[~live] == 0.0)
    e = e[live] / h[live, None, None]
    du, dv = e[..., 0], e[..., 1]
    Dl = D[live]
    Dmax = Dl.max(axis=1)
    Dn = Dl / np.where(Dmax > 0, Dmax, 1.0)[:, None]
    unit = Dmax * h[live] ** 2 / scale[live]  # ratio per unit of normalized diam^2
    U, W = du.T ** 2, dv.T ** 2
    cross = -(du[:, 2] * dv[:, 1] - dv[:, 2] * du[:, 1])
    q = Dn[:, [0]].T * U + 2.0 * Dn[:, [1]].T * np.abs(du.T * dv.T) + Dn[:, [2]].T * W  # (3, M)
    lower = q.max(axis=0) * unit
    assert np.all(got[live] >= lower * (1.0 - 1e-13))
    al = a[live]
    chosen = al > 0
    A = Dn[:, 0] + al * Dn[:, 1]
    B = Dn[:, 2] + Dn[:, 1] / np.where(chosen, al, 1.0)
    d = TR._diam2(A, B, list(U), list(W), cross * cross) * unit
    np.testing.assert_allclose(got[live][chosen], d[chosen], rtol=1e-13, atol=0.0)
    # no a chosen: collinear (the longest edge's q, exactly) or D_uv = 0 (diagonal metric)
    none = ~chosen
    diag = TR._diam2(Dn[:, 0], Dn[:, 2], list(U), list(W), cross * cross) * unit
    exact = np.where(cross == 0.0, lower, diag)
    np.testing.assert_allclose(got[live][none], exact[none], rtol=1e-13, atol=0.0)
    assert np.all((cross[none] == 0.0) | (Dn[none, 1] == 0.0))


@needs_kernel
def test_triangle_ratio_runs_the_kernel(monkeypatch):
    """The public triangle_ratio takes the compiled path when it is built (and the numpy
    path when it is not): both give the certificate of one right triangle exactly."""
    tri = np.array([[[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]])
    calls = []
    real = TR._compiled_ratios

    def spy(*args):
        calls.append(1)
        return real(*args)

    monkeypatch.setattr(TR, "_compiled_ratios", spy)
    r = TR.triangle_ratio((1.0, 0.5, 2.0), 8.0, tri)
    assert calls
    monkeypatch.setattr(TR, "_compiled_ratios", None)
    r_np = TR.triangle_ratio((1.0, 0.5, 2.0), 8.0, tri)
    np.testing.assert_allclose(r, r_np, rtol=1e-14)


# ------------------------------------------------------------------ pcurve chord bulges

from ratess import edges as E  # noqa: E402
from ratess.brep import BezierCurvePiece, PiecewiseCurve  # noqa: E402
from ratess.conics import conic_chord_distance  # noqa: E402

needs_edges_kernel = pytest.mark.skipif(not E.COMPILED, reason="ratess._cedges is not built")


def _pcurve(rng, P: int, degrees: list[int], dim: int = 2):
    """A random continuous piecewise rational Bézier curve in ``dim`` dimensions (2: a
    pcurve) of ``P`` pieces (degrees from the list, weights 0.2-5, coordinates up to 1e3)
    and its breaks ``(P+1,)``."""
    br = np.cumsum(np.concatenate([[rng.uniform(-5, 5)], rng.uniform(0.1, 3.0, size=P)]))
    pieces = []
    size = 10.0 ** rng.uniform(-3, 3)
    last = rng.normal(size=dim) * size
    for k in range(P):
        n1 = int(rng.choice(degrees)) + 1
        pts = rng.normal(size=(n1, dim)) * size
        pts[0] = last
        last = pts[-1]
        w = rng.uniform(0.2, 5.0, size=n1) if rng.random() < 0.7 else np.ones(n1)
        pieces.append(BezierCurvePiece(float(br[k]), float(br[k + 1]), np.column_stack([pts * w[:, None], w])))
    return PiecewiseCurve(pieces, [1] * (P - 1)), br


def _reference(pc, t):
    h, box, quad = E._chord_bulge_parts(pc, t)
    hc = np.full(len(h), np.inf)
    for idx, sub in quad:
        hc[idx] = conic_chord_distance(sub)
    return h, box, hc


@needs_edges_kernel
@given(seed=st.integers(0, 10_000), P=st.integers(1, 6), K=st.integers(2, 30),
       degrees=st.sampled_from([[0], [1], [2], [3], [1, 2, 3], [4, 5, 9], [2, 7, 25]]))
def test_compiled_bulges_match_numpy(seed, P, K, degrees):
    """h and the conic distances bit for bit (the same de Casteljau table); the boxes
    too, except on degree-one pieces, where numpy's end points come from a matrix
    product (BLAS may fuse its multiply-adds): there within a few ulps."""
    rng = np.random.default_rng(seed)
    pc, br = _pcurve(rng, P, degrees)
    t = np.unique(np.concatenate([br, rng.uniform(br[0], br[-1], size=K)]))
    h, box, hc = E._chord_bulge_compiled(pc, t)
    rh, rbox, rhc = _reference(pc, t)
    assert h.tobytes() == rh.tobytes()
    assert hc.tobytes() == rhc.tobytes()
    mid = 0.5 * (t[:-1] + t[1:])
    deg1 = np.array([pc.pieces[j].net.shape[0] <= 2 for j in E.piece_index(pc, mid)])
    assert box[~deg1].tobytes() == rbox[~deg1].tobytes()
    mag = np.abs(rbox[deg1]).max(initial=0.0)
    np.testing.assert_allclose(box[deg1], rbox[deg1], rtol=0, atol=1e-14 * max(mag, 1e-300))


@needs_edges_kernel
@given(seed=st.integers(0, 10_000), P=st.integers(1, 4), K=st.integers(2, 12),
       degrees=st.sampled_from([[1], [2], [3], [1, 2, 3], [5, 8]]))
def test_compiled_bulges_hold_the_arc(seed, P, K, degrees):
    """Against the curve itself (an independent oracle): 200 points of each interval's
    arc lie within h (the conic value where it is smaller) of the interval's chord and
    inside its box, up to rounding."""
    rng = np.random.default_rng(seed)
    pc, br = _pcurve(rng, P, degrees)
    t = np.unique(np.concatenate([br, rng.uniform(br[0], br[-1], size=K)]))
    h, box, hc = E._chord_bulge_compiled(pc, t)
    hh = np.minimum(h, hc)
    s = np.linspace(0.0, 1.0, 200)
    for k in range(len(t) - 1):
        arc = E._evaluate_numpy(pc, t[k] + s * (t[k + 1] - t[k]))
        a, b = arc[0], arc[-1]
        d = E._max_distances_to_segments(arc[None], a[None], b[None])[0]
        scale = np.abs(arc).max() + 1.0
        assert d <= hh[k] + 1e-12 * scale
        assert np.all(arc[:, 0] >= box[k, 0] - 1e-12 * scale) and np.all(arc[:, 0] <= box[k, 1] + 1e-12 * scale)
        assert np.all(arc[:, 1] >= box[k, 2] - 1e-12 * scale) and np.all(arc[:, 1] <= box[k, 3] + 1e-12 * scale)


# ------------------------------------------------------------------ curve evaluation

from fractions import Fraction  # noqa: E402


def _exact_point(pc, t: float) -> np.ndarray:
    """The curve's point at ``t`` in exact rational arithmetic (de Casteljau on the
    piece numpy's lookup picks, with the same local parameter), rounded once."""
    j = int(E.piece_index(pc, np.array([t]))[0])
    p = pc.pieces[j]
    u = (t - p.t0) / (p.t1 - p.t0)  # to_local, in floating point as the loops do
    uf = Fraction(u)
    rows = [[Fraction(float(x)) for x in r] for r in p.net]
    while len(rows) > 1:
        rows = [[(1 - uf) * a + uf * b for a, b in zip(r0, r1)] for r0, r1 in zip(rows[:-1], rows[1:])]
    h = rows[0]
    return np.array([float(x / h[-1]) for x in h[:-1]])


@needs_edges_kernel
@given(seed=st.integers(0, 10_000), P=st.integers(1, 6), T=st.integers(0, 40),
       degrees=st.sampled_from([[0], [1], [2], [3], [1, 2, 3], [4, 5, 9], [2, 7, 25]]), d=st.sampled_from([2, 3]))
def test_compiled_evaluate_matches_numpy_and_exact(seed, P, T, degrees, d):
    """The compiled evaluation against numpy's (to rounding: the products' roundings
    differ, numpy's depend on BLAS) and against the exact rational point (an independent
    oracle), inside and outside the parameter range (extrapolation) and at the breaks."""
    rng = np.random.default_rng(seed)
    pc, br = _pcurve(rng, P, degrees)
    if d == 3:  # a 3D curve: a third coordinate on the same weights
        for p in pc.pieces:
            z = rng.normal(size=(p.net.shape[0], 1)) * np.abs(p.net[:, :2]).max()
            p.net = np.concatenate([p.net[:, :2], z, p.net[:, 2:]], axis=1)
    # a little outside the range too (extrapolation on the end pieces, 10 % of their span)
    out = 0.1 * min(br[1] - br[0], br[-1] - br[-2])
    t = np.concatenate([rng.uniform(br[0] - out, br[-1] + out, size=T), br])
    got = E.evaluate(pc, t)
    ref = E._evaluate_numpy(pc, t)
    assert got.shape == ref.shape == (len(t), d)
    # a point's rounding error is relative to the size of the homogeneous terms it sums
    size = np.abs(np.concatenate([p.net[:, :-1] / p.net[:, -1:] for p in pc.pieces])).max()
    size = max(size, float(np.abs(ref).max()))
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12 * size)
    for i in range(0, len(t), max(len(t) // 6, 1)):
        np.testing.assert_allclose(got[i], _exact_point(pc, float(t[i])), rtol=0, atol=1e-12 * size)


# ------------------------------------------------------------------ patch bounds

from ratess.steps import surfaces as SF  # noqa: E402

needs_surfaces_kernel = pytest.mark.skipif(not SF.COMPILED, reason="ratess.steps._csurfaces is not built")


@needs_surfaces_kernel
@given(seed=st.integers(0, 10_000), n=st.integers(0, 7), m=st.integers(0, 7), d=st.sampled_from([2, 3]),
       K=st.integers(1, 5), method=st.sampled_from(SF.BEST_CANDIDATES))
def test_compiled_surface_bounds_equal_numpy(seed, n, m, d, K, method):
    """Every field of surface_bounds_many, bit for bit: the loop uses no library function
    but sqrt, in numpy's order (patches far from the origin and flat ones included)."""
    rng = np.random.default_rng(seed)
    P = rng.normal(size=(K, n + 1, m + 1, d)) * 10.0 ** rng.uniform(-3, 4)
    P += rng.normal(size=(K, 1, 1, d)) * 10.0 ** rng.uniform(0, 6)
    w = rng.uniform(0.2, 4.0, size=(K, n + 1, m + 1, 1)) if rng.random() < 0.8 else np.ones((K, n + 1, m + 1, 1))
    S = np.concatenate([P * w, w], axis=-1)
    eps = rng.uniform(1e-4, 1.0, size=K) * 10.0 ** rng.uniform(-3, 6)  # some patches flat
    ref = SF._surface_bounds_numpy(S, np.broadcast_to(eps, (K,)), method)
    got = SF._surface_bounds_compiled(S, eps, method)
    assert set(got) == set(ref)
    for key in ref:
        a, b = np.asarray(ref[key]), np.asarray(got[key])
        assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes(), key
    # and the public function takes the compiled path with the same result
    pub = SF.surface_bounds_many(S, eps, method)
    assert pub["D"].tobytes() == ref["D"].tobytes()


from ratess.steps import gradients as GR  # noqa: E402


@pytest.mark.skipif(not GR.COMPILED, reason="ratess.steps._csurfaces is not built")
@given(seed=st.integers(0, 10_000), n=st.integers(0, 7), m=st.integers(0, 7), d=st.sampled_from([1, 2, 3]),
       K=st.integers(1, 5))
def test_compiled_gradient_bounds_equal_numpy(seed, n, m, d, K):
    """surface_gradient_bounds_many's compiled loop against its numpy reference, bit for
    bit (degree 0 in a direction, unit weights, patches far from the origin included),
    and the public function taking it."""
    rng = np.random.default_rng(seed)
    P = rng.normal(size=(K, n + 1, m + 1, d)) * 10.0 ** rng.uniform(-3, 4)
    P += rng.normal(size=(K, 1, 1, d)) * 10.0 ** rng.uniform(0, 6)
    w = rng.uniform(0.05, 4.0, size=(K, n + 1, m + 1, 1)) if rng.random() < 0.8 else np.ones((K, n + 1, m + 1, 1))
    S = np.concatenate([P * w, w], axis=-1)
    ref = GR._gradient_bounds_numpy(S)
    got = GR._gradient_bounds_unchecked(S)
    assert got.shape == ref.shape == (K, 2) and got.tobytes() == ref.tobytes()
    assert GR.surface_gradient_bounds_many(S).tobytes() == ref.tobytes()
    if n == 0:
        assert (got[:, 0] == 0).all()


@needs_surfaces_kernel
@given(seed=st.integers(0, 10_000), K=st.integers(1, 40), jitter=st.booleans(), zeros=st.booleans())
def test_compiled_ulp_rounding_equals_numpy(seed, K, jitter, zeros):
    """_round_into_31 with its float steps compiled against the numpy loop: the same
    steps bit for bit and the same ok flags, the exact-arithmetic decisions included (the
    rule's steps solve (31) with equality, so many patches reach them)."""
    rng = np.random.default_rng(seed)
    D = rng.uniform(0.0, 1.0, size=(K, 3)) * 10.0 ** rng.uniform(-8, 6, size=(K, 1))
    if zeros:
        for j in range(3):
            D[rng.random(K) < 0.25, j] = 0.0
    scale = rng.uniform(1e-6, 10.0, size=K)
    with np.errstate(all="ignore"):
        du, dv = SF._rule_steps_many(D, scale)
        if jitter:
            du = du * (1.0 + 1e-13 * rng.normal(size=K))
            dv = np.minimum(dv * (1.0 + 3e-14 * rng.normal(size=K)), 1.0)
        ref = SF._round_into_31_numpy(D, scale, du, dv)
        got = SF._round_into_31(D, scale, du, dv)
    for a, b in zip(ref, got):
        assert a.shape == b.shape and np.array_equal(a, b, equal_nan=True)


from ratess.steps import extrusion as EX  # noqa: E402


@pytest.mark.skipif(not EX.COMPILED, reason="ratess.steps._csurfaces is not built")
@given(seed=st.integers(0, 10_000), n=st.integers(0, 12), K=st.integers(1, 5),
       spoil=st.sampled_from(["none", "nan", "inf", "weight", "rounding"]))
def test_compiled_ruled_bounds_equal_numpy(seed, n, K, spoil):
    """ruled_bounds' compiled loop against its numpy reference, bit for bit, with nets
    far from the origin, weights differing by rounding between the rows, and spoiled
    nets (a NaN, an infinity, a non-positive weight: +inf rows in both)."""
    rng = np.random.default_rng(seed)
    P = rng.normal(size=(K, n + 1, 2, 3)) * 10.0 ** rng.uniform(-3, 4)
    P += rng.normal(size=(K, 1, 1, 3)) * 10.0 ** rng.uniform(0, 6)
    w = np.repeat(rng.uniform(0.05, 4.0, size=(K, n + 1, 1, 1)), 2, axis=2)
    if spoil == "rounding":
        w[:, :, 1] *= 1.0 + 1e-10 * rng.normal(size=(K, n + 1, 1))
    S = np.concatenate([P * w, w], axis=-1)
    k = int(rng.integers(0, K))
    if spoil == "nan":
        S[k, 0, 0, 0] = np.nan
    elif spoil == "inf":
        S[k, -1, 1, 2] = np.inf
    elif spoil == "weight":
        S[k, 0, 1, 3] = 0.0
    ref = EX._ruled_bounds_numpy(S)
    got = EX.ruled_bounds(S)
    assert got.shape == ref.shape == (K, 3) and got.tobytes() == ref.tobytes()
    if spoil in ("nan", "inf", "weight"):
        assert np.isinf(got[k]).all()


# ------------------------------------------------------------------ revolution bounds

from ratess.steps import revolution as RV  # noqa: E402

_SPECIAL_ANGLES = [0.0, 0.5 * np.pi, np.pi, 1.5 * np.pi, 2.0 * np.pi, -0.5 * np.pi, -np.pi]


@pytest.mark.skipif(not RV.COMPILED, reason="ratess.steps._csurfaces is not built")
@given(seed=st.integers(0, 10_000), K=st.integers(1, 12), special=st.booleans(), shift=st.sampled_from([0.0, 1e3, 1e6]))
def test_compiled_revolution_bounds_equal_numpy(seed, K, special, shift):
    """revolution_bounds' compiled loop (rows in the angles' own parameters) against
    its numpy reference, bit for bit: every kind, boxes anywhere in the angle (several
    turns, negative, ends exactly at multiples of pi/2 or one ulp off them, empty
    width), radii from 0 (a sphere's R) to far from the origin."""
    rng = np.random.default_rng(seed)
    code = rng.integers(0, 4, size=K)
    R = rng.uniform(-2.0, 5.0, size=K) * 10.0 ** rng.uniform(-3, 3, size=K) + shift
    R[code == 1] = 0.0
    r = np.where(code == 3, rng.uniform(-1.4, 1.4, size=K), rng.uniform(0.0, 3.0, size=K))
    r[code == 2] = 0.0
    lo = rng.uniform(-8.0, 8.0, size=K)
    hi = lo + rng.uniform(0.0, 7.0, size=K) * (rng.random(K) < 0.9)
    if special:
        pick = rng.integers(0, len(_SPECIAL_ANGLES), size=(K, 2))
        a = np.array(_SPECIAL_ANGLES)[pick]
        nudge = rng.integers(-1, 2, size=(K, 2))
        a = np.where(nudge < 0, np.nextafter(a, -np.inf), np.where(nudge > 0, np.nextafter(a, np.inf), a))
        lo, hi = a.min(axis=1), a.max(axis=1)
    v = rng.uniform(-50.0, 50.0, size=(K, 2))
    box = np.stack([lo - 0.1, hi + 0.1, np.where(code >= 2, v.min(axis=1), lo), np.where(code >= 2, v.max(axis=1), hi)],
                   axis=1)
    span = (np.zeros(K), np.ones(K))
    nat = np.ones(K, dtype=bool)
    ref = RV._revolution_bounds_numpy(R, r, span, span, box, code, nat)
    got = RV.revolution_bounds(R, r, span, span, box, code, nat)
    assert got.shape == ref.shape == (K, 3) and got.tobytes() == ref.tobytes()


@pytest.mark.skipif(not RV.COMPILED, reason="ratess.steps._csurfaces is not built")
def test_revolution_bounds_run_the_kernel_on_native_rows_only(monkeypatch):
    """The compiled loop takes the calls whose rows are all native, and no other: a
    row in the arcs' parameters (tan and arctan, which numpy computes its own way) keeps
    the whole call in numpy."""
    calls = []
    real = RV._compiled_native

    def spy(*args):
        calls.append(len(args[3]))
        return real(*args)

    monkeypatch.setattr(RV, "_compiled_native", spy)
    box = np.array([[0.1, 0.5, 0.2, 0.9], [0.3, 0.7, -0.4, 0.1]])
    span = (np.array([0.0, 0.0]), np.array([2.0, 2.0]))
    RV.revolution_bounds(np.array([3.0, 2.0]), np.array([1.0, 0.5]), span, span, box, "torus", np.array([True, True]))
    assert calls == [2]
    mixed = RV.revolution_bounds(np.array([3.0, 2.0]), np.array([1.0, 0.5]), span, span, box, "torus",
                                 np.array([True, False]))
    assert calls == [2]
    ref = RV._revolution_bounds_numpy(np.array([3.0, 2.0]), np.array([1.0, 0.5]), span, span, box,
                                      np.zeros(2, dtype=np.int64), np.array([True, False]))
    assert mixed.tobytes() == ref.tobytes()


# ------------------------------------------------------------------ patch restriction

from ratess import bezier as BZ  # noqa: E402

needs_bezier_kernel = pytest.mark.skipif(not BZ.COMPILED, reason="ratess._cbezier is not built")


@needs_bezier_kernel
@given(seed=st.integers(0, 10_000), n=st.integers(0, 9), m=st.integers(0, 9), D=st.sampled_from([3, 4]),
       K=st.integers(1, 6), one=st.booleans())
def test_compiled_surface_restriction_equals_numpy(seed, n, m, D, K, one):
    """The restricted nets bit for bit (the same de Casteljau table), one net for all
    boxes or one net per box, boxes reversed and reaching outside [0, 1]; and each is the
    restriction: its corner points are the patch's points at the box's corners (to
    rounding)."""
    rng = np.random.default_rng(seed)
    S = rng.normal(size=(1 if one else K, n + 1, m + 1, D)) * 10.0 ** rng.uniform(-3, 3)
    S[..., -1] = rng.uniform(0.3, 3.0, size=S.shape[:-1])
    u0, u1, v0, v1 = (rng.uniform(-0.1, 1.1, size=K) for _ in range(4))
    got = BZ._surface_restrict_many(S, u0, u1, v0, v1)
    ref = BZ._surface_restrict_numpy(S, u0, u1, v0, v1)
    assert got.shape == ref.shape == (K, n + 1, m + 1, D)
    assert got.tobytes() == ref.tobytes()
    for k in range(K):
        net = S[0 if one else k]
        for iu, s_ in ((0, u0[k]), (-1, u1[k])):
            for iv, t_ in ((0, v0[k]), (-1, v1[k])):
                if 0.0 <= s_ <= 1.0 and 0.0 <= t_ <= 1.0:
                    want = BZ.surface_eval_h(net, np.array([s_]), np.array([t_]))[0]
                    np.testing.assert_allclose(got[k, iu, iv], want, rtol=0, atol=1e-12 * np.abs(net).max())


@needs_bezier_kernel
@given(seed=st.integers(0, 10_000), n=st.integers(0, 31), T=st.integers(0, 60), strided=st.booleans())
def test_compiled_bernstein_equals_numpy(seed, n, T, strided):
    """ratess._cbezier.bernstein (session 13) gives bezier._bernstein_numpy's rows bit for
    bit, for every degree the kernel takes (0-31), parameters in [0, 1] with its ends and
    signed zeros, just outside it, and a strided (non-contiguous) parameter array; the
    rows sum to 1 (a partition of unity, to rounding)."""
    rng = np.random.default_rng(seed)
    t = rng.uniform(-0.05, 1.05, 2 * T)
    t[rng.random(2 * T) < 0.2] = rng.choice([0.0, -0.0, 1.0, 0.5])
    t = t[::2] if strided else t[:T]
    got = BZ._bernstein(n, t)
    ref = BZ._bernstein_numpy(n, t)
    assert got.shape == ref.shape == (T, n + 1)
    assert got.tobytes() == ref.tobytes()
    np.testing.assert_allclose(got.sum(axis=1), 1.0, rtol=0, atol=1e-12 * (n + 1))


def _random_points_on_patches(seed, n, m, P, N, outside):
    """``(rng, nets (P, n+1, m+1, 4), patch (N,), u (N,), v (N,))``: random rational nets
    (weights 0.2-3, coordinates scaled by 1e-3 to 1e3) and parameters in [0, 1], or with
    ``outside`` in [-0.05, 1.05]."""
    rng = np.random.default_rng(seed)
    nets = rng.normal(size=(P, n + 1, m + 1, 4)) * 10.0 ** rng.uniform(-3, 3)
    nets[..., 3] = rng.uniform(0.2, 3.0, size=(P, n + 1, m + 1))
    nets[..., :3] *= nets[..., 3:]
    patch = rng.integers(0, P, N)
    lo, hi = (-0.05, 1.05) if outside else (0.0, 1.0)
    return rng, nets, patch, rng.uniform(lo, hi, N), rng.uniform(lo, hi, N)


@needs_bezier_kernel
@given(seed=st.integers(0, 10_000), n=st.integers(0, 7), m=st.integers(0, 7), P=st.integers(1, 6),
       N=st.integers(1, 80), normals=st.booleans(), outside=st.booleans())
def test_compiled_surface_points_equal_numpy(seed, n, m, P, N, normals, outside):
    """ratess._cbezier.surface_points (session 10) gives bezier._surface_points_numpy's
    points and normal cross products bit for bit: the same Bernstein recursion, the
    same two contractions in einsum's order, the same quotient rule (degrees 0-7,
    parameters inside and, extrapolated, just outside [0, 1])."""
    _, nets, patch, u, v = _random_points_on_patches(seed, n, m, P, N, outside)
    a = BZ.surface_points_many(nets, patch, u, v, normals=normals)
    b = BZ._surface_points_numpy(nets, patch, u, v, normals=normals)
    assert np.array_equal(a, b)
    if not normals:  # and both are the surface's points (the rational tensor product)
        exact = np.array([BZ.surface_eval(nets[p], np.array([x]), np.array([y]))[0]
                          for p, x, y in zip(patch, u, v)])
        np.testing.assert_array_equal(a, exact)


@needs_bezier_kernel
@given(seed=st.integers(0, 10_000), n=st.integers(0, 7), m=st.integers(0, 7), P=st.integers(1, 6),
       N=st.integers(1, 80), outside=st.booleans())
def test_compiled_first_derivatives_equal_numpy(seed, n, m, P, N, outside):
    """The compiled loop's first-derivative mode (session 23) gives
    bezier._surface_first_derivs_numpy's points and partials bit for bit (the same
    operations as the normals), and both are surface_derivs' first three rows to
    rounding; nets of different shapes (a list) take the numpy path, patch by patch."""
    rng, nets, patch, u, v = _random_points_on_patches(seed, n, m, P, N, outside)
    got = BZ.surface_first_derivs_many(nets, patch, u, v)
    ref = BZ._surface_first_derivs_numpy(nets, patch, u, v)
    for a, b in zip(got, ref):
        assert a.shape == (N, 3) and np.array_equal(a, b)
    full = np.stack([BZ.surface_derivs(nets[p], np.array([x]), np.array([y]))[:3, 0]
                     for p, x, y in zip(patch, u, v)], axis=1)
    for a, b in zip(got, full):
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-12 * float(np.abs(b).max()))
    mixed = [nets[0], np.concatenate([nets[0], nets[0][-1:]], axis=0)]  # (n+1) and (n+2) rows
    k = rng.integers(0, 2, N)
    for a, b in zip(BZ.surface_first_derivs_many(mixed, k, u, v), BZ._surface_first_derivs_numpy(mixed, k, u, v)):
        assert np.array_equal(a, b)


def test_face_derivatives_in_one_call_equal_the_patch_loop(corpus_dir, samples_dir):
    """``_Tessellator.surface_derivs_face`` (the boundary projections' derivatives: one
    call over the plan's patch table, session 23) gives what the loop over the cells'
    patches with ``surface_derivs`` gave, to rounding, at points spread over each face's
    parameter box and just outside it (B-spline faces of many cells, a freeform face,
    analytic faces kept in their own parameters)."""
    from ratess.meshing import _Tessellator, plan
    from ratess.occ.read import load
    from ratess.occ.topology import extract

    rng = np.random.default_rng(5)
    n = 0
    for path in (corpus_dir / "occt" / "bug32596_abc_0_13.step", samples_dir / "freeform.step",
                 samples_dir / "bracket.step"):
        model = extract(load(str(path)), workers=1).model
        for pl in plan(model, 0.5):
            if not pl.ok:
                continue
            u0, u1, v0, v1 = pl.face.uv_bounds
            du, dv = 0.01 * (u1 - u0), 0.01 * (v1 - v0)
            uv = np.column_stack([rng.uniform(u0 - du, u1 + du, 40), rng.uniform(v0 - dv, v1 + dv, 40)])
            got = _Tessellator.surface_derivs_face(pl, uv)
            ref = _Tessellator._surface_derivs_face_reference(pl, uv)
            for a, b in zip(got, ref):
                scale = float(np.abs(b).max()) + 1.0
                np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-11 * scale)
            n += 1
    assert n > 100


def _curve3d(rng, P: int, degrees: list[int], circle: bool):
    """A random continuous 3D piecewise rational curve (:func:`_pcurve`), or with
    ``circle`` a full circle of radius up to 1e3 in ``P`` exact rational quadratic arcs
    (weights cos of the half angle), far from the origin or not."""
    if not circle:
        return _pcurve(rng, P, degrees, dim=3)[0]
    P = max(P, 3)
    R = 10.0 ** rng.uniform(-2, 3)
    c = rng.normal(size=3) * 10.0 ** rng.uniform(0, 6)
    ang = np.linspace(0.0, 2 * np.pi, P + 1)
    pieces = []
    for k in range(P):
        a0, a1 = ang[k], ang[k + 1]
        h = 0.5 * (a1 - a0)
        am = 0.5 * (a0 + a1)
        p0 = c + R * np.array([np.cos(a0), np.sin(a0), 0.0])
        p2 = c + R * np.array([np.cos(a1), np.sin(a1), 0.0])
        p1 = c + R / np.cos(h) * np.array([np.cos(am), np.sin(am), 0.0])
        w = np.array([1.0, np.cos(h), 1.0])
        pieces.append(BezierCurvePiece(float(a0), float(a1), np.column_stack([np.array([p0, p1, p2]) * w[:, None], w])))
    return PiecewiseCurve(pieces, [1] * (P - 1))


@needs_edges_kernel
@given(seed=st.integers(0, 10_000), P=st.integers(1, 8), circle=st.booleans(), conic=st.booleans(),
       degrees=st.sampled_from([[1], [2], [3], [1, 2, 3], [4, 5, 9], [2, 7, 25]]),
       eps_rel=st.sampled_from([1e-1, 1e-3, 1e-5, 1e-8]))
def test_compiled_edge_seed_equals_numpy(seed, P, circle, conic, degrees, eps_rel):
    """ratess._cedges.edge_seed (session 10) gives meshing._edge_initial_params' numpy
    seed bit for bit: the "new-tw" step per piece, the conic counts, the uniform
    parameters and the dropped breaks (random curves of degrees 1-25, full circles
    in 3-8 arcs far from the origin, tolerances from 1e-1 to 1e-8 of the size)."""
    from ratess import meshing as MS
    from ratess.brep import Edge, Model

    rng = np.random.default_rng(seed)
    pc = _curve3d(rng, P, degrees, circle)
    pts = np.concatenate([p.net[:, :3] / p.net[:, 3:] for p in pc.pieces])
    eps = float(eps_rel * np.linalg.norm(pts.max(0) - pts.min(0)) + 1e-300)
    model = Model(vertices=[], edges=[Edge(0, pc.t_range, (0, 1), 0.0, False, pc)], faces=[], bodies=[])
    fast = MS._edge_initial_params(model, 0, eps, "new-tw", conic=conic)
    assert MS._edge_seed_compiled(pc, eps, conic) is not None
    import unittest.mock as um

    with um.patch.object(MS, "_compiled_seed", None):
        slow = MS._edge_initial_params(model, 0, eps, "new-tw", conic=conic)
    assert fast.dtype == slow.dtype and np.array_equal(fast, slow)


@pytest.mark.occ
@needs_edges_kernel
def test_compiled_sampling_round_equals_numpy(samples_dir, corpus_dir):
    """ratess._cedges.use_round (session 10), one round of the edge sampler, gives
    meshing._use_round_numpy's split counts, sliver terms and inside flags bit for bit
    on every use of every face of real models (bracket.step; as1-oc-214, B-spline and
    analytic faces with seed layers), on the sampler's own samples and on coarser and
    finer ones, with and without the grid spacing, also where pcurve breaks lie inside
    an interval (its cuts, session 13); it declines only at a jump of a pcurve inside an
    interval (none here)."""
    from ratess import meshing as MS
    from ratess.api import resolve_tolerance
    from ratess.edges import merge_params
    from ratess.occ.read import load
    from ratess.occ.topology import extract

    compared = declined = 0
    for path, tol_rel in ((samples_dir / "bracket.step", 1e-3), (corpus_dir / "asitus" / "as1-oc-214.stp", 1e-2)):
        model = extract(load(str(path))).model
        tol = resolve_tolerance(model, None, tol_rel)
        tess = MS._Tessellator(model, tol, "best", dict(MS.DEFAULT_SHARES))
        tess.sample_edges()
        for plan in tess.plans:
            if not plan.ok:
                continue
            for loop in plan.face.loops:
                for use in loop.uses:
                    t = tess.edge_t[use.edge]
                    mids = 0.5 * (t[:-1] + t[1:])
                    for tt in (t, t[::2] if len(t) > 4 else t, merge_params([t, mids], t[0], t[-1])):
                        if tt[-1] != t[-1]:
                            tt = np.append(tt, t[-1])
                        for spacing in (0.0, 0.5, 1.0):
                            a = MS._use_round_compiled(plan, use.pcurve, tt, spacing)
                            if a is None:
                                declined += 1
                                continue
                            b = MS._use_round_numpy(plan, use.pcurve, tt, spacing)
                            for x, y in zip(a, b):
                                assert x.dtype == y.dtype and np.array_equal(x, y)
                            compared += 1
    assert compared > 1000 and declined == 0


# ------------------------------------------------------------------ triangulate's bookkeeping (session 10)

from ratess import domain as DM  # noqa: E402
from ratess.errors import ConversionError  # noqa: E402

needs_domain_kernel = pytest.mark.skipif(not DM.COMPILED, reason="ratess._cdomain is not built")


def _star(rng, n: int, r0: float, r1: float) -> np.ndarray:
    gaps = rng.uniform(0.55, 1.0, n)
    ang = np.cumsum(gaps) / gaps.sum() * 2 * np.pi
    r = rng.uniform(r0, r1, n)
    return np.c_[r * np.cos(ang), r * np.sin(ang)]


def _loop(start: int, n: int) -> np.ndarray:
    i = np.arange(n)
    return np.c_[start + i, start + (i + 1) % n]


def _domain(seed: int, n: int, n_inner: int, hole: bool, knot: bool, dup: bool, broken: int):
    """A star-shaped outer loop (radii 0.5-1), optionally a hole (radii < 0.3, clockwise),
    interior points in the ring between them, a vertical constraint polyline through
    interior points (a knot line), duplicated points, and one of several defects
    (``broken``: 0 none, 1 an open loop, 2 a point outside, 3 an interior point on a
    boundary segment, 4 two crossing constraints, 5 a bow-tie loop, 6 a constraint
    leaving the domain)."""
    rng = np.random.default_rng(seed)
    outer = _star(rng, n, 0.5, 1.0)
    pts = [outer]
    segs = [_loop(0, n)]
    nb = n
    if hole:
        m = max(3, n // 2)
        pts.append(_star(rng, m, 0.1, 0.3)[::-1])
        segs.append(_loop(nb, m))
        nb += m
    if broken == 5:  # swap two outer points: the loop crosses itself
        pts[0] = pts[0].copy()
        pts[0][[0, 1]] = pts[0][[1, 0]]
    ang = rng.uniform(0, 2 * np.pi, n_inner)
    rad = rng.uniform(0.32, 0.48, n_inner)
    inner = [np.c_[rad * np.cos(ang), rad * np.sin(ang)]]
    extra = []
    base = nb + n_inner
    if knot:  # a vertical constraint at u = 0.4 (inside the ring) with points on it
        ys = np.sort(rng.uniform(-0.15, 0.15, 3))
        inner.append(np.c_[np.full(3, 0.4), ys])
        extra += [[base, base + 1], [base + 1, base + 2]]
        base += 3
    if broken == 2:
        inner.append(np.array([[2.0, 2.0]]))
        base += 1
    if broken == 3:
        inner.append(0.5 * (outer[:1] + outer[1:2]))
        base += 1
    if broken == 4:  # two crossing constraints: pythoncdt splits them (a Steiner point)
        inner.append(np.array([[-0.4, -0.05], [-0.4, 0.05], [-0.45, 0.0], [-0.35, 0.0]]))
        extra += [[base, base + 1], [base + 2, base + 3]]
        base += 4
    if broken == 6:
        inner.append(np.array([[0.4, 0.0], [3.0, 0.0]]))
        extra += [[base, base + 1]]
        base += 2
    P = np.vstack(pts + inner)
    if dup and n_inner:
        P = np.vstack([P, P[nb:nb + 1], P[:1]])
    S = np.vstack(segs + [np.array(extra, dtype=np.int64).reshape(-1, 2)])
    if broken == 1:
        S = S[1:]
    return P, S, nb


def _outcome(fn, *args):
    try:
        return fn(*args), None
    except ConversionError as exc:
        return None, str(exc)


@needs_domain_kernel
@given(seed=st.integers(0, 10_000), n=st.integers(3, 40), n_inner=st.integers(0, 30), hole=st.booleans(),
       knot=st.booleans(), dup=st.booleans(), broken=st.sampled_from([0, 0, 0, 1, 2, 3, 4, 5, 6]),
       on_tol=st.sampled_from([0.0, 1e-12]))
def test_compiled_triangulate_equals_numpy(seed, n, n_inner, hole, knot, dup, broken, on_tol):
    """triangulate's bookkeeping in C (ratess._cdomain) gives the numpy path's arrays
    (points, triangles, vertex map, constraint edges, their origins and boundary flags:
    values and dtypes) or the same error message, on random domains with holes, knot
    lines, duplicate points, crossing constraints (pythoncdt splits them) and defects."""
    P, S, nb = _domain(seed, n, n_inner, hole, knot, dup, broken)
    pts = DM._as_points(P, "points")
    segs = DM._as_segments(S, len(pts), "segments")
    is_bnd = np.all(segs < nb, axis=1)
    a, ea = _outcome(DM._triangulate_compiled, pts, segs, nb, is_bnd, on_tol)
    b, eb = _outcome(DM._triangulate_numpy, pts, segs, nb, is_bnd, 0.0, on_tol)
    assert ea == eb
    if a is None:
        return
    for f in ("points", "triangles", "vertex_map", "edges", "edge_origin", "edge_boundary"):
        x, y = getattr(a, f), getattr(b, f)
        assert x.dtype == y.dtype, f
        assert np.array_equal(x, y), f
    if broken == 0:  # a valid domain: its triangles cover the ring's area
        tri = a.points[a.triangles]
        d1, d2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
        assert np.all(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0] > 0)


@needs_domain_kernel
def test_triangulate_runs_the_compiled_bookkeeping(monkeypatch):
    """triangulate takes the compiled path for exact duplicates (merge_tol 0) and numpy's
    for merge_tol > 0 or without the module."""
    calls = []
    real = DM._triangulate_compiled
    monkeypatch.setattr(DM, "_triangulate_compiled", lambda *a: calls.append("c") or real(*a))
    sq = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    DM.triangulate(sq, _loop(0, 4), 4)
    assert calls == ["c"]
    DM.triangulate(sq, _loop(0, 4), 4, merge_tol=1e-12)
    assert calls == ["c"]
    monkeypatch.setattr(DM, "_cdomain", None)
    DM.triangulate(sq, _loop(0, 4), 4)
    assert calls == ["c"]


@needs_domain_kernel
@given(seed=st.integers(0, 10_000), n=st.integers(3, 60), N=st.integers(0, 300), snap=st.booleans(),
       hole=st.booleans(), on_boundary=st.booleans())
def test_compiled_inside_domain_equals_numpy(seed, n, N, snap, hole, on_boundary):
    """domain.inside_domain's pair loop in C (ratess._cdomain.inside_counts) classifies
    every point as the numpy loop does: random star loops (with a hole), query points
    anywhere, on vertices, on edge midpoints and, snapped to a 1/8 grid with the loops,
    exactly on axis-aligned and slanted edges."""
    rng = np.random.default_rng(seed)
    loops = [_star(rng, n, 0.5, 1.0)]
    if hole:
        loops.append(_star(rng, max(3, n // 2), 0.1, 0.3)[::-1])
    if snap:
        loops = [np.round(L * 8.0) / 8.0 for L in loops]
    pts = np.vstack(loops)
    segs = np.vstack([_loop(sum(len(x) for x in loops[:i]), len(L)) for i, L in enumerate(loops)])
    q = rng.uniform(-1.1, 1.1, size=(N, 2))
    if snap:
        q = np.round(q * 8.0) / 8.0
    q = np.vstack([q, pts, 0.5 * (pts[segs[:, 0]] + pts[segs[:, 1]])])
    import unittest.mock as um

    a = DM.inside_domain(q, pts, segs, on_boundary=on_boundary)
    with um.patch.object(DM, "_cdomain", None):
        b = DM.inside_domain(q, pts, segs, on_boundary=on_boundary)
    assert a.dtype == b.dtype and np.array_equal(a, b)


# ------------------------------------------------------------------ the whole mesher, both ways


@pytest.mark.occ
@needs_kernel
@needs_edges_kernel
@needs_surfaces_kernel
@needs_bezier_kernel
@needs_domain_kernel
def test_mesher_without_the_compiled_loops(samples_dir, corpus_dir, monkeypatch):
    """The fallback (no C compiler: every loop in numpy) meshes a model as the compiled
    loops do: the same triangles, vertices within rounding, certified within tol, the
    same bound (bracket.step; as1-oc-214, an assembly of analytic and B-spline faces)."""
    from scipy.spatial import cKDTree

    from ratess import meshing as MS
    from ratess.api import resolve_tolerance
    from ratess.meshing import tessellate
    from ratess.occ.read import load
    from ratess.occ.topology import extract

    for path, tol_rel in ((samples_dir / "bracket.step", 1e-3), (corpus_dir / "asitus" / "as1-oc-214.stp", 1e-2)):
        model = extract(load(str(path))).model
        tol = resolve_tolerance(model, None, tol_rel)
        fast = tessellate(model, tol, workers=1)
        with monkeypatch.context() as m:
            m.setattr(TR, "_compiled_ratios", None)
            m.setattr(E, "_compiled_bulges", None)
            m.setattr(E, "_compiled_points", None)
            m.setattr(SF, "_compiled_bounds", None)
            m.setattr(BZ, "_compiled_restrict", None)
            m.setattr(DM, "_cdomain", None)
            m.setattr(BZ, "_compiled_points", None)
            m.setattr(MS, "_compiled_seed", None)
            m.setattr(MS, "_compiled_round", None)
            slow = tessellate(model, tol, workers=1)
        assert fast.certified and slow.certified
        assert fast.bound <= tol and slow.bound <= tol
        Vf, Tf = fast.combined()[:2]
        Vs, Ts = slow.combined()[:2]
        assert Tf.shape == Ts.shape
        d, _ = cKDTree(Vs).query(Vf)
        assert d.max() <= 1e-9 * max(1.0, float(np.abs(Vs).max()))
        assert abs(fast.bound - slow.bound) <= 1e-12 * tol


@needs_domain_kernel
@given(seed=st.integers(0, 10_000), P=st.integers(2, 40), S=st.integers(0, 128), grid=st.booleans())
def test_compiled_crossing_pairs_equal_numpy(seed, P, S, grid):
    """ratess._cdomain.crossing_pairs_all (session 13), the pair test of
    domain.crossing_segments up to 128 segments, gives the numpy reference's pairs
    (_crossing_segments_naive) exactly: points on a small integer grid (collinear,
    overlapping and touching segments, shared ends, zero-length segments) or random."""
    rng = np.random.default_rng(seed)
    pts = rng.integers(0, 5, size=(P, 2)).astype(float) if grid else rng.normal(size=(P, 2))
    segs = rng.integers(0, P, size=(S, 2))
    got = DM.crossing_segments(pts, segs)
    ref = DM._crossing_segments_naive(pts, segs)
    assert got.dtype == ref.dtype == np.int64 and got.shape == ref.shape
    assert np.array_equal(got, ref)


# ----------------------------------------------------------------------------- the certificate's cell lookups


@pytest.fixture(scope="module")
def cell_plans():
    """Plans of the samples' faces at 1e-3 (some with a seed layer, some without)."""
    from pathlib import Path

    from ratess.api import resolve_tolerance
    from ratess.meshing import DEFAULT_SHARES, _plan_faces_all
    from ratess.occ.read import load
    from ratess.occ.topology import extract

    samples = Path(__file__).resolve().parent.parent / "samples"
    out = []
    for name in ("freeform.step", "vase.step", "bracket.step", "sphere.step"):
        m = extract(load(str(samples / name))).model
        tol = resolve_tolerance(m, None, 1e-3)
        out += [p for p in _plan_faces_all(m, list(m.faces), tol, "best", dict(DEFAULT_SHARES)) if p.ok]
    assert any(p.seed is not None for p in out) and any(p.seed is None for p in out)
    assert any(len(p.u_knots) > 2 for p in out)
    return out


def _coord(knots: np.ndarray, lo: float, hi: float):
    span = hi - lo
    return st.one_of(st.sampled_from(knots.tolist()),  # on a knot or cut line
                     st.floats(lo - 0.1 * span, hi + 0.1 * span, allow_nan=False),
                     st.sampled_from(knots.tolist()).map(lambda k: k + 1e-10 * span))  # a hair past one


@given(st.data())
def test_cell_bounds_compiled_equals_numpy(cell_plans, data):
    """meshing._cell_bounds (the C loops of ratess._cdomain) gives the arrays of its numpy
    reference, bit for bit: the face-parameter triangles, each triangle's patch, whether
    it lies within one, and its bounds (the boundary ones where it touches the boundary,
    the seed patch's where a seed patch holds it), for triangles with vertices on knot
    and seed cut lines, a hair past them, and outside the face's range."""
    from ratess import meshing as M

    if M._compiled_cell_bounds is None:
        pytest.skip("ratess._cdomain is not built")
    plan = data.draw(st.sampled_from(cell_plans))
    sp = plan.seeds
    uk = np.union1d(plan.u_knots, sp.u_knots)
    vk = np.union1d(plan.v_knots, sp.v_knots)
    T = data.draw(st.integers(1, 12))
    pts = [(data.draw(_coord(uk, uk[0], uk[-1])), data.draw(_coord(vk, vk[0], vk[-1]))) for _ in range(3 * T)]
    sc = np.array([1.0 / M._median(sp.du_face), 1.0 / M._median(sp.dv_face)])
    tri_s = np.array(pts, dtype=np.float64).reshape(T, 3, 2) * sc
    touches = np.array(data.draw(st.lists(st.booleans(), min_size=T, max_size=T)))
    tiny_u = 1e-9 * (plan.u_knots[-1] - plan.u_knots[0])
    tiny_v = 1e-9 * (plan.v_knots[-1] - plan.v_knots[0])
    got = M._cell_bounds(plan, sp, tri_s, sc, touches, tiny_u, tiny_v)
    want = M._cell_bounds_numpy(plan, sp, tri_s, sc, touches, tiny_u, tiny_v)
    for g, w in zip(got, want):
        assert g.dtype == w.dtype and g.shape == w.shape and g.tobytes() == w.tobytes()


def test_cell_bounds_fall_back_on_tables_it_cannot_read(cell_plans):
    """A plan whose tables are not C-contiguous of the expected types goes through the
    numpy reference (the same arrays), not the C loops."""
    from dataclasses import replace

    from ratess import meshing as M

    plan = next(p for p in cell_plans if len(p.patches) >= 2)
    odd = replace(plan, D_int=np.repeat(plan.D_int, 2, axis=0)[::2])  # (the same values, every other row)
    assert M._cell_arrays(odd) is None and M._cell_arrays(plan) is not None
    rng = np.random.default_rng(5)
    lo = np.array([plan.u_knots[0], plan.v_knots[0]])
    hi = np.array([plan.u_knots[-1], plan.v_knots[-1]])
    tri = lo + rng.uniform(size=(20, 3, 2)) * (hi - lo)
    touches = rng.uniform(size=20) < 0.5
    sc = np.array([2.0, 0.5])
    got = M._cell_bounds(odd, odd, tri * sc, sc, touches, 1e-12, 1e-12)
    want = M._cell_bounds_numpy(plan, plan, tri * sc, sc, touches, 1e-12, 1e-12)
    assert all(g.tobytes() == w.tobytes() for g, w in zip(got, want))


@needs_domain_kernel
@given(seed=st.integers(0, 10**6), L=st.integers(1, 4))
def test_compiled_boundary_columns_equal_numpy(seed, L):
    """The boundary polylines' index columns (session 30) against their numpy
    reference, array for array: loops of one to several uses, each walked along or
    against its edge, uses of one point (a two-sample edge) and of many."""
    from ratess import meshing as M

    rng = np.random.default_rng(seed)
    edges, counts, revs, loop_n = [], [], [], []
    for _ in range(L):
        U = int(rng.integers(1, 7))
        c = [int(x) for x in rng.integers(1, 12, U)]
        edges += [int(x) for x in rng.integers(0, 500, U)]
        counts += c
        revs += [bool(x) for x in rng.random(U) < 0.5]
        loop_n.append(sum(c))
    B = sum(counts)
    got = [np.empty((B, 2), dtype=np.int64) for _ in range(3)]
    M._compiled_boundary_columns(np.array(edges, dtype=np.int64), np.array(counts, dtype=np.int64),
                                 np.array(revs, dtype=np.uint8), np.array(loop_n, dtype=np.int64), *got)
    want = M._boundary_columns_numpy(edges, counts, revs, loop_n)
    assert all(g.dtype == w.dtype and g.tobytes() == w.tobytes() for g, w in zip(got, want))
