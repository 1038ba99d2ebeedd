"""Verifier speed: ``ratess.verify.measure`` on a mesh, fast path vs the previous path
(``fast=False``: every point exact when at most ``exact_budget`` points, else the
BRepMesh-reference screening), same process, same mesh (a script, not a test).

    python benchmarks/verify_speed.py STEP MESH --tol-rel 1e-3 [--slow]

Prints one JSON line per path: wall seconds, mesh sample points, points/s, exact and
fast counts, both maxima."""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("step")
    ap.add_argument("mesh")
    ap.add_argument("--tol-rel", type=float, required=True)
    ap.add_argument("--slow", action="store_true", help="also time the previous path (fast=False)")
    args = ap.parse_args(argv)
    from cli.check import load_mesh
    from ratess.api import resolve_tolerance
    from ratess.occ.read import load
    from ratess.occ.topology import extract
    from ratess.verify import measure

    V, T = load_mesh(args.mesh)
    ext = extract(load(args.step))
    tol = resolve_tolerance(ext.model, None, args.tol_rel)
    for fast in ([True, False] if args.slow else [True]):
        t0 = time.perf_counter()
        dev = measure(ext.original_faces, V, T, tol=tol, fast=fast)
        dt = time.perf_counter() - t0
        print(json.dumps({
            "file": Path(args.step).name, "tol_rel": args.tol_rel, "triangles": len(T), "fast": fast,
            "seconds": round(dt, 2), "points": dev.n_mesh_points, "points_per_s": round(dev.n_mesh_points / dt),
            "exact": dev.measured_exactly, "fast_bounded": dev.fast_measured, "screened": dev.screened,
            "m2b": dev.mesh_to_brep_max, "m2b_exact": dev.mesh_to_brep_max_exact, "b2m": dev.brep_to_mesh_max,
            "fast_below_exact": dev.fast_below_exact, "fast_excess_max": dev.fast_excess_max,
            "oracle_inconsistencies": dev.oracle_inconsistencies,
        }), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
