"""Benchmark ratess against OpenCASCADE's BRepMesh (a script, not a test).

For every model and every relative tolerance (times the bounding-box diagonal that
``ratess mesh --tol-rel`` uses), in one run:

* ``ratess``: read -> mesh -> STL written (wall time inside the job, peak RSS of the
  job process), triangles, and the verified deviation of the written STL;
* ``brepmesh``: BRepMesh_IncrementalMesh at deflection = tol, angular 0.5 rad, the same
  figures (read -> mesh -> STL written);
* ``brepmesh_tuned``: the BRepMesh deflection bisected until its verified deviation is
  within tol both ways (:func:`ratess.occ.brepmesh.brepmesh_tuned`), then meshed again
  in a fresh process at that deflection for the time and memory.

``--repeat N`` runs every timed job N times, in turn with the others of its case, and keeps
its fastest run (all times in the JSON's ``times_s``): single runs on this machine vary by
+-30 %.

Every job runs in its own subprocess (``--timeout`` seconds, then killed: recorded as
``timeout``); peak memory is the child's ``ru_maxrss`` from ``os.wait4``.  The timed
jobs run one at a time; verification and tuning (not timed against anything) run on
``--workers`` processes.  Verification is :func:`ratess.verify.measure` on the STL read
back as ``ratess check`` reads it.

Outputs: ``--csv`` (default benchmarks/results.csv), ``--json`` (everything, with the
tuning histories), ``--png`` (log-log triangles vs verified deviation per model) and a
table on stdout.

    python benchmarks/run.py --tols 1e-2 1e-3 --timeout 600
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SAMPLES = ROOT / "samples"
CORPUS = ROOT.parent / "shared" / "corpus"

CSV_FIELDS = [
    "file", "tol_rel", "tol", "method", "status", "error", "deflection", "time_s", "peak_rss_mb",
    "base_rss_mb", "triangles", "problems", "watertight", "m2b", "b2m", "dev_over_tol", "within_tol",
    "m2b_exact", "m2b_worst_ref", "verify_s", "tune_steps", "tune_s", "faces",
    "verify_points", "verify_exact", "verify_fast", "verify_status", "tight_median", "tight_worst", "tight_n_patches",
    "tight_s",
]


# --------------------------------------------------------------------------- jobs (child side)


def _rss_mb() -> float:
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def job_prep(path: str) -> dict:
    from ratess.api import model_diagonal
    from ratess.occ import topology
    from ratess.occ.brepmesh import exact_properties
    from ratess.occ.read import load
    from ratess.occ.topology import extract

    # the rows' absolute tolerances stay those of runs 4-18 (tol_rel times the diagonal of
    # the NurbsConverted control points), so that the tuned BRepMesh rows merged from
    # earlier runs still apply; parts kept in their own parameters (session 12) have a
    # tighter box, the true one within rounding
    topology.NATIVE = False
    ext = extract(load(path))
    return {"diag": model_diagonal(ext.model), "faces": len(ext.original_faces), **exact_properties(ext.original_shape)}


def job_ratess(path: str, tol: float, out: str, workers: float = 0) -> dict:
    # workers: 0 = ratess's default (every core), else that many processes
    import ratess
    import ratess.api  # noqa: F401  (every module the job uses is imported before t0, as for
    import ratess.meshing  # noqa: F401  BRepMesh: runs 1-6 imported ratess.api/meshing, hence
    import ratess.occ.read  # noqa: F401  scipy.spatial/sparse, inside the timed window, 0.3-0.7 s)
    import ratess.occ.topology  # noqa: F401
    from ratess.export import collapse_float32_collisions, write_mesh

    base = _rss_mb()
    t0 = time.perf_counter()
    conv = ratess.convert(path, tol, allow_partial=True, workers=int(workers) or None)
    V, T, N, _ = conv.result.combined()
    # as `ratess mesh` writes a float32 format (runs 1-7 skipped this step, so their
    # `watertight` column counted vertices a hair apart that float32 merges)
    V, T, _ = collapse_float32_collisions(V, T, groups=conv.result.vertex_body())
    write_mesh(out, V, T)
    dt = time.perf_counter() - t0
    return {"time_s": dt, "base_rss_mb": base, "triangles": int(len(T)), "problems": len(conv.result.problems),
            "bound": conv.result.bound}


def job_brepmesh(path: str, deflection: float, out: str, parallel: float = 0) -> dict:
    # OCC's own pipeline, as a BRepMesh user runs it: OCC's plain STEP reader (runs 1-10
    # read with ratess's `load`, whose input screens are ~40% of its time: BRepMesh's
    # figures were inflated by them), BRepMesh, the STL written
    from ratess.export import write_mesh
    from ratess.occ.brepmesh import brepmesh_mesh, read_step_plain

    base = _rss_mb()
    t0 = time.perf_counter()
    m = brepmesh_mesh(read_step_plain(path), deflection, angular=0.5, parallel=bool(parallel))
    write_mesh(out, m.vertices, m.triangles)
    dt = time.perf_counter() - t0
    return {"time_s": dt, "base_rss_mb": base, "triangles": int(len(m.triangles)),
            "failed_faces": len(m.failed_faces)}


def job_verify(path: str, mesh: str, tol: float) -> dict:
    from ratess.occ.distance import FaceSet
    from ratess.occ.read import load
    from ratess.occ.topology import extract
    from ratess.verify import measure
    from ratess_cli.check import load_mesh

    V, T = load_mesh(mesh)
    ext = extract(load(path))
    fs = FaceSet(ext.original_faces)
    t0 = time.perf_counter()
    d = measure(fs, V, T, tol=tol)
    dt = time.perf_counter() - t0
    # cross-check of the worst mesh point with the oracle's slow reference path
    ref, _ = fs.distance_reference(d.mesh_to_brep_worst_point[None, :])
    return {"m2b": d.mesh_to_brep_max, "b2m": d.brep_to_mesh_max, "m2b_exact": d.mesh_to_brep_max_exact,
            "m2b_worst_ref": float(ref[0]), "verify_s": dt, "watertight": watertight(T),
            "verify_points": d.n_mesh_points, "verify_exact": d.measured_exactly, "verify_fast": d.fast_measured}


def watertight(T) -> bool:
    """Every undirected edge of ``T`` (F, 3) in exactly two triangles, once each way."""
    import numpy as np

    d = np.concatenate([T[:, [0, 1]], T[:, [1, 2]], T[:, [2, 0]]])
    _, cnt = np.unique(np.sort(d, axis=1), axis=0, return_counts=True)
    _, dcnt = np.unique(d, axis=0, return_counts=True)
    return bool(len(T) and np.all(cnt == 2) and np.all(dcnt == 1))


def job_tune(path: str, tol: float) -> dict:
    from ratess.occ.brepmesh import brepmesh_tuned
    from ratess.occ.read import load
    from ratess.occ.topology import extract
    from ratess.verify import measure

    from ratess.occ.distance import FaceSet

    ext = extract(load(path))
    hist = []
    t0 = time.perf_counter()
    # one face set for every step (its per-face caches are reused); a failing mesh only
    # needs its verdict: the measurement stops at the first deviation above tol
    # confirmed by an exact query (passing meshes are measured in full)
    fs = FaceSet(ext.original_faces)
    d, V, T, dev = brepmesh_tuned(ext.original_shape, tol, lambda v, t: measure(fs, v, t, tol=tol, stop_above=tol),
                                  history=hist)
    return {
        "deflection": d, "triangles": int(len(T)), "m2b": dev.mesh_to_brep_max, "b2m": dev.brep_to_mesh_max,
        "m2b_exact": dev.mesh_to_brep_max_exact, "within_tol": bool(dev.within(tol)), "watertight": watertight(T),
        "tune_steps": len(hist), "tune_s": time.perf_counter() - t0,
        "history": [{"deflection": h.deflection, "triangles": h.triangles, "m2b": h.deviation.mesh_to_brep_max,
                     "b2m": h.deviation.brep_to_mesh_max, "ok": h.ok,
                     "stopped_early": bool(getattr(h.deviation, "stopped_early", False))} for h in hist],
    }


def job_tightness(path: str, tol: float) -> dict:
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from tightness import model_tightness

    return model_tightness(path, tol, max_patches=60)


JOBS = {"prep": job_prep, "ratess": job_ratess, "brepmesh": job_brepmesh, "verify": job_verify, "tune": job_tune,
        "tightness": job_tightness}


def child_main(argv: list[str]) -> int:
    kind, *rest = argv
    args = [float(a) if _is_float(a) else a for a in rest]
    import logging
    import warnings

    logging.disable(logging.WARNING)
    warnings.simplefilter("ignore")
    try:
        res = JOBS[kind](*args)
        res["status"] = "ok"
    except Exception as exc:  # recorded, not hidden: the parent writes it to the CSV
        res = {"status": "error", "error": f"{type(exc).__name__}: {str(exc)[:200]}"}
    res["peak_rss_mb"] = _rss_mb()
    sys.stdout.write("\n@@RESULT@@" + json.dumps(res) + "\n")
    sys.stdout.flush()
    return 0


def _is_float(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return "/" not in s


# --------------------------------------------------------------------------- parent side


def run_job(kind: str, *args, timeout: float) -> dict:
    """Run one job in a subprocess; its result dict, with ``status`` ok / error /
    timeout and ``child_maxrss_mb`` from ``os.wait4``."""
    cmd = [sys.executable, str(Path(__file__).resolve()), "--job", kind, *map(str, args)]
    with tempfile.TemporaryFile() as out:
        p = subprocess.Popen(cmd, stdout=out, stderr=subprocess.DEVNULL, start_new_session=True)
        t0 = time.monotonic()
        status = None
        while True:
            pid, st, ru = os.wait4(p.pid, os.WNOHANG)
            if pid:
                status = st
                break
            if time.monotonic() - t0 > timeout:
                os.killpg(p.pid, signal.SIGKILL)
                os.wait4(p.pid, 0)
                p.returncode = -9
                return {"status": "timeout", "error": f"killed after {timeout:.0f} s"}
            time.sleep(0.02)
        p.returncode = os.waitstatus_to_exitcode(status)
        out.seek(0)
        text = out.read().decode("utf-8", "replace")
    marker = text.rfind("@@RESULT@@")
    if marker < 0:
        return {"status": "error", "error": f"job died (exit {p.returncode})", "peak_rss_mb": ru.ru_maxrss / 1024}
    res = json.loads(text[marker + len("@@RESULT@@"):].splitlines()[0])
    res["peak_rss_mb"] = ru.ru_maxrss / 1024.0  # the child's own peak, from the kernel
    return res


def default_files() -> list[Path]:
    files = sorted(SAMPLES.glob("*.step"))
    man = CORPUS / "MANIFEST.tsv"
    if man.exists():
        with open(man, encoding="utf-8") as f:
            for row in csv.DictReader(f, delimiter="\t"):
                files.append(CORPUS / row["file"])
    return files


def label(path: Path) -> str:
    try:
        return str(path.resolve().relative_to(CORPUS.resolve()))
    except ValueError:
        return path.name


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--files", nargs="+", type=Path, help="STEP files (default: samples + corpus)")
    ap.add_argument("--tols", nargs="+", type=float, default=[1e-2, 1e-3, 1e-4],
                    help="tolerances relative to the bounding-box diagonal")
    ap.add_argument("--timeout", type=float, default=600.0, help="seconds per job")
    ap.add_argument("--workers", type=int, default=1, help="parallel verification/tuning jobs")
    ap.add_argument("--csv", type=Path, default=ROOT / "benchmarks" / "results.csv")
    ap.add_argument("--json", type=Path, default=ROOT / "benchmarks" / "results.json")
    ap.add_argument("--png", type=Path, default=ROOT / "docs" / "benchmarks.png")
    ap.add_argument("--no-tuned", action="store_true", help="skip the tuned BRepMesh")
    ap.add_argument("--merge-tuned", type=Path, nargs="+",
                    help="with --no-tuned: take the brepmesh_tuned rows (and sweeps) of the same (file, tol_rel) "
                    "from earlier --json files (valid while BRepMesh and the verifier's values are unchanged); "
                    "of several files, the last one that has a row for a case wins")
    ap.add_argument("--from-json", type=Path, help="no runs: print the table and redraw the PNG from a --json file")
    ap.add_argument("--verify-timeout", type=float, help="seconds per verification job (default: --timeout)")
    ap.add_argument("--tune-timeout", type=float, help="seconds per tuned-BRepMesh search (default: --timeout)")
    ap.add_argument("--budget", type=float, default=0.0,
                    help="wall-time budget in seconds: no case starts after it (recorded as not_run)")
    ap.add_argument("--order", choices=("given", "size"), default="given",
                    help="case order: as given, or by file size (small first)")
    ap.add_argument("--repeat", type=int, default=1,
                    help="run each timed job this many times (in turn) and keep its fastest run")
    ap.add_argument("--time-variants", action="store_true",
                    help="also time ratess in one process and BRepMesh in parallel mode (timings only)")
    ap.add_argument("--tightness", action="store_true",
                    help="also the bound-tightness report (ratess's step / largest uniform step within tol)")
    args = ap.parse_args(argv)
    if args.repeat < 1:
        ap.error("--repeat must be at least 1")
    if args.from_json:
        data = json.loads(args.from_json.read_text(encoding="utf-8"))
        print(table(data["rows"]))
        plot(data["rows"], data["tuning_history"], args.png)
        return 0
    files = args.files or default_files()
    t_start = time.monotonic()

    def log(msg):
        print(f"[{time.monotonic() - t_start:7.1f}s] {msg}", file=sys.stderr, flush=True)

    work = Path(tempfile.mkdtemp(prefix="ratess-bench-"))
    pool = ThreadPoolExecutor(max_workers=max(1, args.workers))
    vt = args.verify_timeout or args.timeout
    tt = args.tune_timeout or args.timeout
    # ---- cases (file, tol_rel); each file is prepared (diagonal, exact properties)
    # when its first case comes up, so a budget spent early skips the rest cheaply
    rows, history, preps = [], {}, {}
    cases = [(f, tr) for f in files for tr in args.tols]
    if args.order == "size":  # the small files first: within a budget, as many cases as fit
        cases.sort(key=lambda c: (c[0].stat().st_size, -c[1]))
    def out_files():
        _write_outputs(args, rows, history, preps, cases)

    # ---- one case at a time: timed meshing (alone), then its verification and tuning
    # (on --workers processes), so a case is complete (or recorded as timed out) before
    # the next one starts, and the wall-time budget stops cleanly between cases
    for i, (f, tr) in enumerate(cases):
        if args.budget and time.monotonic() - t_start > args.budget:
            for m in ("ratess", "brepmesh", "brepmesh_tuned"):
                rows.append({"file": label(f), "tol_rel": tr, "method": m, "status": "not_run",
                             "error": f"wall-time budget of {args.budget:.0f} s used up before this case"})
            log(f"{label(f)} {tr:g}: not run (budget)")
            continue
        if f not in preps:
            preps[f] = run_job("prep", f, timeout=args.timeout)
        pr = preps[f]
        if pr["status"] != "ok":
            log(f"{label(f)}: cannot be read/extracted: {pr.get('error')}")
            for m in ("ratess", "brepmesh", "brepmesh_tuned"):
                rows.append({"file": label(f), "tol_rel": tr, "method": m, "status": "unreadable",
                             "error": pr.get("error")})
            continue
        tol = tr * pr["diag"]
        results = {}
        timed_jobs = [("ratess", "ratess", ()), ("brepmesh", "brepmesh", ())]
        if args.time_variants:  # the same meshes (ratess's does not depend on its processes)
            timed_jobs += [("ratess_1proc", "ratess", (1,)), ("brepmesh_par", "brepmesh", (1,))]
        # --repeat: the timed jobs in turn, N rounds; each keeps its fastest run (the
        # machine's noise between single runs is +-30 %: docs/benchmarks.md, run 14)
        for rep in range(args.repeat):
            for m, kind, extra in timed_jobs:
                out = work / f"{i}_{m}.stl"
                r = run_job(kind, f, tol, out, *extra, timeout=args.timeout)
                r["mesh"] = str(out)
                r["deflection"] = tol if kind == "brepmesh" else None
                prev = results.get(m)
                times = (prev or {}).get("times_s", []) + ([r["time_s"]] if r.get("status") == "ok" else [])
                if prev is None or (r.get("status") == "ok" and prev.get("status") == "ok"
                                    and r["time_s"] < prev["time_s"]):
                    results[m] = r
                elif prev.get("status") == "ok" and r.get("status") != "ok":
                    results[m] = dict(r)  # a run that failed: the case failed
                results[m]["times_s"] = times
                log(f"{label(f)} {tr:g} {m}: {r['status']} {r.get('time_s', float('nan')):.2f}s "
                    f"{r.get('triangles', '')} tris {r.get('error', '')}")
        vfuts = {m: pool.submit(run_job, "verify", f, results[m]["mesh"], tol, timeout=vt)
                 for m in ("ratess", "brepmesh") if results[m]["status"] == "ok"}
        tfut = None if args.no_tuned else pool.submit(run_job, "tune", f, tol, timeout=tt)
        for m, fu in vfuts.items():
            v = fu.result()
            results[m]["verify"] = v
            log(f"{label(f)} {tr:g} {m} verified: {v.get('status')} "
                f"m2b={v.get('m2b', float('nan')):.4g} b2m={v.get('b2m', float('nan')):.4g} ({v.get('verify_s', 0):.1f}s)")
        if tfut is not None:
            t = tfut.result()
            history[f"{label(f)}@{tr:g}"] = t.get("history", [])
            r = {"status": t["status"], "error": t.get("error"), "tune": t}
            if t["status"] == "ok":
                timed = None
                for rep in range(args.repeat):
                    run = run_job("brepmesh", f, t["deflection"], work / f"{i}_tuned.stl", timeout=args.timeout)
                    if timed is None or run["status"] != "ok" or (
                            timed["status"] == "ok" and run["time_s"] < timed["time_s"]):
                        timed = run
                    if run["status"] != "ok":
                        break
                r.update({k: timed.get(k) for k in ("time_s", "peak_rss_mb", "base_rss_mb")})
                if timed["status"] != "ok":
                    r["status"], r["error"] = timed["status"], timed.get("error")
            results["brepmesh_tuned"] = r
            log(f"{label(f)} {tr:g} tuned: {t['status']} defl={t.get('deflection', float('nan')):.4g} "
                f"tris={t.get('triangles')} within={t.get('within_tol')} ({t.get('tune_s', 0):.1f}s search) "
                f"{t.get('error') or ''}")
        if args.tightness:
            results["tightness"] = run_job("tightness", f, tol, timeout=args.timeout)
            log(f"{label(f)} {tr:g} tightness: {results['tightness'].get('status')} "
                f"median {results['tightness'].get('median', float('nan')):.3g} "
                f"worst {results['tightness'].get('worst', float('nan')):.3g}")
        rows.extend(_case_rows(f, tr, tol, results, preps))
        for p in work.glob(f"{i}_*.stl"):
            p.unlink()
        out_files()  # after every case: an interrupted run keeps what it measured
    pool.shutdown()

    if args.merge_tuned:
        have = {(label(f), tr) for f, tr in cases}
        merged: dict = {}
        for src in args.merge_tuned:
            old = json.loads(src.read_text(encoding="utf-8"))
            for r in old["rows"]:
                key = (r["file"], r["tol_rel"])
                if r["method"] == "brepmesh_tuned" and key in have:
                    merged[key] = {**r, "error": (r.get("error") or "") + f"(merged from {src.name})"}
                    hk = f"{key[0]}@{key[1]:g}"
                    if hk in old.get("tuning_history", {}):
                        history[hk] = old["tuning_history"][hk]
        rows.extend(merged.values())
    out_files()
    print(table(rows))
    try:
        plot(rows, history, args.png)
    except ImportError:
        log("matplotlib is not installed: no PNG (pip install matplotlib)")
    log(f"done; CSV {args.csv}, JSON {args.json}, PNG {args.png}")
    return 0


def _case_rows(f: Path, tr: float, tol: float, results: dict, preps: dict) -> list[dict]:
    """CSV rows of one case from its job results."""
    rows = []
    for m in ("ratess", "brepmesh", "brepmesh_tuned", "tightness", "ratess_1proc", "brepmesh_par"):
        r = results.get(m)
        if r is None:
            continue
        row = {"file": label(f), "tol_rel": tr, "tol": tol, "method": m, "status": r["status"],
               "error": r.get("error") or "", "faces": preps[f].get("faces")}
        if m == "tightness":
            for k in ("median", "worst", "n_patches", "tight_s"):
                if r.get(k) is not None:
                    row["tight_" + k if not k.startswith("tight") else k] = r[k]
            rows.append(row)
            continue
        for k in ("time_s", "times_s", "peak_rss_mb", "base_rss_mb", "triangles", "watertight", "deflection",
                  "problems"):
            if r.get(k) is not None:
                row[k] = r[k]  # (times_s, every run of --repeat: in the JSON only)
        v = r.get("verify") if m != "brepmesh_tuned" else r.get("tune")
        if m == "brepmesh_tuned" and v is not None and v.get("status") == "ok":
            row.update({k: v[k] for k in ("deflection", "triangles", "tune_steps", "tune_s", "watertight")})
        if v is not None and v.get("status") == "ok":
            row.update({"m2b": v["m2b"], "b2m": v["b2m"], "m2b_exact": v["m2b_exact"],
                        "m2b_worst_ref": v.get("m2b_worst_ref")})
            for k in ("watertight", "verify_s", "verify_points", "verify_exact", "verify_fast"):
                if k in v:
                    row[k] = v[k]
            row["dev_over_tol"] = max(v["m2b"], v["b2m"]) / tol
            row["within_tol"] = max(v["m2b"], v["b2m"]) <= tol
        elif v is not None and r["status"] == "ok":
            row["error"] = f"verification {v.get('status')}: {v.get('error', '')}"
            row["verify_status"] = v.get("status")
        rows.append(row)
    return rows


def _write_outputs(args, rows, history, preps, cases) -> None:
    args.csv.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.csv.with_suffix(".csv.tmp")
    with open(tmp, "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=CSV_FIELDS, extrasaction="ignore")
        w.writeheader()
        for row in rows:
            w.writerow({k: _fmt(row.get(k)) for k in CSV_FIELDS})
    os.replace(tmp, args.csv)
    tmp = args.json.with_suffix(".json.tmp")
    tmp.write_text(json.dumps({"rows": rows, "tuning_history": history, "prep": {label(f): p for f, p in preps.items()},
                               "argv": sys.argv[1:]}, indent=1, default=str) + "\n", encoding="utf-8")
    os.replace(tmp, args.json)


def _fmt(x):
    if isinstance(x, float):
        return f"{x:.6g}"
    return "" if x is None else x


def table(rows: list[dict]) -> str:
    """Markdown table of the ratios ratess / BRepMesh per (file, tol) and their medians."""
    by = {}
    for r in rows:
        if r["method"] == "tightness":
            continue
        by.setdefault((r["file"], r["tol_rel"]), {})[r["method"]] = r
    head = ("| model | tol_rel | ratess tris | ratess s | ratess dev/tol | BRepMesh@tol tris | s | dev/tol "
            "| tuned tris | tuned s | tuned dev/tol | time ratess/BRepMesh@tol | time ratess/tuned "
            "| tris ratess/tuned |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    ratios = {"t_bm": [], "t_tu": [], "n_tu": []}

    def ok(r):
        return r is not None and r.get("status") == "ok"

    def cell(r, k, f="{:.3g}"):
        if r is None:
            return ""
        if r.get("status") != "ok":
            return r.get("status", "")
        x = r.get(k)
        if x is None and k == "dev_over_tol" and r.get("verify_status"):
            return "verify " + r["verify_status"]  # e.g. the verification timed out
        return "" if x is None else f.format(x)

    for (f, tr), ms in by.items():
        a, b, c = ms.get("ratess"), ms.get("brepmesh"), ms.get("brepmesh_tuned")
        t_bm = a["time_s"] / b["time_s"] if ok(a) and ok(b) and b.get("time_s") else None
        t_tu = a["time_s"] / c["time_s"] if ok(a) and ok(c) and c.get("time_s") else None
        n_tu = a["triangles"] / c["triangles"] if ok(a) and ok(c) and c.get("triangles") and c.get("within_tol") else None
        for k, x in (("t_bm", t_bm), ("t_tu", t_tu), ("n_tu", n_tu)):
            if x is not None:
                ratios[k].append(x)
        lines.append("| " + " | ".join([
            f, f"{tr:g}", cell(a, "triangles", "{}"), cell(a, "time_s"), cell(a, "dev_over_tol"),
            cell(b, "triangles", "{}"), cell(b, "time_s"), cell(b, "dev_over_tol"),
            cell(c, "triangles", "{}"), cell(c, "time_s"), cell(c, "dev_over_tol"),
            "" if t_bm is None else f"{t_bm:.3g}", "" if t_tu is None else f"{t_tu:.3g}",
            "" if n_tu is None else f"{n_tu:.3g}"]) + " |")
    med = {k: (statistics.median(v) if v else math.nan) for k, v in ratios.items()}
    var = []  # --time-variants: ratess in one process, BRepMesh in parallel mode
    for (f, tr), ms in by.items():
        a, b, a1, bp = ms.get("ratess"), ms.get("brepmesh"), ms.get("ratess_1proc"), ms.get("brepmesh_par")
        if ok(a) and ok(b) and ok(a1) and ok(bp) and b.get("time_s") and bp.get("time_s"):
            var.append((f, tr, a["time_s"], a1["time_s"], b["time_s"], bp["time_s"]))
    if var:
        lines.append("")
        lines.append("| model | tol_rel | ratess s | ratess 1 proc s | BRepMesh@tol s | BRepMesh parallel s "
                     "| ratess/BRepMesh | ratess 1 proc/BRepMesh | ratess/BRepMesh parallel |")
        lines.append("|" + "---|" * 9)
        for f, tr, ta, ta1, tb, tbp in var:
            lines.append(f"| {f} | {tr:g} | {ta:.3g} | {ta1:.3g} | {tb:.3g} | {tbp:.3g} | {ta / tb:.3g} "
                         f"| {ta1 / tb:.3g} | {ta / tbp:.3g} |")
        vm = [statistics.median([v[k] for v in var]) for k in range(2, 6)]
        r1 = statistics.median([v[2] / v[4] for v in var])
        r2 = statistics.median([v[3] / v[4] for v in var])
        r3 = statistics.median([v[2] / v[5] for v in var])
        lines.append("")
        lines.append(f"time variants (n={len(var)}): median ratess/BRepMesh@tol {r1:.3g}, ratess in one process/"
                     f"BRepMesh@tol {r2:.3g}, ratess/BRepMesh parallel {r3:.3g}; median seconds {vm[0]:.3g} / "
                     f"{vm[1]:.3g} / {vm[2]:.3g} / {vm[3]:.3g}")
    lines.append("")
    lines.append(f"median ratios (over the rows where both ran): time ratess/BRepMesh@tol {med['t_bm']:.3g} "
                 f"(n={len(ratios['t_bm'])}), time ratess/tuned {med['t_tu']:.3g} (n={len(ratios['t_tu'])}), "
                 f"triangles ratess/tuned {med['n_tu']:.3g} (n={len(ratios['n_tu'])})")
    return "\n".join(lines)


def plot(rows: list[dict], history: dict, png: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    models = sorted({r["file"] for r in rows if r.get("status") == "ok" and r.get("dev_over_tol") is not None})
    if not models:
        return
    n = len(models)
    cols = min(4, n)
    nrows = math.ceil(n / cols)
    fig, axes = plt.subplots(nrows, cols, figsize=(4.2 * cols, 3.6 * nrows), squeeze=False)
    style = {"ratess": ("o-", "C0"), "brepmesh": ("s--", "C1"), "brepmesh_tuned": ("^-", "C2")}
    for ax, mname in zip(axes.ravel(), models):
        for meth, (mk, col) in style.items():
            pts = sorted((max(r["m2b"], r["b2m"]), r["triangles"]) for r in rows
                         if r["file"] == mname and r["method"] == meth and r.get("status") == "ok"
                         and r.get("m2b") is not None and r.get("triangles"))
            if pts:
                ax.plot([p[0] for p in pts], [p[1] for p in pts], mk, color=col, label=meth, ms=5)
        hx, hy = [], []
        for key, hist in history.items():
            if key.rsplit("@", 1)[0] == mname:
                for h in hist:
                    dv = max(h["m2b"], h["b2m"])
                    if dv > 0 and h["triangles"] > 0:
                        hx.append(dv)
                        hy.append(h["triangles"])
        if hx:
            ax.plot(hx, hy, ".", color="C2", alpha=0.35, label="BRepMesh sweep (tuning steps)")
        for r in rows:
            if r["file"] == mname and r["method"] == "ratess" and r.get("tol"):
                ax.axvline(r["tol"], color="0.8", lw=0.8, zorder=0)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.yaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.set_title(mname, fontsize=9)
        ax.set_xlabel("verified deviation (max of both ways)", fontsize=8)
        ax.set_ylabel("triangles", fontsize=8)
        ax.tick_params(labelsize=7)
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    axes.ravel()[0].legend(fontsize=7)
    fig.suptitle("triangles vs verified deviation (grey lines: the tolerances asked)", fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--job":
        sys.exit(child_main(sys.argv[2:]))
    sys.exit(main())
