"""``ratess mesh IN [IN ...] -o OUT --tol T``: the conversion, as a thin command.

All the work is in :mod:`ratess.batch` (the per-file pipeline over :func:`ratess.api.convert`
and :func:`ratess.export.write_mesh`, and the isolated workers); this module only parses
arguments, shows progress and the summary, and chooses the exit code.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
from pathlib import Path

from ratess.errors import InvalidInputError

FORMATS = ("stl", "obj", "ply", "glb", "3mf")

EPILOG = """\
several inputs or a folder:
  With more than one input or any folder, -o names a folder (created); folders are
  searched recursively for *.step / *.stp (any case) and the relative paths are kept
  under it: OUT/<relative stem>.<format, default stl>.  Each file runs in its own worker
  process (--jobs at once); a crash, a timeout or memory exhaustion fails that file
  only.  A summary table ends the run on stderr; --summary writes it as JSON.

exit codes:
  0    all files ok (or skipped by --skip-existing)
  1    verification failed: --check measured a deviation above the tolerance
  2    bad input or failed conversion (including a crash of the worker on that file)
  3    a file hit --timeout or --max-memory
  130  interrupted (Ctrl-C); finished outputs are complete, no partial file is left
  A batch exits with the largest code among its files.
"""


def register(sub) -> None:
    p = sub.add_parser(
        "mesh",
        help="mesh STEP files within an absolute tolerance",
        description="Mesh STEP files into watertight triangle meshes whose deviation from the "
        "B-rep is certified to stay within the tolerance (both directions).",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("input", nargs="+", help="STEP files (AP203/AP214/AP242) and/or folders of them")
    p.add_argument("-o", "--output", required=True,
                   help="output mesh (.stl .obj .ply .glb .3mf), or a folder with several inputs or a folder")
    tol = p.add_mutually_exclusive_group(required=True)
    tol.add_argument("--tol", type=float, help="absolute tolerance in output units")
    tol.add_argument("--tol-rel", type=float, help="tolerance relative to the bounding-box diagonal")
    p.add_argument("--method", default="best",
                   help="surface step method: best (default), new-tw, new-t, new-w, new, cheng")
    p.add_argument("--units", default="mm", help="output length unit: mm (default), cm, m, in")
    p.add_argument("--codepage", help="decoding of raw non-ASCII bytes in the STEP's names "
                   "(UTF8, CP1251, CP1252, ...; default: UTF8 if the file is valid UTF-8, else CP1252)")
    p.add_argument("--format", choices=FORMATS,
                   help="output format (default: from the suffix; stl for a folder of outputs)")
    p.add_argument("--ascii", action="store_true", help="ASCII STL/PLY instead of binary")
    p.add_argument("--group", choices=("face", "solid"), default="face",
                   help="OBJ groups: one per face (default) or per solid")
    p.add_argument("--report", help="write a JSON report (per-face steps, triangles, problems); one input only")
    p.add_argument("--report-dir", help="write one JSON report per file: REPORT_DIR/<relative stem>.json")
    p.add_argument("--summary", help="write the batch summary as JSON (files, status, exit codes)")
    p.add_argument("--check", action="store_true",
                   help="measure the written mesh against the B-rep (OCC distances, both directions); "
                   "exit 1 if the deviation exceeds the tolerance")
    p.add_argument("--allow-partial", action="store_true",
                   help="write the mesh even when some faces failed (they are listed in the report)")
    p.add_argument("-j", "--jobs", type=int, default=None,
                   help="worker processes at once (default: the number of CPUs): the files of a "
                   "batch, or the meshing processes of a single file")
    p.add_argument("--timeout", type=float, default=None, help="fail a file after SECONDS (exit code 3)")
    p.add_argument("--max-memory", type=float, default=None, metavar="MB",
                   help="address-space limit of each worker in MB (RLIMIT_AS; it includes the ~0.8 GB "
                   "of loaded libraries); a file exceeding it fails with exit code 3")
    p.add_argument("--skip-existing", action="store_true",
                   help="skip files whose output exists (outputs are written atomically, so an "
                   "existing one is complete): resumes an interrupted batch")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run the files on a Dask cluster (dask.distributed scheduler address); the "
                   "workers must see the same paths")
    p.add_argument("--no-isolation", action="store_true",
                   help="convert a single input in this process (debugging; a crash in OCC then "
                   "ends ratess, and --timeout/--max-memory are not applied)")
    p.set_defaults(func=run)


def _options(args):
    from ratess.batch import Options

    if args.jobs is not None and args.jobs < 1:
        raise InvalidInputError(f"--jobs must be at least 1, got {args.jobs}")
    return Options(tol=args.tol, tol_rel=args.tol_rel, method=args.method, unit=args.units,
                   codepage=args.codepage, fmt=args.format, ascii=args.ascii, group=args.group,
                   check=args.check, allow_partial=args.allow_partial, timeout=args.timeout,
                   max_memory=args.max_memory)


def _show_progress(args) -> bool:
    return not getattr(args, "quiet", False) and sys.stderr.isatty()


def run(args: argparse.Namespace) -> int:
    import signal
    import threading

    from ratess.batch import is_batch

    opts = _options(args)
    # SIGTERM stops like Ctrl-C: workers killed, temporary files removed, exit code 130
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _raise_interrupt) if main_thread else None
    try:
        if is_batch(args.input):
            return run_batch(args, opts)
        return run_single(args, opts)
    finally:
        if main_thread:
            signal.signal(signal.SIGTERM, previous)


def _raise_interrupt(signum, frame):
    raise KeyboardInterrupt


def run_single(args, opts) -> int:
    from ratess.batch import EXIT_OK, Job, convert_file, run_isolated, run_local, summary_dict
    from ratess.export import atomic_write_text, resolve_output

    src = args.input[0]
    # refuse bad outputs before any work is done
    out = resolve_output(args.output, inputs=(src,))
    if args.report:
        report = resolve_output(args.report, inputs=(src, args.output))
    elif args.report_dir:
        folder = Path(args.report_dir)
        folder.mkdir(parents=True, exist_ok=True)
        report = resolve_output(folder / (Path(src).stem + ".json"), inputs=(src, args.output))
    else:
        report = None
    summary = resolve_output(args.summary, inputs=(src, args.output)) if args.summary else None
    job = Job(input=str(Path(src).absolute()), output=str(out), report=str(report) if report else None)
    if args.jobs is not None:  # one file: its meshing processes
        opts = dataclasses.replace(opts, workers=args.jobs)
    bar = _face_bar(args)
    try:
        if args.skip_existing and out.exists():
            res = run_local([job], opts, skip_existing=True)[0]
            res.notes.append(f"{out}: exists, skipped (--skip-existing)")
        elif args.no_isolation:
            res = convert_file(job, opts, progress=bar)
        else:
            res = run_isolated(job, opts, progress=bar)
    finally:
        if bar is not None:
            bar.close()
    if res.detail:  # an unexpected error: show where (a bug, not a user error)
        print(res.detail.rstrip(), file=sys.stderr)
    for note in res.notes:
        print(note, file=sys.stderr)
    if res.exit_code not in (EXIT_OK,) and res.message and res.status != "verify failed":
        msg = res.message
        if os.path.basename(src) not in msg:
            msg = f"{src}: {msg}"
        print(f"ratess: error: {msg}", file=sys.stderr)
    if summary is not None:
        atomic_write_text(summary, json.dumps(summary_dict([res]), indent=1, ensure_ascii=False) + "\n",
                          inputs=(src,))
    return res.exit_code


class _FaceBar:
    """tqdm bar over the faces of one file (created on the first progress call)."""

    def __init__(self, desc: str):
        self.desc = desc
        self.bar = None

    def __call__(self, done: int, total: int) -> None:
        from tqdm import tqdm

        if self.bar is None:
            tqdm.monitor_interval = 0  # no monitor thread: workers are forked from this process
            self.bar = tqdm(total=total, desc=self.desc, unit="face", file=sys.stderr, leave=False)
        self.bar.n = done
        self.bar.refresh()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _face_bar(args):
    return _FaceBar(os.path.basename(args.input[0])) if _show_progress(args) else None


def run_batch(args, opts) -> int:
    from ratess.batch import batch_exit_code, format_table, plan_jobs, run_dask, run_local, summary_dict
    from ratess.export import atomic_write_text

    if args.report:
        raise InvalidInputError("--report names one file: with several inputs or a folder use --report-dir")
    if args.no_isolation:
        raise InvalidInputError("--no-isolation takes a single input file")
    outp = Path(args.output)
    if not outp.exists() and outp.suffix.lower().lstrip(".") in FORMATS:
        folders = [i for i in args.input if Path(i).is_dir()]
        if len(args.input) == 1 and folders:
            raise InvalidInputError(f"{folders[0]}: is a folder: with a folder as input, -o names a folder, "
                                    f"not a mesh file ({outp})")
        raise InvalidInputError(f"with several inputs or a folder, -o names a folder, not a mesh file: {outp}")
    summary = Path(args.summary).resolve() if args.summary else None
    if summary is not None and not summary.parent.is_dir():
        raise InvalidInputError(f"the summary's folder {summary.parent} does not exist")
    jobs = plan_jobs(args.input, args.output, fmt=args.format or "stl", report_dir=args.report_dir)
    if summary is not None and any(Path(j.input) == summary for j in jobs):
        raise InvalidInputError(f"refusing to overwrite the input file {summary}")
    events = _BatchProgress(len(jobs), _show_progress(args))
    try:
        if args.scheduler:
            results = run_dask(jobs, opts, args.scheduler, skip_existing=args.skip_existing, on_event=events)
        else:
            results = run_local(jobs, opts, n_jobs=args.jobs, skip_existing=args.skip_existing, on_event=events)
    finally:
        events.close()
    roots = [str(Path(i).resolve()) for i in args.input if Path(i).is_dir()]
    root = roots[0] if len(roots) == 1 and len(args.input) == 1 else None
    print(format_table(results, check=args.check, root=root), file=sys.stderr)
    if summary is not None:
        atomic_write_text(summary, json.dumps(summary_dict(results), indent=1, ensure_ascii=False) + "\n")
    return batch_exit_code(results)


class _BatchProgress:
    """Files done/total (and the faces of the latest file) as a tqdm bar; notes on stderr."""

    def __init__(self, total: int, show: bool):
        self.bar = None
        if show:
            from tqdm import tqdm

            tqdm.monitor_interval = 0  # no monitor thread: workers are forked from this process
            self.bar = tqdm(total=total, unit="file", file=sys.stderr)

    def __call__(self, kind, job, payload) -> None:
        if self.bar is None:
            return
        if kind == "progress":
            self.bar.set_postfix_str(f"{os.path.basename(job.input)} {payload[0]}/{payload[1]} faces")
        elif kind == "done":
            self.bar.update(1)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
