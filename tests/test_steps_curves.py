"""Tests of ratess.steps.curves: naive references, the bounds' validity, degenerate input.

The naive references below loop over control points and spell each formula of the paper
out literally; the fast path in ratess.steps.curves is tested against them.  The property
tests measure the true deviation of the curve from the interpolant each method claims to
bound (fractional-linear for cheng/new*, linear for approx-D/exact-D) over sub-intervals
no longer than the step, densely and with local maximization.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, strategies as st
from scipy.optimize import minimize_scalar

from ratess.bezier import curve_derivs, curve_eval, curve_eval_h, curve_elevate
from ratess.errors import InvalidInputError
from ratess.steps.curves import (
    CURVE_METHODS,
    CurveStep,
    curve_step,
    sup_rational_norm,
    weight_points,
)

FRACTIONAL = ("cheng", "new", "new-w", "new-t", "new-tw")
LINEAR = ("approx-D", "exact-D")


# ----------------------------------------------------------------------------------------
# naive references (loops, the paper's formulas written out)
# ----------------------------------------------------------------------------------------

def net_from(points, weights) -> np.ndarray:
    points = np.asarray(points, dtype=float)
    weights = np.asarray(weights, dtype=float)
    return np.column_stack([points * weights[:, None], weights])


def naive_step(P: np.ndarray, eps: float, method: str) -> float:
    """eq. (4)+Remarks, eq. (17), eqs. (22)-(24), Steps 1-2, written with explicit loops."""
    P = np.asarray(P, dtype=float)
    n = P.shape[0] - 1
    w = [P[i, -1] for i in range(n + 1)]
    pts = [P[i, :-1] / w[i] for i in range(n + 1)]
    if method in ("new-t", "new-tw"):
        lo = [min(p[k] for p in pts) for k in range(len(pts[0]))]
        hi = [max(p[k] for p in pts) for k in range(len(pts[0]))]
        c = np.array([(a + b) / 2 for a, b in zip(lo, hi)])
        pts = [p - c for p in pts]
    r = max(math.sqrt(sum(x * x for x in p)) for p in pts)
    wmin = min(w)
    if method in LINEAR:
        D = naive_approx_D(P) if method == "approx-D" else dense_sup_r2(P)[0]
        return 1.0 if D == 0 else min(1.0, math.sqrt(8 * eps / D))
    # homogeneous second differences n(n-1) Delta^2 (w_i P_i, w_i), i = 0..n-2
    H = []
    for i in range(n - 1):
        R = n * (n - 1) * (w[i + 2] * pts[i + 2] - 2 * w[i + 1] * pts[i + 1] + w[i] * pts[i])
        ww = n * (n - 1) * (w[i + 2] - 2 * w[i + 1] + w[i])
        H.append((R, ww))
    if method.startswith("cheng"):
        if eps <= r:
            eps_h = wmin * eps / math.sqrt(1 + (r - eps) ** 2)
        elif eps <= 2 * r:
            eps_h = wmin * eps
        else:
            return 1.0
        if method == "cheng-printed":
            eps_h *= wmin
        M = max((math.sqrt(float(R @ R) + ww * ww) for R, ww in H), default=0.0)
        return 1.0 if M == 0 else min(1.0, math.sqrt(8 * eps_h / M))
    if method in ("new-w", "new-tw") and len(H) > 0:
        Wp = [H[0]]
        for i in range(1, n - 1):
            Wp.append(((H[i - 1][0] + H[i][0]) / 2, (H[i - 1][1] + H[i][1]) / 2))
        Wp.append(H[-1])
        H = Wp
    if eps >= 2 * r:
        return 1.0
    if eps < r:
        D = max((np.linalg.norm(R) + (r - eps) * abs(ww) for R, ww in H), default=0.0)
    else:
        D = max((np.linalg.norm(R) for R, _ in H), default=0.0)
    return 1.0 if D == 0 else min(1.0, math.sqrt(8 * wmin * eps / D))


def _bmul(a, b):
    """Naive Bernstein product (loops), trailing axes ride along."""
    m, k = len(a) - 1, len(b) - 1
    out = np.zeros((m + k + 1,) + np.broadcast_shapes(a.shape[1:], b.shape[1:]))
    for i in range(m + 1):
        for j in range(k + 1):
            out[i + j] = out[i + j] + math.comb(m, i) * math.comb(k, j) / math.comb(m + k, i + j) * a[i] * b[j]
    return out


def _bdiff(a):
    n = len(a) - 1
    return n * (a[1:] - a[:-1]) if n > 0 else np.zeros((1,) + a.shape[1:])


def naive_approx_D(P: np.ndarray) -> float:
    """max |N_i / W_i| with N = R'' w^2 - 2 R' w' w - R w'' w + 2 R w'^2 (degree 3n-2,
    elevated to 3n by multiplying with (1-t+t)^2) and W = w^3, products done by loops."""
    P = np.asarray(P, dtype=float)
    n = P.shape[0] - 1
    R, w = P[:, :-1], P[:, -1:]
    if n == 0:
        return 0.0
    R1, w1 = _bdiff(R), _bdiff(w)
    N = -2 * _bmul(_bmul(R1, w1), w) + 2 * _bmul(R, _bmul(w1, w1))
    if n >= 2:
        R2, w2 = _bdiff(R1), _bdiff(w1)
        N = N + _bmul(R2, _bmul(w, w)) - _bmul(R, _bmul(w2, w))
    N = _bmul(N, np.ones((3, 1)))
    W = _bmul(w, _bmul(w, w))
    return max(float(np.linalg.norm(N[i] / W[i, 0])) for i in range(3 * n + 1))


def dense_sup_r2(P: np.ndarray, samples: int = 20001, column=None) -> tuple[float, float]:
    """sup_t |r''(t)| (or of one coordinate) by dense sampling plus bounded local
    maximization around every sampled local maximum (scipy)."""
    t = np.linspace(0.0, 1.0, samples)

    def f(tt):
        r2 = curve_derivs(P, np.atleast_1d(tt))[2]
        if column is not None:
            r2 = r2[:, column : column + 1]
        return np.linalg.norm(r2, axis=1)

    v = f(t)
    best, t_best = float(v.max()), float(t[v.argmax()])
    interior = np.flatnonzero((v[1:-1] >= v[:-2]) & (v[1:-1] >= v[2:])) + 1
    # the 12 largest sampled local maxima, plus the end points (a peak can hide between
    # the last two samples)
    starts = list(interior[np.argsort(v[interior])[::-1][:12]]) + [0, samples - 1]
    for j in starts:
        lo, hi = t[max(j - 1, 0)], t[min(j + 1, samples - 1)]
        res = minimize_scalar(lambda x: -f(x)[0], bounds=(lo, hi), method="bounded",
                              options={"xatol": 1e-13})
        if -res.fun > best:
            best, t_best = float(-res.fun), float(res.x)
    return best, t_best


def max_deviation(P: np.ndarray, a: float, h: float, kind: str, samples: int = 2001) -> float:
    """sup over [a, a+h] of |r(t) - L(t)|, L the fractional-linear ("fractional") or the
    linear ("linear") interpolant of the end points; dense sampling + local maximization."""
    b = a + h
    Qa, Qb = curve_eval_h(P, np.array([a, b]))

    def dev(tt):
        tt = np.atleast_1d(np.asarray(tt, dtype=float))
        s = (tt - a) / h
        r = curve_eval(P, tt)
        if kind == "fractional":
            Lh = (1 - s)[:, None] * Qa + s[:, None] * Qb
            L = Lh[:, :-1] / Lh[:, -1:]
        else:
            ra, rb = Qa[:-1] / Qa[-1], Qb[:-1] / Qb[-1]
            L = (1 - s)[:, None] * ra + s[:, None] * rb
        return np.linalg.norm(r - L, axis=1)

    t = a + h * np.linspace(0.0, 1.0, samples)
    t[-1] = b
    v = dev(t)
    best = float(v.max())
    for j in np.argsort(v)[::-1][:3]:
        lo, hi = t[max(j - 1, 0)], t[min(j + 1, samples - 1)]
        if hi <= lo:
            continue
        res = minimize_scalar(lambda x: -dev(x)[0], bounds=(lo, hi), method="bounded",
                              options={"xatol": h * 1e-12})
        best = max(best, float(-res.fun))
    return best


# ----------------------------------------------------------------------------------------
# strategies
# ----------------------------------------------------------------------------------------

@st.composite
def rational_curves(draw, min_degree=1, max_degree=7):
    n = draw(st.integers(min_degree, max_degree))
    d = draw(st.sampled_from([2, 3]))
    scale = 10.0 ** draw(st.floats(-1.0, 4.0))
    coords = draw(st.lists(st.floats(-1.0, 1.0), min_size=(n + 1) * d, max_size=(n + 1) * d))
    logw = draw(st.lists(st.floats(-3.0, 3.0), min_size=n + 1, max_size=n + 1))
    pts = scale * np.array(coords).reshape(n + 1, d)
    return net_from(pts, 10.0 ** np.array(logw))


def coord_scale(P: np.ndarray) -> float:
    return float(np.max(np.abs(P[:, :-1] / P[:, -1:]))) + 1e-300


# ----------------------------------------------------------------------------------------
# fast path vs naive reference
# ----------------------------------------------------------------------------------------

@given(P=rational_curves(min_degree=0, max_degree=8), log_eps=st.floats(-4.0, 1.0))
def test_fast_matches_naive(P, log_eps):
    eps = coord_scale(P) * 10.0 ** log_eps
    for m in CURVE_METHODS:
        if m == "exact-D":
            continue  # compared with dense sampling below
        fast = curve_step(P, eps, m).step
        ref = naive_step(P, eps, m)
        assert fast == pytest.approx(ref, rel=1e-9), m


@given(P=rational_curves(min_degree=1, max_degree=7))
def test_exact_D_matches_dense_sampling(P):
    s = curve_step(P, 1.0, "exact-D")
    D_ref, t_ref = dense_sup_r2(P)
    # rounding floor: |r''| is formed from terms of size ~ |P| (n w_max / w_min)^2
    w = P[:, -1]
    floor = 1e-12 * coord_scale(P) * (P.shape[0] * w.max() / w.min()) ** 2
    # the sampled values are lower bounds of the sup; the local maximization reaches it
    assert s.D >= D_ref * (1 - 1e-9) - floor
    assert s.D == pytest.approx(D_ref, rel=1e-8, abs=floor)
    # the Bernstein hull bound of approx-D is an upper bound of the exact sup
    a = curve_step(P, 1.0, "approx-D")
    assert s.D <= a.D * (1 + 1e-12)
    assert s.step >= a.step * (1 - 1e-12)


@pytest.mark.parametrize("n", [12, 20, pytest.param(40, marks=pytest.mark.slow)])
def test_exact_D_high_degree(n):
    """Degree 40 -> a degree 359 stationary-point polynomial in Bernstein form."""
    rng = np.random.default_rng(n)
    P = net_from(rng.uniform(-100, 100, (n + 1, 3)), 10.0 ** rng.uniform(-2, 2, n + 1))
    s = curve_step(P, 0.1, "exact-D")
    D_ref, _ = dense_sup_r2(P, samples=40001)
    assert s.D >= D_ref * (1 - 1e-9)
    assert s.D == pytest.approx(D_ref, rel=1e-7)


def test_exact_D_interior_maximum():
    """A quarter circle: |r''| peaks at the middle, not at an end point."""
    s2 = math.sqrt(0.5)
    P = np.array([[1, 0, 1], [s2, s2, s2], [0, 1, 1.0]])
    s = curve_step(P, 0.01, "exact-D")
    D_ref, t_ref = dense_sup_r2(P)
    assert t_ref == pytest.approx(0.5, abs=1e-6)
    assert s.D == pytest.approx(D_ref, rel=1e-12)
    assert "stationary point" in s.case
    # the same curve degree-elevated has the same sup
    assert curve_step(curve_elevate(P, 6), 0.01, "exact-D").D == pytest.approx(s.D, rel=1e-10)


def test_sup_rational_norm_constant_and_zero():
    # polynomial parabola: r'' is constant, the stationary polynomial is zero (to rounding)
    P = np.array([[0, 0, 1], [1, 2, 1], [2, 0, 1.0]])
    s = curve_step(P, 0.01, "exact-D")
    assert s.D == pytest.approx(8.0, rel=1e-14)
    # a straight line, uniformly parameterized: r'' = 0
    P = net_from([[0, 0], [1, 1], [2, 2], [3, 3]], [1, 1, 1, 1])
    s = curve_step(P, 0.01, "exact-D")
    assert s.D == 0.0 and s.step == 1.0 and s.case == "D=0"
    with pytest.raises(InvalidInputError):
        sup_rational_norm(np.zeros((3, 2)), np.array([1.0, -1.0, 1.0]))


# ----------------------------------------------------------------------------------------
# the bounds hold
# ----------------------------------------------------------------------------------------

@given(P=rational_curves(), log_eps=st.floats(-4.0, 0.7), frac=st.floats(0.0, 1.0),
       shrink=st.sampled_from([1.0, 1.0, 0.7, 0.3]))
def test_steps_bound_the_deviation(P, log_eps, frac, shrink):
    """Every proven bound: over [a, a+h] with h <= step, |r - L| <= eps (+ rounding)."""
    scale = coord_scale(P)
    eps = scale * 10.0 ** log_eps
    slack = 1e-9 * scale
    for m in FRACTIONAL + LINEAR:
        s = curve_step(P, eps, m)
        h = s.step * shrink
        a = frac * (1.0 - h)
        kind = "fractional" if m in FRACTIONAL else "linear"
        dev = max_deviation(P, a, h, kind)
        assert dev <= eps + slack, (m, s, dev)


@given(P=rational_curves(), log_eps=st.floats(-4.0, 0.7))
def test_proven_orderings(P, log_eps):
    """Remark 1: new >= cheng.  The weight-point hull lies inside the second-difference
    hull, so new-w >= new and new-tw >= new-t.  exact-D >= approx-D (exact sup <= bound)."""
    eps = coord_scale(P) * 10.0 ** log_eps
    st_ = {m: curve_step(P, eps, m).step for m in CURVE_METHODS}
    tol = 1 - 1e-12
    assert st_["new"] >= st_["cheng"] * tol
    assert st_["new-w"] >= st_["new"] * tol
    assert st_["new-tw"] >= st_["new-t"] * tol
    assert st_["exact-D"] >= st_["approx-D"] * tol


@given(P=rational_curves(min_degree=2), dirs=st.lists(st.floats(-1, 1), min_size=4, max_size=4))
def test_weight_points_hull(P, dirs):
    """(R'', w'')(t) lies in the hull of the weight points: every linear functional of the
    curve is at most its maximum over the weight points."""
    from ratess.bezier import curve_derivs_h, curve_hodograph_h

    H = curve_hodograph_h(P, 2)
    Wp = weight_points(H)
    assert Wp.shape == (P.shape[0] - 1, P.shape[1])
    u = np.array(dirs[: P.shape[1]])
    t = np.linspace(0, 1, 501)
    vals = curve_derivs_h(P, t, 2)[2] @ u
    scale = np.abs(H).max() + 1e-300
    assert vals.max() <= (Wp @ u).max() + 1e-12 * scale


@pytest.mark.parametrize("method", ["new", "new-w", "new-t", "new-tw", "cheng"])
def test_weight_term_matters(method):
    """R(t) linear (Delta^2 (w_i P_i) = 0) but w(t) not: only the (r - eps)|Delta^2 w_i|
    term of eq. (17) sees the curvature.  The step must be < 1 and hold; the whole
    interval [0, 1] does not."""
    P = np.array([[0.0, 5.0, 1.0], [10.0, 5.0, 3.0], [20.0, 5.0, 1.0]])
    eps = 0.05
    s = curve_step(P, eps, method)
    assert s.step < 0.5
    assert max_deviation(P, 0.0, 1.0, "fractional") > 10 * eps
    for a in np.linspace(0.0, 1.0 - s.step, 7):
        assert max_deviation(P, a, s.step, "fractional") <= eps


def test_cheng_printed_is_not_a_bound():
    """Scaling every weight by c leaves the curve unchanged; Remarks-cheng and new do not
    move, cheng-printed grows like sqrt(c) -- and then violates the tolerance."""
    P = net_from([[0, 0], [1, 2], [2, 0]], [1, 1, 1])  # a parabola, |r''| = 8
    eps = 0.01
    base = {m: curve_step(P, eps, m).step for m in ("cheng", "cheng-printed", "new")}
    Pc = P * 100.0
    scaled = {m: curve_step(Pc, eps, m).step for m in ("cheng", "cheng-printed", "new")}
    assert scaled["cheng"] == pytest.approx(base["cheng"], rel=1e-12)
    assert scaled["new"] == pytest.approx(base["new"], rel=1e-12)
    assert scaled["cheng-printed"] == pytest.approx(base["cheng-printed"] * 10, rel=1e-12)
    h = scaled["cheng-printed"]
    assert h > scaled["new"]
    assert max_deviation(Pc, 0.0, h, "fractional") > 10 * eps


# ----------------------------------------------------------------------------------------
# special cases of the formulas
# ----------------------------------------------------------------------------------------

@given(P=rational_curves(min_degree=2, max_degree=8), logw=st.floats(-3, 3), log_eps=st.floats(-4, 0.7))
def test_equal_weights_reduce_to_filip(P, logw, log_eps):
    """Remark 2: all weights equal -> new is eq. (21), sqrt(8 eps / (n(n-1) max |D^2 P_i|))."""
    pts = P[:, :-1] / P[:, -1:]
    n = pts.shape[0] - 1
    eps = coord_scale(P) * 10.0 ** log_eps
    w = 10.0 ** logw
    M = n * (n - 1) * max(np.linalg.norm(pts[i + 2] - 2 * pts[i + 1] + pts[i]) for i in range(n - 1))
    eq21 = 1.0 if M == 0 else min(1.0, math.sqrt(8 * eps / M))
    s = curve_step(net_from(pts, np.full(n + 1, w)), eps, "new")
    s1 = curve_step(net_from(pts, np.ones(n + 1)), eps, "new")
    if s.case == "2r<=eps":
        assert s.step == 1.0 >= eq21
    else:
        assert s.step == pytest.approx(eq21, rel=1e-13)
        assert s1.step == pytest.approx(eq21, rel=1e-14)


def test_quadratic_example_formula():
    """The worked quadratic example after Corollary 1 (case eps < r)."""
    w = np.array([0.96, 2.3, 0.63])
    p = np.array([[-3.0, -10], [6, 8], [2, 4]])
    eps = 0.1
    r = max(np.linalg.norm(p, axis=1))
    num = 4 * w.min() * eps
    den = np.linalg.norm(w[2] * p[2] - 2 * w[1] * p[1] + w[0] * p[0]) + (r - eps) * abs(w[2] - 2 * w[1] + w[0])
    s = curve_step(net_from(p, w), eps, "new")
    assert s.case == "eps<r"
    assert s.step == pytest.approx(math.sqrt(num / den), rel=1e-14)


def test_cubic_weight_points_change_nothing():
    """Section 3.3: for a cubic the weight points add only a convex combination."""
    P = net_from([[19, 61], [-61, 52], [17, 55], [49, -20]], [0.08, 0.5, 1, 0.4])
    assert curve_step(P, 0.1, "new-w").step == curve_step(P, 0.1, "new").step
    assert curve_step(P, 0.1, "new-tw").step == curve_step(P, 0.1, "new-t").step


def test_cases_and_fields():
    P = net_from([[0, 0], [1, 2], [2, 0]], [1, 2, 1])
    r = math.sqrt(5)
    s = curve_step(P, 0.1, "new")
    assert isinstance(s, CurveStep)
    assert (s.method, s.case, s.r, s.w_min, s.eps) == ("new", "eps<r", r, 1.0, 0.1)
    assert s.center.shape == (2,) and not s.center.any() and not s.center.flags.writeable
    assert curve_step(P, r, "new").case == "r<=eps<2r"
    s = curve_step(P, 2 * r, "new")
    assert (s.case, s.step, s.D) == ("2r<=eps", 1.0, None)
    assert curve_step(P, r, "cheng").case == "eps<=r"
    assert curve_step(P, 1.5 * r, "cheng").case == "r<eps<=2r"
    assert curve_step(P, 2.5 * r, "cheng").case == "2r<eps"
    t = curve_step(P, 0.1, "new-tw")
    assert np.allclose(t.center, [1.0, 1.0]) and t.r == pytest.approx(math.sqrt(2))
    assert curve_step(P, 0.1, "approx-D").case == "bernstein-hull"
    with pytest.raises(Exception):
        s.step = 2.0  # frozen


def test_translation_invariance_of_new_t():
    """new-t translates to the box centre, so translating the input does not change it."""
    P = net_from([[1, 5], [7, 7], [-8, -10], [-1, -10], [-6, -3]], [6.1, 0.39, 18.4, 1.1, 0.03])
    pts = P[:, :-1] / P[:, -1:]
    Q = net_from(pts + np.array([1000.0, -250.0]), P[:, -1])
    for m in ("new-t", "new-tw"):
        assert curve_step(Q, 0.1, m).step == pytest.approx(curve_step(P, 0.1, m).step, rel=1e-9)
    assert curve_step(Q, 0.1, "new").step < curve_step(P, 0.1, "new").step


# ----------------------------------------------------------------------------------------
# degenerate and bad input
# ----------------------------------------------------------------------------------------

@pytest.mark.parametrize("method", CURVE_METHODS)
def test_degree_zero_and_one(method):
    P0 = net_from([[3.0, 4.0, 5.0]], [2.0])
    s = curve_step(P0, 0.1, method)
    assert s.step == 1.0
    # a fractional-linear segment: the fractional-linear methods give 1
    P1 = net_from([[2, 5], [1, 8]], [5.6, 0.7])
    s = curve_step(P1, 0.1, method)
    if method in LINEAR:
        assert 0 < s.step < 1  # r'' of a fractional-linear curve is not zero
    else:
        assert s.step == 1.0
    # equal weights: a linear segment, r'' = 0
    assert curve_step(net_from([[2, 5], [1, 8]], [3.0, 3.0]), 0.1, method).step == 1.0


@pytest.mark.parametrize("method", CURVE_METHODS)
def test_zero_second_differences(method):
    """Collinear, equally spaced, equal weights: every second difference vanishes."""
    P = net_from([[0, 0, 0], [1, 2, 3], [2, 4, 6], [3, 6, 9]], [2.0, 2.0, 2.0, 2.0])
    s = curve_step(P, 1e-3, method)
    assert s.step == 1.0
    assert s.D == 0.0


@pytest.mark.parametrize(
    "P, eps, method",
    [
        (np.array([[0, 0, 1], [1, 1, 1.0]]), 0.0, "new"),
        (np.array([[0, 0, 1], [1, 1, 1.0]]), -1.0, "new"),
        (np.array([[0, 0, 1], [1, 1, 1.0]]), float("nan"), "new"),
        (np.array([[0, 0, 1], [1, 1, 1.0]]), float("inf"), "new"),
        (np.array([[0, 0, 1], [1, 1, 1.0]]), True, "new"),
        (np.array([[0, 0, 1], [1, 1, 1.0]]), "0.1", "new"),
        (np.array([[0, 0, 1], [1, 1, 1.0]]), 0.1, "newest"),
        (np.array([[0, 0, 1], [1, 1, 1.0]]), 0.1, None),
        (np.array([[0, 0, 1], [1, 1, 0.0]]), 0.1, "new"),
        (np.array([[0, 0, 1], [1, 1, -2.0]]), 0.1, "exact-D"),
        (np.array([[0, 0, 1], [1, float("nan"), 1.0]]), 0.1, "new"),
        ([[0, 0, 1], [1, 1]], 0.1, "new"),
        (np.zeros((0, 3)), 0.1, "new"),
        (np.ones(3), 0.1, "new"),
    ],
)
def test_bad_arguments(P, eps, method):
    with pytest.raises(InvalidInputError):
        curve_step(P, eps, method)


def test_methods_tuple():
    assert CURVE_METHODS == ("cheng", "cheng-printed", "new", "new-w", "new-t", "new-tw",
                             "approx-D", "exact-D")


@given(P=rational_curves(min_degree=0, max_degree=8), log_eps=st.floats(-4.0, 1.0), d=st.sampled_from([2, 3]))
def test_new_tw_step_equals_curve_step(P, log_eps, d):
    """The edge sampler's unchecked new-tw step equals curve_step's, bit for bit (3D
    nets too: the points padded with a coordinate), and a net curve_step rejects is
    still rejected."""
    from ratess.steps.curves import _new_tw_step

    if d == 3:
        P = np.concatenate([P[:, :-1], 0.3 * P[:, :1], P[:, -1:]], axis=1)
    eps = coord_scale(P) * 10.0 ** log_eps
    assert _new_tw_step(P, eps) == curve_step(P, eps, "new-tw").step
    bad = P.copy()
    bad[0, -1] = -1.0
    with pytest.raises(InvalidInputError):
        _new_tw_step(bad, eps)
