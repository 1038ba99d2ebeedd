"""Independent items computed on several cores: :func:`fork_map`, and :class:`Team`
(session 14: the processes forked once for a whole computation, every map's results
exchanged so that all of them hold all of them; the tessellator runs as one).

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

A child that has sent everything it had to send exits on its own; its exit (the kernel
freeing its pages) takes several milliseconds, which the parent no longer waits for
(session 23): its results are complete (a pickle that ends, or the team's farewell
message), so its exit status tells nothing more.  Such children are reaped without
waiting at the next :func:`fork_map` or :class:`Team`, and at once by
:func:`reap_children`, which waits for them.

Where ``fork`` is not available or not safe (not Linux, or ``workers`` <= 1), or the
items are too few to pay for the forks, the loop runs serially in the caller.
"""

from __future__ import annotations

import contextlib
import functools
import gc
import io
import os
import pickle
import sys
from typing import Callable, Iterator, Sequence

import numpy as np

from .errors import InvalidInputError

__all__ = ["fork_map", "Team", "available_workers", "resolve_workers", "collector_paused", "pausing_collector",
           "reap_children"]

_OK, _RAISED = 0, 1

# a team's child's last message (Team.leave), after its last results
_FAREWELL = b"farewell"

# children that sent all their results and exit on their own, not yet waited for
# (their pids); reaped by _reap_exited and reap_children
_unreaped: list[int] = []


def _reap_exited() -> None:
    """Wait for the children of :data:`_unreaped` that have exited, without blocking."""
    left = []
    for pid in _unreaped:
        try:
            done, _ = os.waitpid(pid, os.WNOHANG)
        except ChildProcessError:  # reaped already (by the caller's own wait, say)
            continue
        if done == 0:
            left.append(pid)
    _unreaped[:] = left


def reap_children() -> None:
    """Wait until every worker process that :func:`fork_map` and :class:`Team` left to
    exit on its own has exited (they sent all their results before; the computations
    no longer wait for their exits, which take several milliseconds each)."""
    while _unreaped:
        pid = _unreaped.pop()
        try:
            os.waitpid(pid, 0)
        except ChildProcessError:
            pass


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
    _reap_exited()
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
                    os.close(tw)  # the parent's tick reader sees the end now, not at the exit
                    try:
                        # (pickle's own: what the callers send here is a few large
                        # arrays, which _Pickler sends no faster: 0.021 s against 0.015
                        # on bug31670's extraction, 6.3 MB; session 17)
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
            # a pickle cut short does not load (it ends with its STOP opcode): a child
            # that died before or while writing leaves None here
            try:
                res = _loads(data) if data else None
            except Exception:
                res = None
            if res is None:
                _, status = os.waitpid(pid, 0)
                kids.pop(0)
                for fd in (r, tr):
                    os.close(fd)
                raise RuntimeError(f"a worker process ended without its results (wait status {status})")
            # complete results: the child only exits now (its pages freed, several
            # milliseconds), which is not waited for (reaped later: _reap_exited)
            kids.pop(0)
            _unreaped.append(pid)
            os.close(r)
            if tick is not None:
                # the child closed its tick pipe before it wrote its results
                os.set_blocking(tr, True)
                rest = _read_all(tr)
                if rest:
                    tick(len(rest))
            os.close(tr)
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


# --------------------------------------------------------------------------- teams


def _write_msg(fd: int, data: bytes) -> None:
    """``data`` on ``fd``, preceded by its length (8 bytes)."""
    view = memoryview(len(data).to_bytes(8, "little") + data)
    while view:
        k = os.write(fd, view)
        view = view[k:]


def _read_msg(fd: int) -> bytes | None:
    """One message of :func:`_write_msg` from ``fd``; None at end of file."""
    head = _read_exactly(fd, 8)
    if head is None:
        return None
    body = _read_exactly(fd, int.from_bytes(head, "little"))
    return body


def _write_parts(fd: int, parts: list[bytes]) -> None:
    """The messages ``parts`` on ``fd``, preceded by their count (:func:`_read_parts`)."""
    _write_msg(fd, len(parts).to_bytes(8, "little"))
    for data in parts:
        _write_msg(fd, data)


def _read_parts(fd: int) -> list[bytes] | None:
    """The messages of one :func:`_write_parts` from ``fd``; None at end of file."""
    head = _read_msg(fd)
    if head is None or len(head) != 8:
        return None
    parts = []
    for _ in range(int.from_bytes(head, "little")):
        data = _read_msg(fd)
        if data is None:
            return None
        parts.append(data)
    return parts


def _read_exactly(fd: int, n: int) -> bytes | None:
    parts, got = [], 0
    while got < n:
        b = os.read(fd, min(n - got, 1 << 20))
        if not b:
            return None
        parts.append(b)
        got += len(b)
    return b"".join(parts)


@contextlib.contextmanager
def collector_paused() -> Iterator[None]:
    """Pause Python's cyclic garbage collector for the block, and give it back its
    state afterwards, even when the block raises.  A nested pause is a no-op: only
    the outermost one re-enables the collector.

    ratess makes many objects and almost no reference cycles: a whole conversion of
    corpus nist_ctc_04 leaves 529 objects that only the collector frees, while the
    collections its allocations trigger take 6 % of its time in one process (a full
    collection of a heap that holds OCP is 80 ms here; session 18).  Reference counting
    still frees everything else at once; only those few cyclic objects wait for the
    collector's next run."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


def pausing_collector(fn: Callable) -> Callable:
    """``fn`` run under :func:`collector_paused` (a decorator for the entry points:
    ``ratess.convert``, ``extract``, ``tessellate``)."""

    @functools.wraps(fn)
    def paused(*args, **kwargs):
        with collector_paused():
            return fn(*args, **kwargs)

    return paused


def _loads(data: bytes):
    """``pickle.loads(data)`` with the garbage collector paused: every object it makes
    stays alive (they are the results), so the collections their allocations trigger
    find nothing, and on the plans of a large model they cost twice the unpickling
    itself (bug31670: 0.25 s against 0.08 s; session 17)."""
    with collector_paused():
        return pickle.loads(data)


def _array_from_buffer(buf, dtype: str, shape: tuple):
    """An array pickled by :class:`_Pickler`: its bytes (a ``bytearray`` when it was
    writeable, so it is again), dtype string and shape."""
    return np.frombuffer(buf, dtype=dtype).reshape(shape)


class _Pickler(pickle.Pickler):
    """The team's pickler (:meth:`Team.map`): a C-contiguous numeric array goes as its
    raw bytes (in band, protocol 5), its dtype string and its shape, what numpy's own
    pickling sends for it less the per-array dtype object and module lookups (the
    team's results hold thousands of small arrays: 0.5x the time on 21,000 of them;
    session 17).  The array comes back with the same dtype, shape, values and writeable
    flag; any other object is pickled as ``pickle`` does."""

    def reducer_override(self, obj):
        if type(obj) is np.ndarray and obj.dtype.kind in "biufc" and obj.flags.c_contiguous:
            return _array_from_buffer, (pickle.PickleBuffer(obj), obj.dtype.str, obj.shape)
        return NotImplemented


def _pickle(obj) -> bytes:
    """``obj`` pickled by :class:`_Pickler` (highest protocol)."""
    f = io.BytesIO()
    _Pickler(f, protocol=pickle.HIGHEST_PROTOCOL).dump(obj)
    return f.getvalue()


def _dumps(res: list) -> bytes:
    try:
        return _pickle(res)
    except Exception as exc:  # an unpicklable result (an exception of a C library, say)
        return pickle.dumps([(i, (_RAISED, RuntimeError(f"worker result not picklable: {exc}"))) for i, _ in res])


class Team:
    """One computation run by several processes at once (session 14).

    Created with ``workers > 1``, it forks ``workers - 1`` children once; from then on
    every process runs the same code on the same data (the children are copies of the
    caller).  At each :meth:`map` the processes share out the items (whoever asks next
    takes the next heaviest, through a counter in shared memory), then exchange their
    results, so that every process holds every result and takes the same next steps as
    the others.  :meth:`close` ends the children (in a child it never returns).  The
    results are those of a serial loop, item for item; what a map costs is the exchange
    (each result pickled once each way), not a fork and the copying of the pages the
    fork shares (which :func:`fork_map` pays at every call).

    The code between maps must be deterministic (no clocks, no object identities across
    processes) and must not call back into the caller: a child runs it without the
    caller's progress callback (``is_child``) and with logging off.  A process that dies
    makes the others' next map raise :class:`RuntimeError`.  With ``workers <= 1`` (or
    where forking fails) the team is the caller alone and :meth:`map` a serial loop."""

    def __init__(self, workers: int):
        self.is_child = False
        self.size = 1
        self._kids: list[tuple[int, int, int]] = []  # (pid, read fd, write fd), in the parent
        self._leaving: list[tuple[int, int]] = []  # (pid, read fd) of children that left (leave()), not yet joined
        self._up: tuple[int, int] | None = None  # (read fd, write fd) to the parent, in a child
        self._seq = 0
        self._counter = None
        self._aborting = False
        if workers <= 1:
            return
        _reap_exited()
        try:
            import multiprocessing

            self._counter = multiprocessing.get_context("fork").Array("q", 2, lock=True)  # (map, next item)
        except OSError:  # no shared-memory semaphores here: the caller alone
            return
        gc.freeze()  # the pages fork shares stay shared (fork_map's comment)
        try:
            for _ in range(workers - 1):
                try:
                    r1, w1 = os.pipe()  # child -> parent
                except OSError:  # out of file descriptors: go on with the children there are
                    break
                try:
                    r2, w2 = os.pipe()  # parent -> child
                except OSError:
                    os.close(r1)
                    os.close(w1)
                    break
                sys.stdout.flush()
                sys.stderr.flush()
                try:
                    pid = os.fork()
                except OSError:
                    for fd in (r1, w1, r2, w2):
                        os.close(fd)
                    break
                if pid == 0:
                    gc.disable()
                    _die_with_parent()
                    import logging

                    logging.disable(logging.CRITICAL)
                    for _, r, w in self._kids:  # the earlier children's pipes are the parent's
                        os.close(r)
                        os.close(w)
                    self._kids = []
                    os.close(r1)
                    os.close(w2)
                    self.is_child = True
                    self._up = (r2, w1)
                    # the team's size once every fork is done (a later one may fail)
                    msg = _read_msg(r2)
                    if msg is None:
                        os._exit(1)  # the parent is gone before the team began
                    self.size = int(msg)
                    return
                os.close(w1)
                os.close(r2)
                self._kids.append((pid, r1, w2))
        finally:
            if not self.is_child:
                gc.unfreeze()
        self.size = 1 + len(self._kids)
        for _, _, wfd in self._kids:
            try:
                _write_msg(wfd, str(self.size).encode())
            except OSError:  # a child already gone: the first map reports it
                pass

    def _take(self, n: int, order: list[int]) -> int | None:
        c = self._counter
        with c.get_lock():
            if c[0] != self._seq:  # the first process to reach this map starts it
                c[0], c[1] = self._seq, 0
            k = c[1]
            if k >= n:
                return None
            c[1] = k + 1
        return order[k]

    def map(self, fn: Callable, items: Sequence, *, weights: Sequence[float] | None = None,
            min_items: int = 2, tick: Callable[[int], None] | None = None) -> list[tuple[int, object]]:
        """``[(status, value)]`` per item, in item order, in every process of the team (as
        :func:`fork_map` returns them).  Fewer than ``min_items`` items: each process
        computes them all.  ``tick(k)``: called in the parent only (``k`` items done),
        after each of its own items and once per child's results at the exchange."""
        n = len(items)
        w = weights if weights is not None else [1.0] * n
        if len(w) != n:
            raise InvalidInputError(f"weights has {len(w)} entries for {n} items")
        if self.size <= 1 or n < max(min_items, 2):
            out = []
            for item in items:
                out.append(_one(fn, item))
                if tick is not None and not self.is_child:
                    tick(1)
            return out
        self._seq += 1
        order = sorted(range(n), key=lambda i: -float(w[i]))
        mine = []
        while True:
            i = self._take(n, order)
            if i is None:
                break
            mine.append((i, _one(fn, items[i])))
            if tick is not None and not self.is_child:
                tick(1)
        out: list = [None] * n
        for i, r in mine:
            out[i] = r
        # every process pickles its own results before it reads anyone's, and the parent
        # forwards each child's bytes as they came (session 21: it unpickled and pickled
        # them again before, so a child waited for the parent's unpickling of its
        # results, then for the parent's pickling); a child writes all it sends before
        # it reads, and the parent reads every child before it writes, so no pipe fills
        # up on both sides at once
        own = _dumps(mine)
        if self.is_child:
            r, wfd = self._up
            _write_msg(wfd, own)
            parts = _read_parts(r)
            if parts is None:
                raise RuntimeError("the team's parent process is gone")
        else:
            parts = []
            for pid, r, _ in self._kids:
                data = _read_msg(r)
                if data is None:
                    raise RuntimeError("a worker process of the team ended without its results")
                parts.append(data)
            for k, (_, _, wfd) in enumerate(self._kids):
                # each child gets the results it does not have: the parent's and the
                # other children's
                _write_parts(wfd, [own] + [d for j, d in enumerate(parts) if j != k])
        for data in parts:
            got = _loads(data)
            if tick is not None and not self.is_child:
                tick(len(got))
            for i, res in got:
                out[i] = res
        if any(x is None for x in out):
            raise RuntimeError("the team left items without results")
        return out

    def close(self) -> None:
        """End the team: a child exits here (status 0), the parent reads their farewells
        (and raises :class:`RuntimeError` if one of them failed): :meth:`leave`, then
        :meth:`join`."""
        self.leave()
        self.join()

    def leave(self) -> None:
        """End the team's work: a child says farewell to the parent and exits here
        (status 0); the parent closes its pipes to the children and goes on alone, until
        :meth:`join` reads their farewells."""
        if self.is_child:
            try:
                _write_msg(self._up[1], _FAREWELL)
            except OSError:  # the parent is gone: nobody to tell
                pass
            os._exit(0)
        kids, self._kids = self._kids, []
        for pid, r, wfd in kids:
            try:
                os.close(wfd)
            except OSError:
                pass
            self._leaving.append((pid, r))
        self.size = 1

    def join(self) -> None:
        """Read the farewell of each child that left (:meth:`leave`); raise
        :class:`RuntimeError` if one of them failed (a child whose own code raised
        between or after the maps ends without a farewell: its results were all in by
        then, but the failure is not hidden).  A child that said farewell only exits
        then (its pages freed, several milliseconds), which is not waited for: it is
        reaped later (:func:`reap_children`)."""
        kids, self._leaving = self._leaving, []
        failed = []
        for pid, r in kids:
            try:
                msg = _read_msg(r)
            except OSError:
                msg = None
            finally:
                os.close(r)
            if msg == _FAREWELL:
                _unreaped.append(pid)
                continue
            try:
                _, status = os.waitpid(pid, 0)
            except ChildProcessError:
                continue
            failed.append(status)
        _reap_exited()
        if failed and not self._aborting:
            raise RuntimeError(f"a worker process of the team failed (wait status {failed[0]})")

    def abort(self) -> None:
        """End the team after an error: a child exits here (status 1), the parent kills
        its children."""
        if self.is_child:
            os._exit(1)
        for pid in [k[0] for k in self._kids] + [k[0] for k in self._leaving]:
            try:
                os.kill(pid, 9)
            except ProcessLookupError:
                pass
        self._aborting = True
        self.close()
