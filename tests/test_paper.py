"""Tests of ratess.paper: Table 1 cell by cell, Table 2 against its confidence intervals.

"Reproduces" means: the measured value rounds to the printed digits,
``|measured - printed| < half a unit of the last printed digit`` (``0.0549`` -> 5e-5).
The cells that do not reproduce are listed below (measured, see docs/paper.md); the test
asserts that exactly those fail, that each equals an independent computation (the naive
loop formulas of test_steps_curves, dense sampling for exact-D), and how it relates to
the printed value.
"""
from __future__ import annotations

import csv
import io
import json
import math

import numpy as np
import pytest

from ratess import paper
from ratess.errors import InvalidInputError
from ratess.steps.curves import CURVE_METHODS

from test_steps_curves import dense_sup_r2, naive_step

CURVES = paper.CURVE_NAMES

# Cells that do not round to the printed digits (measured; documented in docs/paper.md).
# "truncated": the measured value truncates (rather than rounds) to the print;
# "unexplained": neither (new C2 0.05482 vs 0.0549, C7 about 1.5% off: a typo in the
# printed C7 data is possible); "remarks": Cheng's Remarks formula is not what was
# printed; "definition": exact-D as defined (the true sup) is not what was printed.
NOT_REPRODUCED = {
    ("cheng", c): "remarks" for c in CURVES[1:]
} | {
    ("cheng-printed", "C6"): "truncated",
    ("cheng-printed", "C7"): "truncated",
    ("new", "C2"): "unexplained",
    ("new", "C7"): "unexplained",
    ("new-w", "C2"): "unexplained",
    ("new-w", "C4"): "truncated",
    ("new-w", "C5"): "truncated",
    ("new-t", "C7"): "unexplained",
    ("approx-D", "C6"): "truncated",
    ("approx-D", "C7"): "truncated",
} | {
    ("exact-D", c): "definition" for c in ("C1", "C2", "C4", "C6", "C7", "C8")
}


@pytest.fixture(scope="module")
def t1():
    return paper.table1()


def _truncates_to(x: float, s: str) -> bool:
    p, h = paper.printed_value(s), paper.printed_half_unit(s)
    return p <= x < p + 2 * h


def test_paper_curves_as_printed():
    assert CURVES == ("C1", "C2", "C3", "C4", "C5", "C6", "C7", "C8")
    for k, name in enumerate(CURVES, start=1):
        assert len(paper.PAPER_CURVES[name]) == k + 1  # C_i has degree i
        P = paper.paper_curve_net(name)
        assert P.shape == (k + 1, 3)
        c = np.array(paper.PAPER_CURVES[name], dtype=float)
        assert np.allclose(P[:, :2] / P[:, 2:], c[:, :2]) and np.all(P[:, 2] == c[:, 2])
    assert paper.PAPER_CURVES["C5"][2] == (-64, -46, 147)
    assert paper.PAPER_CURVES["C8"][-1] == (6, -1, 2.3)
    with pytest.raises(InvalidInputError):
        paper.paper_curve_net("C9")


def test_printed_precision():
    assert paper.printed_half_unit("0.0549") == pytest.approx(5e-5)
    assert paper.printed_half_unit("1.0") == pytest.approx(0.05)
    assert paper.printed_half_unit("0.0130") == pytest.approx(5e-5)
    assert paper.printed_half_unit("0.00008") == pytest.approx(5e-6)
    assert paper.within_printed(0.05484, "0.0548") and not paper.within_printed(0.05482, "0.0549")


def test_table1_shape(t1):
    assert t1["eps"] == 0.1 and t1["curves"] == list(CURVES)
    assert set(t1["measured"]) == set(CURVE_METHODS)
    assert set(t1["printed"]) == {"cheng", "new", "new-w", "new-t", "new-tw", "approx-D", "exact-D"}
    assert t1["compared_to"]["cheng-printed"] == "cheng"
    for m in CURVE_METHODS:
        assert len(t1["measured"][m]) == 8 and len(t1["within_printed"][m]) == 8
    other = paper.table1(eps=0.2)
    assert other["rel_diff"] is None and other["within_printed"] is None
    assert other["measured"]["new"][1] > t1["measured"]["new"][1]


def test_table1_matches_independent_computation(t1):
    for m in CURVE_METHODS:
        for k, c in enumerate(CURVES):
            P = paper.paper_curve_net(c)
            if m == "exact-D":
                ref = min(1.0, math.sqrt(0.8 / dense_sup_r2(P)[0]))
                assert t1["measured"][m][k] == pytest.approx(ref, rel=1e-9), (m, c)
            else:
                assert t1["measured"][m][k] == pytest.approx(naive_step(P, 0.1, m), rel=1e-12), (m, c)


def test_table1_cells_reproduce_to_printed_digits(t1):
    failing = {}
    for m in CURVE_METHODS:
        ref = paper.TABLE1_PRINTED[t1["compared_to"][m]]
        for k, c in enumerate(CURVES):
            x = t1["measured"][m][k]
            ok = paper.within_printed(x, ref[k])
            assert ok == t1["within_printed"][m][k]
            if not ok:
                failing[(m, c)] = x
    assert set(failing) == set(NOT_REPRODUCED)
    for (m, c), why in NOT_REPRODUCED.items():
        s = paper.TABLE1_PRINTED[t1["compared_to"][m]][CURVES.index(c)]
        assert _truncates_to(failing[(m, c)], s) == (why == "truncated"), (m, c)


def test_new_tw_reproduces_everywhere(t1):
    """The paper's recommended method reproduces every printed cell."""
    assert all(t1["within_printed"]["new-tw"])


def test_cheng_variants(t1):
    """The printed Cheng row follows the variant with eps_H * min w (cheng-printed), not
    the Remarks formula: the latter is 23%..480% larger on C2..C8."""
    rd_remarks = t1["rel_diff"]["cheng"][1:]
    rd_printed = t1["rel_diff"]["cheng-printed"][1:]
    assert min(rd_remarks) > 0.2
    assert max(abs(x) for x in rd_printed) < 0.08
    # every cheng-printed cell at least truncates to the print
    for x, s in zip(t1["measured"]["cheng-printed"], paper.TABLE1_PRINTED["cheng"]):
        assert paper.within_printed(x, s) or _truncates_to(x, s)


def test_c7_new_and_new_t_off(t1):
    """C7: new and new-t are 1.2-1.6% above the print; new-w and new-tw reproduce."""
    k = CURVES.index("C7")
    for m in ("new", "new-t"):
        assert 0.01 < t1["rel_diff"][m][k] < 0.02
    for m in ("new-w", "new-tw"):
        assert t1["within_printed"][m][k]


def test_exact_d_investigation():
    """exact-D as defined equals approx-D on all eight curves (the sup sits at an end
    point); the printed exact-D column instead matches sup |x''| (the first coordinate
    alone) on C1..C6.  Checked by dense sampling, independently of the root isolation."""
    rows = paper.exact_d_investigation()
    assert [r["curve"] for r in rows] == list(CURVES)
    for r in rows:
        P = paper.paper_curve_net(r["curve"])
        D, t = dense_sup_r2(P)
        assert r["sup_r2"] == pytest.approx(D, rel=1e-9)
        assert t in (0.0, 1.0) and r["t_sup"] in (0.0, 1.0)
        assert r["sup_r2"] == pytest.approx(r["approx_D"], rel=1e-12)
        Dx, _ = dense_sup_r2(P, column=0)
        assert r["sup_x2"] == pytest.approx(Dx, rel=1e-9)
        assert r["sup_y2"] == pytest.approx(dense_sup_r2(P, column=1)[0], rel=1e-9)
        x_matches = paper.within_printed(math.sqrt(0.8 / Dx), r["printed"])
        assert x_matches == (r["curve"] not in ("C7", "C8")), r
        lo, hi = r["D_printed_range"]
        assert lo <= 0.8 / paper.printed_value(r["printed"]) ** 2 <= hi
    c7, c8 = rows[6], rows[7]
    assert 0.0 < (c7["D_printed_range"][0] - c7["sup_x2"]) / c7["sup_x2"] < 0.002
    assert 0.0 < (c8["sup_x2"] - c8["D_printed_range"][1]) / c8["sup_x2"] < 0.02


# ----------------------------------------------------------------------------------------
# Table 2
# ----------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def t2_500():
    return paper.table2(trials=500, seed=0)


def test_table2_shape(t2_500):
    assert [(r["L"], r["degree"]) for r in t2_500] == [(1000, 3), (1000, 4), (100, 3), (10, 3)]
    for r, pr in zip(t2_500, paper.TABLE2_PRINTED):
        assert r["trials"] == 500 and r["seed"] == 0 and r["eps"] == 0.1
        assert r["cheng_variant"] == "cheng-printed"
        for key in ("new-tw/cheng", "new-tw/approx-D"):
            st = r[key]
            assert st["printed"] == float(pr[key])
            assert st["ci95"][0] <= st["mean"] <= st["ci95"][1]
            assert st["min"] <= st["median"] <= st["max"]
        assert r["new-tw/cheng-remarks"]["printed"] is None


def test_table2_printed_means_in_ci_500(t2_500):
    """At the paper's 'several hundred' trials (500, seed 0) every printed mean lies
    inside the 95% bootstrap CI of the recomputed mean."""
    for r in t2_500:
        for key in ("new-tw/cheng", "new-tw/approx-D"):
            assert r[key]["printed_in_ci"], (r["L"], r["degree"], key, r[key])


@pytest.mark.slow
def test_table2_2000_trials():
    """With 2000 trials (seed 0) the CIs shrink and three printed means fall above them
    (by 7%, 9% and 24%); the other five stay inside."""
    t2 = paper.table2(trials=2000, seed=0)
    outside = {(1000, 3, "new-tw/cheng"), (10, 3, "new-tw/cheng"), (10, 3, "new-tw/approx-D")}
    for r in t2:
        for key in ("new-tw/cheng", "new-tw/approx-D"):
            st = r[key]
            if (r["L"], r["degree"], key) in outside:
                assert st["printed"] > st["ci95"][1]
                assert (st["printed"] - st["mean"]) / st["mean"] < 0.25
            else:
                assert st["printed_in_ci"]


def test_table2_orderings_per_trial():
    """Remark 1 (new >= cheng) holds on every trial; so do the hull orderings
    new-w >= new and new-tw >= new-t.  new-tw >= new is *not* a theorem and fails on about
    a fifth of the trials (translation can increase max |Delta^2 (w_i P_i)|); new-tw is
    then still at least 0.8 of new.  new-tw >= cheng fails rarely (L = 10)."""
    for L, deg in [(1000, 3), (1000, 4), (10, 3)]:
        s = paper.table2_steps(L, deg, 500, 0, methods=("cheng", "cheng-printed", "new", "new-w",
                                                         "new-t", "new-tw"))
        tol = 1 - 1e-12
        assert np.all(s["new"] >= s["cheng"] * tol)
        assert np.all(s["new-w"] >= s["new"] * tol)
        assert np.all(s["new-tw"] >= s["new-t"] * tol)
        assert np.all(np.maximum(s["new"], s["new-tw"]) >= s["cheng"] * tol)
        frac = np.mean(s["new-tw"] < s["new"] * tol)
        assert 0.1 < frac < 0.35, frac
        assert np.min(s["new-tw"] / s["new"]) > 0.8


def test_table2_checks_field(t2_500):
    for r in t2_500:
        c = r["checks"]
        assert c["trials_new<cheng"] == 0
        assert c["trials_max(new,new-tw)<cheng"] == 0
        assert 0.1 * r["trials"] < c["trials_new-tw<new"] < 0.35 * r["trials"]


def test_random_curves_distribution():
    nets = paper.random_curves(10.0, 3, 4000, np.random.default_rng(5))
    assert nets.shape == (4000, 4, 3)
    w = nets[..., 2]
    xy = nets[..., :2] / w[..., None]
    assert np.all(np.abs(xy) <= 10.0) and abs(xy.mean()) < 0.3
    assert np.all((w >= 1e-4) & (w <= 1e4))
    assert abs(np.mean(w > 1) - 0.5) < 0.02  # the ratio of two iid numbers
    a = paper.table2_steps(10.0, 3, 5, seed=7, methods=("new",))
    b = paper.table2_steps(10.0, 3, 5, seed=7, methods=("new",))
    assert np.array_equal(a["new"], b["new"])


def test_ratio_stats_bootstrap():
    rng = np.random.default_rng(3)
    x = rng.normal(10.0, 2.0, 2000)
    st = paper.ratio_stats(x, seed=1)
    half = 1.96 * x.std(ddof=1) / math.sqrt(x.size)
    assert st["mean"] == pytest.approx(x.mean())
    assert st["median"] == pytest.approx(np.median(x))
    assert st["ci95"][0] == pytest.approx(x.mean() - half, rel=0.01)
    assert st["ci95"][1] == pytest.approx(x.mean() + half, rel=0.01)
    assert paper.ratio_stats(x, seed=1) == st
    # a right-skewed sample: the percentile interval is asymmetric about the mean
    y = rng.lognormal(0.0, 1.5, 500)
    sy = paper.ratio_stats(y, seed=1)
    assert sy["ci95"][1] - sy["mean"] > sy["mean"] - sy["ci95"][0]


def test_formatters(t1):
    text = paper.format_table1_text(t1)
    for m in CURVE_METHODS:
        assert m in text
    assert "0.0549" in text and "C8" in text
    rows = list(csv.reader(io.StringIO(paper.format_table1_csv(t1))))
    assert rows[0][:3] == ["method", "curve", "measured"]
    assert len(rows) == 1 + 8 * len(CURVE_METHODS)
    assert json.loads(paper.format_json(t1)) == json.loads(json.dumps(t1))
    t2 = paper.table2(trials=20, seed=1, rows=[(10, 3), (5, 2)])
    assert t2[1]["new-tw/cheng"]["printed"] is None  # not a printed row
    rows = list(csv.reader(io.StringIO(paper.format_table2_csv(t2))))
    assert len(rows) == 1 + 2 * 3
    assert "cheng-printed" in paper.format_table2_text(t2)
    assert "C8" in paper.format_exact_d_text(paper.exact_d_investigation())


@pytest.mark.parametrize("kwargs", [
    {"trials": 1}, {"trials": 2.5}, {"seed": -1}, {"seed": "x"}, {"eps": 0.0},
    {"eps": float("nan")}, {"rows": [(10, 3, 4)]}, {"rows": [(-10, 3)]}, {"rows": [(10, 0)]},
])
def test_table2_bad_arguments(kwargs):
    with pytest.raises(InvalidInputError):
        paper.table2(**({"trials": 5} | kwargs))


@pytest.mark.parametrize("eps", [0.0, -0.1, float("nan"), float("inf"), "0.1", None])
def test_table1_bad_eps(eps):
    with pytest.raises(InvalidInputError):
        paper.table1(eps)
