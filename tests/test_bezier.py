"""Tests of ratess.bezier (pure numpy, no OCP).

Every fast path is compared with a naive reference written here with Python loops and
``math.comb`` (explicit ``C(n,i) t^i (1-t)^(n-i)`` sums, explicit derivatives of the basis,
the quotient rule written in a different algebraic form), with finite differences as a
sanity check of the derivative formulas, and with exact rational arithmetic at degree 20.

Tolerances for projected quantities are scaled by a running magnitude bound (the size of
the terms that cancel), not by the result alone: a rational curve whose weights span
1e-3..1e3 genuinely loses that many digits in any floating-point implementation.
"""
from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from ratess import bezier as bz
from ratess.errors import InvalidInputError

EPS = np.finfo(np.float64).eps

# ----------------------------------------------------------------------------------------
# naive references (Python loops, math.comb)
# ----------------------------------------------------------------------------------------


def falling(a: int, k: int) -> int:
    """a (a-1) ... (a-k+1); 0 when k > a >= 0."""
    out = 1
    for j in range(k):
        out *= a - j
    return out


def naive_basis_deriv(n: int, i: int, t: float, k: int = 0) -> float:
    """d^k/dt^k of C(n,i) t^i (1-t)^(n-i), by the Leibniz rule on the two powers."""
    j = n - i
    total = 0.0
    for l in range(k + 1):
        a = falling(i, l)
        b = falling(j, k - l)
        if a == 0 or b == 0:
            continue
        total += math.comb(k, l) * a * t ** (i - l) * (-1) ** (k - l) * b * (1.0 - t) ** (j - k + l)
    return math.comb(n, i) * total


def naive_curve_h(P, t: float, k: int = 0) -> np.ndarray:
    P = np.asarray(P, dtype=float)
    n = P.shape[0] - 1
    out = np.zeros(P.shape[1])
    for i in range(n + 1):
        out += naive_basis_deriv(n, i, t, k) * P[i]
    return out


def naive_curve_point(P, t: float) -> np.ndarray:
    h = naive_curve_h(P, t)
    return h[:-1] / h[-1]


def naive_curve_derivs(P, t: float) -> np.ndarray:
    """(3, d): r, r', r'' written as r' = (R'w - Rw')/w^2 and
    r'' = ((R''w - Rw'') w - 2 w' (R'w - Rw')) / w^3."""
    H0, H1, H2 = (naive_curve_h(P, t, k) for k in range(3))
    R0, R1, R2 = H0[:-1], H1[:-1], H2[:-1]
    w0, w1, w2 = H0[-1], H1[-1], H2[-1]
    r = R0 / w0
    num1 = R1 * w0 - R0 * w1
    r1 = num1 / w0**2
    r2 = ((R2 * w0 - R0 * w2) * w0 - 2.0 * w1 * num1) / w0**3
    return np.stack([r, r1, r2])


def naive_surface_h(S, u: float, v: float, ku: int = 0, kv: int = 0) -> np.ndarray:
    S = np.asarray(S, dtype=float)
    n, m = S.shape[0] - 1, S.shape[1] - 1
    out = np.zeros(S.shape[2])
    for i in range(n + 1):
        bu = naive_basis_deriv(n, i, u, ku)
        for j in range(m + 1):
            out += bu * naive_basis_deriv(m, j, v, kv) * S[i, j]
    return out


def naive_surface_derivs(S, u: float, v: float) -> np.ndarray:
    """(6, d) projected (s, s_u, s_v, s_uu, s_uv, s_vv), from s w = R differentiated:
    R_a = s_a w + s w_a, R_ab = s_ab w + s_a w_b + s_b w_a + s w_ab, solved for s_ab."""
    order = [(0, 0), (1, 0), (0, 1), (2, 0), (1, 1), (0, 2)]
    H = {ab: naive_surface_h(S, u, v, *ab) for ab in order}
    R = {ab: h[:-1] for ab, h in H.items()}
    w = {ab: h[-1] for ab, h in H.items()}
    s = R[0, 0] / w[0, 0]
    su = (R[1, 0] - s * w[1, 0]) / w[0, 0]
    sv = (R[0, 1] - s * w[0, 1]) / w[0, 0]
    suu = (R[2, 0] - s * w[2, 0] - 2.0 * su * w[1, 0]) / w[0, 0]
    suv = (R[1, 1] - s * w[1, 1] - su * w[0, 1] - sv * w[1, 0]) / w[0, 0]
    svv = (R[0, 2] - s * w[0, 2] - 2.0 * sv * w[0, 1]) / w[0, 0]
    return np.stack([s, su, sv, suu, suv, svv])


def naive_hodograph(P, k: int) -> np.ndarray:
    P = np.asarray(P, dtype=float)
    n = P.shape[0] - 1
    rows = []
    for i in range(n - k + 1):
        acc = np.zeros(P.shape[1:])
        for j in range(k + 1):
            acc += (-1) ** (k - j) * math.comb(k, j) * P[i + j]
        rows.append(falling(n, k) * acc)
    return np.array(rows).reshape((max(n - k + 1, 0),) + P.shape[1:])


def naive_elevate_once(P) -> np.ndarray:
    P = np.asarray(P, dtype=float)
    n = P.shape[0] - 1
    out = np.zeros((n + 2,) + P.shape[1:])
    for i in range(n + 2):
        a = i / (n + 1)
        if i > 0:
            out[i] += a * P[i - 1]
        if i <= n:
            out[i] += (1.0 - a) * P[i]
    return out


def naive_multiply(a, b) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    p, q = a.shape[0] - 1, b.shape[0] - 1
    out = []
    for k in range(p + q + 1):
        acc = 0.0
        for i in range(max(0, k - q), min(p, k) + 1):
            acc = acc + math.comb(p, i) * math.comb(q, k - i) / math.comb(p + q, k) * a[i] * b[k - i]
        out.append(acc * np.ones(np.broadcast_shapes(a.shape[1:], b.shape[1:])))
    return np.array(out)


def naive_poly_eval(c, t: float):
    """sum_i c_i B_i^n(t) for coefficients along axis 0."""
    c = np.asarray(c, dtype=float)
    n = c.shape[0] - 1
    return sum(math.comb(n, i) * t**i * (1 - t) ** (n - i) * c[i] for i in range(n + 1))


def naive_power_eval(a, t: float):
    a = np.asarray(a, dtype=float)
    return sum(a[k] * t**k for k in range(a.shape[0]))


# ----------------------------------------------------------------------------------------
# magnitude bounds for tolerances
# ----------------------------------------------------------------------------------------


def l1(x: np.ndarray, axis: int = -1) -> np.ndarray:
    """Sum of absolute values: an upper bound of the Euclidean norm that does not underflow
    for tiny coordinates (np.linalg.norm squares them)."""
    return np.abs(x).sum(axis=axis)


def curve_scales(P, t: np.ndarray) -> np.ndarray:
    """(3, T): running bounds on the size of the terms in r, r', r'' (what rounding acts on).

    A_k: bound on |k-th homogeneous derivative| terms, perm(n,k) 2^k max|row|;
    m0 = (|R|_abs + |r| w) / w, m1 = (A1R + m0 A1w) / w, m2 = (A2R + 2 m1 A1w + m0 A2w) / w.
    """
    P = np.asarray(P, dtype=float)
    n = P.shape[0] - 1
    R, w = P[:, :-1], P[:, -1]
    Rmax = l1(R).max()
    wmax = w.max()
    wt = bz.curve_eval_h(P, t)[:, -1]
    A = [falling(n, k) * 2**k for k in range(3)]
    m0 = (Rmax + l1(bz.curve_eval(P, t)) * wmax) / wt
    m1 = (A[1] * Rmax + m0 * A[1] * wmax) / wt
    m2 = (A[2] * Rmax + 2 * m1 * A[1] * wmax + m0 * A[2] * wmax) / wt
    return np.stack([m0, m1, m2])


def surface_scales(S, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(6, N) magnitude bounds for (s, s_u, s_v, s_uu, s_uv, s_vv), as in curve_scales."""
    S = np.asarray(S, dtype=float)
    n, m = S.shape[0] - 1, S.shape[1] - 1
    Rmax = l1(S[..., :-1]).max()
    wmax = S[..., -1].max()
    wt = bz.surface_eval_h(S, u, v)[:, -1]
    au, av = 2 * n, 2 * m
    auu, auv, avv = 4 * n * n, 4 * n * m, 4 * m * m
    m0 = (Rmax + l1(bz.surface_eval(S, u, v)) * wmax) / wt
    mu = (au * Rmax + m0 * au * wmax) / wt
    mv = (av * Rmax + m0 * av * wmax) / wt
    muu = (auu * Rmax + 2 * mu * au * wmax + m0 * auu * wmax) / wt
    muv = (auv * Rmax + mu * av * wmax + mv * au * wmax + m0 * auv * wmax) / wt
    mvv = (avv * Rmax + 2 * mv * av * wmax + m0 * avv * wmax) / wt
    return np.stack([m0, mu, mv, muu, muv, mvv])


def assert_close_scaled(actual, expected, scale, rtol=1e-11):
    """|actual - expected| <= rtol * scale (scale broadcast over the trailing axis)."""
    actual = np.asarray(actual)
    expected = np.asarray(expected)
    assert actual.shape == expected.shape, (actual.shape, expected.shape)
    err = np.abs(actual - expected)
    lim = rtol * np.asarray(scale)[..., None] + 1e-300
    bad = err > lim
    assert not bad.any(), f"max err/limit = {(err / lim).max():.3g} at {np.argwhere(bad)[0]}"


# ----------------------------------------------------------------------------------------
# strategies
# ----------------------------------------------------------------------------------------

coord = st.floats(-1e4, 1e4, allow_nan=False, allow_infinity=False)
moderate_coord = st.floats(-10.0, 10.0, allow_nan=False, allow_infinity=False)
log_weight = st.floats(-3.0, 3.0).map(lambda e: 10.0**e)
moderate_weight = st.floats(np.log10(0.5), np.log10(2.0)).map(lambda e: 10.0**e)
unit = st.floats(0.0, 1.0, allow_nan=False)


@st.composite
def curve_nets(draw, max_degree=7, coords=coord, weights=log_weight, dims=(1, 2, 3), min_degree=0):
    n = draw(st.integers(min_degree, max_degree))
    d = draw(st.sampled_from(dims))
    pts = np.array(draw(st.lists(st.lists(coords, min_size=d, max_size=d), min_size=n + 1, max_size=n + 1)))
    w = np.array(draw(st.lists(weights, min_size=n + 1, max_size=n + 1)))
    return np.column_stack([pts * w[:, None], w])


@st.composite
def surface_nets(draw, max_degree=4, coords=coord, weights=log_weight, dims=(1, 2, 3)):
    n = draw(st.integers(0, max_degree))
    m = draw(st.integers(0, max_degree))
    d = draw(st.sampled_from(dims))
    cnt = (n + 1) * (m + 1)
    pts = np.array(draw(st.lists(st.lists(coords, min_size=d, max_size=d), min_size=cnt, max_size=cnt)))
    w = np.array(draw(st.lists(weights, min_size=cnt, max_size=cnt)))
    S = np.column_stack([pts * w[:, None], w]).reshape(n + 1, m + 1, d + 1)
    return S


params = st.lists(unit, min_size=1, max_size=6).map(np.array)
pairs = st.integers(1, 5).flatmap(lambda N: st.tuples(
    st.lists(unit, min_size=N, max_size=N).map(np.array),
    st.lists(unit, min_size=N, max_size=N).map(np.array)))


def hscale(P) -> float:
    """Magnitude of a homogeneous net: rounding in any Bernstein evaluation is relative to it."""
    return float(np.abs(np.asarray(P)).max())


# ----------------------------------------------------------------------------------------
# basis and curve evaluation
# ----------------------------------------------------------------------------------------


@pytest.mark.parametrize("n", [0, 1, 2, 3, 7, 12, 20, 25])
def test_bernstein_matrix_matches_naive(n):
    t = np.concatenate([[0.0, 1.0], np.random.default_rng(n).random(9)])
    B = bz.bernstein_matrix(n, t)
    assert B.shape == (t.size, n + 1)
    ref = np.array([[math.comb(n, i) * tk**i * (1 - tk) ** (n - i) for i in range(n + 1)] for tk in t])
    np.testing.assert_allclose(B, ref, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(B.sum(axis=1), 1.0, rtol=1e-14)


def test_bernstein_matrix_scalar_keeps_batch_axis():
    B = bz.bernstein_matrix(3, 0.25)
    assert B.shape == (1, 4)
    np.testing.assert_allclose(B[0], [27 / 64, 27 / 64, 9 / 64, 1 / 64])


@given(curve_nets(), params)
def test_curve_eval_matches_naive(P, t):
    H = bz.curve_eval_h(P, t)
    assert H.shape == (t.size, P.shape[1])
    ref = np.array([naive_curve_h(P, tk) for tk in t])
    assert_close_scaled(H, ref, np.full(t.size, hscale(P)), rtol=1e-13)
    r = bz.curve_eval(P, t)
    assert r.shape == (t.size, P.shape[1] - 1)
    ref_r = np.array([naive_curve_point(P, tk) for tk in t])
    assert_close_scaled(r, ref_r, curve_scales(P, t)[0], rtol=1e-13)


@given(curve_nets(), params, st.integers(0, 4))
def test_curve_derivs_h_matches_naive(P, t, order):
    D = bz.curve_derivs_h(P, t, order=order)
    assert D.shape == (order + 1, t.size, P.shape[1])
    n = P.shape[0] - 1
    for k in range(order + 1):
        ref = np.array([naive_curve_h(P, tk, k) for tk in t])
        scale = falling(n, k) * 2**k * hscale(P)
        assert_close_scaled(D[k], ref, np.full(t.size, scale), rtol=1e-13)
        if k > n:
            assert np.all(D[k] == 0.0)


@given(curve_nets(), params)
def test_curve_derivs_match_naive_quotient_rule(P, t):
    D = bz.curve_derivs(P, t)
    assert D.shape == (3, t.size, P.shape[1] - 1)
    ref = np.array([naive_curve_derivs(P, tk) for tk in t]).transpose(1, 0, 2)
    assert_close_scaled(D, ref, curve_scales(P, t), rtol=1e-12)


@given(curve_nets(coords=moderate_coord, weights=moderate_weight, dims=(2, 3)), params)
def test_curve_derivs_tight_on_moderate_nets(P, t):
    """With weights within a factor 4 there is little cancellation: compare relatively."""
    D = bz.curve_derivs(P, t)
    ref = np.array([naive_curve_derivs(P, tk) for tk in t]).transpose(1, 0, 2)
    size = np.linalg.norm(ref, axis=2, keepdims=True).max(axis=1, keepdims=True)
    floor = 1e-12 * (1 + np.abs(P).max()) * 8.0 ** np.arange(3)[:, None, None]
    assert np.all(np.abs(D - ref) <= 1e-11 * size + floor)


@given(curve_nets(coords=moderate_coord, weights=moderate_weight, max_degree=6, dims=(1, 2, 3)),
       st.floats(0.05, 0.95))
def test_curve_derivs_agree_with_finite_differences(P, t0):
    """Central differences of the naive projected evaluation (sanity of the formulas)."""
    D = bz.curve_derivs(P, np.array([t0]))[:, 0]
    h1, h2 = 1e-5, 1e-3
    f = lambda x: naive_curve_point(P, x)  # noqa: E731
    fd1 = (f(t0 + h1) - f(t0 - h1)) / (2 * h1)
    fd2 = (f(t0 + h2) - 2 * f(t0) + f(t0 - h2)) / h2**2
    size = curve_scales(P, np.array([t0]))[:, 0]
    np.testing.assert_allclose(fd1, D[1], atol=1e-5 * size[1])
    np.testing.assert_allclose(fd2, D[2], atol=1e-4 * size[2])


def test_curve_derivs_known_circle():
    """Quarter circle as a rational quadratic: |r| = 1, r' perpendicular to r, and
    |r''| from the known parameterization r(t) = ((1-t^2), 2t)/(1+t^2)... with weights
    (1, 1, 2) and points (1,0), (1,1), (0,1) the curve is the unit quarter circle."""
    w = np.array([1.0, 1.0, 2.0])
    pts = np.array([[1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    P = np.column_stack([pts * w[:, None], w])
    t = np.linspace(0.0, 1.0, 11)
    r, r1, r2 = bz.curve_derivs(P, t)
    # x = (1 - t^2)/(1 + t^2), y = 2t/(1 + t^2) after the substitution below
    np.testing.assert_allclose(np.linalg.norm(r, axis=1), 1.0, rtol=1e-14)
    np.testing.assert_allclose(np.einsum("td,td->t", r, r1), 0.0, atol=1e-13)
    # closed form: w(t) = (1-t)^2 + 2t(1-t) + 2t^2 = 1 + t^2, R = (1 - t^2, 2t)
    x = (1 - t**2) / (1 + t**2)
    y = 2 * t / (1 + t**2)
    np.testing.assert_allclose(r, np.column_stack([x, y]), atol=1e-15)
    dx = -4 * t / (1 + t**2) ** 2
    dy = 2 * (1 - t**2) / (1 + t**2) ** 2
    np.testing.assert_allclose(r1, np.column_stack([dx, dy]), atol=1e-14)
    ddx = (12 * t**2 - 4) / (1 + t**2) ** 3
    ddy = (4 * t**3 - 12 * t) / (1 + t**2) ** 3
    np.testing.assert_allclose(r2, np.column_stack([ddx, ddy]), atol=1e-13)


@pytest.mark.parametrize("n", [20, 25])
def test_high_degree_against_exact_arithmetic(n):
    """Degree 20/25 evaluation and derivatives vs exact rational arithmetic."""
    rng = np.random.default_rng(n)
    w = 10.0 ** rng.uniform(-1, 1, n + 1)
    P = np.column_stack([rng.uniform(-100, 100, (n + 1, 3)) * w[:, None], w])
    t = np.array([0.0, 0.1, 0.37, 0.5, 0.93, 1.0])
    D = bz.curve_derivs_h(P, t, order=2)
    Pf = [[Fraction(float(x)) for x in row] for row in P]
    for a, tk in enumerate(t):
        tf = Fraction(float(tk))
        for k in range(3):
            ref = [Fraction(0)] * 4
            for i in range(n + 1):
                # exact d^k/dt^k of the basis function
                j = n - i
                b = Fraction(0)
                for l in range(k + 1):
                    fa, fb = falling(i, l), falling(j, k - l)
                    if fa and fb:
                        b += math.comb(k, l) * fa * tf ** (i - l) * (-1) ** (k - l) * fb * (1 - tf) ** (j - k + l)
                b *= math.comb(n, i)
                for c in range(4):
                    ref[c] += b * Pf[i][c]
            ref = np.array([float(x) for x in ref])
            scale = falling(n, k) * 2**k * np.abs(P).max()
            assert np.all(np.abs(D[k, a] - ref) <= 1e-13 * scale), (k, tk, np.abs(D[k, a] - ref).max() / scale)


@given(curve_nets(), st.integers(0, 9))
def test_hodograph_matches_naive(P, k):
    H = bz.curve_hodograph_h(P, k)
    n = P.shape[0] - 1
    assert H.shape == (max(n - k + 1, 0), P.shape[1])
    assert_close_scaled(H, naive_hodograph(P, k), np.full(H.shape[0], falling(n, k) * 2**k * hscale(P)), 1e-14)


def test_hodograph_k0_is_copy():
    P = np.array([[1.0, 1.0], [4.0, 2.0]])
    H = bz.curve_hodograph_h(P, 0)
    np.testing.assert_array_equal(H, P)
    H[0, 0] = 99.0
    assert P[0, 0] == 1.0


def test_scalar_parameter_keeps_batch_axis():
    P = np.array([[0.0, 1.0], [2.0, 2.0], [1.0, 1.0]])
    assert bz.curve_eval_h(P, 0.5).shape == (1, 2)
    assert bz.curve_eval(P, 0.5).shape == (1, 1)
    assert bz.curve_derivs(P, 0.5).shape == (3, 1, 1)
    assert bz.curve_derivs_h(P, 0.5, order=1).shape == (2, 1, 2)
    assert bz.curve_eval(P, np.array([])).shape == (0, 1)


# ----------------------------------------------------------------------------------------
# rational second derivative in Bernstein form
# ----------------------------------------------------------------------------------------


@given(curve_nets(), params)
def test_rational_second_derivative_projects_to_r2(P, t):
    Q = bz.rational_second_derivative(P)
    n = P.shape[0] - 1
    assert Q.shape == (3 * n + 1, P.shape[1])
    H = bz.curve_eval_h(Q, t)  # Q's last column (w^3) is positive, so Q is a valid net
    r2 = H[:, :-1] / H[:, -1:]
    assert_close_scaled(r2, bz.curve_derivs(P, t)[2], curve_scales(P, t)[2], rtol=1e-11)


@given(curve_nets(), params)
def test_rational_second_derivative_weight_column_is_w_cubed(P, t):
    Q = bz.rational_second_derivative(P)
    w = bz.curve_eval_h(P, t)[:, -1]
    np.testing.assert_allclose(bz.curve_eval_h(Q, t)[:, -1], w**3, rtol=1e-12)


def test_rational_second_derivative_low_degrees():
    P0 = np.array([[3.0, 6.0, 1.5]])
    Q0 = bz.rational_second_derivative(P0)
    np.testing.assert_array_equal(Q0, [[0.0, 0.0, 1.5**3]])
    # degree 1 with unequal weights: r'' = -2 C w' / w^3, C = R'w - R w' constant
    P1 = np.array([[2 * 5.6, 5 * 5.6, 5.6], [1 * 0.7, 8 * 0.7, 0.7]])
    Q1 = bz.rational_second_derivative(P1)
    assert Q1.shape == (4, 3)
    t = np.linspace(0, 1, 7)
    H0, H1 = bz.curve_derivs_h(P1, t, order=1)
    C = H1[:, :2] * H0[:, 2:] - H0[:, :2] * H1[:, 2:]
    expected = -2.0 * C * H1[:, 2:] / H0[:, 2:] ** 3
    Ht = bz.curve_eval_h(Q1, t)
    np.testing.assert_allclose(Ht[:, :2] / Ht[:, 2:], expected, rtol=1e-12)
    assert np.abs(expected).min() > 0.1  # really not zero
    # degree 1 with equal weights: a straight line at constant speed, r'' = 0 exactly
    L = np.array([[0.0, 0.0, 2.0], [2.0, 4.0, 2.0]])
    np.testing.assert_allclose(bz.rational_second_derivative(L)[:, :2], 0.0, atol=1e-15)


# Table 1 of the paper (reference data): eight planar curves and the printed approx-D
# step sizes, eq. (25) with D = max_i |N_i / W_i| of r'' in rational Bernstein form, eps = 0.1.
PAPER_CURVES = {
    1: [(2, 5, 5.6), (1, 8, 0.7)],
    2: [(-3, -10, 0.96), (6, 8, 2.3), (2, 4, 0.63)],
    3: [(19, 61, 0.08), (-61, 52, 0.5), (17, 55, 1), (49, -20, 0.4)],
    4: [(1, 5, 6.1), (7, 7, 0.39), (-8, -10, 18.4), (-1, -10, 1.1), (-6, -3, 0.03)],
    5: [(53, -6, 0.7), (-7, 66, 1.8), (-64, -46, 147), (-71, 43, 6.6), (97, -68, 4), (-66, 57, 0.7)],
    6: [(36, -23, 1.7), (48, 54, 0.8), (14, -13, 0.2), (64, 13, 1), (-68, 54, 1.4), (43, -1, 0.4), (34, 92, 0.2)],
    7: [(9, 9, 1.5), (-4, 0, 3.1), (5, 0, 3.3), (-7, 0, 2.7), (10, -10, 2.6), (2, -3, 0.7), (-4, 9, 1.1),
        (1, -5, 1.3)],
    8: [(3, 2, 0.2), (-5, 8, 1.6), (1, 4, 0.8), (7, 10, 0.8), (1, -8, 1.1), (-7, 5, 1.3), (0, 10, 0.4),
        (4, 1, 0.7), (6, -1, 2.3)],
}
PRINTED_APPROX_D = {1: "0.048", 2: "0.0335", 3: "0.0039", 4: "0.0015", 5: "0.001", 6: "0.0052",
                    7: "0.0121", 8: "0.0032"}


def paper_net(k: int) -> np.ndarray:
    a = np.array(PAPER_CURVES[k], dtype=float)
    return np.column_stack([a[:, :2] * a[:, 2:], a[:, 2]])


@pytest.mark.parametrize("k", sorted(PAPER_CURVES))
def test_paper_table1_approx_d(k):
    """Within one unit of the last printed digit.  Measured: all eight round to the print
    except C7, 0.012167 vs printed 0.0121 (0.55 % off; C7 also disagrees in "new", see
    /work/shared/paper/NOTES.md)."""
    Q = bz.rational_second_derivative(paper_net(k))
    D = np.linalg.norm(Q[:, :-1] / Q[:, -1:], axis=1).max()
    delta = math.sqrt(8 * 0.1 / D)
    printed = PRINTED_APPROX_D[k]
    ulp = 10.0 ** -(len(printed.split(".")[1]))
    assert abs(delta - float(printed)) <= ulp, (delta, printed)


# ----------------------------------------------------------------------------------------
# subdivision, restriction, elevation (curves)
# ----------------------------------------------------------------------------------------


@given(curve_nets(), unit, params)
def test_split_halves_reevaluate(P, s, x):
    left, right = bz.curve_split(P, s)
    assert left.shape == right.shape == P.shape
    sc = np.full(x.size, hscale(P))
    assert_close_scaled(bz.curve_eval_h(left, x), bz.curve_eval_h(P, s * x), sc, 1e-13)
    assert_close_scaled(bz.curve_eval_h(right, x), bz.curve_eval_h(P, s + (1 - s) * x), sc, 1e-13)
    np.testing.assert_array_equal(left[-1], right[0])


def test_split_at_ends_is_degenerate_consistently():
    P = np.array([[0.0, 1.0], [3.0, 2.0], [1.0, 1.0], [4.0, 2.0]])
    left, right = bz.curve_split(P, 0.0)
    np.testing.assert_array_equal(left, np.repeat(P[:1], 4, axis=0))
    np.testing.assert_array_equal(right, P)
    left, right = bz.curve_split(P, 1.0)
    np.testing.assert_array_equal(left, P)
    np.testing.assert_array_equal(right, np.repeat(P[-1:], 4, axis=0))


@given(curve_nets(), unit, unit, params)
def test_restrict_reparameterizes(P, a, b, x):
    Q = bz.curve_restrict(P, a, b)
    assert Q.shape == P.shape
    sc = np.full(x.size, hscale(P))
    assert_close_scaled(bz.curve_eval_h(Q, x), bz.curve_eval_h(P, a + x * (b - a)), sc, 1e-12)


@given(curve_nets(), st.floats(0.01, 1.0), st.floats(0.0, 0.99))
def test_restrict_equals_two_subdivisions(P, b, frac):
    a = frac * b
    left, _ = bz.curve_split(P, b)
    _, ref = bz.curve_split(left, a / b)
    assert_close_scaled(bz.curve_restrict(P, a, b), ref, np.full(P.shape[0], hscale(P)), 1e-12)


def test_restrict_reversed_and_point():
    P = np.array([[0.0, 1.0], [3.0, 2.0], [1.0, 1.0]])
    np.testing.assert_allclose(bz.curve_restrict(P, 1.0, 0.0), P[::-1], rtol=1e-15)
    np.testing.assert_allclose(bz.curve_restrict(P, 0.0, 1.0), P, rtol=1e-15)
    Q = bz.curve_restrict(P, 0.3, 0.3)
    np.testing.assert_allclose(Q, np.repeat(bz.curve_eval_h(P, 0.3), 3, axis=0), rtol=1e-15)


def eval_unchecked(net, *params):
    """Bernstein evaluation without validation (extended nets may have weights <= 0)."""
    mats = [bz.bernstein_matrix(net.shape[k] - 1, p) for k, p in enumerate(params)]
    if len(mats) == 1:
        return mats[0] @ net
    return np.einsum("ni,ijk,nj->nk", mats[0], net, mats[1])


@given(curve_nets(), st.floats(-0.3, 0.5), st.floats(0.6, 1.3), params)
def test_restrict_extrapolate_reparameterizes(P, a, b, x):
    """Q(x) = P(a + x (b - a)) with ends outside [0, 1]: blossoming against the Bernstein
    matrix at parameters outside [0, 1].  Both sides grow like (|1-t| + |t|)^n <= 1.6^n."""
    Q = bz.curve_restrict(P, a, b, extrapolate=True)
    grow = 1.6 ** (P.shape[0] - 1)
    ref = bz.curve_eval_h(P, a + x * (b - a))
    assert_close_scaled(eval_unchecked(Q, x), ref, np.full(x.size, hscale(P) * grow), 1e-13)


@given(surface_nets(), st.floats(-0.3, 0.0), st.floats(1.0, 1.3), pairs)
def test_surface_restrict_extrapolate(S, lo, hi, uv):
    u, v = uv
    Q = bz.surface_restrict(S, lo, hi, lo, 1.0, extrapolate=True)
    grow = 1.6 ** (S.shape[0] + S.shape[1] - 2)
    ref = bz.surface_eval_h(S, lo + u * (hi - lo), lo + v * (1.0 - lo))
    assert_close_scaled(eval_unchecked(Q, u, v), ref, np.full(u.size, hscale(S) * grow), 1e-13)


def test_restrict_extrapolate_only_when_asked():
    with pytest.raises(InvalidInputError, match=r"\[0, 1\]"):
        bz.curve_restrict(GOOD_CURVE, -0.1, 1.0)
    with pytest.raises(InvalidInputError, match="finite"):
        bz.curve_restrict(GOOD_CURVE, -np.inf, 1.0, extrapolate=True)
    Q = bz.curve_restrict(GOOD_CURVE, -1.0, 2.0, extrapolate=True)
    np.testing.assert_allclose(eval_unchecked(Q, np.array([1 / 3, 2 / 3])), bz.curve_eval_h(GOOD_CURVE, [0.0, 1.0]),
                               rtol=1e-14, atol=1e-14)
    # this extension has a negative weight: returned as is, for the caller to check
    assert Q[:, -1].min() <= 0.0
    with pytest.raises(InvalidInputError, match="weights must be positive"):
        bz.as_curve(Q)
    with pytest.raises(InvalidInputError, match="finite"):
        bz.surface_restrict(GOOD_SURFACE, 0.0, np.nan, 0.0, 1.0, extrapolate=True)


@given(curve_nets(), st.integers(0, 4), params)
def test_elevate_keeps_curve(P, r, x):
    E = bz.curve_elevate(P, r)
    assert E.shape == (P.shape[0] + r, P.shape[1])
    ref = P
    for _ in range(r):
        ref = naive_elevate_once(ref)
    sc = hscale(P)
    assert_close_scaled(E, ref, np.full(E.shape[0], sc), 1e-13)
    assert_close_scaled(bz.curve_eval_h(E, x), bz.curve_eval_h(P, x), np.full(x.size, sc), 1e-13)


def test_operations_do_not_mutate_inputs():
    P = np.array([[0.0, 1.0], [3.0, 2.0], [1.0, 1.0]])
    S = np.stack([P, P * 2.0], axis=1)
    P0, S0 = P.copy(), S.copy()
    bz.curve_split(P, 0.4)
    bz.curve_restrict(P, 0.2, 0.9)
    bz.curve_elevate(P, 2)
    bz.curve_elevate(P, 0)[0, 0] = 7.0
    bz.rational_second_derivative(P)
    bz.surface_split(S, 0.4, 1)
    bz.surface_restrict(S, 0.1, 0.2, 0.3, 0.4)
    bz.surface_elevate(S, 0, 0)[0, 0, 0] = 7.0
    bz.surface_second_nets(S)
    np.testing.assert_array_equal(P, P0)
    np.testing.assert_array_equal(S, S0)


# ----------------------------------------------------------------------------------------
# Bernstein algebra
# ----------------------------------------------------------------------------------------

poly_coeffs = st.integers(0, 7).flatmap(
    lambda n: st.lists(st.floats(-10, 10, allow_nan=False), min_size=n + 1, max_size=n + 1)
).map(np.array)


@given(poly_coeffs)
def test_power_bernstein_round_trip(c):
    a = bz.bernstein_to_power(c)
    assert a.shape == c.shape
    np.testing.assert_allclose(bz.power_to_bernstein(a), c, atol=1e-9)
    np.testing.assert_allclose(bz.bernstein_to_power(bz.power_to_bernstein(c)), c, atol=1e-9)
    for t in (0.0, 0.3, 0.8, 1.0):
        assert abs(naive_power_eval(a, t) - naive_poly_eval(c, t)) <= 1e-9


def test_power_basis_exact_small_case():
    # B^2 = ((1-t)^2, 2t(1-t), t^2): c = (1, 0, 0) is 1 - 2t + t^2
    np.testing.assert_array_equal(bz.bernstein_to_power(np.array([1.0, 0.0, 0.0])), [1.0, -2.0, 1.0])
    np.testing.assert_array_equal(bz.bernstein_to_power(np.array([0.0, 1.0, 0.0])), [0.0, 2.0, -2.0])
    # t^3 in degree 3 is (0, 0, 0, 1); t in degree 3 is (0, 1/3, 2/3, 1)
    np.testing.assert_allclose(bz.power_to_bernstein(np.array([0.0, 1.0, 0.0, 0.0])), [0, 1 / 3, 2 / 3, 1])


@given(poly_coeffs, poly_coeffs)
def test_multiply_matches_naive_and_product(a, b):
    c = bz.bernstein_multiply(a, b)
    assert c.shape == (a.size + b.size - 1,)
    np.testing.assert_allclose(c, naive_multiply(a, b), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(c, bz.bernstein_multiply(b, a), rtol=1e-12, atol=1e-12)
    for t in (0.0, 0.25, 0.6, 1.0):
        assert abs(naive_poly_eval(c, t) - naive_poly_eval(a, t) * naive_poly_eval(b, t)) <= 1e-9
    # and through the power basis: the product of polynomials is the convolution
    pa, pb = bz.bernstein_to_power(a), bz.bernstein_to_power(b)
    np.testing.assert_allclose(bz.bernstein_to_power(c), np.convolve(pa, pb), atol=1e-6 * (1 + np.abs(np.convolve(pa, pb)).max()))


def test_multiply_broadcasts_trailing_axes():
    rng = np.random.default_rng(1)
    a = rng.normal(size=(3, 4, 2))
    b = rng.normal(size=(5, 1, 2))
    c = bz.bernstein_multiply(a, b)
    assert c.shape == (7, 4, 2)
    for i in range(4):
        for j in range(2):
            np.testing.assert_allclose(c[:, i, j], naive_multiply(a[:, i, j], b[:, 0, j]), rtol=1e-12, atol=1e-14)


@given(poly_coeffs, st.integers(0, 5))
def test_bernstein_elevate_keeps_polynomial(c, r):
    e = bz.bernstein_elevate(c, r)
    assert e.shape == (c.size + r,)
    ref = c
    for _ in range(r):
        ref = naive_elevate_once(ref)
    np.testing.assert_allclose(e, ref, rtol=1e-12, atol=1e-12)
    for t in (0.0, 0.4, 1.0):
        assert abs(naive_poly_eval(e, t) - naive_poly_eval(c, t)) <= 1e-10


def test_bernstein_functions_take_trailing_axes():
    rng = np.random.default_rng(2)
    c = rng.normal(size=(4, 3, 2))
    np.testing.assert_allclose(bz.power_to_bernstein(bz.bernstein_to_power(c)), c, atol=1e-12)
    e = bz.bernstein_elevate(c, 2)
    assert e.shape == (6, 3, 2)
    np.testing.assert_allclose(e[:, 1, 0], bz.bernstein_elevate(c[:, 1, 0], 2), rtol=1e-14)


# ----------------------------------------------------------------------------------------
# surfaces
# ----------------------------------------------------------------------------------------

@given(surface_nets(), pairs)
def test_surface_eval_matches_naive(S, uv):
    u, v = uv
    H = bz.surface_eval_h(S, u, v)
    assert H.shape == (u.size, S.shape[2])
    ref = np.array([naive_surface_h(S, a, b) for a, b in zip(u, v)])
    assert_close_scaled(H, ref, np.full(u.size, hscale(S)), 1e-13)
    p = bz.surface_eval(S, u, v)
    assert p.shape == (u.size, S.shape[2] - 1)
    assert_close_scaled(p, ref[:, :-1] / ref[:, -1:], surface_scales(S, u, v)[0], 1e-13)


@given(surface_nets(), params, params)
def test_surface_grid_matches_pairs(S, u, v):
    G = bz.surface_eval_grid_h(S, u, v)
    assert G.shape == (u.size, v.size, S.shape[2])
    uu, vv = np.meshgrid(u, v, indexing="ij")
    P = bz.surface_eval_h(S, uu.ravel(), vv.ravel()).reshape(G.shape)
    assert_close_scaled(G, P, np.full(G.shape[:2], hscale(S)), 1e-13)


@given(surface_nets(), pairs)
def test_surface_derivs_h_match_naive(S, uv):
    u, v = uv
    D = bz.surface_derivs_h(S, u, v)
    assert D.shape == (6, u.size, S.shape[2])
    n, m = S.shape[0] - 1, S.shape[1] - 1
    for idx, (ku, kv) in enumerate([(0, 0), (1, 0), (0, 1), (2, 0), (1, 1), (0, 2)]):
        ref = np.array([naive_surface_h(S, a, b, ku, kv) for a, b in zip(u, v)])
        scale = falling(n, ku) * falling(m, kv) * 2 ** (ku + kv) * hscale(S)
        assert_close_scaled(D[idx], ref, np.full(u.size, scale), 1e-13)


@given(surface_nets(), pairs)
def test_surface_derivs_match_naive(S, uv):
    u, v = uv
    D = bz.surface_derivs(S, u, v)
    assert D.shape == (6, u.size, S.shape[2] - 1)
    ref = np.array([naive_surface_derivs(S, a, b) for a, b in zip(u, v)]).transpose(1, 0, 2)
    assert_close_scaled(D, ref, surface_scales(S, u, v), 1e-12)


@given(surface_nets(coords=moderate_coord, weights=moderate_weight, dims=(3,)), st.floats(0.05, 0.95),
       st.floats(0.05, 0.95))
def test_surface_derivs_agree_with_finite_differences(S, u0, v0):
    D = bz.surface_derivs(S, np.array([u0]), np.array([v0]))[:, 0]
    f = lambda a, b: naive_surface_derivs(S, a, b)[0]  # noqa: E731
    h1, h2 = 1e-5, 1e-3
    fu = (f(u0 + h1, v0) - f(u0 - h1, v0)) / (2 * h1)
    fv = (f(u0, v0 + h1) - f(u0, v0 - h1)) / (2 * h1)
    fuu = (f(u0 + h2, v0) - 2 * f(u0, v0) + f(u0 - h2, v0)) / h2**2
    fvv = (f(u0, v0 + h2) - 2 * f(u0, v0) + f(u0, v0 - h2)) / h2**2
    fuv = (f(u0 + h2, v0 + h2) - f(u0 + h2, v0 - h2) - f(u0 - h2, v0 + h2) + f(u0 - h2, v0 - h2)) / (4 * h2**2)
    sc = surface_scales(S, np.array([u0]), np.array([v0]))[:, 0]
    for k, fd, tol in [(1, fu, 1e-5), (2, fv, 1e-5), (3, fuu, 1e-4), (4, fuv, 1e-4), (5, fvv, 1e-4)]:
        np.testing.assert_allclose(fd, D[k], atol=tol * sc[k])


@given(surface_nets(), st.floats(0.0, 1.0), params)
def test_surface_isocurve_consistency(S, v0, u):
    """At fixed v the surface is the curve with net sum_j S[:, j] B_j(v0): u-derivatives
    of the surface equal the curve derivatives of that net."""
    Bv = bz.bernstein_matrix(S.shape[1] - 1, np.array([v0]))[0]
    C = np.einsum("ijk,j->ik", S, Bv)
    Ds = bz.surface_derivs(S, u, np.full(u.size, v0))
    Dc = bz.curve_derivs(C, u)
    sc = surface_scales(S, u, np.full(u.size, v0))
    assert_close_scaled(Ds[[0, 1, 3]], Dc, sc[[0, 1, 3]], 1e-12)


@given(surface_nets())
def test_surface_second_nets_shapes_and_values(S):
    Huu, Huv, Hvv = bz.surface_second_nets(S)
    n, m, d1 = S.shape[0] - 1, S.shape[1] - 1, S.shape[2]
    assert Huu.shape == (max(n - 1, 0), m + 1, d1)
    assert Huv.shape == (n, m, d1)
    assert Hvv.shape == (n + 1, max(m - 1, 0), d1)
    # naive: explicit second differences with the factors
    for i in range(n - 1):
        for j in range(m + 1):
            ref = n * (n - 1) * (S[i + 2, j] - 2 * S[i + 1, j] + S[i, j])
            np.testing.assert_allclose(Huu[i, j], ref, rtol=1e-14, atol=1e-14 * hscale(S) * n * n)
    for i in range(n):
        for j in range(m):
            ref = n * m * (S[i + 1, j + 1] - S[i + 1, j] - S[i, j + 1] + S[i, j])
            np.testing.assert_allclose(Huv[i, j], ref, rtol=1e-14, atol=1e-14 * hscale(S) * n * m)
    for i in range(n + 1):
        for j in range(m - 1):
            ref = m * (m - 1) * (S[i, j + 2] - 2 * S[i, j + 1] + S[i, j])
            np.testing.assert_allclose(Hvv[i, j], ref, rtol=1e-14, atol=1e-14 * hscale(S) * m * m)


def test_surface_second_nets_low_degree_zero_size():
    S = np.ones((2, 4, 4))
    Huu, Huv, Hvv = bz.surface_second_nets(S)
    assert Huu.shape == (0, 4, 4) and Huv.shape == (1, 3, 4) and Hvv.shape == (2, 2, 4)
    S = np.ones((1, 1, 3))
    Huu, Huv, Hvv = bz.surface_second_nets(S)
    assert Huu.shape == (0, 1, 3) and Huv.shape == (0, 0, 3) and Hvv.shape == (1, 0, 3)
    D = bz.surface_derivs(S, np.array([0.3]), np.array([0.6]))
    np.testing.assert_array_equal(D[1:], 0.0)
    np.testing.assert_array_equal(D[0], [[1.0, 1.0]])


@given(surface_nets(), unit, st.sampled_from([0, 1]), pairs)
def test_surface_split_halves(S, s, axis, uv):
    u, v = uv
    lo, hi = bz.surface_split(S, s, axis)
    assert lo.shape == hi.shape == S.shape
    sc = np.full(u.size, hscale(S))
    if axis == 0:
        assert_close_scaled(bz.surface_eval_h(lo, u, v), bz.surface_eval_h(S, s * u, v), sc, 1e-13)
        assert_close_scaled(bz.surface_eval_h(hi, u, v), bz.surface_eval_h(S, s + (1 - s) * u, v), sc, 1e-13)
    else:
        assert_close_scaled(bz.surface_eval_h(lo, u, v), bz.surface_eval_h(S, u, s * v), sc, 1e-13)
        assert_close_scaled(bz.surface_eval_h(hi, u, v), bz.surface_eval_h(S, u, s + (1 - s) * v), sc, 1e-13)


@given(surface_nets(), unit, unit, unit, unit, pairs)
def test_surface_restrict(S, u0, u1, v0, v1, uv):
    u, v = uv
    Q = bz.surface_restrict(S, u0, u1, v0, v1)
    assert Q.shape == S.shape
    ref = bz.surface_eval_h(S, u0 + u * (u1 - u0), v0 + v * (v1 - v0))
    assert_close_scaled(bz.surface_eval_h(Q, u, v), ref, np.full(u.size, hscale(S)), 1e-12)


@given(surface_nets(), st.integers(0, 3), st.integers(0, 3), pairs)
def test_surface_elevate(S, ru, rv, uv):
    u, v = uv
    E = bz.surface_elevate(S, ru, rv)
    assert E.shape == (S.shape[0] + ru, S.shape[1] + rv, S.shape[2])
    sc = np.full(u.size, hscale(S))
    assert_close_scaled(bz.surface_eval_h(E, u, v), bz.surface_eval_h(S, u, v), sc, 1e-13)
    # rows of the u-elevation are the curve elevation of each column
    Eu = bz.surface_elevate(S, ru, 0)
    for j in range(S.shape[1]):
        np.testing.assert_allclose(Eu[:, j], bz.curve_elevate(S[:, j], ru), rtol=1e-15, atol=0)


# ----------------------------------------------------------------------------------------
# bad input: every validation branch
# ----------------------------------------------------------------------------------------

GOOD_CURVE = np.array([[0.0, 0.0, 1.0], [1.0, 2.0, 2.0], [3.0, 1.0, 1.0]])
GOOD_SURFACE = np.ones((2, 3, 4))

BAD_CURVES = {
    "ragged": ([[1.0, 2.0], [3.0]], "regular numeric array"),
    "ragged-deep": ([[1.0, [2.0, 3.0]], [1.0, 1.0]], "regular numeric array"),
    "string": ([["a", "b"]], "real numbers"),
    "complex": (np.array([[1 + 1j, 1.0]]), "real numbers"),
    "bool": (np.array([[True, True]]), "real numbers"),
    "none": ([[None, 1.0]], "non-numeric"),
    "0d": (3.0, "2 dimensions"),
    "1d": ([1.0, 2.0], "2 dimensions"),
    "3d": (np.ones((2, 2, 2)), "2 dimensions"),
    "empty": (np.zeros((0, 3)), "at least one control point"),
    "no-coordinate": (np.ones((3, 1)), "at least one coordinate"),
    "nan": ([[1.0, 1.0], [np.nan, 1.0]], "finite"),
    "inf": ([[1.0, 1.0], [1.0, np.inf]], "finite"),
    "zero-weight": ([[1.0, 1.0], [1.0, 0.0]], "w[1] = 0.0"),
    "negative-weight": ([[1, 2, 1], [3, 4, 1], [5, 6, 1], [7, 8, -0.5]], "w[3] = -0.5"),
}


@pytest.mark.parametrize("name", sorted(BAD_CURVES))
def test_as_curve_rejects(name):
    bad, msg = BAD_CURVES[name]
    with pytest.raises(InvalidInputError, match=msg.replace("[", r"\[").replace("]", r"\]")):
        bz.as_curve(bad)


BAD_SURFACES = {
    "ragged": ([[[1.0, 1.0], [1.0, 1.0]], [[1.0, 1.0]]], "regular numeric array"),
    "2d": (np.ones((2, 2)), "3 dimensions"),
    "4d": (np.ones((2, 2, 2, 2)), "3 dimensions"),
    "empty-u": (np.ones((0, 2, 3)), "at least one control point"),
    "empty-v": (np.ones((2, 0, 3)), "at least one control point"),
    "no-coordinate": (np.ones((2, 2, 1)), "at least one coordinate"),
    "nan": (np.where(np.arange(8).reshape(2, 2, 2) == 3, np.nan, 1.0), "finite"),
    "string": (np.full((1, 1, 2), "x"), "real numbers"),
    "negative-weight": (np.array([[[1.0, 1.0], [1.0, -2.0]]]), r"w\[0, 1\] = -2.0"),
}


@pytest.mark.parametrize("name", sorted(BAD_SURFACES))
def test_as_surface_rejects(name):
    bad, msg = BAD_SURFACES[name]
    with pytest.raises(InvalidInputError, match=msg):
        bz.as_surface(bad)


def test_validators_accept_and_convert():
    P = bz.as_curve([[1, 2], [3, 4]])
    assert P.dtype == np.float64 and P.shape == (2, 2)
    assert bz.as_curve(np.array([[1.0, 1.0]], dtype=np.float32)).dtype == np.float64
    assert bz.as_curve(np.array([[1.0, 1.0]], dtype=object)).dtype == np.float64
    assert bz.as_surface([[[1, 1]]]).shape == (1, 1, 2)


CURVE_FUNCS = {
    "curve_eval_h": lambda P: bz.curve_eval_h(P, [0.5]),
    "curve_derivs_h": lambda P: bz.curve_derivs_h(P, [0.5]),
    "curve_eval": lambda P: bz.curve_eval(P, [0.5]),
    "curve_derivs": lambda P: bz.curve_derivs(P, [0.5]),
    "curve_hodograph_h": lambda P: bz.curve_hodograph_h(P, 1),
    "rational_second_derivative": bz.rational_second_derivative,
    "curve_split": lambda P: bz.curve_split(P, 0.5),
    "curve_restrict": lambda P: bz.curve_restrict(P, 0.1, 0.5),
    "curve_elevate": bz.curve_elevate,
}
SURFACE_FUNCS = {
    "surface_eval_h": lambda S: bz.surface_eval_h(S, [0.5], [0.5]),
    "surface_eval_grid_h": lambda S: bz.surface_eval_grid_h(S, [0.5], [0.5]),
    "surface_eval": lambda S: bz.surface_eval(S, [0.5], [0.5]),
    "surface_derivs_h": lambda S: bz.surface_derivs_h(S, [0.5], [0.5]),
    "surface_derivs": lambda S: bz.surface_derivs(S, [0.5], [0.5]),
    "surface_second_nets": bz.surface_second_nets,
    "surface_split": lambda S: bz.surface_split(S, 0.5, 0),
    "surface_restrict": lambda S: bz.surface_restrict(S, 0, 1, 0, 1),
    "surface_elevate": lambda S: bz.surface_elevate(S, 1, 1),
}


@pytest.mark.parametrize("name", sorted(CURVE_FUNCS))
def test_curve_functions_validate_net(name):
    CURVE_FUNCS[name](GOOD_CURVE)
    for bad in ([[1.0, 2.0], [3.0]], np.array([[1.0, -1.0]]), np.ones(3), [[np.nan, 1.0]]):
        with pytest.raises(InvalidInputError):
            CURVE_FUNCS[name](bad)


@pytest.mark.parametrize("name", sorted(SURFACE_FUNCS))
def test_surface_functions_validate_net(name):
    SURFACE_FUNCS[name](GOOD_SURFACE)
    for bad in (np.ones((2, 2)), -np.ones((2, 2, 3)), [[[1.0, 1.0]], [[1.0]]], np.full((1, 1, 2), np.inf)):
        with pytest.raises(InvalidInputError):
            SURFACE_FUNCS[name](bad)


@pytest.mark.parametrize("t", [np.ones((2, 2)), [np.nan], [np.inf], ["a"], [[0.1], [0.2, 0.3]], [1j]])
def test_bad_parameters(t):
    with pytest.raises(InvalidInputError):
        bz.curve_eval(GOOD_CURVE, t)
    with pytest.raises(InvalidInputError):
        bz.bernstein_matrix(3, t)
    with pytest.raises(InvalidInputError):
        bz.surface_eval_grid_h(GOOD_SURFACE, t, [0.5])


def test_bad_paired_parameters():
    with pytest.raises(InvalidInputError, match="paired"):
        bz.surface_eval_h(GOOD_SURFACE, [0.1, 0.2], [0.3])
    with pytest.raises(InvalidInputError, match="paired"):
        bz.surface_derivs(GOOD_SURFACE, [0.1], [0.3, 0.4])


@pytest.mark.parametrize("bad", [-1, 1.5, 2.0, True, "2", None])
def test_bad_integers(bad):
    with pytest.raises(InvalidInputError):
        bz.bernstein_matrix(bad, [0.5])
    with pytest.raises(InvalidInputError):
        bz.curve_derivs_h(GOOD_CURVE, [0.5], order=bad)
    with pytest.raises(InvalidInputError):
        bz.curve_hodograph_h(GOOD_CURVE, bad)
    with pytest.raises(InvalidInputError):
        bz.curve_elevate(GOOD_CURVE, bad)
    with pytest.raises(InvalidInputError):
        bz.bernstein_elevate([1.0, 2.0], bad)
    with pytest.raises(InvalidInputError):
        bz.surface_elevate(GOOD_SURFACE, bad, 0)
    with pytest.raises(InvalidInputError):
        bz.surface_elevate(GOOD_SURFACE, 0, bad)


def test_numpy_integers_accepted():
    assert bz.bernstein_matrix(np.int64(2), [0.5]).shape == (1, 3)
    assert bz.curve_elevate(GOOD_CURVE, np.int32(1)).shape == (4, 3)


@pytest.mark.parametrize("s", [-0.1, 1.1, np.nan, np.inf, [0.2, 0.3], "x"])
def test_bad_split_and_restrict_parameters(s):
    with pytest.raises(InvalidInputError):
        bz.curve_split(GOOD_CURVE, s)
    with pytest.raises(InvalidInputError):
        bz.curve_restrict(GOOD_CURVE, s, 0.5)
    with pytest.raises(InvalidInputError):
        bz.curve_restrict(GOOD_CURVE, 0.5, s)
    with pytest.raises(InvalidInputError):
        bz.surface_split(GOOD_SURFACE, s, 0)
    for k in range(4):
        args = [0.0, 1.0, 0.0, 1.0]
        args[k] = s
        with pytest.raises(InvalidInputError):
            bz.surface_restrict(GOOD_SURFACE, *args)


@pytest.mark.parametrize("axis", [2, -1, "u", 0.0, True, None])
def test_bad_split_axis(axis):
    with pytest.raises(InvalidInputError, match="axis"):
        bz.surface_split(GOOD_SURFACE, 0.5, axis)


@pytest.mark.parametrize("bad", [np.zeros(0), np.zeros((0, 3)), 1.0, [np.nan], [[1.0], [2.0, 3.0]], ["a"]])
def test_bernstein_algebra_rejects(bad):
    for f in (bz.bernstein_to_power, bz.power_to_bernstein, lambda c: bz.bernstein_elevate(c, 1),
              lambda c: bz.bernstein_multiply(c, [1.0]), lambda c: bz.bernstein_multiply([1.0], c)):
        with pytest.raises(InvalidInputError):
            f(bad)


def test_bernstein_multiply_rejects_non_broadcasting_tails():
    with pytest.raises(InvalidInputError, match="broadcast"):
        bz.bernstein_multiply(np.ones((2, 3)), np.ones((2, 4)))


def _bernstein_table(n, t):
    """The triangular recursion on a (T, n+1) table (the form bezier._bernstein replaced)."""
    B = np.zeros((t.shape[0], n + 1))
    B[:, 0] = 1.0
    s = 1.0 - t
    for k in range(1, n + 1):
        old = B[:, :k].copy()
        B[:, :k] = s[:, None] * old
        B[:, 1 : k + 1] += t[:, None] * old
    return B


@pytest.mark.parametrize("n", [0, 1, 2, 3, 5, 9])
def test_bernstein_columns_equal_the_table_recursion_bit_for_bit(n):
    from ratess.bezier import _bernstein

    rng = np.random.default_rng(n)
    t = np.concatenate([[-0.0, 0.0, 1.0, 0.5, 1e-300, -1e-300], rng.uniform(-0.3, 1.3, size=200)])
    got = _bernstein(n, t)
    want = _bernstein_table(n, t)
    assert got.shape == want.shape == (len(t), n + 1) and got.flags.c_contiguous
    assert got.tobytes() == want.tobytes()
    assert _bernstein(n, np.zeros(0)).shape == (0, n + 1)
