"""Throughput of the verifier's two distance paths on the same points (a script, not a
test): ``FaceSet.distance`` (OCC Extrema + seeded Newton, the exact path) against
``FaceSet.fast_distance`` (the vectorized projection; first call includes building the
evaluators), on every ``--every``-th mesh sample point of a mesh, one process, back to
back (so both see the same machine load).

    python benchmarks/verify_throughput.py STEP MESH --tol-rel 1e-3 --every 10
"""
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
    ap.add_argument("--every", type=int, default=10)
    args = ap.parse_args(argv)
    import numpy as np

    from cli.check import load_mesh
    from ratess.api import resolve_tolerance
    from ratess.occ.distance import FaceSet
    from ratess.occ.read import load
    from ratess.occ.topology import extract
    from ratess.verify import mesh_sample_points

    V, T = load_mesh(args.mesh)
    ext = extract(load(args.step))
    tol = resolve_tolerance(ext.model, None, args.tol_rel)
    P, _, _ = mesh_sample_points(V, T, tol, 4)
    P = P[:: args.every]
    fs = FaceSet(ext.original_faces)
    t = time.perf_counter()
    fd1, _ = fs.fast_distance(P, eps=1e-3 * tol)
    t_fast1 = time.perf_counter() - t
    t = time.perf_counter()
    fd, _ = fs.fast_distance(P, eps=1e-3 * tol)
    t_fast = time.perf_counter() - t
    t = time.perf_counter()
    ed, _ = fs.distance(P)
    t_occ = time.perf_counter() - t
    diff = fd - ed
    print(json.dumps({
        "file": Path(args.step).name, "tol_rel": args.tol_rel, "points": len(P),
        "occ_pts_s": round(len(P) / t_occ), "fast_pts_s_first": round(len(P) / t_fast1),
        "fast_pts_s": round(len(P) / t_fast), "speedup_first": round(t_occ / t_fast1, 2),
        "speedup": round(t_occ / t_fast, 2), "max_fast": float(fd.max()), "max_occ": float(ed.max()),
        "fast_minus_occ_min": float(diff.min()), "fast_minus_occ_max": float(diff.max()),
        "n_fast_below_occ_1e-9": int(np.sum(diff < -1e-9)), "stats": fs.stats,
    }), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
