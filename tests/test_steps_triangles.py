"""Tests of the general-triangle certificate, ratess.steps.triangles.

The fast, vectorized ``triangle_ratio`` is compared with naive references written from
the other side of the derivation (docs/bounds.md):

* the min-max dual ``4 max_l G(l) / scale`` with
  ``G = D_uu F_u + D_vv F_v + 2 D_uv sqrt(F_u F_v)`` (F the variances of u and v under the
  barycentric weights l), maximized by SLSQP per triangle;
* for ``D_uv = 0``, the smallest enclosing circle by brute force over pair and triple
  circles.

Then the certificate itself: on surfaces, a triangle with ratio <= 1 is within eps
(measured), on the quadratic family the ratio *is* the measured deviation / eps, right
triangles give (31) exactly, and the equilateral gain is 3 sqrt(3) / 4.
"""
from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.optimize import minimize

from ratess.errors import InvalidInputError
from ratess.steps.surfaces import SURFACE_METHODS, surface_bounds, surface_step
from ratess.steps.triangles import triangle_ratio, triangle_ratio_for
from test_steps_surfaces import (
    coordinate_scale,
    homogeneous,
    max_deviation,
    quadratic_family,
    rational_surfaces,
)

# ----------------------------------------------------------------------------------------
# naive references
# ----------------------------------------------------------------------------------------


def _variances(l, tri):
    """F_u, F_v: variances of the vertex u and v under barycentric weights l."""
    m = l @ tri
    F = l @ (tri - m) ** 2
    return F[0], F[1]


def naive_ratio_dual(D, scale, tri):
    """4 max_l [D_uu F_u + D_vv F_v + 2 D_uv sqrt(F_u F_v)] / scale over the simplex,
    one triangle at a time (SLSQP from several starts)."""
    Dmax = max(D)
    if Dmax == 0:
        return 0.0
    Duu, Duv, Dvv = (x / Dmax for x in D)  # (linear in D; keeps SLSQP's tolerances meaningful)

    def negG(l):
        Fu, Fv = _variances(l, tri)
        Fu, Fv = max(Fu, 0.0), max(Fv, 0.0)
        return -(Duu * Fu + Dvv * Fv + 2.0 * Duv * math.sqrt(Fu * Fv))

    # G is concave (so one start would do in exact arithmetic); the edge midpoints are the
    # maxima of degenerate metrics, where G is nearly flat and SLSQP stops early
    starts = [np.full(3, 1 / 3)] + [np.roll([0.5, 0.5, 0.0], k) for k in range(3)]
    starts += [np.roll([0.45, 0.45, 0.1], k) for k in range(3)]
    best = 0.0
    for x0 in starts:
        res = minimize(
            negG,
            x0,
            method="SLSQP",
            bounds=[(0.0, 1.0)] * 3,
            constraints=[{"type": "eq", "fun": lambda l: l.sum() - 1.0}],
            options={"ftol": 1e-15, "maxiter": 500},
        )
        l = np.clip(res.x, 0.0, None)
        l = l / l.sum()
        best = max(best, -negG(l), -negG(x0))
    return 4.0 * best * Dmax / scale


def naive_enclosing_diameter2(pts):
    """Squared diameter of the smallest circle enclosing the points (K, 2): brute force over
    the circles on a pair as diameter and the circumcircles of triples."""
    best = math.inf
    cands = []
    for i, j in itertools.combinations(range(len(pts)), 2):
        cands.append(((pts[i] + pts[j]) / 2, np.sum((pts[i] - pts[j]) ** 2) / 4))
    for i, j, k in itertools.combinations(range(len(pts)), 3):
        a, b, c = pts[i], pts[j], pts[k]
        M = 2 * np.array([b - a, c - a])
        if abs(np.linalg.det(M)) < 1e-300:
            continue
        o = np.linalg.solve(M, np.array([b @ b - a @ a, c @ c - a @ a]))
        cands.append((o, np.sum((a - o) ** 2)))
    for o, r2 in cands:
        if all(np.sum((p - o) ** 2) <= r2 * (1 + 1e-12) + 1e-300 for p in pts):
            best = min(best, 4 * r2)
    return best


# ----------------------------------------------------------------------------------------
# strategies
# ----------------------------------------------------------------------------------------


@st.composite
def triangle_shapes(draw):
    """(3, 2) triangles inside [0, 1]^2 of every kind: random (often obtuse), slivers,
    axis-parallel right triangles, exact degenerate ones, near-equilateral."""
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    kind = draw(st.sampled_from(["random", "sliver", "right", "degenerate", "equilateral", "needle"]))
    if kind == "random":
        tri = rng.uniform(0, 1, (3, 2))
    elif kind == "sliver":
        a, b = rng.uniform(0, 1, (2, 2))
        t = rng.uniform(0, 1)
        n = np.array([-(b - a)[1], (b - a)[0]])
        c = a + t * (b - a) + n * 10.0 ** rng.uniform(-7, -2)
        tri = np.array([a, b, c])
    elif kind == "right":
        du, dv = rng.uniform(0.01, 0.5, 2)
        o = rng.uniform(0, 0.5, 2)
        tri = np.array([o, o + [du, 0], o + [0, dv]])
        if rng.uniform() < 0.5:
            tri = np.array([o + [du, dv], o + [0, dv], o + [du, 0]])
    elif kind == "degenerate":
        a, b = rng.uniform(0, 1, (2, 2))
        tri = np.array([a, b, a + rng.uniform(-0.5, 1.5) * (b - a)])
        if rng.uniform() < 0.3:  # axis-parallel
            tri[:, rng.integers(2)] = tri[0, rng.integers(2)]
    elif kind == "needle":
        a = rng.uniform(0, 1, 2)
        d = rng.normal(size=2)
        tri = np.array([a, a + d, a + d * (1 + 10.0 ** rng.uniform(-6, -1)) + 1e-9 * rng.normal(size=2)])
    else:
        ang = rng.uniform(0, 2 * np.pi)
        tri = 0.3 * np.array([[np.cos(ang + k * 2 * np.pi / 3), np.sin(ang + k * 2 * np.pi / 3)] for k in range(3)])
        tri = tri * np.array([1.0, rng.uniform(0.2, 5)]) + rng.normal(0, 0.01, (3, 2))
    tri = np.clip(tri, -2, 3)
    lo, hi = tri.min(axis=0), tri.max(axis=0)
    ext = max(float((hi - lo).max()), 1e-300)
    return (tri - lo) / ext * 0.999


# D entries: 0 or normal floats (the naive references are not built for subnormals)
d_entry = st.just(0.0) | st.floats(1e-100, 1e3)

D_values = st.sampled_from(
    [
        (1.0, 0.5, 2.0),
        (1.0, 0.0, 1.0),
        (0.0, 1.0, 0.0),
        (0.0, 0.0, 3.0),
        (2.0, 0.0, 0.0),
        (1e-3, 10.0, 1e3),
        (5.0, 1e-6, 5.0),
        (0.0, 1.0, 1.0),
        (1.0, 1.0, 0.0),
    ]
) | st.tuples(d_entry, d_entry, d_entry)


# ----------------------------------------------------------------------------------------
# fast vs naive
# ----------------------------------------------------------------------------------------


@given(D=D_values, tris=st.lists(triangle_shapes(), min_size=1, max_size=4), scale=st.floats(1e-3, 1e3))
def test_fast_matches_min_max_dual(D, tris, scale):
    tri = np.array(tris)
    fast = triangle_ratio(np.array(D), scale, tri)
    assert fast.shape == (len(tris),)
    for t, f in zip(tri, fast):
        ref = naive_ratio_dual(D, scale, t)
        # every a gives a valid bound >= the true min = the dual max >= the SLSQP value
        assert f >= ref * (1 - 1e-9) - 1e-300
        # the fast minimization is tight (16 golden steps: ~1e-8 relative at worst)
        assert f <= ref * (1 + 1e-6) + 1e-12 * max(D) / scale, (D, t, f, ref)


@given(D=st.tuples(d_entry, st.just(0.0), d_entry), tris=st.lists(triangle_shapes(), min_size=1, max_size=4))
def test_diagonal_form_is_the_smallest_enclosing_circle(D, tris):
    tri = np.array(tris)
    fast = triangle_ratio(np.array(D), 1.0, tri)
    for t, f in zip(tri, fast):
        pts = t * np.sqrt([D[0], D[2]])
        ref = naive_enclosing_diameter2(pts)
        assert f == pytest.approx(ref, rel=1e-10, abs=1e-14 * max(D + (1e-300,)))


@given(
    D=st.lists(st.tuples(*(st.floats(0, 100) for _ in range(3))), min_size=5, max_size=5),
    tris=st.lists(triangle_shapes(), min_size=5, max_size=5),
    scale=st.lists(st.floats(0.01, 100), min_size=5, max_size=5),
)
def test_per_triangle_arrays_equal_one_by_one(D, tris, scale):
    D, tri, scale = np.array(D), np.array(tris), np.array(scale)
    batch = triangle_ratio(D, scale, tri)
    one = np.array([triangle_ratio(D[i], scale[i], tri[i : i + 1])[0] for i in range(5)])
    np.testing.assert_allclose(batch, one, rtol=1e-14, atol=0)


@given(D=D_values, t=triangle_shapes(), data=st.data())
def test_invariances(D, t, data):
    D = np.array(D)
    rng = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1)))
    base = triangle_ratio(D, 1.0, t[None])[0]
    perm = t[rng.permutation(3)]
    moved = t + rng.uniform(-5, 5, 2)
    lam = 10.0 ** rng.uniform(-3, 3)
    out = triangle_ratio(D, 1.0, np.array([perm, moved, t * lam]))
    np.testing.assert_allclose(out[:2], base, rtol=1e-6, atol=1e-12 * D.max())
    assert out[2] == pytest.approx(base * lam**2, rel=1e-6, abs=1e-12 * D.max() * lam**2)
    # reflections u -> -u, v -> -v, and the swap (u, v) -> (v, u) with D_uu <-> D_vv
    refl = triangle_ratio(D, 1.0, np.array([t * [-1, 1], t * [1, -1]]))
    np.testing.assert_allclose(refl, base, rtol=1e-6, atol=1e-12 * D.max())
    swap = triangle_ratio(D[::-1].copy(), 1.0, t[None, :, ::-1].copy())[0]
    assert swap == pytest.approx(base, rel=1e-6, abs=1e-12 * D.max())


# ----------------------------------------------------------------------------------------
# right triangles: exactly (31); equilateral: 3 sqrt(3) / 4 more area
# ----------------------------------------------------------------------------------------


@given(
    D=st.tuples(*(st.floats(0, 1e4) for _ in range(3))).filter(lambda D: max(D) > 0),
    du=st.floats(1e-4, 0.5),
    dv=st.floats(1e-4, 0.5),
    o=st.tuples(st.floats(0, 0.5), st.floats(0, 0.5)),
    scale=st.floats(1e-3, 1e3),
)
def test_right_triangles_give_exactly_31(D, du, dv, o, scale):
    u0, v0 = o
    halves = np.array(
        [
            [[u0, v0], [u0 + du, v0], [u0, v0 + dv]],
            [[u0 + du, v0 + dv], [u0, v0 + dv], [u0 + du, v0]],
            [[u0 + du, v0], [u0, v0], [u0 + du, v0 + dv]],  # the other diagonal
            [[u0, v0 + dv], [u0 + du, v0 + dv], [u0, v0]],
        ]
    )
    lhs = D[0] * du * du + 2 * D[1] * du * dv + D[2] * dv * dv
    out = triangle_ratio(np.array(D), scale, halves)
    # the legs are computed from the vertex coordinates: relative rounding ~1e-12 at most
    np.testing.assert_allclose(out, lhs / scale, rtol=1e-9)


@given(
    D=st.tuples(st.floats(1e-3, 1e3), st.floats(0, 1e3), st.floats(1e-3, 1e3)),
    phase=st.floats(0, 2 * np.pi),
)
def test_equilateral_in_the_scaled_metric_covers_3sqrt3_over_4_more(D, phase):
    """docs/bounds.md section 9: the largest certified triangle is equilateral in the metric
    with a0 = sqrt(D_uu / D_vv); its area over the paper's right triangle is 3 sqrt(3)/4."""
    Duu, Duv, Dvv = D
    scale = 1.0
    st_ = surface_rule_steps(Duu, Duv, Dvv, scale)
    right_area = st_[0] * st_[1] / 2
    a0 = math.sqrt(Duu / Dvv)
    A, B = Duu + a0 * Duv, Dvv + Duv / a0
    # equilateral with circumdiameter^2 = scale in y = (sqrt(A) u, sqrt(B) v)
    R = math.sqrt(scale) / 2
    y = np.array([[R * math.cos(phase + 2 * math.pi * k / 3), R * math.sin(phase + 2 * math.pi * k / 3)] for k in range(3)])
    tri = y / np.sqrt([A, B])
    ratio = triangle_ratio(np.array(D), scale, tri[None])[0]
    assert ratio == pytest.approx(1.0, rel=1e-7)  # a0 is optimal for it: nothing larger fits
    e1, e2 = tri[1] - tri[0], tri[2] - tri[0]
    area = 0.5 * abs(e1[0] * e2[1] - e1[1] * e2[0])
    assert area / right_area == pytest.approx(3 * math.sqrt(3) / 4, rel=1e-9)


def surface_rule_steps(Duu, Duv, Dvv, scale):
    """The paper's balanced right triangle (ratio rule, no cap) written out naively."""
    g = math.sqrt(Duu * Dvv)
    du = math.sqrt(scale * Dvv / (2 * (Duu * Dvv + Duv * g)))
    dv = math.sqrt(scale * Duu / (2 * (Duu * Dvv + Duv * g)))
    return du, dv


def test_equilateral_gain_is_3sqrt3_over_4():
    assert 3 * math.sqrt(3) / 4 == pytest.approx(1.2990381056766578, rel=1e-15)


# ----------------------------------------------------------------------------------------
# the certificate on surfaces: measured deviation
# ----------------------------------------------------------------------------------------


def _place(tri, target, ratio, rng):
    """Scale ``tri`` about a corner so that its ratio becomes ``target`` (ratio scales with
    the square of the size, the D being global), then place it at random in [0, 1]^2."""
    lam = math.sqrt(target / ratio) if ratio > 0 else 1.0
    t = (tri - tri.min(axis=0)) * lam
    ext = t.max(axis=0)
    if ext.max() > 1.0:
        t = t / ext.max()
        ext = t.max(axis=0)
    return t + rng.uniform(0, 1, 2) * (1.0 - ext)


@given(surf=rational_surfaces(), method=st.sampled_from(SURFACE_METHODS), shapes=st.lists(triangle_shapes(), min_size=2, max_size=2), data=st.data())
def test_triangles_are_within_eps_times_max_1_ratio(surf, method, shapes, data):
    """Certified triangles (ratio <= 1) are within eps; rejected ones within ratio * eps
    (docs/bounds.md section 6).  One triangle of each kind per example."""
    S, eps = surf
    rng = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1)))
    b = surface_bounds(S, eps, method)
    slack = 1e-9 * coordinate_scale(S)
    for shape, target in zip(shapes, (rng.uniform(0.3, 1.0), rng.uniform(1.0, 4.0))):
        r0 = triangle_ratio_for(b, shape[None])[0]
        tri = _place(shape, target, r0, rng)
        ratio = triangle_ratio_for(b, tri[None])[0]
        dev = max_deviation(S, tri)
        assert dev <= eps * max(1.0, ratio) + slack, (method, ratio, dev, eps)


@given(q=quadratic_family(), shapes=st.lists(triangle_shapes(), min_size=3, max_size=3), data=st.data())
def test_ratio_is_exact_on_the_quadratic_family(q, shapes, data):
    """x = alpha u^2 + beta v^2 + linear, equal weights: no inequality of the derivation is
    strict (D_uv = 0, a constant second derivative along a single axis), so
    ratio == max deviation / eps for every triangle, certified or rejected."""
    S, eps = q
    rng = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1)))
    b = surface_bounds(S, eps, "new")
    coords = coordinate_scale(S)
    assert b.D_uv == pytest.approx(0.0, abs=1e-12 * coords * S[0, 0, -1])  # rounding only
    for shape in shapes:
        r0 = triangle_ratio_for(b, shape[None])[0]
        tri = _place(shape, rng.uniform(0.2, 3.0), r0, rng)
        ratio = triangle_ratio_for(b, tri[None])[0]
        dev = max_deviation(S, tri)
        assert dev / eps == pytest.approx(ratio, rel=1e-6, abs=1e-12 * coords / eps)


def test_bounds_in_face_params_certify_the_same_triangles():
    rng = np.random.default_rng(7)
    P = rng.uniform(-3, 3, (4, 3, 3))
    w = rng.uniform(0.5, 3, (4, 3))
    b = surface_bounds(homogeneous(P, w), 0.01, "new-tw")
    fb = b.in_face_params((2.0, 5.0), (-1.0, -0.5))
    tri_face = np.stack([rng.uniform(2, 5, (50, 3)), rng.uniform(-1, -0.5, (50, 3))], axis=-1)
    from ratess.brep import to_local

    tri_patch = np.stack([to_local(tri_face[..., 0], 2.0, 5.0), to_local(tri_face[..., 1], -1.0, -0.5)], axis=-1)
    np.testing.assert_allclose(triangle_ratio_for(fb, tri_face), triangle_ratio_for(b, tri_patch), rtol=1e-9)


# ----------------------------------------------------------------------------------------
# corner cases and bad arguments
# ----------------------------------------------------------------------------------------


def test_corner_cases():
    D = np.array([1.0, 0.5, 2.0])
    pt = np.array([[[0.3, 0.3]] * 3])
    assert triangle_ratio(D, 1.0, pt)[0] == 0.0
    assert triangle_ratio(D, 1.0, np.zeros((0, 3, 2))).shape == (0,)
    assert triangle_ratio(np.zeros(3), 1.0, np.array([[[0, 0], [1, 0], [0, 1]]]))[0] == 0.0
    # collinear: exactly q(longest edge) / scale
    seg = np.array([[[0.0, 0.0], [0.5, 0.25], [0.2, 0.1]]])
    q = 1.0 * 0.25 + 2 * 0.5 * 0.5 * 0.25 + 2.0 * 0.0625
    assert triangle_ratio(D, 2.0, seg)[0] == pytest.approx(q / 2.0, rel=1e-15)
    # a metric degenerate in u (D_uu = D_uv = 0): only the v extent counts
    tri = np.array([[[0.0, 0.0], [0.9, 0.1], [0.2, 0.4]]])
    assert triangle_ratio(np.array([0.0, 0.0, 3.0]), 1.0, tri)[0] == pytest.approx(3.0 * 0.4**2, rel=1e-15)
    # iterations=0 only loses tightness
    many = np.random.default_rng(1).uniform(0, 1, (200, 3, 2))
    assert np.all(triangle_ratio(D, 1.0, many, iterations=0) >= triangle_ratio(D, 1.0, many) * (1 - 1e-15))


@pytest.mark.parametrize(
    "args",
    [
        (np.array([1.0, -1.0, 1.0]), 1.0, np.zeros((1, 3, 2))),
        (np.array([1.0, np.nan, 1.0]), 1.0, np.zeros((1, 3, 2))),
        (np.array([1.0, 1.0]), 1.0, np.zeros((1, 3, 2))),
        (np.ones((2, 3)), 1.0, np.zeros((1, 3, 2))),
        (np.ones(3), 0.0, np.zeros((1, 3, 2))),
        (np.ones(3), -1.0, np.zeros((1, 3, 2))),
        (np.ones(3), np.inf, np.zeros((1, 3, 2))),
        (np.ones(3), np.ones(2), np.zeros((1, 3, 2))),
        (np.ones(3), 1.0, np.zeros((3, 2))),
        (np.ones(3), 1.0, np.zeros((1, 4, 2))),
        (np.ones(3), 1.0, np.full((1, 3, 2), np.nan)),
        (np.ones(3), 1.0, [[["a", 0], [0, 0], [0, 0]]]),
    ],
)
def test_bad_arguments(args):
    with pytest.raises(InvalidInputError):
        triangle_ratio(*args)


def test_bad_iterations_and_bounds():
    with pytest.raises(InvalidInputError):
        triangle_ratio(np.ones(3), 1.0, np.zeros((1, 3, 2)), iterations=-1)
    with pytest.raises(InvalidInputError):
        triangle_ratio(np.ones(3), 1.0, np.zeros((1, 3, 2)), iterations=2.5)
    with pytest.raises(InvalidInputError):
        triangle_ratio_for((1.0, 1.0, 1.0), np.zeros((1, 3, 2)))


def test_step_triangles_have_ratio_at_most_one():
    rng = np.random.default_rng(3)
    for _ in range(20):
        P = rng.uniform(-10, 10, (4, 4, 3))
        w = 10.0 ** rng.uniform(-1, 1, (4, 4))
        S = homogeneous(P, w)
        for method in SURFACE_METHODS:
            s = surface_step(S, 0.05, method)
            tri = np.array([[[0, 0], [s.du, 0], [0, s.dv]], [[s.du, s.dv], [0, s.dv], [s.du, 0]]])
            r = triangle_ratio_for(s.bounds, tri)
            assert np.all(r <= 1.0 + 1e-12)
            if s.rule == "ratio":
                np.testing.assert_allclose(r, 1.0, rtol=1e-12)


def test_rejections_are_not_absurdly_loose():
    """A measurement, asserted only weakly.  With the bounds of the whole patch the
    certificate is loose on random rational surfaces (the D, w_min and r are global:
    docs/bounds.md section 10 reports the distribution); the triangle certificate itself is
    measured here with the bounds of the patch restricted to the triangle's box: the
    measured deviation / eps over the ratio has a median near 0.35 ("new"); it is at most 1
    (proven for rejected triangles, section 6), and this test only asserts that its median
    stays above 0.05."""
    from ratess.bezier import surface_restrict
    from ratess.brep import to_local

    rng = np.random.default_rng(2024)
    q = []
    for _ in range(200):
        if len(q) == 25:
            break
        n, m = rng.integers(1, 6, 2)
        L = 10 ** rng.uniform(-1, 3)
        S = homogeneous(L * rng.uniform(-1, 1, (n + 1, m + 1, 3)) + L * rng.uniform(-1, 1, 3), 10 ** rng.uniform(0, 1.5, (n + 1, m + 1)))
        eps = L * 10 ** rng.uniform(-4, -1)
        tri = rng.uniform(0, 1, (3, 2))
        lo, hi = tri.min(axis=0), tri.max(axis=0)
        Sl = surface_restrict(S, lo[0], hi[0], lo[1], hi[1])
        tl = np.stack([to_local(tri[:, 0], lo[0], hi[0]), to_local(tri[:, 1], lo[1], hi[1])], axis=-1)
        b = surface_bounds(Sl, eps, "new")
        r0 = triangle_ratio_for(b, tl[None])[0]
        if r0 == 0.0:
            continue
        # shrink the triangle about its first vertex to a ratio in (1, 3]: rejected
        lam = min(1.0, math.sqrt(rng.uniform(1.0, 3.0) / r0))
        t = tri[0] + lam * (tri - tri[0])
        lo, hi = t.min(axis=0), t.max(axis=0)
        Sl = surface_restrict(S, lo[0], hi[0], lo[1], hi[1])
        tl = np.stack([to_local(t[:, 0], lo[0], hi[0]), to_local(t[:, 1], lo[1], hi[1])], axis=-1)
        ratio = triangle_ratio_for(surface_bounds(Sl, eps, "new"), tl[None])[0]
        if ratio <= 1.0:
            continue
        q.append(max_deviation(S, t) / eps / ratio)
    assert len(q) == 25
    assert max(q) <= 1.0 + 1e-6
    assert np.median(q) > 0.05, np.quantile(q, [0, 0.5, 1])


@given(seed=st.integers(0, 10_000), M=st.integers(1, 40), iterations=st.sampled_from([0, 1, 16]))
def test_min_diam2_equals_reference(seed, M, iterations):
    """triangles._min_diam2 (edges stacked, candidates in one evaluation) equals the
    edge-by-edge _min_diam2_reference bit for bit, with degenerate triangles, D_uv = 0,
    axis-parallel edges and zero bounds mixed in."""
    from ratess.steps.triangles import _min_diam2, _min_diam2_reference

    rng = np.random.default_rng(seed)
    tri = rng.normal(size=(M, 3, 2))
    kind = rng.integers(0, 5, size=M)
    tri[kind == 1, 2] = 0.5 * (tri[kind == 1, 0] + tri[kind == 1, 1])  # collinear
    tri[kind == 2, 1, 1] = tri[kind == 2, 0, 1]  # a horizontal edge
    tri[kind == 3, 2, 0] = tri[kind == 3, 0, 0]  # a vertical edge
    tri[kind == 4, 2] = tri[kind == 4, 0]  # two vertices coincide: cross == 0 exactly
    e = tri[:, [2, 0, 1], :] - tri[:, [1, 2, 0], :]
    du, dv = e[..., 0], e[..., 1]
    cross = -(du[:, 2] * dv[:, 1] - dv[:, 2] * du[:, 1])
    D = rng.uniform(0.0, 1.0, size=(M, 3))
    D[rng.random(M) < 0.3, 1] = 0.0
    D[rng.random(M) < 0.1, 0] = 0.0
    a = _min_diam2(D, du, dv, cross, iterations)
    b = _min_diam2_reference(D, du, dv, cross, iterations)
    assert a.tobytes() == b.tobytes()
