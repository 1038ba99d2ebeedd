"""Tests of the surface step-size bounds, ratess.steps.surfaces (Theorem 4, eq. 31-33).

The fast bounds are compared with naive loops written from the paper's formulas (eq. 33,
eq. 4, the weight points); the steps are checked by *measuring* the parametric deviation
between random rational surfaces and the fractional-linear interpolants of the grid
triangles (dense sampling plus local maximization), which must never exceed eps.
The helpers here (strategies, the deviation measurement) are shared with
tests/test_steps_triangles.py.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.optimize import minimize

from ratess.bezier import surface_elevate, surface_eval, surface_eval_h
from ratess.brep import to_local
from ratess.errors import InvalidInputError
from ratess.steps.surfaces import (
    BEST_CANDIDATES,
    SURFACE_METHODS,
    SURFACE_RULES,
    SurfaceBounds,
    step_from_bounds,
    surface_bounds,
    surface_step,
    weight_point_net,
)
from ratess.steps.triangles import triangle_ratio_for

# ----------------------------------------------------------------------------------------
# shared helpers
# ----------------------------------------------------------------------------------------


def homogeneous(P, w):
    """(n+1, m+1, d) points and (n+1, m+1) weights -> the (n+1, m+1, d+1) net."""
    P = np.asarray(P, dtype=float)
    w = np.asarray(w, dtype=float)
    return np.concatenate([P * w[..., None], w[..., None]], axis=-1)


def coordinate_scale(S):
    """Largest |P_ij|: the scale of the floating slack of a measurement."""
    return float(np.linalg.norm(S[..., :-1] / S[..., -1:], axis=-1).max())


def _bary_grid(n):
    ij = [(i, j) for i in range(n + 1) for j in range(n + 1 - i)]
    return np.array([(i / n, j / n, (n - i - j) / n) for i, j in ij])


_GRID = _bary_grid(20)


def max_deviation(S, tri, polish=3):
    """max over the triangle ``tri (3, 2)`` of |r(x) - L(x)|, L the fractional-linear
    interpolant ``sum l_i w_i r_i / sum l_i w_i`` (w_i = w(p_i)): a barycentric grid of
    231 points, then SLSQP from the ``polish`` best of them."""
    tri = np.asarray(tri, dtype=float)
    H = surface_eval_h(S, tri[:, 0], tri[:, 1])
    wv = H[:, -1]
    rv = H[:, :-1] / wv[:, None]

    def dev(l):
        x = l @ tri
        r = surface_eval(S, x[:, 0], x[:, 1])
        lw = l * wv
        L = (lw @ rv) / lw.sum(axis=1, keepdims=True)
        return np.linalg.norm(r - L, axis=1)

    vals = dev(_GRID)
    best = float(vals.max())

    def l_of(z):  # the unit square onto the triangle
        s, t = z
        return np.array([[1.0 - s, s * (1.0 - t), s * t]])

    for k in np.argsort(vals)[-polish:]:
        l0 = _GRID[k]
        s0 = 1.0 - l0[0]
        t0 = l0[2] / s0 if s0 > 0 else 0.5
        # normalized by the grid maximum, so that SLSQP's ftol is a relative accuracy
        norm = best if best > 0 else 1.0
        res = minimize(
            lambda z: -dev(l_of(z))[0] / norm,
            [s0, t0],
            method="SLSQP",
            bounds=[(0, 1), (0, 1)],
            options={"ftol": 1e-13, "maxiter": 200},
        )
        best = max(best, float(dev(l_of(np.clip(res.x, 0.0, 1.0)))[0]))
    return best


@st.composite
def rational_surfaces(draw, max_degree=5):
    """(S, eps): degrees 1..5 x 1..5 in 3D; coordinates up to ~1e4 (a box of half-size L
    moved by up to 2L); weights 10^[lo, lo + span] inside [1e-3, 1e3] with
    span <= min(6, 8 - log10 L) (so that float64 measurement stays meaningful); eps from
    1e-4 L to ~5 L (all three cases of eq. 32)."""
    n = draw(st.integers(1, max_degree))
    m = draw(st.integers(1, max_degree))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    log_L = draw(st.floats(-1.0, 3.5))
    L = 10.0**log_L
    off = draw(st.floats(0.0, 2.0)) * L * rng.uniform(-1, 1, 3)
    P = off + L * rng.uniform(-1, 1, (n + 1, m + 1, 3))
    span = draw(st.floats(0.0, min(6.0, 8.0 - log_L)))
    lo = draw(st.floats(-3.0, 3.0 - span))
    w = 10.0 ** (lo + span * rng.uniform(0, 1, (n + 1, m + 1)))
    eps = L * 10.0 ** draw(st.floats(-4.0, 0.7))
    return homogeneous(P, w), eps


def _bernstein_quadratic(c2, c1, c0):
    """Degree-2 Bernstein coefficients of c2 t^2 + c1 t + c0."""
    return np.array([c0, c0 + c1 / 2, c0 + c1 + c2])


@st.composite
def quadratic_family(draw):
    """(S, eps) with x = alpha u^2 + beta v^2 + linear, y and z linear, all weights equal
    (a random constant), degree elevated to (2..4, 2..4)."""
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    alpha = draw(st.just(0.0) | st.floats(0.1, 100.0))
    beta = draw(st.just(0.0) | st.floats(0.1, 100.0))
    if alpha + beta == 0:
        alpha = 1.0
    lin = rng.uniform(-5, 5, (3, 3))  # per coordinate: c_u, c_v, c_0
    bu = {k: _bernstein_quadratic(*c) for k, c in {"uu": (1, 0, 0), "u": (0, 1, 0), "1": (0, 0, 1)}.items()}
    P = np.zeros((3, 3, 3))
    for c in range(3):
        P[..., c] = lin[c, 0] * bu["u"][:, None] + lin[c, 1] * bu["u"][None, :] + lin[c, 2]
    P[..., 0] += alpha * bu["uu"][:, None] + beta * bu["uu"][None, :]
    wc = 10.0 ** draw(st.floats(-3, 3))
    S = homogeneous(P, np.full((3, 3), wc))
    S = surface_elevate(S, draw(st.integers(0, 2)), draw(st.integers(0, 2)))
    eps = (alpha + beta) * 10.0 ** draw(st.floats(-4, -1))
    return S, eps


# ----------------------------------------------------------------------------------------
# naive references
# ----------------------------------------------------------------------------------------


def naive_bounds_eq33(S, eps, translate=False, weight_points=False, cheng=False):
    """(D_uu, D_uv, D_vv, scale) from eq. (32)/(33) (or Cheng: eq. 4 and the Euclidean
    norm of the homogeneous differences), with loops over the control points."""
    n, m = S.shape[0] - 1, S.shape[1] - 1
    w = S[..., -1]
    P = S[..., :-1] / w[..., None]
    if translate:
        c = (P.reshape(-1, P.shape[-1]).min(0) + P.reshape(-1, P.shape[-1]).max(0)) / 2
        P = P - c
    r = max(np.linalg.norm(P[i, j]) for i in range(n + 1) for j in range(m + 1))
    wmin = w.min()
    if cheng:
        if eps <= r:
            eps_h = wmin * eps / math.sqrt(1 + (r - eps) ** 2)
        elif eps <= 2 * r:
            eps_h = wmin * eps
        else:
            return 0.0, 0.0, 0.0, None
        scale = 8 * eps_h
    else:
        if eps >= 2 * r:
            return 0.0, 0.0, 0.0, 8 * eps * wmin
        k = r - eps if eps < r else 0.0
        scale = 8 * eps * wmin
    Q = np.concatenate([P * w[..., None], w[..., None]], axis=-1)  # homogeneous (wP, w)

    def norm(h):
        if cheng:
            return float(np.linalg.norm(h))
        return float(np.linalg.norm(h[:-1]) + k * abs(h[-1]))

    Huu = [[n * (n - 1) * (Q[i + 2, j] - 2 * Q[i + 1, j] + Q[i, j]) for j in range(m + 1)] for i in range(n - 1)]
    Huv = [[n * m * (Q[i + 1, j + 1] - Q[i + 1, j] - Q[i, j + 1] + Q[i, j]) for j in range(m)] for i in range(n)]
    Hvv = [[m * (m - 1) * (Q[i, j + 2] - 2 * Q[i, j + 1] + Q[i, j]) for j in range(m - 1)] for i in range(n + 1)]
    out = []
    for H in (Huu, Huv, Hvv):
        if weight_points:
            H = naive_weight_points(H)
        vals = [norm(h) for row in H for h in row]
        out.append(max(vals) if vals else 0.0)
    return out[0], out[1], out[2], scale


def naive_weight_points(H):
    """Lists of lists of coefficients -> the weight points, rows first, then columns."""
    def one(seq):
        if not seq:
            return []
        return [seq[0]] + [(seq[i - 1] + seq[i]) / 2 for i in range(1, len(seq))] + [seq[-1]]

    rows = one([np.array(r) for r in H])
    if not rows or len(rows[0]) == 0:
        return [list(r) for r in rows]
    cols = [one(list(r)) for r in rows]
    return cols


def naive_paper_steps(Duu, Duv, Dvv, scale):
    """The closed forms after Theorem 4 as printed (8 eps inf w -> scale), no caps."""
    if Duu == 0 and Dvv == 0:
        d = math.sqrt(scale / 2 / Duv)
        return d, d
    if Duu == 0:
        return 1.0, (math.sqrt(Duv**2 + Dvv * scale) - Duv) / Dvv
    if Dvv == 0:
        return (math.sqrt(Duv**2 + Duu * scale) - Duv) / Duu, 1.0
    du = math.sqrt(scale / 2 * Dvv / (Duu * Dvv + Duv * math.sqrt(Duu * Dvv)))
    dv = math.sqrt(scale / 2 * Duu / (Duu * Dvv + Duv * math.sqrt(Duu * Dvv)))
    return du, dv


# ----------------------------------------------------------------------------------------
# bounds against the naive formulas
# ----------------------------------------------------------------------------------------


@given(surf=rational_surfaces())
def test_bounds_match_naive_formulas(surf):
    S, eps = surf
    variants = {
        "new": {},
        "new-t": {"translate": True},
        "new-w": {"weight_points": True},
        "new-tw": {"translate": True, "weight_points": True},
        "cheng": {"cheng": True},
    }
    for method, kw in variants.items():
        b = surface_bounds(S, eps, method)
        Duu, Duv, Dvv, scale = naive_bounds_eq33(S, eps, **kw)
        big = max(Duu, Duv, Dvv, 1e-300)
        np.testing.assert_allclose([b.D_uu, b.D_uv, b.D_vv], [Duu, Duv, Dvv], rtol=1e-10, atol=1e-13 * big)
        if scale is not None:
            assert b.scale == pytest.approx(scale, rel=1e-13)
        assert b.w_min == S[..., -1].min()
        assert b.center.shape == (S.shape[-1] - 1,)


@given(
    p=st.integers(0, 6),
    q=st.integers(0, 6),
    seed=st.integers(0, 2**32 - 1),
)
def test_weight_points_enclose_the_polynomial(p, q, seed):
    """Every linear functional of H(u, v) is at most its max over the weight points (the
    convex-hull claim of docs/bounds.md section 6), and the weight points lie in the
    hull of the net (so they are never worse than the net)."""
    rng = np.random.default_rng(seed)
    H = rng.normal(size=(p + 1, q + 1, 3)) * 10.0 ** rng.uniform(-2, 2, (p + 1, q + 1, 1))
    W = weight_point_net(H)
    assert W.shape == (p + 2, q + 2, 3)
    u, v = rng.uniform(0, 1, 400), rng.uniform(0, 1, 400)
    from ratess.bezier import bernstein_matrix

    vals = np.einsum("ti,ijk,tj->tk", bernstein_matrix(p, u), H, bernstein_matrix(q, v))
    dirs = rng.normal(size=(50, 3))
    lhs = vals @ dirs.T  # (400, 50)
    wmax = (W.reshape(-1, 3) @ dirs.T).max(axis=0)
    hmax = (H.reshape(-1, 3) @ dirs.T).max(axis=0)
    scale = np.abs(H).max()
    assert np.all(lhs <= wmax + 1e-12 * scale)
    assert np.all(wmax <= hmax + 1e-12 * scale)
    # and the tensor weight points are the naive ones
    naive = np.array(naive_weight_points([[H[i, j] for j in range(q + 1)] for i in range(p + 1)]))
    np.testing.assert_allclose(W, naive, rtol=0, atol=0)


def test_weight_points_of_empty_axes():
    assert weight_point_net(np.zeros((0, 3, 4))).shape == (0, 4, 4)
    assert weight_point_net(np.zeros((2, 0, 4))).shape == (3, 0, 4)
    with pytest.raises(InvalidInputError):
        weight_point_net(np.zeros(3))


# ----------------------------------------------------------------------------------------
# the steps: measured deviation never exceeds eps
# ----------------------------------------------------------------------------------------


@given(surf=rational_surfaces(), data=st.data())
def test_grid_triangles_are_within_eps(surf, data):
    S, eps = surf
    rng = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1)))
    slack = 1e-9 * coordinate_scale(S)
    for method in SURFACE_METHODS + ("best",):
        s = surface_step(S, eps, method)
        du, dv = s.du, s.dv
        assert 0 < du <= 1 and 0 < dv <= 1
        u0, v0 = rng.uniform(0, 1 - du), rng.uniform(0, 1 - dv)
        lower = [[u0, v0], [u0 + du, v0], [u0, v0 + dv]]
        upper = [[u0 + du, v0 + dv], [u0, v0 + dv], [u0 + du, v0]]
        for tri in (lower, upper):
            dev = max_deviation(S, tri)
            assert dev <= eps + slack, (method, s.rule, s.bounds.case, du, dv, dev, eps)


def test_tight_example_measures_exactly_eps():
    """x = u^2, weights 1: the bound of (31) is attained (error du^2/4 at the middle of
    the u leg), so the measurement must see eps -- and more than eps for a longer leg."""
    u = np.array([0.0, 0.0, 1.0])  # Bernstein coefficients of u^2
    P = np.zeros((3, 2, 3))
    P[..., 0] = u[:, None]
    P[..., 1] = np.array([0.0, 1.0])[None, :]  # y = v
    S = homogeneous(P, np.ones((3, 2)))
    eps = 1e-3
    s = surface_step(S, eps, "new")
    assert s.rule == "D_vv=0" and s.dv == 1.0
    assert s.du == pytest.approx(2 * math.sqrt(eps), rel=1e-15)
    tri = [[0.3, 0.0], [0.3 + s.du, 0.0], [0.3, s.dv]]
    assert max_deviation(S, tri) == pytest.approx(eps, rel=1e-9)
    long = [[0.3, 0.0], [0.3 + 1.01 * s.du, 0.0], [0.3, s.dv]]
    assert max_deviation(S, long) > eps * 1.02


@given(surf=rational_surfaces(), c=st.floats(-3, 3))
def test_equal_weights_give_the_polynomial_bound(surf, c):
    """All weights equal (10^c): the step is Filip et al.'s polynomial one, with D from the
    plain second differences of the points and scale 8 eps."""
    S, eps = surf
    P = S[..., :-1] / S[..., -1:]
    w = np.full(P.shape[:2], 10.0**c)
    Sp = homogeneous(P, w)
    n, m = P.shape[0] - 1, P.shape[1] - 1
    for method, translate in (("new", False), ("new-t", True)):
        b = surface_bounds(Sp, eps, method)
        if b.case == "2r<=eps":
            continue
        Duu = max([n * (n - 1) * np.linalg.norm(P[i + 2, j] - 2 * P[i + 1, j] + P[i, j]) for i in range(n - 1) for j in range(m + 1)], default=0.0)
        Duv = max([n * m * np.linalg.norm(P[i + 1, j + 1] - P[i + 1, j] - P[i, j + 1] + P[i, j]) for i in range(n) for j in range(m)], default=0.0)
        Dvv = max([m * (m - 1) * np.linalg.norm(P[i, j + 2] - 2 * P[i, j + 1] + P[i, j]) for i in range(n + 1) for j in range(m - 1)], default=0.0)
        # the weight term vanishes only up to rounding: |Delta^2 w| ~ 1e-16 w
        np.testing.assert_allclose(
            np.array([b.D_uu, b.D_uv, b.D_vv]) / 10.0**c, [Duu, Duv, Dvv], rtol=1e-9, atol=1e-9 * max(Duu, Duv, Dvv, 1e-300)
        )
        fdu, fdv = naive_paper_steps(Duu, Duv, Dvv, 8 * eps)
        s = surface_step(Sp, eps, method)
        if fdu <= 1 and fdv <= 1 and max(Duu, Duv, Dvv) > 0:
            assert s.du == pytest.approx(fdu, rel=1e-7) and s.dv == pytest.approx(fdv, rel=1e-7)


# ----------------------------------------------------------------------------------------
# rules, rounding, best, comparisons
# ----------------------------------------------------------------------------------------


@given(surf=rational_surfaces())
def test_steps_satisfy_31_exactly_and_tightly(surf):
    from fractions import Fraction

    S, eps = surf
    for method in SURFACE_METHODS:
        s = surface_step(S, eps, method)
        b = s.bounds
        assert s.rule in SURFACE_RULES
        lhs = Fraction(b.D_uu) * Fraction(s.du) ** 2 + 2 * Fraction(b.D_uv) * Fraction(s.du) * Fraction(s.dv) + Fraction(b.D_vv) * Fraction(s.dv) ** 2
        assert lhs <= Fraction(b.scale)
        if s.rule != "flat" and s.du < 1 and s.dv < 1:
            # no cap bit: (31) holds with equality up to rounding
            assert float(lhs) >= b.scale * (1 - 1e-12)
        if s.rule == "ratio":
            assert s.du / s.dv == pytest.approx(math.sqrt(b.D_vv / b.D_uu), rel=1e-12)


@given(surf=rational_surfaces())
def test_best_has_the_fewest_triangles(surf):
    S, eps = surf
    best = surface_step(S, eps, "best")
    counts = {m: surface_step(S, eps, m).grid_triangles for m in BEST_CANDIDATES}
    assert best.grid_triangles == min(counts.values())
    assert best.method in BEST_CANDIDATES
    assert counts[best.method] == best.grid_triangles
    nu, nv = best.cells
    assert best.grid_triangles == 2 * nu * nv and nu == math.ceil(1 / best.du)


@given(surf=rational_surfaces(), seed=st.integers(0, 2**32 - 1))
def test_new_is_never_worse_than_cheng(surf, seed):
    """Remark 1 of the paper carried to surfaces: per coefficient
    |R| + k|w| <= sqrt(1 + k^2) |(R, w)| and scale_new = sqrt(1 + k^2) scale_cheng, so
    every triangle's ratio under "new" is at most its ratio under "cheng"."""
    S, eps = surf
    rng = np.random.default_rng(seed)
    tri = rng.uniform(0, 1, (30, 3, 2))
    rn = triangle_ratio_for(surface_bounds(S, eps, "new"), tri)
    rc = triangle_ratio_for(surface_bounds(S, eps, "cheng"), tri)
    assert np.all(rn <= rc * (1 + 1e-12))


@given(surf=rational_surfaces(), seed=st.integers(0, 2**32 - 1))
def test_translated_methods_are_translation_invariant(surf, seed):
    S, eps = surf
    t = np.random.default_rng(seed).uniform(-1e3, 1e3, 3)
    w = S[..., -1]
    S2 = homogeneous(S[..., :-1] / w[..., None] + t, w)
    for method in ("new-t", "new-tw"):
        a, b = surface_bounds(S, eps, method), surface_bounds(S2, eps, method)
        big = max(a.D_uu, a.D_uv, a.D_vv, 1e-300)
        np.testing.assert_allclose(b.D, a.D, rtol=1e-6, atol=1e-6 * big)
        assert b.r == pytest.approx(a.r, rel=1e-6, abs=1e-9 * np.abs(t).max())
        np.testing.assert_allclose(b.center, a.center + t, rtol=1e-9, atol=1e-9 * np.abs(t).max())


def _bilinear(corners, w=None):
    """Degree (1, 1) net from 2x2 corner points."""
    return homogeneous(np.asarray(corners, float), np.ones((2, 2)) if w is None else w)


def test_rules_and_degenerate_nets():
    eps = 1e-3
    # a parallelogram: a plane, every D is 0
    plane = _bilinear([[[0, 0, 0], [0, 1, 0]], [[1, 0, 0], [1, 1, 0]]])
    s = surface_step(plane, eps, "new")
    assert (s.du, s.dv, s.rule) == (1.0, 1.0, "flat")
    assert s.bounds.case == "eps<r"
    # a hyperbolic paraboloid: degree 1 x 1, only D_uv
    hp = _bilinear([[[0, 0, 0], [0, 1, 0]], [[1, 0, 0], [1, 1, 1]]])
    s = surface_step(hp, eps, "new")
    assert s.rule == "D_uu=D_vv=0"
    assert s.bounds.D_uv == pytest.approx(1.0) and s.bounds.D_uu == 0 and s.bounds.D_vv == 0
    assert s.du == s.dv == pytest.approx(math.sqrt(4 * eps * 1.0 / 1.0), rel=1e-12)
    # degree 1 in u: D_uu = 0 -> du = 1
    rng = np.random.default_rng(0)
    S = homogeneous(rng.uniform(-1, 1, (2, 4, 3)), rng.uniform(0.5, 2, (2, 4)))
    s = surface_step(S, eps, "new")
    assert s.bounds.D_uu == 0 and s.rule == "D_uu=0" and s.du == 1.0
    s = surface_step(np.swapaxes(S, 0, 1).copy(), eps, "new")
    assert s.bounds.D_vv == 0 and s.rule == "D_vv=0" and s.dv == 1.0
    # degree 0 in a direction (a curve swept nowhere) still works
    s = surface_step(homogeneous(rng.uniform(-1, 1, (1, 4, 3)), np.ones((1, 4))), eps, "new-tw")
    assert s.du == 1.0 and s.bounds.D_uv == 0 and s.bounds.D_uu == 0
    # eps >= 2r: flat, for every method
    S = homogeneous(rng.uniform(-1, 1, (3, 3, 3)), rng.uniform(0.5, 2, (3, 3)))
    for method in SURFACE_METHODS:
        s = surface_step(S, 10.0, method)
        assert (s.du, s.dv, s.rule) == (1.0, 1.0, "flat")
        assert s.bounds.case in ("2r<=eps", "2r<eps")
    # r <= eps < 2r: k = 0
    r = surface_bounds(S, 1e-3, "new").r
    b = surface_bounds(S, 1.5 * r, "new")
    assert b.case == "r<=eps<2r" and b.k == 0.0
    assert surface_bounds(S, 0.5 * r, "new").k == pytest.approx(0.5 * r)
    assert surface_bounds(S, 0.5 * r, "cheng").k is None
    # a large eps on a curved patch: the ratio rule caps one step and re-solves the other
    q = _bernstein_quadratic(1.0, 0.0, 0.0)  # t^2
    lin = _bernstein_quadratic(0.0, 1.0, 0.0)  # t
    Pc = np.stack([lin[:, None] + 0 * q[None, :], 0 * q[:, None] + lin[None, :], 0.01 * q[:, None] + 5.0 * q[None, :]], -1)
    curved = homogeneous(Pc, np.ones((3, 3)))  # z = 0.01 u^2 + 5 v^2: D_uu = 0.02, D_vv = 10
    s = surface_step(curved, 0.01, "new")
    b = s.bounds
    assert b.D_uu > 0 and b.D_vv > 0
    assert s.rule == "ratio-capped" and max(s.du, s.dv) == 1.0 and min(s.du, s.dv) < 1.0
    lhs = b.D_uu * s.du**2 + 2 * b.D_uv * s.du * s.dv + b.D_vv * s.dv**2
    assert lhs == pytest.approx(b.scale, rel=1e-12)


def test_in_face_params():
    rng = np.random.default_rng(5)
    S = homogeneous(rng.uniform(-1, 1, (3, 4, 3)), rng.uniform(0.5, 2, (3, 4)))
    b = surface_bounds(S, 1e-3, "new")
    assert b.in_patch_params and b.u_range is None
    f = b.in_face_params((1.0, 3.0), (0.0, 0.5))
    assert not f.in_patch_params and f.u_range == (1.0, 3.0)
    assert f.D_uu == pytest.approx(b.D_uu / 4) and f.D_uv == pytest.approx(b.D_uv / 1.0) and f.D_vv == pytest.approx(b.D_vv * 4)
    assert f.scale == b.scale and f.r == b.r and f.case == b.case
    tri_face = np.stack([rng.uniform(1, 3, (40, 3)), rng.uniform(0, 0.5, (40, 3))], axis=-1)
    tri_patch = np.stack([to_local(tri_face[..., 0], 1.0, 3.0), to_local(tri_face[..., 1], 0.0, 0.5)], axis=-1)
    np.testing.assert_allclose(triangle_ratio_for(f, tri_face), triangle_ratio_for(b, tri_patch), rtol=1e-9)
    with pytest.raises(InvalidInputError):
        f.in_face_params((0.0, 1.0), (0.0, 1.0))
    with pytest.raises(InvalidInputError):
        step_from_bounds(f)
    for bad in [(1.0, 1.0), (0.0, np.nan), (0.0,), "ab", (0.0, np.inf), None]:
        with pytest.raises(InvalidInputError):
            b.in_face_params(bad, (0.0, 1.0))


@pytest.mark.parametrize("eps", [0.0, -1.0, np.nan, np.inf, "0.1", None, True, [0.1]])
def test_bad_eps(eps):
    S = homogeneous(np.zeros((2, 2, 3)), np.ones((2, 2)))
    with pytest.raises(InvalidInputError):
        surface_step(S, eps, "new")
    with pytest.raises(InvalidInputError):
        surface_bounds(S, eps, "new")


@pytest.mark.parametrize(
    "S",
    [
        np.zeros((2, 2)),  # wrong ndim
        np.zeros((0, 2, 4)),  # empty
        homogeneous(np.zeros((2, 2, 3)), -np.ones((2, 2))),  # negative weights
        np.full((2, 2, 4), np.nan),
        [[[1, 2, 3, 1]], [[1, 2]]],  # ragged
        np.ones((2, 2, 1)),  # no coordinate
    ],
)
def test_bad_nets(S):
    with pytest.raises(InvalidInputError):
        surface_step(S, 0.1, "new")


@pytest.mark.parametrize("method", ["NEW", "approx-D", "", None, 3, "best"])
def test_bad_methods(method):
    S = homogeneous(np.zeros((2, 2, 3)), np.ones((2, 2)))
    if method == "best":  # valid for surface_step, not for surface_bounds
        surface_step(S, 0.1, method)
        with pytest.raises(InvalidInputError):
            surface_bounds(S, 0.1, method)
        return
    with pytest.raises(InvalidInputError):
        surface_step(S, 0.1, method)
    with pytest.raises(InvalidInputError):
        surface_bounds(S, 0.1, method)


def test_step_from_bounds_rejects_other_types():
    with pytest.raises(InvalidInputError):
        step_from_bounds((1.0, 0.0, 1.0))
    b = surface_bounds(homogeneous(np.zeros((2, 2, 3)), np.ones((2, 2))), 0.1, "new")
    assert isinstance(b, SurfaceBounds) and not b.center.flags.writeable
