"""Reproducing Tables 1 and 2 of Zheng & Sederberg (1998) as library functions.

* :data:`PAPER_CURVES`: the eight planar curves C1..C8 of Section 3.4, exactly as printed
  (tuples ``(x, y, w)``); :func:`paper_curve_net` turns one into a homogeneous net.
* :data:`TABLE1_PRINTED`, :data:`TABLE2_PRINTED`: every printed cell, kept as the printed
  *text* (so the printed precision is known: ``"0.0130"`` has four decimals), as
  reference data to compare against -- never as a substitute for a computation.
* :func:`table1` recomputes Table 1 with :func:`ratess.steps.curves.curve_step` for every
  method of :data:`~ratess.steps.curves.CURVE_METHODS`; the extra method
  ``"cheng-printed"`` (Cheng with one more factor ``min w_i``) is compared against the
  printed ``"cheng"`` row, which it reproduces while the Remarks formula does not.
* :func:`exact_d_investigation` measures, for each curve, the exact ``sup |r''|``, the
  Bernstein bound of approx-D and the sups of the single coordinates ``|x''|``, ``|y''|``,
  next to the ``D`` implied by the printed exact-D step.
* :func:`table2_steps` / :func:`table2` rerun the random experiment of Table 2 with a
  seeded ``numpy.random.default_rng``.
* ``format_*`` functions render the results as text, JSON or CSV.

"Printed precision" (:func:`printed_half_unit`): a printed cell ``s`` is reproduced when
``|measured - float(s)| < 0.5 * 10**(-decimals(s))``, i.e. the measured value rounds to the
printed digits.
"""
from __future__ import annotations

import csv
import io
import json
import math
import numbers

import numpy as np

from .errors import InvalidInputError
from .steps.curves import CURVE_METHODS, curve_step, sup_rational_norm
from .bezier import rational_second_derivative

__all__ = [
    "PAPER_CURVES",
    "CURVE_NAMES",
    "TABLE1_PRINTED",
    "TABLE1_METHODS",
    "TABLE1_COMPARED_TO",
    "TABLE2_PRINTED",
    "TABLE2_CHENG_VARIANT",
    "paper_curve_net",
    "printed_value",
    "printed_half_unit",
    "within_printed",
    "table1",
    "exact_d_investigation",
    "random_curves",
    "table2_steps",
    "ratio_stats",
    "table2",
    "format_table1_text",
    "format_table1_csv",
    "format_table2_text",
    "format_table2_csv",
    "format_exact_d_text",
    "format_json",
]

# Section 3.4: "In each tuple, the first two numbers stand for the control point's x,
# y-components, and the third for the weight."
PAPER_CURVES: dict[str, tuple[tuple[float, float, float], ...]] = {
    "C1": ((2, 5, 5.6), (1, 8, 0.7)),
    "C2": ((-3, -10, 0.96), (6, 8, 2.3), (2, 4, 0.63)),
    "C3": ((19, 61, 0.08), (-61, 52, 0.5), (17, 55, 1), (49, -20, 0.4)),
    "C4": ((1, 5, 6.1), (7, 7, 0.39), (-8, -10, 18.4), (-1, -10, 1.1), (-6, -3, 0.03)),
    "C5": ((53, -6, 0.7), (-7, 66, 1.8), (-64, -46, 147), (-71, 43, 6.6), (97, -68, 4),
           (-66, 57, 0.7)),
    "C6": ((36, -23, 1.7), (48, 54, 0.8), (14, -13, 0.2), (64, 13, 1), (-68, 54, 1.4),
           (43, -1, 0.4), (34, 92, 0.2)),
    "C7": ((9, 9, 1.5), (-4, 0, 3.1), (5, 0, 3.3), (-7, 0, 2.7), (10, -10, 2.6), (2, -3, 0.7),
           (-4, 9, 1.1), (1, -5, 1.3)),
    "C8": ((3, 2, 0.2), (-5, 8, 1.6), (1, 4, 0.8), (7, 10, 0.8), (1, -8, 1.1), (-7, 5, 1.3),
           (0, 10, 0.4), (4, 1, 0.7), (6, -1, 2.3)),
}
CURVE_NAMES = tuple(PAPER_CURVES)

# Table 1, every cell as printed (eps = 0.1).
TABLE1_PRINTED: dict[str, tuple[str, ...]] = {
    "cheng": ("1.0", "0.017", "0.0003", "0.0001", "0.00008", "0.00018", "0.0027", "0.0012"),
    "new": ("1.0", "0.0549", "0.0075", "0.0015", "0.0007", "0.0035", "0.0108", "0.0072"),
    "new-w": ("1.0", "0.0549", "0.0075", "0.0019", "0.00098", "0.0048", "0.0132", "0.0072"),
    "new-t": ("1.0", "0.0551", "0.0081", "0.0016", "0.0007", "0.0037", "0.0111", "0.0075"),
    "new-tw": ("1.0", "0.0551", "0.0081", "0.0021", "0.001", "0.0052", "0.0132", "0.0075"),
    "approx-D": ("0.048", "0.0335", "0.0039", "0.0015", "0.001", "0.0052", "0.0121", "0.0032"),
    "exact-D": ("0.085", "0.0457", "0.0039", "0.0019", "0.0013", "0.0058", "0.0130", "0.0036"),
}
TABLE1_EPS = 0.1
TABLE1_METHODS = CURVE_METHODS  # measured: every method, "cheng-printed" included
# which printed row each measured method is compared with
TABLE1_COMPARED_TO: dict[str, str] = {m: m for m in TABLE1_PRINTED} | {"cheng-printed": "cheng"}

# Table 2 as printed: "Average ratio of step sizes with eps = 0.1".
TABLE2_PRINTED: tuple[dict, ...] = (
    {"L": 1000, "degree": 3, "new-tw/cheng": "66.4", "new-tw/approx-D": "2.03"},
    {"L": 1000, "degree": 4, "new-tw/cheng": "72.6", "new-tw/approx-D": "1.95"},
    {"L": 100, "degree": 3, "new-tw/cheng": "20.2", "new-tw/approx-D": "1.92"},
    {"L": 10, "degree": 3, "new-tw/cheng": "6.8", "new-tw/approx-D": "2.56"},
)
TABLE2_EPS = 0.1
# The Cheng variant behind the "new-tw/cheng" column: the one that reproduces Table 1.
TABLE2_CHENG_VARIANT = "cheng-printed"
_TABLE2_RATIOS = (
    ("new-tw/cheng", "new-tw", TABLE2_CHENG_VARIANT),
    ("new-tw/approx-D", "new-tw", "approx-D"),
    ("new-tw/cheng-remarks", "new-tw", "cheng"),
)


# ----------------------------------------------------------------------------------------
# small helpers
# ----------------------------------------------------------------------------------------

def paper_curve_net(name: str) -> np.ndarray:
    """The homogeneous net ``(n+1, 3)`` (rows ``(w x, w y, w)``) of curve ``name`` (C1..C8)."""
    if name not in PAPER_CURVES:
        raise InvalidInputError(f"unknown paper curve {name!r}; expected one of {CURVE_NAMES}")
    c = np.array(PAPER_CURVES[name], dtype=np.float64)
    return np.concatenate([c[:, :2] * c[:, 2:], c[:, 2:]], axis=1)


def printed_value(s: str) -> float:
    """The number a printed cell stands for."""
    return float(s)


def printed_half_unit(s: str) -> float:
    """Half a unit in the last printed digit: ``"0.0549" -> 5e-5``, ``"1.0" -> 0.05``,
    ``"66.4" -> 0.05``, ``"0.00008" -> 5e-6``."""
    decimals = len(s.split(".")[1]) if "." in s else 0
    return 0.5 * 10.0 ** (-decimals)


def within_printed(measured: float, s: str) -> bool:
    """True when ``measured`` rounds to the printed cell ``s``
    (``|measured - float(s)| < printed_half_unit(s)``)."""
    return abs(measured - printed_value(s)) < printed_half_unit(s)


def _as_pos_float(x, what: str) -> float:
    if isinstance(x, (bool, np.bool_)) or not isinstance(x, numbers.Real):
        raise InvalidInputError(f"{what} must be a positive number; got {x!r}")
    v = float(x)
    if not math.isfinite(v) or v <= 0.0:
        raise InvalidInputError(f"{what} must be a finite number > 0; got {x!r}")
    return v


def _as_int(x, what: str, minimum: int) -> int:
    if isinstance(x, (bool, np.bool_)) or not isinstance(x, numbers.Integral):
        raise InvalidInputError(f"{what} must be an integer; got {x!r}")
    if int(x) < minimum:
        raise InvalidInputError(f"{what} must be >= {minimum}; got {x}")
    return int(x)


# ----------------------------------------------------------------------------------------
# Table 1
# ----------------------------------------------------------------------------------------

def table1(eps: float = TABLE1_EPS) -> dict:
    """Table 1 recomputed: every method of ``CURVE_METHODS`` on C1..C8.

    Returns ``{"eps", "curves": [8 names], "methods": [...], "measured": {method: [8]},
    "printed": {paper method: [8 floats]}, "printed_text": {paper method: [8 str]},
    "compared_to": {method: paper method}, "rel_diff": {method: [8]},
    "within_printed": {method: [8 bool]}}``.  ``measured["cheng-printed"]`` is the extra
    Cheng variant, compared with the printed ``"cheng"`` row (``compared_to``).
    ``rel_diff = (measured - printed) / printed``.  ``rel_diff`` and ``within_printed``
    are ``None`` when ``eps`` is not the paper's 0.1 (nothing to compare with).
    """
    eps = _as_pos_float(eps, "eps")
    nets = [paper_curve_net(c) for c in CURVE_NAMES]
    measured = {m: [curve_step(P, eps, m).step for P in nets] for m in TABLE1_METHODS}
    printed = {m: [printed_value(s) for s in row] for m, row in TABLE1_PRINTED.items()}
    comparable = eps == TABLE1_EPS
    rel_diff: dict | None = None
    within: dict | None = None
    if comparable:
        rel_diff, within = {}, {}
        for m in TABLE1_METHODS:
            ref = TABLE1_PRINTED[TABLE1_COMPARED_TO[m]]
            rel_diff[m] = [(x - printed_value(s)) / printed_value(s) for x, s in zip(measured[m], ref)]
            within[m] = [within_printed(x, s) for x, s in zip(measured[m], ref)]
    return {
        "eps": eps,
        "curves": list(CURVE_NAMES),
        "methods": list(TABLE1_METHODS),
        "measured": measured,
        "printed": printed,
        "printed_text": {m: list(row) for m, row in TABLE1_PRINTED.items()},
        "compared_to": dict(TABLE1_COMPARED_TO),
        "rel_diff": rel_diff,
        "within_printed": within,
    }


def _step25(eps: float, D: float) -> float:
    return 1.0 if D <= 0.0 else min(1.0, math.sqrt(8.0 * eps / D))


def exact_d_investigation(eps: float = TABLE1_EPS) -> list[dict]:
    """What the printed exact-D column could be: one dict per curve C1..C8.

    Keys: ``"curve"``; ``"sup_r2"`` / ``"t_sup"``: the exact ``sup |r''(t)|`` and where;
    ``"approx_D"``: the Bernstein bound ``max |N_i / W_i|``; ``"sup_x2"``, ``"sup_y2"``:
    the exact sups of the single coordinates ``|x''|``, ``|y''|`` (same root isolation);
    ``"step_exact"``, ``"step_approx"``, ``"step_x"``, ``"step_y"``: ``sqrt(8 eps / D)`` for
    each; ``"printed"``: the printed exact-D cell; ``"D_printed_range"``: the interval of
    ``D`` whose eq. (25) step rounds to the printed cell.
    """
    eps = _as_pos_float(eps, "eps")
    out = []
    for name, s in zip(CURVE_NAMES, TABLE1_PRINTED["exact-D"]):
        P = paper_curve_net(name)
        R2 = rational_second_derivative(P)
        N, W = R2[:, :-1], R2[:, -1]
        sup_r2, t_sup = sup_rational_norm(N, W)
        sup_x2, t_x = sup_rational_norm(N[:, :1], W)
        sup_y2, t_y = sup_rational_norm(N[:, 1:2], W)
        approx = float(np.max(np.linalg.norm(N / W[:, None], axis=1)))
        p, h = printed_value(s), printed_half_unit(s)
        out.append({
            "curve": name,
            "sup_r2": sup_r2, "t_sup": t_sup,
            "approx_D": approx,
            "sup_x2": sup_x2, "t_x": t_x,
            "sup_y2": sup_y2, "t_y": t_y,
            "step_exact": _step25(eps, sup_r2),
            "step_approx": _step25(eps, approx),
            "step_x": _step25(eps, sup_x2),
            "step_y": _step25(eps, sup_y2),
            "printed": s,
            "D_printed_range": [8.0 * eps / (p + h) ** 2, 8.0 * eps / (p - h) ** 2],
        })
    return out


# ----------------------------------------------------------------------------------------
# Table 2
# ----------------------------------------------------------------------------------------

def random_curves(L: float, degree: int, trials: int, rng: np.random.Generator) -> np.ndarray:
    """The random curves of Table 2: ``(trials, degree+1, 3)`` homogeneous nets.

    Coordinates uniform in ``[-L, L]^2``, weights the ratio of two numbers uniform in
    ``[1, 10000]``.  Draw order (for reproducibility): all coordinates
    ``(trials, degree+1, 2)``, then all numerators, then all denominators
    ``(trials, degree+1)``.
    """
    xy = rng.uniform(-L, L, size=(trials, degree + 1, 2))
    num = rng.uniform(1.0, 1e4, size=(trials, degree + 1))
    den = rng.uniform(1.0, 1e4, size=(trials, degree + 1))
    w = num / den
    return np.concatenate([xy * w[..., None], w[..., None]], axis=2)


def table2_steps(
    L: float, degree: int, trials: int, seed: int, eps: float = TABLE2_EPS,
    methods: tuple[str, ...] = ("cheng", "cheng-printed", "new", "new-tw", "approx-D"),
) -> dict[str, np.ndarray]:
    """Per-trial steps of one Table 2 row: ``{method: (trials,)}``.

    The curves are :func:`random_curves` drawn from ``numpy.random.default_rng(seed)``.
    """
    L = _as_pos_float(L, "L")
    degree = _as_int(degree, "degree", 1)
    trials = _as_int(trials, "trials", 1)
    seed = _as_int(seed, "seed", 0)
    eps = _as_pos_float(eps, "eps")
    for m in methods:
        if m not in CURVE_METHODS:
            raise InvalidInputError(f"unknown curve step method {m!r}")
    nets = random_curves(L, degree, trials, np.random.default_rng(seed))
    return {m: np.array([curve_step(P, eps, m).step for P in nets]) for m in methods}


def ratio_stats(x: np.ndarray, seed: int, n_boot: int = 10000) -> dict:
    """Mean, median and a 95% percentile-bootstrap CI of the mean of ``x`` ``(T,)``.

    The bootstrap resamples ``x`` ``n_boot`` times with ``default_rng((seed, 1))``.
    A percentile bootstrap is used rather than a t-interval because the ratios are
    strongly right-skewed with heavy tails: a symmetric t-interval ignores the skew, the
    percentile bootstrap follows it (its upper end lies farther from the mean than its
    lower end).  Neither is reliable when the tail is so heavy that a few trials dominate
    the mean, so the median, minimum and maximum are reported too.
    """
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 1 or x.shape[0] < 2:
        raise InvalidInputError(f"need at least 2 samples (T,), got shape {x.shape}")
    rng = np.random.default_rng((seed, 1))
    T = x.shape[0]
    means = np.empty(n_boot)
    chunk = max(1, 2_000_000 // T)
    for s in range(0, n_boot, chunk):
        e = min(n_boot, s + chunk)
        idx = rng.integers(0, T, size=(e - s, T))
        means[s:e] = x[idx].mean(axis=1)
    lo, hi = np.quantile(means, [0.025, 0.975])
    return {
        "mean": float(np.mean(x)),
        "median": float(np.median(x)),
        "ci95": [float(lo), float(hi)],
        "min": float(np.min(x)),
        "max": float(np.max(x)),
    }


def table2(
    trials: int = 500, seed: int = 0, rows: list[tuple[float, int]] | None = None,
    eps: float = TABLE2_EPS, n_boot: int = 10000,
) -> list[dict]:
    """Table 2 recomputed; one dict per row ``(L, degree)`` (default: the four printed).

    Each row: ``{"L", "degree", "trials", "seed", "eps", "cheng_variant",
    "new-tw/cheng": stats, "new-tw/approx-D": stats, "new-tw/cheng-remarks": stats,
    "checks": {...}}`` where ``stats`` is :func:`ratio_stats` plus ``"printed"`` (the
    printed mean, ``None`` for rows or ratios the paper does not have) and
    ``"printed_in_ci"``.  ``"new-tw/cheng"`` uses :data:`TABLE2_CHENG_VARIANT`
    (``"cheng-printed"``, the variant that reproduces Table 1; its means are close to the
    paper's), ``"new-tw/cheng-remarks"`` the Remarks formula.  ``"checks"`` counts trials
    violating ``new >= cheng``, ``new >= cheng-printed``, ``new-tw >= new`` and
    ``max(new, new-tw) >= cheng``.

    Every row draws its curves from ``default_rng(seed)`` afresh, so a row does not depend
    on which other rows are computed; rows of the same degree therefore use the same
    uniform numbers scaled by ``L`` (common random numbers).
    """
    trials = _as_int(trials, "trials", 2)
    seed = _as_int(seed, "seed", 0)
    eps = _as_pos_float(eps, "eps")
    n_boot = _as_int(n_boot, "n_boot", 100)
    if rows is None:
        rows = [(r["L"], r["degree"]) for r in TABLE2_PRINTED]
    printed_by_row = {(r["L"], r["degree"]): r for r in TABLE2_PRINTED}
    out = []
    for row in rows:
        try:
            L, degree = row
        except (TypeError, ValueError):
            raise InvalidInputError(f"a Table 2 row is a pair (L, degree); got {row!r}") from None
        steps = table2_steps(L, degree, trials, seed, eps)
        printed = printed_by_row.get((L, degree)) if eps == TABLE2_EPS else None
        res = {"L": L, "degree": degree, "trials": trials, "seed": seed, "eps": eps,
               "cheng_variant": TABLE2_CHENG_VARIANT}
        for key, num, den in _TABLE2_RATIOS:
            st = ratio_stats(steps[num] / steps[den], seed, n_boot)
            s = printed.get(key) if printed else None
            st["printed"] = printed_value(s) if s is not None else None
            st["printed_in_ci"] = (st["ci95"][0] <= st["printed"] <= st["ci95"][1]
                                   if s is not None else None)
            res[key] = st
        res["checks"] = {
            "trials_new<cheng": int(np.sum(steps["new"] < steps["cheng"])),
            "trials_new<cheng-printed": int(np.sum(steps["new"] < steps["cheng-printed"])),
            "trials_new-tw<new": int(np.sum(steps["new-tw"] < steps["new"])),
            "trials_max(new,new-tw)<cheng": int(np.sum(np.maximum(steps["new"], steps["new-tw"]) < steps["cheng"])),
        }
        out.append(res)
    return out


# ----------------------------------------------------------------------------------------
# formatters
# ----------------------------------------------------------------------------------------

def format_json(result) -> str:
    """Any result of this module as indented JSON."""
    return json.dumps(result, indent=2)


def _g(x, digits: int = 4) -> str:
    return "-" if x is None else f"{x:.{digits}g}"


def format_table1_text(t1: dict) -> str:
    """Table 1 as text: per method, the measured steps, the printed row it is compared
    with and the relative difference (``*`` marks a cell that does not round to the
    printed digits)."""
    curves = t1["curves"]
    width = 11
    lines = [f"Table 1: step sizes, eps = {t1['eps']:g}  (measured / printed / relative difference;"
             " * = does not round to the printed digits)", ""]
    lines.append("method".ljust(26) + "".join(c.rjust(width) for c in curves))
    for m in t1["methods"]:
        ref = t1["compared_to"][m]
        lines.append(m.ljust(26) + "".join(f"{x:.5g}".rjust(width) for x in t1["measured"][m]))
        if t1["rel_diff"] is None:
            continue
        label = f"  printed ({ref})"
        lines.append(label.ljust(26) + "".join(s.rjust(width) for s in t1["printed_text"][ref]))
        cells = []
        for d, ok in zip(t1["rel_diff"][m], t1["within_printed"][m]):
            cells.append((f"{100 * d:+.1f}%" + ("" if ok else "*")).rjust(width))
        lines.append("  rel. diff".ljust(26) + "".join(cells))
    return "\n".join(lines) + "\n"


def format_table1_csv(t1: dict) -> str:
    """Table 1 as CSV, one line per (method, curve): ``method, curve, measured,
    printed_method, printed, rel_diff, within_printed``."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["method", "curve", "measured", "printed_method", "printed", "rel_diff", "within_printed"])
    for m in t1["methods"]:
        ref = t1["compared_to"][m]
        for k, c in enumerate(t1["curves"]):
            rd = t1["rel_diff"][m][k] if t1["rel_diff"] else ""
            ok = t1["within_printed"][m][k] if t1["within_printed"] else ""
            w.writerow([m, c, repr(t1["measured"][m][k]), ref, t1["printed_text"][ref][k], rd, ok])
    return buf.getvalue()


def format_table2_text(t2: list[dict]) -> str:
    """Table 2 as text: per row and ratio, mean, median, CI, printed mean."""
    keys = [k for k, _, _ in _TABLE2_RATIOS]
    lines = []
    if t2:
        r0 = t2[0]
        lines.append(f"Table 2: average ratio of step sizes, eps = {r0['eps']:g}; "
                     f"trials = {r0['trials']}, seed = {r0['seed']}; coordinates uniform in "
                     "[-L, L]^2, weights u1/u2 with u1, u2 uniform in [1, 10000]")
        lines.append(f"'cheng' = {r0['cheng_variant']} (the variant that reproduces Table 1); "
                     "'cheng-remarks' = the Remarks formula; CI = 95% percentile bootstrap of the mean")
        lines.append("")
    head = ("L".rjust(6) + "deg".rjust(4) + "  " + "ratio".ljust(22) + "mean".rjust(9)
            + "median".rjust(9) + "95% CI".rjust(20) + "printed".rjust(9) + "  in CI")
    lines.append(head)
    for r in t2:
        for k in keys:
            st = r[k]
            ci = f"[{st['ci95'][0]:.3g}, {st['ci95'][1]:.3g}]"
            inci = "-" if st["printed_in_ci"] is None else ("yes" if st["printed_in_ci"] else "no")
            lines.append(f"{r['L']:>6g}{r['degree']:>4d}  {k:<22}{st['mean']:>9.3g}{st['median']:>9.3g}"
                         f"{ci:>20}{_g(st['printed'], 3):>9}  {inci}")
        c = r["checks"]
        lines.append(f"{'':10}  trials with new < cheng: {c['trials_new<cheng']}, new < cheng-printed: "
                     f"{c['trials_new<cheng-printed']}, new-tw < new: {c['trials_new-tw<new']}, "
                     f"max(new, new-tw) < cheng: {c['trials_max(new,new-tw)<cheng']}")
    return "\n".join(lines) + "\n"


def format_table2_csv(t2: list[dict]) -> str:
    """Table 2 as CSV, one line per (row, ratio)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["L", "degree", "trials", "seed", "eps", "cheng_variant", "ratio", "mean", "median",
                "ci95_lo", "ci95_hi", "min", "max", "printed", "printed_in_ci"])
    for r in t2:
        for k, _, _ in _TABLE2_RATIOS:
            st = r[k]
            w.writerow([r["L"], r["degree"], r["trials"], r["seed"], r["eps"], r["cheng_variant"], k,
                        st["mean"], st["median"], st["ci95"][0], st["ci95"][1], st["min"], st["max"],
                        "" if st["printed"] is None else st["printed"],
                        "" if st["printed_in_ci"] is None else st["printed_in_ci"]])
    return buf.getvalue()


def format_exact_d_text(rows: list[dict]) -> str:
    """:func:`exact_d_investigation` as text: the D values (with the parameter of the
    sup), the D range the printed step stands for, and the eq. (25) steps."""
    head = ("curve", "sup|r''|", "t", "approx-D", "sup|x''|", "t", "sup|y''|", "t",
            "D(printed) from", "to", "step exact", "approx", "x-only", "y-only", "printed")
    table = [head]
    for r in rows:
        table.append((
            r["curve"], f"{r['sup_r2']:.6g}", f"{r['t_sup']:.3g}", f"{r['approx_D']:.6g}",
            f"{r['sup_x2']:.6g}", f"{r['t_x']:.3g}", f"{r['sup_y2']:.6g}", f"{r['t_y']:.3g}",
            f"{r['D_printed_range'][0]:.5g}", f"{r['D_printed_range'][1]:.5g}",
            f"{r['step_exact']:.5g}", f"{r['step_approx']:.5g}", f"{r['step_x']:.5g}",
            f"{r['step_y']:.5g}", r["printed"],
        ))
    widths = [max(len(row[k]) for row in table) for k in range(len(head))]
    lines = ["exact-D investigation: D in eq. (25), step = sqrt(8 eps / D); "
             "D(printed) = the range of D whose step rounds to the printed exact-D cell", ""]
    for row in table:
        lines.append("  ".join(c.rjust(wd) for c, wd in zip(row, widths)))
    return "\n".join(lines) + "\n"
