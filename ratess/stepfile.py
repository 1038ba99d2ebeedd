"""The screens of a STEP file's text, before OCCT parses it (no OCP here).

OCCT's STEP parser and transfer crash the process or never return on some damaged
files (found by tests/test_fuzz.py): an entity number beyond 2^31-1, a number beyond
1e100, an entity defined twice differently, a cycle of references.
:func:`check_entity_ids` refuses them with a :class:`~ratess.errors.ReadError` naming
the file; :mod:`ratess.occ.read` calls it on every file it reads.

Two paths give the same answer (tests/test_stepfile.py compares them):

* :func:`check_entity_ids_reference`, regular expressions and a dict of references
  (sessions 4-11: 0.25 s on a 3.5 MB file, 0.10 s of it the per-entity loop);
* :func:`check_entity_ids`, one compiled pass (``ratess._cstepfile``, optional) that
  strips strings and comments, collects every instance's number and references into
  arrays and notes anything unusual (a ``#`` with ten digits or more, an exponent of
  three digits, 101 digits in a row, a number defined twice); then a compiled
  cycle check on the arrays.  When anything unusual is noted, or the cycle check finds
  a cycle, the reference runs and raises its own error (with its own message), so the
  fast path only ever answers "nothing to refuse".
"""
from __future__ import annotations

import re

import numpy as np

from .errors import ReadError

try:
    from ratess import _cstepfile
except ImportError:  # no C compiler at install: the reference runs
    _cstepfile = None

COMPILED = _cstepfile is not None  # whether check_entity_ids has its compiled pass

#: The largest entity number OCCT's STEP parser handles: it reads ``#N`` into a 32-bit
#: int, so ``#2147483648`` crashes the process and larger ones wrap around (silently
#: colliding with small ids).
MAX_ENTITY_ID = 2**31 - 1
_STRING_OR_COMMENT_RE = re.compile(rb"'(?:[^']|'')*'|/\*.*?\*/", re.DOTALL)
_LONG_ID_RE = re.compile(rb"#\s*(\d{10,})")


_INSTANCE_RE = re.compile(rb"#(\d+)\s*=([^;]*);")
#: A real literal that may exceed :data:`MAX_LITERAL`: an exponent of three digits or more,
#: or more than 100 digits before the point (checked with float() afterwards).
_BIG_REAL_RE = re.compile(rb"(?<![#\w.])[-+]?(?:\d+\.\d*[eE]\+?0*[1-9]\d{2,}|\d{101,}\.\d*(?:[eE][-+]?\d+)?)")
#: The largest magnitude of a number accepted in a STEP file (in the file's own unit).
#: OCCT's transfer was seen to spin forever on points at 1e308; no corpus file has a
#: number beyond 1e6.
MAX_LITERAL = 1e100
_REF_RE = re.compile(rb"#(\d+)")
#: Necessary conditions of a :data:`_BIG_REAL_RE` match, much cheaper to look for: a
#: three-digit exponent, or 101 digits in a row (found in the text with every digit
#: mapped to "0" and every other byte to " ").
_BIG_EXPONENT_RE = re.compile(rb"[eE]\+?0*[1-9]\d\d")
_DIGITS_AS_ZERO = bytes(0x30 if 0x30 <= i <= 0x39 else 0x20 for i in range(256))


def _may_have_big_real(text: bytes) -> bool:
    """False only when :data:`_BIG_REAL_RE` cannot match ``text`` (each of its
    alternatives contains one of the two patterns looked for)."""
    return _BIG_EXPONENT_RE.search(text) is not None or b"0" * 101 in text.translate(_DIGITS_AS_ZERO)


def _has_reference_cycle(refs: dict) -> bool:
    """Whether the entity graph ``refs`` (entity -> referenced entities; references to
    undefined entities ignored) has a cycle: repeatedly remove the entities all of whose
    references are removed (Kahn's algorithm, one numpy pass per level of the graph);
    entities left over lie on or above a cycle."""
    if not refs:
        return False
    ids = np.fromiter(refs.keys(), dtype=np.int64, count=len(refs))
    order = np.argsort(ids)
    sid = ids[order]
    counts = np.fromiter((len(v) for v in refs.values()), dtype=np.int64, count=len(refs))
    flat = np.fromiter((c for v in refs.values() for c in v), dtype=np.int64, count=int(counts.sum()))
    src = np.repeat(np.arange(len(ids)), counts)
    pos = np.minimum(np.searchsorted(sid, flat), len(sid) - 1)
    known = sid[pos] == flat
    src, dst = src[known], order[pos[known]]
    left = np.bincount(src, minlength=len(ids))  # references not yet removed
    removed = np.zeros(len(ids), dtype=bool)
    frontier = left == 0
    while frontier.any():
        removed |= frontier
        hit = frontier[dst]
        left -= np.bincount(src[hit], minlength=len(ids))
        frontier = (left == 0) & ~removed
    return not removed.all()


def check_entity_ids_reference(path, data: bytes) -> None:
    """Raise :class:`ReadError` if an entity number (``#N``, outside strings and comments)
    exceeds :data:`MAX_ENTITY_ID`, a number exceeds :data:`MAX_LITERAL` in magnitude, an
    entity number is defined twice with different contents (OCCT then resolves
    references to either, of the wrong type, and crashes), or if the references form a
    cycle (an entity that
    contains itself, directly or through others: OCCT's parser and transfer recurse on
    references and crash the process on a cycle; no file of the corpus has one)."""
    text = _STRING_OR_COMMENT_RE.sub(b"''", data)
    for m in _LONG_ID_RE.finditer(text):
        num = m.group(1).lstrip(b"0").decode()
        if len(num) > 10 or int(num or "0") > MAX_ENTITY_ID:  # no int() of 5000 digits
            shown = num if len(num) <= 24 else num[:12] + "..." + num[-4:]
            raise ReadError(f"{path}: entity number #{shown} exceeds the largest the STEP reader "
                            f"supports (#{MAX_ENTITY_ID})")
    refs: dict[int, list[int]] = {}
    bodies: dict[int, bytes] = {}
    findall = _REF_RE.findall
    for num, body in _INSTANCE_RE.findall(text):  # (the matches of finditer, as group tuples)
        ident = int(num)
        if ident in bodies and b"".join(bodies[ident].split()) != b"".join(body.split()):
            # identical repeats are harmless (corpus bug25013 has one)
            raise ReadError(f"{path}: entity #{ident} is defined twice, differently")
        bodies[ident] = body
        refs[ident] = list(map(int, findall(body)))
    for m in _BIG_REAL_RE.finditer(text) if _may_have_big_real(text) else ():
        if not abs(float(m.group())) <= MAX_LITERAL:
            shown = m.group().decode()
            shown = shown if len(shown) <= 30 else shown[:24] + "..."
            raise ReadError(f"{path}: the number {shown} is beyond {MAX_LITERAL:g} in magnitude: damaged data, "
                            "not geometry")
    if not _has_reference_cycle(refs):
        return
    # a cycle exists: find one to name (depth-first walk)
    state: dict[int, int] = {}  # 1: on the current path, 2: done
    for root in refs:
        if root in state:
            continue
        state[root] = 1
        path_ids = [root]
        stack = [iter(refs[root])]
        while stack:
            for child in stack[-1]:
                if child not in refs:
                    continue
                st = state.get(child)
                if st == 1:
                    cyc = path_ids[path_ids.index(child):] + [child]
                    shown = " -> ".join(f"#{i}" for i in cyc[:8]) + (" -> ..." if len(cyc) > 8 else "")
                    raise ReadError(f"{path}: the entity references form a cycle ({shown})")
                if st is None:
                    state[child] = 1
                    path_ids.append(child)
                    stack.append(iter(refs[child]))
                    break
            else:
                state[path_ids.pop()] = 2
                stack.pop()


def check_entity_ids(path, data: bytes) -> None:
    """Raise :class:`ReadError` (naming ``path``) if the STEP text ``data`` has an entity
    number beyond :data:`MAX_ENTITY_ID`, a number beyond :data:`MAX_LITERAL` in
    magnitude, an entity defined twice differently or a cycle of references: what
    :func:`check_entity_ids_reference` refuses, with its messages.  With the compiled
    pass, a file with none of the unusual features of the module docstring and no
    cycle is accepted without the reference."""
    if _cstepfile is None:
        check_entity_ids_reference(path, data)
        return
    unusual, ids, offs, refs = _cstepfile.scan(_cstepfile.strip(data))
    if not unusual and len(ids):
        order = np.argsort(ids, kind="stable")
        sid = ids[order]
        if (sid[1:] == sid[:-1]).any():
            unusual = True  # a number defined twice (the reference compares the bodies)
        else:
            # each reference to a defined instance as (its instance, the one referred to)
            pos = np.minimum(np.searchsorted(sid, refs), len(sid) - 1)
            known = sid[pos] == refs
            src = np.repeat(np.arange(len(ids), dtype=np.int64), np.diff(offs))
            unusual = _cstepfile.has_cycle(len(ids), src[known], order[pos[known]])
    if unusual:
        check_entity_ids_reference(path, data)
