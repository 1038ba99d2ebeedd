"""Watertightness of ratess's binary STL as ``ratess mesh`` writes it (a script).

``benchmarks/run.py`` before session 3's run 8 wrote the ratess STL with
``ratess.export.write_mesh`` alone, without the float32 collapse that the command line
applies (``ratess.export.collapse_float32_collisions``), so its ``watertight`` column
counted vertices a hair apart that float32 merges.  This script meshes each file at each
tolerance like ``ratess mesh`` does, writes the binary STL through the same two calls,
reads it back as ``ratess check`` does, and prints per (file, tol_rel): bodies, whether
every body is closed in the B-rep sense (the mesher's own per-body flag), and whether the
STL read back is watertight (every edge in exactly two triangles, once each way).

    python benchmarks/stl_watertight.py --tols 1e-2 1e-3 --files samples/*.step ...
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))


def main(argv=None) -> int:
    import ratess
    from ratess.export import collapse_float32_collisions, write_mesh
    from ratess_cli.check import load_mesh
    from run import watertight

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--files", nargs="+", required=True)
    ap.add_argument("--tols", nargs="+", type=float, default=[1e-2, 1e-3])
    args = ap.parse_args(argv)
    print("| model | tol_rel | bodies | float64 mesh watertight | vertices identified (float32) | STL read back watertight |")
    print("|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "m.stl"
        for f in args.files:
            for tr in args.tols:
                try:
                    conv = ratess.convert(f, tol_rel=tr, allow_partial=True)
                except ratess.RatessError as exc:
                    print(f"| {f} | {tr:g} | error: {str(exc)[:60]} | | | |")
                    continue
                V, T, _, _ = conv.result.combined()
                V2, T2, n = collapse_float32_collisions(V, T, groups=conv.result.vertex_body())
                write_mesh(out, V2, T2)
                Vr, Tr = load_mesh(out)
                print(f"| {f} | {tr:g} | {len(conv.result.bodies)} | {watertight(T)} | {n} | {watertight(Tr)} |",
                      flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
