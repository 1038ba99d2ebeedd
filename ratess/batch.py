"""Batch conversion: many STEP files, each converted in its own isolated worker process.

Pure Python orchestration; nothing here imports OCP at module level (the conversion
itself, :func:`convert_file`, imports the OCC layer lazily).

Pieces
------
- :func:`plan_jobs` turns inputs (files and folders) into :class:`Job` s: input path,
  output path, report path.  Folders are searched recursively for ``*.step`` / ``*.stp``
  (any case), sorted; the relative path under the folder is kept under the output folder.
- :func:`convert_file` is the whole per-file pipeline (read, mesh, write atomically,
  optional report and ``--check`` measurement) returning a :class:`FileResult`; it runs
  inside the worker process.
- :func:`run_isolated` runs one job in a child process and supervises it: a crash
  (segfault inside OCC), a hang past ``timeout``, or memory exhaustion (``max_memory``,
  enforced with ``RLIMIT_AS`` in the child) becomes a failed :class:`FileResult` with a
  reason instead of a dead caller.  :func:`run_local` runs many jobs that way, at most
  ``jobs`` at once.  :func:`run_dask` submits one task per file to a Dask cluster; each
  task runs :func:`run_isolated` itself, so a segfault kills a subprocess, not the Dask
  worker.

Isolation: how the child is made
--------------------------------
``launcher="fork"`` (the default for local runs) forks the caller after the OCC stack is
imported (:func:`preload`), so a child starts in milliseconds with everything loaded.
``launcher="server"`` (the default inside Dask workers, which are multi-threaded
processes where a ``fork`` is unsafe: another thread may hold a lock the child then
needs) asks a fork server, a single-threaded ``python -m ratess.batch --serve``
subprocess started once per process with the stack imported, to fork the worker.
``launcher="spawn"`` starts a fresh interpreter per file, which pays the imports (numpy,
scipy, OCP, trimesh: 1-4 s on the development machine) every time (environment variable
``RATESS_DASK_LAUNCHER=spawn`` selects it for Dask tasks).  The worker talks to its
supervisor through a pipe of JSON lines: ``{"progress": [done, total]}`` while faces are
meshed, then ``{"result": {...}}`` (and, from the fork server, ``{"exit": status}``).

Exit codes (per file, and a batch exits with the largest over its files):
0 ok (or skipped), 1 ``--check`` measured a deviation above the tolerance, 2 bad input
or failed conversion (including a crash of the worker on that file, and running out of
memory when no limit was set), 3 the file hit the timeout or the memory limit set,
130 interrupted.

Test hooks (inert unless their environment variable is set; each holds a
comma-separated list of input *file names*, matched against the input's base name):
``RATESS_TEST_HANG`` the worker sleeps (to test ``timeout``); ``RATESS_TEST_SEGFAULT``
the worker kills itself with SIGSEGV (a simulated OCC crash); ``RATESS_TEST_ALLOCATE``
the worker asks for far more memory than its limit (to test ``max_memory``);
``RATESS_TEST_KILL_WORKER`` the Dask task kills its own Dask worker process with
``os._exit`` (to test a worker dying mid-batch).
"""
from __future__ import annotations

import json
import logging
import math
import os
import select
import signal
import subprocess
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

from .errors import InvalidInputError, RatessError

log = logging.getLogger(__name__)

__all__ = [
    "EXIT_OK", "EXIT_VERIFY_FAILED", "EXIT_FAILED", "EXIT_LIMIT", "EXIT_INTERRUPTED",
    "Options", "Job", "FileResult", "find_step_files", "plan_jobs", "convert_file",
    "run_isolated", "run_local", "run_dask", "batch_exit_code", "summary_dict", "format_table",
    "preload",
]

EXIT_OK = 0
EXIT_VERIFY_FAILED = 1
EXIT_FAILED = 2
EXIT_LIMIT = 3
EXIT_INTERRUPTED = 130

STEP_SUFFIXES = (".step", ".stp")
SUMMARY_KEYS = ("input", "output", "status", "exit_code", "message", "faces", "triangles",
                "seconds", "bound", "deviation")
_PROGRESS_INTERVAL = 0.1  # seconds between two progress messages of one child
_CHILD_OOM_STATUS = 86  # exit status of a worker out of memory before it could report
_SERVER_LOST_STATUS = 1000  # no status: the fork server died (not a process status)


@dataclass
class Options:
    """Conversion options of every file of a batch (picklable, JSON-able).

    ``tol`` / ``tol_rel``: exactly one; ``fmt``: output format or None (from the output
    suffix); ``group``: OBJ groups "face" or "solid"; ``check``: measure the written
    mesh; ``allow_partial``: write even when faces failed.  ``timeout`` (seconds) and
    ``max_memory`` (MB, the worker's whole address space, ``RLIMIT_AS``) limit each file's
    worker; None is no limit."""

    tol: float | None = None
    tol_rel: float | None = None
    method: str = "best"
    unit: str = "mm"
    codepage: str | None = None
    fmt: str | None = None
    ascii: bool = False
    group: str = "face"
    check: bool = False
    allow_partial: bool = False
    timeout: float | None = None
    max_memory: float | None = None
    workers: int | None = None  # processes per file for the meshing (None: every core)

    def __post_init__(self):
        # the checks every file would fail, made once before any worker starts
        from .meshing import SURFACE_METHODS

        if (self.tol is None) == (self.tol_rel is None):
            raise InvalidInputError("give exactly one of an absolute tolerance (tol) or a relative one (tol_rel)")
        for name in ("tol", "tol_rel"):
            v = getattr(self, name)
            if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InvalidInputError(f"{name} must be a positive finite number, got {v!r}")
        if self.method not in SURFACE_METHODS:
            raise InvalidInputError(f"unknown method {self.method!r}; choose one of {', '.join(SURFACE_METHODS)}")
        w = self.workers
        if w is not None and (isinstance(w, bool) or not isinstance(w, int) or w < 1):
            raise InvalidInputError(f"workers must be a positive integer, got {w!r}")
        for name in ("timeout", "max_memory"):
            v = getattr(self, name)
            if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InvalidInputError(f"{name} must be a positive number, got {v!r}")


@dataclass
class Job:
    """One file of a batch: the STEP ``input``, the mesh ``output`` and the JSON
    ``report`` (or None) to write, all absolute path strings."""

    input: str
    output: str
    report: str | None = None


@dataclass
class FileResult:
    """What became of one :class:`Job`.  ``status``: "ok", "verify failed", "failed",
    "crashed", "timeout", "out of memory", "skipped", "interrupted" or "worker died";
    ``exit_code`` as in the module docstring; ``message``: one line (empty when ok);
    ``faces`` / ``triangles``: of the model / written; ``seconds``: wall time; ``bound``:
    the certified deviation bound; ``deviation``: the measured two-sided deviation
    (``check`` only).  ``notes``: remarks for the user (not in the summary JSON);
    ``detail``: a traceback for an unexpected error."""

    input: str
    output: str
    status: str
    exit_code: int
    message: str = ""
    faces: int | None = None
    triangles: int | None = None
    seconds: float | None = None
    bound: float | None = None
    deviation: float | None = None
    tol: float | None = None
    notes: list[str] = field(default_factory=list)
    detail: str = ""

    def to_summary(self) -> dict:
        """The summary JSON entry: exactly :data:`SUMMARY_KEYS`."""
        d = asdict(self)
        return {k: d[k] for k in SUMMARY_KEYS}

    @classmethod
    def failed(cls, job: Job, status: str, code: int, message: str, **kw) -> FileResult:
        return cls(input=job.input, output=job.output, status=status, exit_code=code, message=message, **kw)


# --------------------------------------------------------------------------- planning


def find_step_files(folder: Path) -> list[Path]:
    """Every ``*.step`` / ``*.stp`` file (suffix in any case) under ``folder``,
    recursively, sorted by their path relative to ``folder``."""
    found = [p for p in folder.rglob("*") if p.suffix.lower() in STEP_SUFFIXES and p.is_file()]
    return sorted(found, key=lambda p: p.relative_to(folder).as_posix())


def is_batch(inputs: Sequence) -> bool:
    """A batch: more than one input, or any folder."""
    return len(inputs) != 1 or Path(os.fspath(inputs[0])).is_dir()


def plan_jobs(inputs: Sequence, output, *, fmt: str = "stl", report_dir=None) -> list[Job]:
    """The jobs of a batch: every input file, and every STEP file under every input
    folder, with its output ``output/<relative stem>.<fmt>`` and report
    ``report_dir/<relative stem>.json`` (when ``report_dir``).

    Relative stem: a folder's files keep their path relative to the folder (prefixed
    with the folder's name when several folders are given); a file given by itself is
    just its name.  Outputs that would still collide (``a.step`` and ``a.stp``, or two
    ``part.step`` from different places; compared case-insensitively, for
    case-insensitive file systems) keep their STEP suffix in the name (``a.step.stl``),
    and then a ``-2``, ``-3``... in input order.  A file reached twice is converted
    once.  Creates the output (and report) folders.  Raises :class:`InvalidInputError`
    when an input does not exist, no STEP file is found, or ``output`` is a file."""
    if not inputs:
        raise InvalidInputError("no input given")
    out_root = Path(os.fspath(output)).resolve()
    rep_root = Path(os.fspath(report_dir)).resolve() if report_dir is not None else None
    folders = [Path(os.fspath(i)) for i in inputs if Path(os.fspath(i)).is_dir()]
    seen: set[Path] = set()
    items: list[tuple[Path, Path]] = []  # (input, relative path without suffix change)
    for raw in inputs:
        p = Path(os.fspath(raw))
        if p.is_dir():
            files = find_step_files(p)
            if not files:
                log.warning("no .step/.stp file under %s", p)
            prefix = Path(p.resolve().name) if len(folders) > 1 else Path()
            for f in files:
                items.append((f, prefix / f.relative_to(p)))
        elif p.exists():
            items.append((p, Path(p.name)))
        else:
            raise InvalidInputError(f"no such file or folder: {p}")
    unique: list[tuple[Path, Path]] = []
    for f, rel in items:
        key = f.resolve()
        if key in seen:
            continue
        seen.add(key)
        unique.append((f, rel))
    if not unique:
        raise InvalidInputError("no .step or .stp file found in the inputs")
    stems = [rel.with_suffix("") for _, rel in unique]
    counts: dict[str, int] = {}
    for s in stems:
        counts[s.as_posix().lower()] = counts.get(s.as_posix().lower(), 0) + 1
    names = [s if counts[s.as_posix().lower()] == 1 else rel for s, (_, rel) in zip(stems, unique)]
    taken: set[str] = set()
    final: list[Path] = []
    for n in names:
        cand, k = n, 1
        while cand.as_posix().lower() in taken:
            k += 1
            cand = n.with_name(f"{n.name}-{k}")
        taken.add(cand.as_posix().lower())
        final.append(cand)
    if out_root.exists() and not out_root.is_dir():
        raise InvalidInputError(f"the output {out_root} is a file; with several inputs or a folder, -o names a folder")
    jobs = []
    for (f, _), rel in zip(unique, final):
        out = out_root / f"{rel.as_posix()}.{fmt}"
        rep = rep_root / f"{rel.as_posix()}.json" if rep_root is not None else None
        jobs.append(Job(input=str(f.resolve()), output=str(out), report=str(rep) if rep else None))
    for j in jobs:
        Path(j.output).parent.mkdir(parents=True, exist_ok=True)
        if j.report:
            Path(j.report).parent.mkdir(parents=True, exist_ok=True)
    return jobs


# --------------------------------------------------------------------------- one file


def preload(check: bool = False) -> None:
    """Import the conversion stack (OCP included) so that forked workers start with it."""
    from . import api, export  # noqa: F401
    from .occ import read, topology  # noqa: F401

    if check:
        from . import verify  # noqa: F401


def _hooked(var: str, path: str) -> bool:
    """Test hook check: is ``path``'s base name listed in the environment variable?"""
    names = os.environ.get(var)
    return bool(names) and os.path.basename(path) in names.split(",")


def _run_test_hooks(job: Job) -> None:
    """TEST HOOKS (inert unless the variables are set, see the module docstring)."""
    if _hooked("RATESS_TEST_HANG", job.input):
        time.sleep(3600)
    if _hooked("RATESS_TEST_SEGFAULT", job.input):
        os.kill(os.getpid(), signal.SIGSEGV)
    if _hooked("RATESS_TEST_ALLOCATE", job.input):
        import resource

        import numpy as np

        soft, _ = resource.getrlimit(resource.RLIMIT_AS)
        # np.empty maps without touching pages: fails at once under RLIMIT_AS, and a
        # petabyte fails under the kernel's overcommit check when no limit is set
        _ = np.empty(2 * soft if soft != resource.RLIM_INFINITY else 1 << 50, dtype=np.uint8)


def convert_file(job: Job, opts: Options, progress: Callable[[int, int], None] | None = None) -> FileResult:
    """The whole pipeline for one file (read, mesh, write the output atomically, the
    report, the ``check`` measurement).  User errors (:class:`RatessError`) become a
    failed result with exit code 2; ``MemoryError`` and unexpected exceptions are left
    to the caller (:func:`_child_main` maps them)."""
    t0 = time.perf_counter()
    try:
        res = _convert_file(job, opts, progress)
    except RatessError as exc:
        res = FileResult.failed(job, "failed", EXIT_FAILED, _one_line(str(exc) or type(exc).__name__))
    res.seconds = time.perf_counter() - t0
    return res


def _convert_file(job: Job, opts: Options, progress) -> FileResult:
    from .api import convert
    from .errors import ConversionError
    from .export import atomic_write_text, collapse_float32_collisions, detect_format, resolve_output, write_mesh

    _run_test_hooks(job)
    out = resolve_output(job.output, inputs=(job.input,))
    report_path = resolve_output(job.report, inputs=(job.input, job.output)) if job.report else None
    fmt = detect_format(out, opts.fmt)
    conv = convert(job.input, opts.tol, tol_rel=opts.tol_rel, method=opts.method, unit=opts.unit,
                   allow_partial=True, codepage=opts.codepage, progress=progress, workers=opts.workers)
    res = conv.result
    report = res.to_dict()
    if report_path is not None:
        atomic_write_text(report_path, json.dumps(report, indent=1, ensure_ascii=False) + "\n", inputs=(job.input,))
    if res.problems and not opts.allow_partial:
        first = res.problems[0]
        more = f" (and {len(res.problems) - 1} more; see --report)" if len(res.problems) > 1 else ""
        raise ConversionError(f"{job.input}: {first}{more}")
    vertices, triangles, normals, tface = res.combined()
    if len(triangles) == 0:
        raise ConversionError(f"{job.input}: no triangles were produced")
    notes = []
    colors, colored = face_colors(conv, tface)
    if fmt == "glb" or (fmt == "stl" and not opts.ascii):
        # float32 formats: identify vertices a reader would merge, before it does
        kept_before = len(triangles)
        vertices, triangles, merged, kept = collapse_float32_collisions(vertices, triangles, groups=res.vertex_body(),
                                                                      with_kept=True)
        if merged:
            tface = tface[kept]
            if colors is not None:
                colors, colored = colors[kept], colored[kept]
            notes.append(f"note: {merged} vertices closer than float32 resolution identified before writing "
                         f"{fmt.upper()} ({kept_before - len(triangles)} collapsed triangles dropped)")
    groups = obj_groups(conv, tface, opts.group) if fmt == "obj" else None
    write_mesh(out, vertices, triangles, normals=normals, groups=groups, colors=colors, colored=colored,
               fmt=fmt, ascii=opts.ascii, inputs=(job.input,))
    result = FileResult(input=job.input, output=str(out), status="ok", exit_code=EXIT_OK,
                        faces=len(conv.model.faces), triangles=int(len(triangles)),
                        bound=_finite_or_none(res.bound), tol=float(res.tol), notes=notes)
    side = f" (+ {out.with_suffix('.mtl').name}: colours)" if fmt == "obj" and colors is not None else ""
    placed = f" ({len(res.copies)} placed copies of parts meshed once)" if res.copies else ""
    notes.append(f"{out}{side}: {len(triangles)} triangles, {len(res.bodies)} bodies{placed}, certified deviation <= "
                 f"{res.bound:.4g} {res.unit} (tol {res.tol:.4g})")
    if not opts.check:
        return result
    from .verify import measure

    dev = measure(conv.extraction.original_faces, vertices, triangles, tol=res.tol)
    report["check"] = dev.to_dict()
    if report_path is not None:
        atomic_write_text(report_path, json.dumps(report, indent=1, ensure_ascii=False) + "\n", inputs=(job.input,))
    ok = dev.mesh_to_brep_max <= res.tol and dev.brep_to_mesh_max <= res.tol
    result.deviation = float(max(dev.mesh_to_brep_max, dev.brep_to_mesh_max))
    notes.append(f"check: mesh->B-rep max {dev.mesh_to_brep_max:.4g}, B-rep->mesh max {dev.brep_to_mesh_max:.4g} "
                 f"({'within' if ok else 'EXCEEDS'} tol {res.tol:.4g})")
    if not ok:
        result.status, result.exit_code = "verify failed", EXIT_VERIFY_FAILED
        result.message = f"measured deviation {result.deviation:.4g} exceeds tol {res.tol:.4g}"
    return result


def _one_line(text: str) -> str:
    return " ".join(text.splitlines()).strip()


def _finite_or_none(x) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def face_colors(conv, tface):
    """Per-triangle colours ``(F, 3)`` linear RGB and ``colored (F,)`` bool: the face's
    colour, else its body's, else none; ``(None, None)`` when no triangle has a colour."""
    import numpy as np

    model = conv.model
    body_color = {}
    for b in model.bodies:
        for f in b.faces:
            body_color.setdefault(f, b.color)
    table = np.zeros((len(model.faces), 3))
    has = np.zeros(len(model.faces), dtype=bool)
    for face in model.faces:
        c = face.color if face.color is not None else body_color.get(face.index)
        if c is not None:
            table[face.index] = c
            has[face.index] = True
    if not has[tface].any():
        return None, None
    return table[tface], has[tface]


def obj_groups(conv, tface, mode: str):
    """OBJ groups: per face (named by the face name, else body name + face number) or per
    solid (body names)."""
    import numpy as np

    model = conv.model
    if mode == "solid":
        groups = []
        off = 0
        for b in conv.result.bodies:
            n = len(b.triangles)
            groups.append((b.name or f"body{b.index}", np.arange(off, off + n)))
            off += n
        return groups
    body_of_face = {}
    for b in model.bodies:
        for f in b.faces:
            body_of_face[f] = b
    groups = []
    order = np.argsort(tface, kind="stable")
    uniq, starts = np.unique(tface[order], return_index=True)
    ends = list(starts[1:]) + [len(order)]
    for f, s, e in zip(uniq, starts, ends):
        face = model.faces[int(f)]
        b = body_of_face.get(int(f))
        base = face.name or (f"{b.name}_face{int(f)}" if b is not None and b.name else f"face{int(f)}")
        groups.append((base, np.sort(order[s:e])))
    return groups


# --------------------------------------------------------------------------- the child side


def _out_of_memory(job: Job, opts: Options, prefix: str = "") -> FileResult:
    """Exit code 3 when the file hit the ``max_memory`` the user set; without a limit the
    machine ran out, which is a failed conversion (2) like any other."""
    if opts.max_memory is not None:
        return FileResult.failed(job, "out of memory", EXIT_LIMIT, f"{prefix}out of memory (limit {opts.max_memory:g} MB)")
    return FileResult.failed(job, "out of memory", EXIT_FAILED, f"{prefix}out of memory")


def _is_out_of_memory(exc: BaseException) -> bool:
    if isinstance(exc, MemoryError):
        return True
    text = f"{type(exc).__name__} {exc}"
    return "OutOfMemory" in text or "bad_alloc" in text


def _child_main(job: Job, opts: Options, fd: int) -> None:
    """Body of a worker process: limits, the conversion, one JSON line per message on
    ``fd``.  Never returns normally in a forked child (the caller ``os._exit`` s)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the supervisor decides about Ctrl-C
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _die_with_parent()
    import faulthandler

    if faulthandler.is_enabled() and not log.isEnabledFor(logging.DEBUG):
        faulthandler.disable()  # a crash is reported in one line; -vv keeps the C-level traceback
    if opts.max_memory is not None:
        import resource

        limit = int(opts.max_memory * 1024 * 1024)
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    out = os.fdopen(fd, "w", encoding="utf-8", closefd=True)
    last = [0.0]

    def send(msg: dict) -> None:
        out.write(json.dumps(msg) + "\n")
        out.flush()

    def progress(done: int, total: int) -> None:
        now = time.monotonic()
        if done >= total or now - last[0] >= _PROGRESS_INTERVAL:
            last[0] = now
            send({"progress": [int(done), int(total)]})

    try:
        res = convert_file(job, opts, progress)
    except BaseException as exc:  # noqa: BLE001 - everything becomes a per-file result
        if _is_out_of_memory(exc):
            res = _out_of_memory(job, opts)
        else:
            res = FileResult.failed(job, "failed", EXIT_FAILED,
                                    _one_line(f"{os.path.basename(job.input)}: internal error: "
                                              f"{type(exc).__name__}: {exc}"),
                                    detail=traceback.format_exc())
    try:
        send({"result": asdict(res)})
        out.close()
    except MemoryError:
        os._exit(_CHILD_OOM_STATUS)  # not even the result fits: the supervisor maps this status


def _die_with_parent() -> None:
    """Linux: the kernel kills this worker when its supervisor dies (prctl
    PR_SET_PDEATHSIG), so no orphan keeps converting after ``ratess`` was killed."""
    if not sys.platform.startswith("linux"):
        return
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):
        pass


def _child_entry() -> int:
    """``python -m ratess.batch FD`` (the spawn launcher): job and options as one JSON
    object on stdin, messages on file descriptor FD; ``--serve FD``: the fork server."""
    if sys.argv[1] == "--serve":
        return _serve(int(sys.argv[2]))
    fd = int(sys.argv[1])
    spec = json.loads(sys.stdin.read())
    _child_main(Job(**spec["job"]), Options(**spec["options"]), fd)
    return 0


def _serve(ctrl_fd: int) -> int:
    """``python -m ratess.batch --serve FD``: a single-threaded fork server.  It imports
    the conversion stack once, then for every request on the SOCK_SEQPACKET socket FD (a
    JSON packet ``{"job", "options"}`` carrying the write end of a message pipe) forks a
    worker that runs :func:`_child_main` on that pipe, replies ``{"pid": N}``, and once
    the worker is reaped writes ``{"exit": status}`` on the pipe and closes it.  It exits
    (killing its workers) when the socket closes, i.e. when its Dask worker is gone."""
    import socket

    preload(check=True)
    sock = socket.socket(fileno=ctrl_fd)
    wake_r, wake_w = os.pipe()
    os.set_blocking(wake_w, False)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGCHLD, lambda *a: None)
    signal.set_wakeup_fd(wake_w)
    pipes: dict[int, int] = {}  # worker pid -> our copy of its pipe's write end
    while True:
        try:
            ready, _, _ = select.select([sock, wake_r], [], [], 1.0)
        except InterruptedError:
            ready = []
        if wake_r in ready:
            os.read(wake_r, 4096)
        while pipes:  # reap
            try:
                pid, status = os.waitpid(-1, os.WNOHANG)
            except ChildProcessError:
                break
            if pid == 0:
                break
            fd = pipes.pop(pid, None)
            if fd is not None:
                try:
                    os.write(fd, (json.dumps({"exit": os.waitstatus_to_exitcode(status)}) + "\n").encode())
                except OSError:
                    pass
                os.close(fd)
        if sock not in ready:
            continue
        msg, fds, _, _ = socket.recv_fds(sock, 1 << 20, 1)
        if not msg:  # our Dask worker is gone
            for pid in pipes:
                try:
                    os.kill(pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
            return 0
        spec = json.loads(msg)
        pid = os.fork()
        if pid == 0:
            code = 0
            try:
                signal.set_wakeup_fd(-1)
                signal.signal(signal.SIGCHLD, signal.SIG_DFL)
                sock.close()
                os.close(wake_r)
                os.close(wake_w)
                for other in pipes.values():
                    os.close(other)
                _child_main(Job(**spec["job"]), Options(**spec["options"]), fds[0])
            except BaseException:  # noqa: BLE001
                code = 70
            finally:
                os._exit(code)
        pipes[pid] = fds[0]
        sock.send(json.dumps({"pid": pid}).encode())


class _ForkServerClient:
    """The connection of a (multi-threaded) process to its fork server."""

    def __init__(self):
        import socket

        a, b = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        self.proc = subprocess.Popen([sys.executable, "-m", "ratess.batch", "--serve", str(b.fileno())],
                                     pass_fds=(b.fileno(),), start_new_session=True)
        b.close()
        self.sock = a
        self.lock = threading.Lock()

    def alive(self) -> bool:
        return self.proc.poll() is None

    def launch(self, job: Job, opts: Options) -> tuple[int, int]:
        """Fork a worker for ``job``: its pid and the read end of its message pipe."""
        import socket

        r, w = os.pipe()
        try:
            spec = json.dumps({"job": asdict(job), "options": asdict(opts)}).encode()
            with self.lock:
                socket.send_fds(self.sock, [spec], [w])
                reply = self.sock.recv(4096)
        except BaseException:
            os.close(r)
            raise
        finally:
            os.close(w)
        if not reply:
            os.close(r)
            raise RatessError("the ratess fork server died")
        return int(json.loads(reply)["pid"]), r


_SERVER: _ForkServerClient | None = None
_SERVER_LOCK = threading.Lock()


def stop_fork_server() -> None:
    """Stop this process's fork server, if any (the next use starts a new one, with the
    environment of that moment)."""
    global _SERVER
    with _SERVER_LOCK:
        if _SERVER is not None:
            _SERVER.sock.close()
            try:
                _SERVER.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                _SERVER.proc.kill()
                _SERVER.proc.wait()
            _SERVER = None


def _fork_server() -> _ForkServerClient:
    """This process's fork server, started on first use (and again if it died)."""
    global _SERVER
    with _SERVER_LOCK:
        if _SERVER is None or not _SERVER.alive():
            _SERVER = _ForkServerClient()
        return _SERVER


# --------------------------------------------------------------------------- the supervisor side


class _Child:
    """A running worker: its pid, the read end of its pipe, and what it said so far."""

    def __init__(self, job: Job, opts: Options, launcher: str):
        self.job = job
        self.buf = b""
        self.result: dict | None = None
        self.progress: tuple[int, int] | None = None
        self.killed_by_us: str | None = None  # "timeout" / "interrupt"
        self.proc: subprocess.Popen | None = None
        self.exit_status: int | None = None  # sent by the fork server, which reaps its children
        self.via_server = launcher == "server"
        if launcher == "server":
            self.pid, self.fd = _fork_server().launch(job, opts)  # the server's start is not counted
            self._clock(opts)
            return
        self._clock(opts)
        if launcher not in ("fork", "spawn"):
            raise InvalidInputError(f"unknown launcher {launcher!r}")
        r, w = os.pipe()
        if launcher == "fork":
            for s in (sys.stdout, sys.stderr):
                try:
                    s.flush()
                except (OSError, ValueError):
                    pass
            pid = os.fork()
            if pid == 0:  # the child
                code = 0
                try:
                    os.close(r)
                    _child_main(job, opts, w)
                except BaseException:  # noqa: BLE001
                    code = 70
                finally:
                    os._exit(code)
            self.pid = pid
        else:
            spec = json.dumps({"job": asdict(job), "options": asdict(opts)})
            self.proc = subprocess.Popen([sys.executable, "-m", "ratess.batch", str(w)], stdin=subprocess.PIPE,
                                         pass_fds=(w,), start_new_session=True)
            self.pid = self.proc.pid
            try:
                self.proc.stdin.write(spec.encode())
                self.proc.stdin.close()
            except BrokenPipeError:
                pass
        os.close(w)
        self.fd = r

    def _clock(self, opts: Options) -> None:
        self.start = time.monotonic()
        self.deadline = self.start + opts.timeout if opts.timeout is not None else math.inf

    def feed(self) -> bool:
        """Read what is available; return False at end of file."""
        chunk = os.read(self.fd, 1 << 16)
        if not chunk:
            return False
        self.buf += chunk
        *lines, self.buf = self.buf.split(b"\n")
        for line in lines:
            try:
                msg = json.loads(line)
            except ValueError:
                continue
            if "progress" in msg:
                self.progress = tuple(msg["progress"])
            elif "result" in msg:
                self.result = msg["result"]
            elif "exit" in msg:
                self.exit_status = int(msg["exit"])
        return True

    def kill(self, why: str) -> None:
        self.killed_by_us = why
        try:
            os.kill(self.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass

    def reap(self) -> int:
        """Wait for the process; return its status as a Popen returncode (-N: signal N)."""
        if self.via_server:  # the status comes last on the pipe, then end of file
            while self.feed():
                pass
            os.close(self.fd)
            return self.exit_status if self.exit_status is not None else _SERVER_LOST_STATUS
        os.close(self.fd)
        if self.proc is not None:
            return self.proc.wait()
        _, status = os.waitpid(self.pid, 0)
        return os.waitstatus_to_exitcode(status)

    def outcome(self, opts: Options, rc: int) -> FileResult:
        job = self.job
        seconds = time.monotonic() - self.start
        if self.result is not None:  # it finished (maybe just before it was killed)
            res = FileResult(**self.result)
        elif self.killed_by_us == "timeout":
            res = FileResult.failed(job, "timeout", EXIT_LIMIT, f"timed out after {opts.timeout:g} s")
        elif self.killed_by_us == "interrupt":
            res = FileResult.failed(job, "interrupted", EXIT_INTERRUPTED, "interrupted")
        elif rc == _CHILD_OOM_STATUS:
            res = _out_of_memory(job, opts)
        elif rc == _SERVER_LOST_STATUS:
            res = FileResult.failed(job, "crashed", EXIT_FAILED, "crashed (its fork server died)")
        elif rc < 0 and -rc == signal.SIGKILL:
            res = _out_of_memory(job, opts, "killed (signal 9): ")
        elif rc < 0:
            res = FileResult.failed(job, "crashed", EXIT_FAILED, f"crashed (signal {-rc})")
        else:
            res = FileResult.failed(job, "crashed", EXIT_FAILED, f"worker exited with status {rc} and no result")
        if res.exit_code not in (EXIT_OK, EXIT_VERIFY_FAILED) or self.result is None:
            _remove_partial(job)
        res.seconds = seconds
        return res


def _remove_partial(job: Job) -> None:
    """Remove the temporary files a killed worker may have left beside its outputs (the
    atomic writer names them ``.<name>.<random>.tmp``)."""
    for target in (job.output, job.report):
        if not target:
            continue
        folder, name = os.path.split(target)
        try:
            entries = os.listdir(folder or ".")
        except OSError:
            continue
        for e in entries:
            if e.startswith(f".{name}.") and e.endswith(".tmp"):
                try:
                    os.unlink(os.path.join(folder, e))
                except OSError:
                    pass


Event = Callable[[str, Job, object], None]
"""``on_event(kind, job, payload)``: kind "start" (payload None), "progress" (payload
``(faces_done, faces_total)``) or "done" (payload the :class:`FileResult`)."""


def _size(path: str) -> int:
    try:
        return os.path.getsize(path)
    except OSError:
        return 0


def _skip(job: Job) -> FileResult:
    return FileResult(input=job.input, output=job.output, status="skipped", exit_code=EXIT_OK,
                      message="output exists", seconds=0.0)


def run_local(jobs: Sequence[Job], opts: Options, *, n_jobs: int | None = None, skip_existing: bool = False,
              launcher: str = "fork", on_event: Event | None = None) -> list[FileResult]:
    """Run ``jobs``, each in its own worker process, at most ``n_jobs`` at once (default
    ``os.cpu_count()``), biggest files first; return their results in the order of
    ``jobs``.  A worker that
    crashes, hangs past ``opts.timeout`` or exhausts ``opts.max_memory`` fails its file
    only.  On KeyboardInterrupt the running workers are killed, their temporary files
    removed, and every unfinished file is reported "interrupted" (exit code 130): the
    results are returned, not the exception.  ``launcher``: "fork" (fork this process,
    after :func:`preload`), "server" (ask this process's fork server) or "spawn" (a fresh
    interpreter per file), see the module docstring.  ``on_event``: see :data:`Event`."""
    n_jobs = n_jobs or os.cpu_count() or 1
    if n_jobs < 1:
        raise InvalidInputError(f"jobs must be at least 1, got {n_jobs}")
    results: list[FileResult | None] = [None] * len(jobs)
    todo = []
    for i, job in enumerate(jobs):
        if skip_existing and os.path.exists(job.output):
            results[i] = _skip(job)
            if on_event:
                on_event("done", job, results[i])
        else:
            todo.append(i)
    todo.sort(key=lambda i: -_size(jobs[i].input))  # biggest first: a shorter tail with several workers
    if opts.workers is None:
        # the cores are shared out between the files converted at once
        from .parallel import available_workers

        opts = replace(opts, workers=max(1, available_workers() // max(1, min(n_jobs, len(todo)))))
    if todo and launcher == "fork":
        preload(opts.check)
    emit = on_event or (lambda *a: None)
    running: dict[int, tuple[int, _Child]] = {}  # fd -> (job index, child)
    pos = 0
    try:
        while pos < len(todo) or running:
            while pos < len(todo) and len(running) < n_jobs:
                i = todo[pos]
                pos += 1
                child = _Child(jobs[i], opts, launcher)
                running[child.fd] = (i, child)
                log.info("started %s (pid %d)", jobs[i].input, child.pid)
                emit("start", jobs[i], None)
            now = time.monotonic()
            wait = min(c.deadline for _, c in running.values()) - now
            ready, _, _ = select.select(list(running), [], [], max(0.0, min(wait, 3600.0)))
            finished = []
            for fd in ready:
                i, child = running[fd]
                before = child.progress
                if not child.feed():
                    finished.append(fd)
                elif child.progress != before and child.progress is not None:
                    emit("progress", jobs[i], child.progress)
            now = time.monotonic()
            for fd, (i, child) in running.items():
                if fd not in finished and now >= child.deadline:
                    log.info("timeout: killing %s (pid %d)", jobs[i].input, child.pid)
                    child.kill("timeout")
                    while child.feed():
                        pass
                    finished.append(fd)
            for fd in finished:
                i, child = running.pop(fd)
                rc = child.reap()
                results[i] = child.outcome(opts, rc)
                log.info("%s: %s (%s)", jobs[i].input, results[i].status, results[i].message or "-")
                for note in results[i].notes:
                    log.debug("%s", note)
                if results[i].detail:
                    log.debug("%s: %s", jobs[i].input, results[i].detail)
                emit("done", jobs[i], results[i])
    except KeyboardInterrupt:
        log.info("interrupted: killing %d workers", len(running))
        for _, child in running.values():
            child.kill("interrupt")
        for _, (i, child) in list(running.items()):
            try:
                while child.feed():  # a result sent before the kill still counts
                    pass
            except OSError:
                pass
            rc = child.reap()
            results[i] = child.outcome(opts, rc)
        running.clear()
        for i, job in enumerate(jobs):
            if results[i] is None:
                results[i] = FileResult.failed(job, "interrupted", EXIT_INTERRUPTED, "interrupted")
    finally:  # an unexpected error here: leave no worker behind
        for _, child in running.values():
            child.kill("interrupt")
            try:
                child.reap()
            except OSError:
                pass
            _remove_partial(child.job)
    return [r for r in results if r is not None]


def run_isolated(job: Job, opts: Options, *, launcher: str = "fork",
                 progress: Callable[[int, int], None] | None = None) -> FileResult:
    """One job in one isolated worker process (see :func:`run_local`)."""
    def on_event(kind, _job, payload):
        if kind == "progress" and progress is not None:
            progress(*payload)

    return run_local([job], opts, n_jobs=1, launcher=launcher, on_event=on_event)[0]


# --------------------------------------------------------------------------- Dask


def _dask_task(job: dict, opts: dict) -> dict:
    """One file as a Dask task: the conversion in a worker forked by this Dask worker's
    fork server (a Dask worker is multi-threaded, so it is not forked itself), the
    result as a plain dict."""
    j = Job(**job)
    if _hooked("RATESS_TEST_KILL_WORKER", j.input):  # TEST HOOK: the Dask worker dies
        os._exit(1)
    return asdict(run_isolated(j, Options(**opts), launcher=os.environ.get("RATESS_DASK_LAUNCHER", "server")))


def run_dask(jobs: Sequence[Job], opts: Options, scheduler: str | object, *, skip_existing: bool = False,
             on_event: Event | None = None) -> list[FileResult]:
    """Run ``jobs`` on a Dask cluster (``scheduler``: an address, or a
    ``distributed.Client``), one task per file; each task runs the conversion in an
    isolated subprocess on its worker, so the workers must see the same paths (a shared
    file system).  A task whose worker dies is retried by the scheduler up to its
    ``distributed.scheduler.allowed-failures`` (default 3) and then reported "worker
    died" (exit code 2).  Results in the order of ``jobs``."""
    try:
        from distributed import Client, as_completed
    except ImportError:  # pragma: no cover - depends on the installation
        raise InvalidInputError("--scheduler needs dask.distributed: pip install 'ratess[dask]'") from None
    emit = on_event or (lambda *a: None)
    results: list[FileResult | None] = [None] * len(jobs)
    own = not isinstance(scheduler, Client)
    client = Client(scheduler) if own else scheduler
    futures = {}
    # a Dask worker runs several tasks at once: one process per file
    per_file = replace(opts, workers=1) if opts.workers is None else opts
    try:
        for i in sorted(range(len(jobs)), key=lambda i: -_size(jobs[i].input)):  # biggest first
            job = jobs[i]
            if skip_existing and os.path.exists(job.output):
                results[i] = _skip(job)
                emit("done", job, results[i])
                continue
            fut = client.submit(_dask_task, asdict(job), asdict(per_file), pure=False, key=f"ratess-{i}-{os.getpid()}-{time.time_ns()}")
            futures[fut] = i
            emit("start", job, None)
        t0 = {f: time.monotonic() for f in futures}
        try:
            for fut in as_completed(list(futures)):
                i = futures[fut]
                job = jobs[i]
                try:
                    res = FileResult(**fut.result())
                except Exception as exc:  # noqa: BLE001 - a lost worker, a serialization problem...
                    name = type(exc).__name__
                    status = "worker died" if name == "KilledWorker" else "failed"
                    why = " ".join(str(exc).split())[:300]
                    res = FileResult.failed(job, status, EXIT_FAILED, f"{status}: {name}: {why}",
                                            seconds=time.monotonic() - t0[fut])
                results[i] = res
                emit("done", job, res)
        except KeyboardInterrupt:
            for fut in futures:
                fut.cancel()
            for i, job in enumerate(jobs):
                if results[i] is None:
                    results[i] = FileResult.failed(job, "interrupted", EXIT_INTERRUPTED, "interrupted")
    finally:
        if own:
            client.close()
    return [r for r in results if r is not None]


# --------------------------------------------------------------------------- summaries


def batch_exit_code(results: Iterable[FileResult]) -> int:
    """The largest exit code among the files (0 for none)."""
    return max((r.exit_code for r in results), default=EXIT_OK)


def summary_dict(results: Sequence[FileResult]) -> dict:
    """``{"files": [...], "exit_code": N}``, each file with exactly :data:`SUMMARY_KEYS`."""
    return {"files": [r.to_summary() for r in results], "exit_code": batch_exit_code(results)}


def format_table(results: Sequence[FileResult], *, check: bool = False, root: str | None = None) -> str:
    """A plain-text table (status, faces, triangles, seconds, bound, deviation when
    ``check``, file; then failure messages) for a terminal."""
    def num(x, fmt="{:d}"):
        return "-" if x is None else fmt.format(x)

    head = ["status", "faces", "triangles", "time", "bound"] + (["deviation"] if check else []) + ["file"]
    rows = []
    for r in results:
        name = os.path.relpath(r.input, root) if root else r.input
        row = [r.status, num(r.faces), num(r.triangles), num(r.seconds, "{:.2f}s"), num(r.bound, "{:.3g}")]
        if check:
            row.append(num(r.deviation, "{:.3g}"))
        rows.append(row + [name])
    widths = [max(len(h), *(len(row[k]) for row in rows)) if rows else len(h) for k, h in enumerate(head)]
    lines = ["  ".join(c.ljust(w) if k in (0, len(head) - 1) else c.rjust(w) for k, (c, w) in enumerate(zip(row, widths))).rstrip()
             for row in [head, *rows]]
    n_ok = sum(r.exit_code == EXIT_OK for r in results)
    lines.append(f"{n_ok}/{len(results)} files ok, exit code {batch_exit_code(results)}")
    for r in results:
        if r.message and r.status != "skipped":
            lines.append(f"{os.path.basename(r.input)}: {r.message}")
    return "\n".join(lines)


if __name__ == "__main__":  # the spawn launcher's child
    sys.exit(_child_entry())
