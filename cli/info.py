"""``ratess info IN.step [--tol T | --tol-rel R]``: what a STEP file holds and, for a
tolerance, the predicted triangle count and output sizes — without meshing.

All the work is :func:`ratess.info.describe`; this module reads the file, prints the
result (text or JSON) and chooses the exit code.
"""
from __future__ import annotations

import argparse
import json
import sys
import time


def register(sub) -> None:
    p = sub.add_parser(
        "info",
        help="describe a STEP file and predict the mesh size, without meshing",
        description="Units, bodies, faces by surface type, Bézier patches (degrees, rational), bounding "
        "box; with --tol/--tol-rel, the mesher's a-priori steps per face and the predicted triangle "
        "count and output sizes, computed from the bounds alone (no meshing).",
    )
    p.add_argument("input", help="STEP file (AP203/AP214/AP242)")
    tol = p.add_mutually_exclusive_group()
    tol.add_argument("--tol", type=float, help="absolute tolerance in output units")
    tol.add_argument("--tol-rel", type=float, help="tolerance relative to the bounding-box diagonal")
    p.add_argument("--method", default="best",
                   help="surface step method: best (default), new-tw, new-t, new-w, new, cheng")
    p.add_argument("--units", default="mm", help="length unit: mm (default), cm, m, in")
    p.add_argument("--codepage", help="decoding of raw non-ASCII bytes in the STEP's names (see ratess mesh)")
    p.add_argument("--format", choices=("text", "json"), default="text", help="output format (default text)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ratess.api import tolerance_hint
    from ratess.info import describe
    from ratess.occ.read import load
    from ratess.occ.topology import extract

    t0 = time.perf_counter()
    doc = load(args.input, unit=args.units, codepage=args.codepage)
    # with a tolerance, the model `ratess mesh` extracts for it (extract's mesh_tol)
    model = extract(doc, mesh_tol=tolerance_hint(doc, args.tol, args.tol_rel)).model
    t_read = time.perf_counter() - t0
    info = describe(model, args.tol, tol_rel=args.tol_rel, method=args.method)
    if args.format == "json":
        d = info.to_dict()
        d["read_seconds"] = t_read
        sys.stdout.write(json.dumps(d, indent=1, ensure_ascii=False) + "\n")
    else:
        sys.stdout.write(info.to_text())
        what = "planned and predicted" if info.tolerance is not None else "described"
        sys.stdout.write(f"\nread {t_read:.2f} s, {what} in {info.seconds:.2f} s\n")
    return 0
