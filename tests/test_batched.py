"""The batched (vectorized over patches / intervals / boxes) forms of the Bézier and bound
routines must agree bit for bit with the scalar ones they replace in the mesher: the
mesher's certificates rest on the scalar functions' proofs."""
from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from ratess.bezier import curve_restrict, curve_restrict_many, surface_restrict, surface_restrict_many
from ratess.edges import bernstein_roots, bernstein_roots_many
from ratess.errors import InvalidInputError
from ratess.steps.gradients import surface_gradient_bound, surface_gradient_bounds_many
from ratess.steps.surfaces import BEST_CANDIDATES, _lhs31_exact, surface_bounds, surface_bounds_many, surface_step, surface_steps_many


def _nets(seed: int, K: int, n: int, m: int, degenerate: bool = True) -> np.ndarray:
    rng = np.random.default_rng(seed)
    S = rng.normal(size=(K, n + 1, m + 1, 4)) * rng.uniform(0.01, 100.0)
    S[..., -1] = rng.uniform(0.2, 3.0, size=(K, n + 1, m + 1))
    S[..., :3] *= S[..., -1:]
    if degenerate and K > 3:
        S[0, ..., 2] = 0.0  # planar
        S[1, ..., :3] = S[1, :1, :1, :3] / S[1, :1, :1, 3:] * S[1, ..., 3:]  # a single point
        S[2, ..., -1] = 1.0  # polynomial
    return S


@given(st.integers(0, 10**6), st.integers(0, 4), st.integers(0, 4), st.integers(1, 6))
def test_surface_restrict_many_matches_scalar(seed, n, m, K):
    S = _nets(seed, 1, n, m, degenerate=False)[0]
    rng = np.random.default_rng(seed + 1)
    u0, u1, v0, v1 = rng.uniform(0.0, 1.0, size=(4, K))
    Q = surface_restrict_many(S, u0, u1, v0, v1)
    for k in range(K):
        assert np.array_equal(Q[k], surface_restrict(S, u0[k], u1[k], v0[k], v1[k]))
    Qc = curve_restrict_many(S[:, 0], u0, u1)
    for k in range(K):
        assert np.array_equal(Qc[k], curve_restrict(S[:, 0], u0[k], u1[k]))


def test_restrict_many_rejects_bad_ranges():
    S = _nets(0, 1, 2, 2, degenerate=False)[0]
    with pytest.raises(InvalidInputError):
        surface_restrict_many(S, [0.0], [1.5], [0.0], [1.0])
    with pytest.raises(InvalidInputError):
        surface_restrict_many(S, [0.0, 0.1], [1.0], [0.0], [1.0])
    Q = surface_restrict_many(S, [-0.1], [1.1], [0.0], [1.0], extrapolate=True)
    assert np.array_equal(Q[0], surface_restrict(S, -0.1, 1.1, 0.0, 1.0, extrapolate=True))


@given(st.integers(0, 10**6), st.integers(1, 3), st.integers(1, 3),
       st.sampled_from([1e-6, 1e-3, 1e-1, 10.0, 1e4]))
def test_surface_bounds_and_steps_many_match_scalar(seed, n, m, eps):
    S = _nets(seed, 6, n, m)
    for method in BEST_CANDIDATES:
        b = surface_bounds_many(S, eps, method)
        for i in range(len(S)):
            o = surface_bounds(S[i], eps, method)
            assert np.array_equal(b["D"][i], o.D)
            assert b["scale"][i] == o.scale and b["r"][i] == o.r
    du, dv, methods, D, sc = surface_steps_many(S, eps, "best")
    for i in range(len(S)):
        o = surface_step(S[i], eps, "best")
        # (31) holds exactly for the batched steps, which are at most a few dozen ulps
        # below the scalar ones (the float test may settle lower than exact stepping)
        assert _lhs31_exact(*D[i], du[i], dv[i]) <= Fraction(sc[i])
        assert o.du * (1 - 1e-13) <= du[i] <= o.du and o.dv * (1 - 1e-13) <= dv[i] <= o.dv
        if (math.ceil(1 / du[i]), math.ceil(1 / dv[i])) == o.cells:
            assert methods[i] == o.method
            assert np.array_equal(D[i], o.bounds.D) and sc[i] == o.bounds.scale


@given(st.integers(0, 10**6), st.integers(0, 4), st.integers(0, 4))
def test_gradient_bounds_many_match_scalar(seed, n, m):
    S = _nets(seed, 5, n, m)
    G = surface_gradient_bounds_many(S)
    for i in range(len(S)):
        assert tuple(G[i]) == surface_gradient_bound(S[i])


@given(st.integers(0, 10**6), st.integers(1, 8))
def test_bernstein_roots_many_matches_scalar(seed, n):
    rng = np.random.default_rng(seed)
    C = rng.normal(size=(40, n + 1))
    C[::9] = 0.0
    C[4::9] = C[4::9, :1]  # constants
    many = bernstein_roots_many(C)
    for r in range(len(C)):
        assert np.array_equal(bernstein_roots(C[r]), many[r])
