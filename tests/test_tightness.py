"""Bound tightness (benchmarks/tightness.py): the vectorized grid measurement against a
naive loop, a case with a closed-form answer, and ratess's own step never measured
above its tolerance."""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
from tightness import grid_deviation, grid_deviation_naive, patch_tightness  # noqa: E402


def _net(data, n, m, wlo=0.5, whi=2.0):
    k = (n + 1) * (m + 1)
    xyz = np.array(data.draw(st.lists(st.floats(-3, 3), min_size=3 * k, max_size=3 * k))).reshape(n + 1, m + 1, 3)
    w = np.array(data.draw(st.lists(st.floats(wlo, whi), min_size=k, max_size=k))).reshape(n + 1, m + 1, 1)
    return np.concatenate([xyz * w, w], axis=2)


@settings(max_examples=10)
@given(data=st.data(), n=st.integers(1, 3), m=st.integers(1, 3),
       du=st.floats(0.26, 1.0), dv=st.floats(0.26, 1.0))
def test_grid_deviation_matches_naive(data, n, m, du, dv):
    S = _net(data, n, m)
    assert grid_deviation(S, du, dv) == pytest.approx(grid_deviation_naive(S, du, dv), rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("a, eps", [(1.0, 1e-3), (5.0, 1e-4), (0.3, 2e-2)])
def test_parabolic_cylinder_has_the_closed_form_step(a, eps):
    """z = a u^2: the chord error of a cell of width h is a h^2 / 4 (at the midpoints);
    the largest uniform grid within eps has 1/h = ceil(sqrt(a / (4 eps)))."""
    S = np.zeros((3, 2, 4))
    for i, u in enumerate((0.0, 0.5, 1.0)):
        for j in range(2):
            S[i, j] = (u, float(j), (0.0, 0.0, a)[i], 1.0)
    r = patch_tightness(S, eps)
    assert not r["flat"] and r["ratio"] <= 1.0
    cells = math.ceil(1.0 / min(1.0, r["lam"] * r["du"]) - 1e-12)
    assert cells == math.ceil(math.sqrt(a / (4 * eps)) - 1e-12)
    assert grid_deviation(S, 1.0 / cells, 1.0) <= eps


@settings(max_examples=15)
@given(data=st.data(), n=st.integers(2, 3), m=st.integers(1, 3), eps=st.sampled_from([1e-1, 1e-2, 1e-3]))
def test_ratess_step_is_never_measured_above_eps(data, n, m, eps):
    """Theorem 4: the grid at ratess's step measures within eps (ratio <= 1)."""
    S = _net(data, n, m)
    r = patch_tightness(S, eps, max_cells=400)
    if not r["flat"]:
        assert r["dev_at_step"] <= eps * (1 + 1e-9)
        assert 0 < r["ratio"] <= 1.0
