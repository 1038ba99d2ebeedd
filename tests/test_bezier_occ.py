"""ratess.bezier against OpenCASCADE's Geom_BezierCurve / Geom_BezierSurface (the oracle).

OCC evaluates rational Béziers with its own code (unweighted poles plus weights), so
agreement to ~1e-12 relative is an independent check of our hodographs, the quotient
rule and our derivative order (OCC's surface D2 yields D2U, D2V, D2UV).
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
from ratess.occ.oracle import (
    MAX_DEGREE,
    occ_bezier_curve,
    occ_bezier_surface,
    occ_curve_derivs,
    occ_surface_derivs,
)

pytestmark = pytest.mark.occ

coord = st.floats(-100.0, 100.0, allow_nan=False)
weight = st.floats(-1.0, 1.0).map(lambda e: 10.0**e)  # 0.1 .. 10, log-uniform
unit = st.floats(0.0, 1.0, allow_nan=False)


def homogeneous(points: np.ndarray, w: np.ndarray) -> np.ndarray:
    return np.concatenate([points * w[..., None], w[..., None]], axis=-1)


@st.composite
def curve3(draw, max_degree=5):
    n = draw(st.integers(1, max_degree))  # OCC needs >= 2 poles
    pts = np.array(draw(st.lists(st.lists(coord, min_size=3, max_size=3), min_size=n + 1, max_size=n + 1)))
    w = np.array(draw(st.lists(weight, min_size=n + 1, max_size=n + 1)))
    return homogeneous(pts, w)


@st.composite
def surface3(draw, max_degree=4):
    n = draw(st.integers(1, max_degree))
    m = draw(st.integers(1, max_degree))
    cnt = (n + 1) * (m + 1)
    pts = np.array(draw(st.lists(st.lists(coord, min_size=3, max_size=3), min_size=cnt, max_size=cnt)))
    w = np.array(draw(st.lists(weight, min_size=cnt, max_size=cnt)))
    return homogeneous(pts.reshape(n + 1, m + 1, 3), w.reshape(n + 1, m + 1))


def assert_matches(ours: np.ndarray, occ: np.ndarray, rtol: float) -> None:
    """Per derivative order, relative to the largest magnitude of that order (plus the
    point magnitude, since cancellation in the quotient rule acts on |r| * |w'| / w)."""
    assert ours.shape == occ.shape
    mag = np.abs(occ).max(axis=(1, 2)) + np.abs(occ[0]).max()
    err = np.abs(ours - occ).max(axis=(1, 2))
    assert np.all(err <= rtol * mag), (err / mag)


@given(curve3(), st.lists(unit, min_size=1, max_size=8).map(np.array))
def test_curve_derivs_match_occ(P, t):
    assert_matches(bz.curve_derivs(P, t), occ_curve_derivs(P, t), rtol=1e-11)


@given(surface3(), st.integers(1, 6).flatmap(lambda N: st.tuples(
    st.lists(unit, min_size=N, max_size=N).map(np.array),
    st.lists(unit, min_size=N, max_size=N).map(np.array))))
def test_surface_derivs_match_occ(S, uv):
    u, v = uv
    assert_matches(bz.surface_derivs(S, u, v), occ_surface_derivs(S, u, v), rtol=1e-11)


@given(surface3(max_degree=4))
def test_surface_transpose_matches_occ(S):
    """Surfaces up to 5x5 control points in both orientations: transposing the net swaps
    the roles of u and v, in ours and in OCC's."""
    rng = np.random.default_rng(S.shape[0] * 10 + S.shape[1])
    u, v = rng.random(5), rng.random(5)
    assert_matches(bz.surface_derivs(S, u, v), occ_surface_derivs(S, u, v), rtol=1e-11)
    St = np.swapaxes(S, 0, 1)
    D = bz.surface_derivs(St, v, u)
    O = occ_surface_derivs(St, v, u)
    assert_matches(D, O, rtol=1e-11)
    # transposing swaps u and v: (s, s_u, s_v, s_uu, s_uv, s_vv) -> (s, s_v, s_u, s_vv, s_uv, s_uu)
    assert_matches(D[[0, 2, 1, 5, 4, 3]], occ_surface_derivs(S, u, v), rtol=1e-11)


def test_mixed_partial_order_is_ours():
    """A surface with s_uv != s_vv at the sample: a swap of OCC's D2UV/D2V would show."""
    rng = np.random.default_rng(7)
    S = homogeneous(rng.uniform(-5, 5, (3, 4, 3)), 10.0 ** rng.uniform(-1, 1, (3, 4)))
    u, v = np.array([0.3]), np.array([0.6])
    O = occ_surface_derivs(S, u, v)
    assert np.abs(O[4] - O[5]).max() > 1e-3 * np.abs(O[4]).max()
    np.testing.assert_allclose(bz.surface_derivs(S, u, v), O, rtol=1e-11, atol=1e-11 * np.abs(O).max())


def test_equal_non_unit_weights():
    """OCC stores a curve whose weights are all equal (here 3.0) as non-rational with the
    same poles; that is the same curve, and OCC does not reject it."""
    rng = np.random.default_rng(3)
    P = homogeneous(rng.uniform(-5, 5, (4, 3)), np.full(4, 3.0))
    curve = occ_bezier_curve(P)
    assert not curve.IsRational()
    t = np.linspace(0, 1, 9)
    assert_matches(bz.curve_derivs(P, t), occ_curve_derivs(P, t), rtol=1e-12)
    S = homogeneous(rng.uniform(-5, 5, (3, 3, 3)), np.full((3, 3), 2.5))
    surface = occ_bezier_surface(S)
    assert not surface.IsURational() and not surface.IsVRational()
    u = np.linspace(0, 1, 4)
    assert_matches(bz.surface_derivs(S, u, u[::-1]), occ_surface_derivs(S, u, u[::-1]), rtol=1e-12)


def exact_point(P: np.ndarray, t: float) -> np.ndarray:
    """The projected point in exact rational arithmetic (Fractions of the float inputs)."""
    n = P.shape[0] - 1
    tf = Fraction(float(t))
    Pf = [[Fraction(float(x)) for x in row] for row in P]
    h = [sum(math.comb(n, i) * tf**i * (1 - tf) ** (n - i) * Pf[i][c] for i in range(n + 1)) for c in range(4)]
    return np.array([float(h[c] / h[3]) for c in range(3)])


def test_max_degree_25():
    """OCC accepts degree 25 but loses digits there.  Measured (coordinates in [-10, 10],
    weights 10^U(-0.5, 0.5)), max point error against exact arithmetic: OCC 1.5e-14 at
    degree 5, 1.5e-11 at 10, 3.4e-9 at 15, 3.7e-7 at 20, 1.7e-5 at 25; ratess.bezier stays
    below 2e-15 at every degree.  So at degree 25 the oracle is only a coarse check and the
    reference is exact arithmetic."""
    assert MAX_DEGREE == 25
    rng = np.random.default_rng(25)
    P = homogeneous(rng.uniform(-10, 10, (26, 3)), 10.0 ** rng.uniform(-0.5, 0.5, 26))
    t = np.linspace(0, 1, 7)
    exact = np.array([exact_point(P, tk) for tk in t])
    ours = bz.curve_derivs(P, t)
    assert np.abs(ours[0] - exact).max() <= 1e-14 * np.abs(exact).max()
    assert_matches(ours, occ_curve_derivs(P, t), rtol=1e-3)  # same curve, OCC's digits
    with pytest.raises(InvalidInputError, match="degree 1..25"):
        occ_bezier_curve(homogeneous(rng.uniform(-1, 1, (27, 3)), np.ones(27)))


def test_oracle_rejects_what_occ_cannot_build():
    with pytest.raises(InvalidInputError, match="degree 1..25"):
        occ_bezier_curve(np.array([[1.0, 2.0, 3.0, 1.0]]))  # degree 0: OCC needs 2 poles
    with pytest.raises(InvalidInputError, match="3D"):
        occ_bezier_curve(np.array([[1.0, 2.0, 1.0], [2.0, 1.0, 1.0]]))
    with pytest.raises(InvalidInputError, match="degree 1..25"):
        occ_bezier_surface(np.ones((1, 3, 4)))
    with pytest.raises(InvalidInputError, match="weights must be positive"):
        occ_bezier_curve(np.array([[0.0, 0.0, 0.0, 1.0], [1.0, 1.0, 1.0, -1.0]]))
    with pytest.raises(InvalidInputError, match="paired"):
        occ_surface_derivs(np.ones((2, 2, 4)), [0.1, 0.2], [0.3])
