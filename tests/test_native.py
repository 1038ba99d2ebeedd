"""Circles, ellipses and the four analytic surfaces kept in their own parameters
(ratess.native, session 12): every piece stays within its proven bound of the true
shape at equal parameters, the bound is small, and poles stay points.  Pure numpy."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from ratess import native as N
from ratess.bezier import curve_eval, surface_eval

_ANGLE = st.floats(-20.0, 20.0, allow_nan=False)


def _frame(seed: int) -> np.ndarray:
    """``(4, 3)``: a random origin and a random right- or left-handed orthonormal frame."""
    rng = np.random.default_rng(seed)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return np.vstack([rng.normal(size=3) * 10.0 ** rng.uniform(-2, 4), q.T])


@given(_ANGLE, st.floats(1e-6, N.MAX_SPAN))
def test_the_interpolant_of_cos_and_sin_stays_within_its_bound(a, h):
    c, bound = N.trig_coeffs(a, a + h)
    s = np.concatenate([np.linspace(0.0, 1.0, 401), np.random.default_rng(0).uniform(0, 1, 200)])
    got = curve_eval(np.concatenate([c, np.ones((len(c), 1))], axis=1), s)
    t = a + s * h
    err = np.linalg.norm(got - np.stack([np.cos(t), np.sin(t)], axis=1), axis=1).max()
    assert err <= bound
    # the bound is no blanket: a few hundred times the rounding at most
    assert bound <= 3e-13


def test_spans_and_their_limits():
    ts = N.trig_spans(0.0, 2.0 * math.pi)
    assert len(ts) == 4 and ts[0] == 0.0 and ts[-1] == 2.0 * math.pi
    assert np.all(np.diff(ts) <= N.MAX_SPAN * (1 + 1e-12))
    assert len(N.trig_spans(1.0, 1.5)) == 2
    with pytest.raises(ValueError):
        N.trig_error(0.0)
    with pytest.raises(ValueError):
        N.trig_error(N.MAX_SPAN * 1.01)


@given(st.integers(0, 10**6), st.floats(1e-3, 1e3), st.floats(0.05, 1.0), _ANGLE, st.floats(1e-3, 14.0),
       st.booleans())
def test_circles_and_ellipses_within_their_bound(seed, r, ratio, t0, length, planar):
    fr = _frame(seed)
    o, x, y = (fr[0], fr[1], fr[2]) if not planar else (fr[0][:2], np.array([1.0, 0.0]), np.array([0.0, -1.0]))
    rx, ry = r, r * ratio
    pieces, bound = N.circle_pieces(o, x, y, rx, ry, t0, t0 + length)
    assert pieces[0][0] == t0 and pieces[-1][1] == t0 + length
    for (a, b, net), (a2, _, _) in zip(pieces, pieces[1:] + [(pieces[-1][1], None, None)]):
        assert b == a2 and b - a <= N.MAX_SPAN * (1 + 1e-12)
        s = np.linspace(0.0, 1.0, 97)
        t = a + s * (b - a)
        true = o + rx * np.cos(t)[:, None] * x + ry * np.sin(t)[:, None] * y
        assert np.linalg.norm(curve_eval(net, s) - true, axis=1).max() <= bound
    assert bound <= 3e-13 * rx + 2e-14 * (np.abs(o).max() + rx + ry)


def _check_surface(pats, bound, true_fn):
    for (u, v, net) in pats:
        s = np.linspace(0.0, 1.0, 17)
        S, T = np.meshgrid(s, s, indexing="ij")
        got = surface_eval(net, S.ravel(), T.ravel())
        uu, vv = u[0] + S.ravel() * (u[1] - u[0]), v[0] + T.ravel() * (v[1] - v[0])
        assert np.linalg.norm(got - true_fn(uu, vv), axis=1).max() <= bound


@given(st.integers(0, 10**6), st.floats(1e-2, 1e3), _ANGLE, st.floats(1e-2, 2 * math.pi), st.floats(-50, 50),
       st.floats(1e-2, 100), st.floats(-1.2, 1.2))
def test_cylinders_and_cones_within_their_bound(seed, R, u0, du, v0, dv, angle):
    fr = _frame(seed)
    O, X, Y, Z = fr

    def cone(u, v, a):
        rad = (R + v * math.sin(a))[:, None] if np.ndim(v) else R
        return O + rad * (np.cos(u)[:, None] * X + np.sin(u)[:, None] * Y) + (v * math.cos(a))[:, None] * Z

    pats, us, vs, bound = N.cylinder_nets(fr, R, u0, u0 + du, v0, v0 + dv)
    assert us[0] == u0 and vs.tolist() == [v0, v0 + dv]
    _check_surface(pats, bound, lambda u, v: cone(u, v, 0.0))
    pats, us, vs, bound = N.cone_nets(fr, R, angle, u0, u0 + du, v0, v0 + dv)
    _check_surface(pats, bound, lambda u, v: cone(u, v, angle))
    assert bound <= 3e-13 * (R + (abs(v0) + dv)) + 2e-14 * (np.abs(O).max() + R + abs(v0) + dv)


@given(st.integers(0, 10**6), st.floats(0.0, 100.0), st.floats(1e-2, 50.0), _ANGLE, st.floats(1e-2, 2 * math.pi),
       st.floats(-1.5707963267948966, 1.5), st.floats(1e-2, 3.0))
def test_spheres_and_tori_within_their_bound(seed, R, r, u0, du, v0, dv):
    fr = _frame(seed)
    O, X, Y, Z = fr
    v1 = min(v0 + dv, 0.5 * math.pi) if R == 0.0 else v0 + dv

    def torus(u, v):
        rad = (R + r * np.cos(v))[:, None]
        return O + rad * (np.cos(u)[:, None] * X + np.sin(u)[:, None] * Y) + (r * np.sin(v))[:, None] * Z

    pats, us, vs, bound = N.torus_nets(fr, R, r, u0, u0 + du, v0, v1)
    _check_surface(pats, bound, torus)
    assert bound <= 1e-12 * (R + r) + 2e-14 * np.abs(O).max()


def test_a_sphere_keeps_its_poles_points():
    fr = _frame(3)
    pats, us, vs, bound = N.sphere_nets(fr, 7.0, 0.0, 2.0 * math.pi, -0.5 * math.pi, 0.5 * math.pi)
    for u, v, net in pats:
        for row, pole in ((0, -1.0), (-1, 1.0)):
            if (v[0] if row == 0 else v[1]) == pole * 0.5 * math.pi:
                P = net[:, row, :3]
                assert np.all(P == P[0])  # one point, exactly
                assert np.allclose(P[0], fr[0] + pole * 7.0 * fr[3], rtol=0, atol=1e-12)


def test_a_cell_net_is_the_net_of_its_surface():
    fr = _frame(5)
    pats, _, _, bound = N.torus_nets(fr, 3.0, 1.0, 0.0, 2.0 * math.pi, 0.0, 2.0 * math.pi)
    u, v, net = pats[4]
    got, b = N.cell_net("torus", fr, 3.0, 1.0, u, v)
    assert np.array_equal(got, net) and b <= bound
    with pytest.raises(ValueError):
        N.cell_net("cylinder", fr, 1.0, 0.0, (0.0, math.pi), (0.0, 1.0))


def _distances_to_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = b - a
    L2 = float(d @ d)
    lam = np.clip((p - a) @ d / L2, 0.0, 1.0) if L2 > 0 else np.zeros(len(p))
    return np.linalg.norm(p - (a + lam[:, None] * d), axis=1)


@given(st.integers(0, 10**6), st.floats(1e-3, 1e4), st.floats(0.05, 1.0), _ANGLE, st.floats(1e-3, 14.0),
       st.booleans(), st.lists(st.floats(0.0, 1.0), min_size=2, max_size=6))
def test_arc_bulge_bounds_the_pieces_hull_from_the_chord_also_across_breaks(seed, r, ratio, t0, length,
                                                                               planar, cuts):
    """``arc_bulge`` (session 13) bounds the distance of the pieces' arc over any interval
    of at most pi (across piece breaks too) from the chord of the pieces' points at its
    ends, for circles and ellipses at any size and place; and it is no blanket: at most
    the true circle's sagitta plus a few times the proven error."""
    fr = _frame(seed)
    o, x, y = (fr[0], fr[1], fr[2]) if not planar else (fr[0][:2], np.array([1.0, 0.0]), np.array([0.0, -1.0]))
    rx, ry = (r, r * ratio) if seed % 2 else (r * ratio, r)
    pieces, bound = N.circle_pieces(o, x, y, rx, ry, t0, t0 + length)
    t = np.unique(np.clip(t0 + length * np.array(sorted(cuts)), t0, t0 + length))
    if len(t) < 2:
        return
    h = N.arc_bulge(max(rx, ry), bound, t)
    assert h.shape == (len(t) - 1,)

    def point(tt):
        out = []
        for a, b, net in pieces:
            sel = (tt >= a) & (tt <= b)
            if sel.any():
                out.append((tt[sel], curve_eval(net, (tt[sel] - a) / (b - a))))
        ts = np.concatenate([q[0] for q in out])
        ps = np.concatenate([q[1] for q in out])
        _, first = np.unique(ts, return_index=True)
        return ps[first]

    for k in range(len(t) - 1):
        d = t[k + 1] - t[k]
        if d > math.pi:
            assert h[k] == math.inf
            continue
        ends = point(np.array([t[k], t[k + 1]]))
        dense = point(np.linspace(t[k], t[k + 1], 301))
        worst = float(_distances_to_segment(dense, ends[0], ends[1]).max())
        assert worst <= h[k]
        assert h[k] <= max(rx, ry) * (1.0 - math.cos(d / 2.0)) * (1 + 1e-9) + 2.5 * bound + 1e-300


def test_arc_bulge_on_degenerate_input():
    assert N.arc_bulge(1.0, 0.0, np.array([0.0])).shape == (0,)
    h = N.arc_bulge(2.0, 0.0, np.array([0.0, 0.0, math.pi, 2.0 * math.pi + 0.5]))
    assert h[0] == 0.0 and h[1] == pytest.approx(2.0) and h[2] == math.inf


@given(st.integers(0, 10**6), _ANGLE, st.floats(1e-2, 2 * math.pi), st.integers(1, 3), st.integers(1, 5))
def test_surfaces_of_revolution_within_their_bound(seed, u0, du, n_pieces, degree):
    """A rational curve's revolution about a random axis (session 14): the nets against
    Rodrigues' rotation of the curve's exact points, at equal ``(u, v)``."""
    rng = np.random.default_rng(seed)
    O = rng.normal(size=3) * 10.0 ** rng.uniform(-2, 3)
    A = rng.normal(size=3)
    A /= np.linalg.norm(A)
    scale = 10.0 ** rng.uniform(-2, 3)
    breaks = np.cumsum(np.concatenate([[rng.uniform(-5, 5)], rng.uniform(0.1, 3.0, n_pieces)]))
    pieces = []
    for a, b in zip(breaks[:-1], breaks[1:]):
        w = rng.uniform(0.2, 3.0, degree + 1)
        pts = O + rng.normal(size=(degree + 1, 3)) * scale
        if pieces:  # C0 at the breaks, as a curve's pieces join
            pts[0] = pieces[-1][2][-1, :3] / pieces[-1][2][-1, 3]
        pieces.append((float(a), float(b), np.concatenate([pts * w[:, None], w[:, None]], axis=1)))
    pats, us, vs, bound = N.revolution_nets(O, A, pieces, u0, u0 + du)
    assert us[0] == u0 and us[-1] == u0 + du and vs.tolist() == breaks.tolist()
    assert len(pats) == (len(us) - 1) * n_pieces

    def true_fn(u, v):
        out = np.empty((len(u), 3))
        for a, b, net in pieces:
            sel = (v >= a) & (v <= b)
            d = curve_eval(net, (v[sel] - a) / (b - a)) - O
            c, s = np.cos(u[sel])[:, None], np.sin(u[sel])[:, None]
            out[sel] = O + c * d + s * np.cross(A, d) + (1.0 - c) * (d @ A)[:, None] * A
        return out

    _check_surface(pats, bound, true_fn)
    reach = max(float(np.abs(net[:, :3] / net[:, 3:] - O).max()) for _, _, net in pieces)
    assert bound <= 3e-13 * 2.0 * reach + 1e-13 * (np.abs(O).max() + 4.0 * reach)


@given(st.integers(0, 10**6), st.floats(1e-3, 1e3), st.floats(0.05, 2.0), st.floats(-5.0, 5.0), st.floats(1e-3, 6.0),
       st.booleans())
def test_hyperbolas_within_their_bound(seed, a, ratio, t0, length, planar):
    """OCC's hyperbola ``O + a cosh t X + b sinh t Y`` as pieces in ``t`` (session 14),
    against the exact points at equal ``t``; the bound is no blanket."""
    fr = _frame(seed)
    O, X, Y = (fr[0][:2], np.array([1.0, 0.0]), np.array([0.0, 1.0])) if planar else fr[:3]
    b = a * ratio
    t1 = t0 + length
    pieces, bound = N.hyperbola_pieces(O, X, Y, a, b, t0, t1)
    assert pieces[0][0] == t0 and pieces[-1][1] == t1
    worst = 0.0
    for ta, tb, net in pieces:
        s = np.linspace(0.0, 1.0, 257)
        t = ta + s * (tb - ta)
        ref = O + (a * np.cosh(t))[:, None] * X + (b * np.sinh(t))[:, None] * Y
        worst = max(worst, float(np.linalg.norm(curve_eval(net, s) - ref, axis=1).max()))
    assert worst <= bound
    big = math.cosh(max(abs(t0), abs(t1)))
    assert bound <= 1e-11 * (a + b) * big + 1e-13 * (np.abs(O).max() + (a + b) * big)
