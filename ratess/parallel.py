"""Independent items computed on several cores: :func:`fork_map`.

The tessellator's per-edge sampling and per-face meshing are independent once the
plans (and, for the faces, the edge samples) exist, but they are many small numpy
calls, not one big one: threads would hold the GIL.  :func:`fork_map` forks worker
processes (POSIX ``fork``: the children start with the parent's memory, copied on
write, so nothing is pickled on the way in); every process, the parent included, takes
the next item from a shared queue (heaviest first) until none is left; each child
pickles its results (or the exception an item raised) back through a pipe and exits.
Results come back in item order, each item computed by the same code on the same data
as in a serial loop, so they are identical to it (``tests/test_parallel.py`` checks
whole meshes).

What a child changes in its memory (memo caches, say) is lost: ``fn`` must return
everything the caller needs and leave nothing else behind that the caller relies on.
Children never call back into the caller; the parent reports their progress through
``tick`` (one byte per item, read without blocking between its own items).  Children
die with their parent (``PR_SET_PDEATHSIG``), so a batch worker killed on a timeout
leaves none behind.

Where ``fork`` is not available or not safe (not Linux, or ``workers`` <= 1), or the
items are too few to pay for the forks, the loop runs serially in the caller.
"""

from __future__ import annotations

import gc
import os
import pickle
import sys
from typing import Callable, Sequence

from .errors import InvalidInputError

__all__ = ["fork_map", "available_workers", "resolve_workers"]

_OK, _RAISED = 0, 1


def available_workers() -> int:
    """The cores this process may run on (its CPU affinity), 1 where ``fork`` is not
    used (only Linux forks: macOS's system libraries are not fork-safe)."""
    if not sys.platform.startswith("linux") or not hasattr(os, "fork"):
        return 1
    try:
        return max(len(os.sched_getaffinity(0)), 1)
    except (AttributeError, OSError):  # pragma: no cover - Linux has sched_getaffinity
        return max(os.cpu_count() or 1, 1)


def resolve_workers(workers: int | None) -> int:
    """``workers`` as a count: None means :func:`available_workers` in a process that
    runs no other Python thread, else 1 (forking a threaded process can deadlock the
    child on a lock another thread held); a positive int is taken as given (capped at
    what fork allows: 1 off Linux)."""
    if workers is None:
        import threading

        return available_workers() if threading.active_count() == 1 else 1
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise InvalidInputError(f"workers must be a positive integer or None, got {workers!r}")
    return workers if available_workers() > 1 or workers == 1 else 1


class _Queue:
    """The items' indices, heaviest first, handed out one at a time to whichever process
    asks next (a counter in shared memory, taken under its lock): the processes finish
    together however unevenly the items cost."""

    def __init__(self, weights: Sequence[float]):
        import multiprocessing

        self.order = sorted(range(len(weights)), key=lambda i: -float(weights[i]))
        self.next = multiprocessing.get_context("fork").Value("q", 0, lock=True)

    def take(self) -> int | None:
        with self.next.get_lock():
            k = self.next.value
            if k >= len(self.order):
                return None
            self.next.value = k + 1
        return self.order[k]


def _die_with_parent() -> None:
    """Ask the kernel to kill this (child) process when its parent dies (a batch worker
    killed on a timeout must not leave its helpers computing)."""
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, 9, 0, 0, 0)  # PR_SET_PDEATHSIG, SIGKILL
    except (OSError, AttributeError):  # pragma: no cover - Linux has prctl
        pass


def _one(fn, item):
    try:
        return (_OK, fn(item))
    except Exception as exc:  # the caller sees it where a serial loop would have raised it
        return (_RAISED, exc)


def _run(fn, items, queue: _Queue, tick_fd: int | None) -> list:
    """``[(index, result)]`` of the items this process took from ``queue``."""
    out = []
    while True:
        i = queue.take()
        if i is None:
            return out
        out.append((i, _one(fn, items[i])))
        if tick_fd is not None:
            try:
                os.write(tick_fd, b".")
            except BlockingIOError:  # the parent reads ticks only now and then: drop one
                pass


def _read_all(fd: int) -> bytes:
    parts = []
    while True:
        b = os.read(fd, 1 << 20)
        if not b:
            return b"".join(parts)
        parts.append(b)


def fork_map(fn: Callable, items: Sequence, workers: int, *, weights: Sequence[float] | None = None,
             min_items: int = 8, tick: Callable[[int], None] | None = None) -> list[tuple[int, object]]:
    """``[(status, value)]`` per item, in item order: ``(0, fn(item))``, or ``(1, exc)``
    for an item whose ``fn`` raised the :class:`Exception` ``exc`` (the caller decides
    what a serial loop would have done with it).

    ``workers``: processes to use, the caller included (<= 1: serial).  ``weights``: the
    items' expected costs (the heaviest are handed out first; default 1 each).  Fewer
    than ``min_items`` items run serially.  ``tick(k)``: called in the caller as items
    complete (``k`` more done), for progress reports.

    A child that dies without sending its results (killed, out of memory) makes the whole
    map raise :class:`RuntimeError`: nothing is silently lost.
    """
    n = len(items)
    w = weights if weights is not None else [1.0] * n
    if len(w) != n:
        raise InvalidInputError(f"weights has {len(w)} entries for {n} items")
    queue = None
    if workers > 1 and n >= max(min_items, 2):
        try:
            queue = _Queue(w)
        except OSError:  # no shared-memory semaphores here (a container without /dev/shm)
            queue = None
    if queue is None:
        out = []
        for item in items:
            out.append(_one(fn, item))
            if tick is not None:
                tick(1)
        return out
    kids = []  # (pid, result fd, tick fd)
    # the objects that exist now move to the collector's permanent generation for the
    # map: neither the children's collections nor the caller's touch their headers, so the
    # pages fork shares stay shared (a collection of the whole heap in each process had
    # copied it page by page; session 14)
    gc.freeze()
    try:
        for _ in range(min(workers, n) - 1):
            r, wfd = os.pipe()
            tr, tw = os.pipe()
            sys.stdout.flush()
            sys.stderr.flush()
            try:
                pid = os.fork()
            except OSError:  # no more processes (a limit, memory): go on with those started
                for fd in (r, wfd, tr, tw):
                    os.close(fd)
                break
            if pid == 0:  # the child: compute, send, leave without running the parent's cleanup
                code = 0
                try:
                    gc.disable()  # a short life: nothing worth collecting, pages kept shared
                    _die_with_parent()
                    os.close(r)
                    os.close(tr)
                    os.set_blocking(tw, False)
                    res = _run(fn, items, queue, tw)
                    try:
                        data = pickle.dumps(res, protocol=pickle.HIGHEST_PROTOCOL)
                    except Exception as exc:  # an unpicklable result: say so instead
                        data = pickle.dumps(RuntimeError(f"worker result not picklable: {exc}"))
                    with os.fdopen(wfd, "wb") as fh:
                        fh.write(data)
                except BaseException:
                    code = 1
                finally:
                    os._exit(code)
            os.close(wfd)
            os.close(tw)
            os.set_blocking(tr, False)
            kids.append((pid, r, tr))

        out: list = [None] * n
        while True:
            i = queue.take()
            if i is None:
                break
            out[i] = _one(fn, items[i])
            if tick is not None:
                tick(1)
                for _, _, tr in kids:
                    try:
                        b = os.read(tr, 1 << 16)
                    except BlockingIOError:
                        continue
                    if b:
                        tick(len(b))
        while kids:
            pid, r, tr = kids[0]
            data = _read_all(r)
            _, status = os.waitpid(pid, 0)
            kids.pop(0)
            os.close(r)
            if tick is not None:
                os.set_blocking(tr, True)
                rest = _read_all(tr)
                if rest:
                    tick(len(rest))
            os.close(tr)
            if not data or status != 0:
                raise RuntimeError(f"a worker process ended without its results (wait status {status})")
            res = pickle.loads(data)
            if isinstance(res, BaseException):
                raise res
            for i, r_i in res:
                out[i] = r_i
        if any(x is None for x in out):  # cannot happen unless a child was corrupted
            raise RuntimeError("worker processes left items without results")
        return out
    finally:
        gc.unfreeze()
        for pid, r, tr in kids:  # an error in the parent: do not leave children behind
            for fd in (r, tr):
                try:
                    os.close(fd)
                except OSError:
                    pass
            try:
                os.kill(pid, 9)
                os.waitpid(pid, 0)
            except (ChildProcessError, ProcessLookupError):
                pass
