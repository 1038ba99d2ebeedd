"""``ratess paper``: reproduce Tables 1 and 2 of Zheng & Sederberg (1998).

``ratess paper table1 [--eps 0.1] [--format text|json|csv]``
``ratess paper table2 [--trials N] [--seed S] [--format text|json|csv]``
``ratess paper exact-d [--eps 0.1] [--format text|json]`` (what the exact-D column could be)
``ratess paper`` alone prints Tables 1 and 2 as text.

A thin layer: every number comes from :mod:`ratess.paper`.
"""
from __future__ import annotations

import argparse

from ratess import paper

FORMATS = ("text", "json", "csv")
DEFAULT_TRIALS = 1000
DEFAULT_SEED = 0


def _emit(text: str) -> int:
    print(text, end="" if text.endswith("\n") else "\n")
    return 0


def _table1(args: argparse.Namespace) -> int:
    t1 = paper.table1(args.eps)
    if args.format == "json":
        return _emit(paper.format_json(t1))
    if args.format == "csv":
        return _emit(paper.format_table1_csv(t1))
    return _emit(paper.format_table1_text(t1))


def _table2(args: argparse.Namespace) -> int:
    t2 = paper.table2(trials=args.trials, seed=args.seed)
    if args.format == "json":
        return _emit(paper.format_json(t2))
    if args.format == "csv":
        return _emit(paper.format_table2_csv(t2))
    return _emit(paper.format_table2_text(t2))


def _exact_d(args: argparse.Namespace) -> int:
    rows = paper.exact_d_investigation(args.eps)
    if args.format == "json":
        return _emit(paper.format_json(rows))
    return _emit(paper.format_exact_d_text(rows))


def _both(args: argparse.Namespace) -> int:
    _emit(paper.format_table1_text(paper.table1()))
    print()
    return _emit(paper.format_table2_text(paper.table2(trials=DEFAULT_TRIALS, seed=DEFAULT_SEED)))


def register(subparsers) -> None:
    """Add ``paper`` and its subcommands ``table1``, ``table2``, ``exact-d``."""
    p = subparsers.add_parser(
        "paper",
        help="reproduce Tables 1 and 2 of Zheng & Sederberg (1998)",
        description="Recompute the paper's tables next to the printed values. "
        "Without a subcommand, print Tables 1 and 2 as text.",
    )
    p.set_defaults(func=_both)
    sub = p.add_subparsers(dest="table", metavar="TABLE")

    t1 = sub.add_parser("table1", help="step sizes of every method for the curves C1..C8")
    t1.add_argument("--eps", type=float, default=paper.TABLE1_EPS,
                    help="tolerance (default 0.1, the paper's; other values are not compared)")
    t1.add_argument("--format", choices=FORMATS, default="text")
    t1.set_defaults(func=_table1)

    t2 = sub.add_parser("table2", help="average step ratios over random cubic and quartic curves")
    t2.add_argument("--trials", type=int, default=DEFAULT_TRIALS,
                    help=f"random curves per row (default {DEFAULT_TRIALS})")
    t2.add_argument("--seed", type=int, default=DEFAULT_SEED,
                    help=f"seed of numpy.random.default_rng (default {DEFAULT_SEED})")
    t2.add_argument("--format", choices=FORMATS, default="text")
    t2.set_defaults(func=_table2)

    xd = sub.add_parser("exact-d", help="exact sup |r''| vs. the printed exact-D column")
    xd.add_argument("--eps", type=float, default=paper.TABLE1_EPS)
    xd.add_argument("--format", choices=("text", "json"), default="text")
    xd.set_defaults(func=_exact_d)
