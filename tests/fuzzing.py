"""Deterministic mutations of STEP files, for the fuzz test (tests/test_fuzz.py).

This is a test-suite helper, not public API: it knows nothing of ratess and is only
useful to attack a STEP reader, so it lives beside the tests (``ratess.testing`` holds
helpers a *user* of the library may want).

``mutations(source, seed, kinds)`` yields :class:`Mutation` s: from the same source
bytes, seed and kind list it always produces the same bytes (``random.Random(seed)``
per mutation, no global state).  Kinds are plain byte damage (truncation, flipped and
deleted bytes, random binary, empty files) and STEP-aware edits made on the parsed
``#id = ENTITY(...);`` statements of the DATA section (dropped or duplicated entities,
absurd numbers, NaN/INF, huge integers, references to missing ids, self references,
huge ids, changed entity types, dropped parameters, a broken header or trailer).
"""
from __future__ import annotations

import random
import re
import sys
from dataclasses import dataclass
from pathlib import Path

__all__ = ["Mutation", "KINDS", "mutate", "mutations", "parse_step", "special_inputs", "write_mutation"]


@dataclass(frozen=True)
class Mutation:
    """One mutated input: ``data`` written to ``<name><suffix>`` (or, with
    ``directory``, an empty directory of that name)."""

    name: str
    kind: str
    data: bytes = b""
    suffix: str = ".step"
    directory: bool = False


def write_mutation(mut: Mutation, folder: Path) -> Path:
    """Write ``mut`` into ``folder``; returns the path given to the CLI."""
    path = Path(folder) / f"{mut.name}{mut.suffix}"
    if mut.directory:
        path.mkdir(parents=True)
    else:
        path.write_bytes(mut.data)
    return path


# --------------------------------------------------------------------------- parsing


@dataclass
class StepFile:
    """A STEP file split into the text before the DATA statements (``head``, ending with
    ``DATA;``), the statements (without their ``;``) and the text after (``tail``,
    starting with ``ENDSEC;``)."""

    head: str
    statements: list[str]
    tail: str

    def render(self) -> bytes:
        body = "".join(s + ";\n" for s in self.statements)
        return (self.head + "\n" + body + self.tail).encode("latin-1")


_DATA_RE = re.compile(r"\bDATA\s*(\([^;]*\))?\s*;")
_ENDSEC_RE = re.compile(r"\bENDSEC\s*;")


_SPLIT_RE = re.compile(r"'(?:[^']|'')*'|/\*.*?\*/|;", re.DOTALL)


def _split_statements(text: str) -> tuple[list[str], int]:
    """Statements of ``text`` split on ``;`` outside quoted strings (``''`` escapes a
    quote) and comments; stops at the first ``ENDSEC``; returns them and the offset of
    the rest."""
    out, start = [], 0
    for m in _SPLIT_RE.finditer(text):
        if m.group() != ";":
            continue
        stmt = text[start:m.start()].strip()
        if stmt.startswith("ENDSEC"):
            return out, start
        out.append(stmt)
        start = m.end()
    return out, start


def parse_step(data: bytes) -> StepFile | None:
    """Parse ``data`` into a :class:`StepFile`, or None if it has no DATA section."""
    text = data.decode("latin-1")
    m = _DATA_RE.search(text)
    if m is None:
        return None
    stmts, off = _split_statements(text[m.end():])
    tail = text[m.end() + off:].lstrip()
    return StepFile(head=text[: m.end()], statements=stmts, tail=tail)


_ENTITY_RE = re.compile(r"^#(\d+)\s*=\s*(.*)$", re.DOTALL)
_REF_RE = re.compile(r"#(\d+)")
_REAL_RE = re.compile(r"(?<![#\w.])[-+]?\d+\.\d*(?:[eE][-+]?\d+)?")
_INT_RE = re.compile(r"(?<![#\w.])[-+]?\d+(?![\d.eE#])")
_TYPE_RE = re.compile(r"^([A-Z_][A-Z0-9_]*)\s*\(")


def _outside_strings(s: str, pattern: re.Pattern) -> list[re.Match]:
    """Matches of ``pattern`` in ``s`` that do not lie inside a quoted string (one scan:
    strings are matched first and skipped)."""
    combined = _COMBINED.get(pattern.pattern)
    if combined is None:
        combined = _COMBINED[pattern.pattern] = re.compile(r"'(?:[^']|'')*'|(?P<tok>" + pattern.pattern + ")")
    return [m for m in combined.finditer(s) if m.group("tok") is not None]


_COMBINED: dict[str, re.Pattern] = {}


def _entities(sf: StepFile) -> list[int]:
    """Indices of the statements that are entity instances ``#id = ...``."""
    return [k for k, s in enumerate(sf.statements) if _ENTITY_RE.match(s)]


def _ids(sf: StepFile) -> set[int]:
    return {int(_ENTITY_RE.match(sf.statements[k]).group(1)) for k in _entities(sf)}


def _replace_tokens(sf: StepFile, rng: random.Random, pattern: re.Pattern, values, count: int) -> bool:
    """Replace ``count`` random matches of ``pattern`` (in entity parameters, outside
    strings) by random choices of ``values``; False if there was nothing to replace."""
    sites = []
    for k in _entities(sf):
        s = sf.statements[k]
        eq = s.index("=")
        for m in _outside_strings(s, pattern):
            if m.start("tok") > eq:
                sites.append((k, m.start("tok"), m.end("tok")))
    if not sites:
        return False
    chosen = sorted(rng.sample(sites, min(count, len(sites))), key=lambda t: (t[0], -t[1]))
    for k, a, b in chosen:  # right to left within a statement: offsets stay valid
        s = sf.statements[k]
        sf.statements[k] = s[:a] + str(rng.choice(values)) + s[b:]
    return True


# --------------------------------------------------------------------------- kinds

ABSURD_REALS = ("1.E308", "-1.E308", "1.7976931348623157E308", "0.", "-0.", "1.E-308", "4.9E-324",
                "123456789012345678901234567890.", "1.E30", "-1.E30")
NONFINITE = ("NaN", "NAN", "INF", "-INF", "1.E400", "-1.E999", "1.#INF", "nan", "Infinity")
HUGE_INTS = ("99999999999", "-1", "0", "2147483648", "-2147483649", "4294967296",
             "999999999999999999999999", "100000")
ENTITY_TYPES = ("CARTESIAN_POINT", "DIRECTION", "VECTOR", "LINE", "CIRCLE", "PLANE",
                "B_SPLINE_SURFACE_WITH_KNOTS", "ADVANCED_FACE", "EDGE_CURVE", "VERTEX_POINT",
                "CLOSED_SHELL", "MANIFOLD_SOLID_BREP", "AXIS2_PLACEMENT_3D", "ORIENTED_EDGE",
                "FACE_BOUND", "EDGE_LOOP", "NOT_AN_ENTITY")


def _k_truncate(data, rng, sf):
    if len(data) < 2:
        return None
    return data[: rng.randrange(1, len(data))]


def _k_truncate_keep_trailer(data, rng, sf):
    """Cut inside the DATA section but end the file properly: gets past a trailer check
    into the parser with half-written entities."""
    if len(data) < 2:
        return None
    lo = len(sf.head) if sf is not None else 1
    if lo >= len(data) - 1:
        lo = 1
    cut = rng.randrange(lo, len(data) - 1)
    return data[:cut] + b"\nENDSEC;\nEND-ISO-10303-21;\n"


def _k_flip_bytes(data, rng, sf):
    if not data:
        return None
    b = bytearray(data)
    for _ in range(rng.choice((1, 3, 10, 50))):
        i = rng.randrange(len(b))
        b[i] ^= 1 << rng.randrange(8)
    return bytes(b)


def _k_delete_bytes(data, rng, sf):
    if len(data) < 4:
        return None
    b = bytearray(data)
    for _ in range(rng.choice((1, 3, 10))):
        i = rng.randrange(len(b) - 1)
        del b[i: i + rng.randint(1, min(16, len(b) - i))]
    return bytes(b)


def _k_drop_entities(data, rng, sf):
    ents = _entities(sf)
    if not ents:
        return None
    drop = set(rng.sample(ents, min(len(ents), rng.choice((1, 2, 5, max(1, len(ents) // 10))))))
    sf.statements = [s for k, s in enumerate(sf.statements) if k not in drop]
    return sf.render()


def _k_duplicate_entities(data, rng, sf):
    """Duplicate entity statements (same id twice), sometimes with a different body."""
    ents = _entities(sf)
    if not ents:
        return None
    for k in sorted(rng.sample(ents, min(len(ents), rng.choice((1, 3, 10)))), reverse=True):
        s = sf.statements[k]
        if rng.random() < 0.5:
            other = sf.statements[rng.choice(ents)]
            s = s.split("=", 1)[0] + "=" + other.split("=", 1)[1]
        sf.statements.insert(k + rng.choice((0, 1)), s)
    return sf.render()


def _k_drop_lines(data, rng, sf):
    lines = data.split(b"\n")
    if len(lines) < 2:
        return None
    drop = set(rng.sample(range(len(lines)), min(len(lines) - 1, rng.choice((1, 3, 10)))))
    return b"\n".join(l for i, l in enumerate(lines) if i not in drop)


def _k_duplicate_lines(data, rng, sf):
    lines = data.split(b"\n")
    if len(lines) < 2:
        return None
    for i in sorted(rng.sample(range(len(lines)), min(len(lines), rng.choice((1, 3, 10)))), reverse=True):
        lines.insert(i, lines[i])
    return b"\n".join(lines)


def _k_absurd_reals(data, rng, sf):
    if not _replace_tokens(sf, rng, _REAL_RE, ABSURD_REALS, rng.choice((1, 5, 20, 200))):
        return None
    return sf.render()


def _k_nonfinite(data, rng, sf):
    if not _replace_tokens(sf, rng, _REAL_RE, NONFINITE, rng.choice((1, 5, 20))):
        return None
    return sf.render()


def _k_huge_ints(data, rng, sf):
    if not _replace_tokens(sf, rng, _INT_RE, HUGE_INTS, rng.choice((1, 3, 10, 50))):
        return None
    return sf.render()


def _k_missing_refs(data, rng, sf):
    """Point references at ids that no entity defines."""
    top = max(_ids(sf) or {0})
    missing = [str(top + 1), str(top + 1000), "0", "99999999999"]
    if not _replace_tokens(sf, rng, re.compile(r"(?<=#)\d+"), missing, rng.choice((1, 5, 50))):
        return None
    return sf.render()


def _k_self_refs(data, rng, sf):
    """Point one reference of an entity at the entity itself (a cycle), or two entities
    at each other."""
    ents = [k for k in _entities(sf) if _REF_RE.search(sf.statements[k].split("=", 1)[1])]
    if not ents:
        return None
    for k in rng.sample(ents, min(len(ents), rng.choice((1, 5)))):
        s = sf.statements[k]
        own, body = s.split("=", 1)
        refs = list(_REF_RE.finditer(body))
        m = rng.choice(refs)
        body = body[: m.start()] + own.strip() + body[m.end():]
        sf.statements[k] = own + "=" + body
    return sf.render()


def _k_huge_ids(data, rng, sf):
    """Renumber entities to huge ids (consistently, references too), or only some of
    the definitions (leaving dangling references)."""
    ids = sorted(_ids(sf))
    if not ids:
        return None
    consistent = rng.random() < 0.6
    if rng.random() < 0.5:
        chosen = ids  # every id shifted by a huge offset
        base = rng.choice((99999999999, 2**31 - 10, 2**32, 10**15))
        new = {i: base + i for i in chosen}
    else:
        chosen = rng.sample(ids, min(len(ids), rng.choice((1, 5, 20))))
        new = {i: rng.choice((99999999999, 2**31 - 1, 2**31, 2**63, 10**30)) + j for j, i in enumerate(chosen)}

    def sub_ref(m):
        i = int(m.group(1))
        return f"#{new[i]}" if i in new else m.group(0)

    out = []
    for s in sf.statements:
        m = _ENTITY_RE.match(s)
        if m is None:
            out.append(s)
            continue
        i, body = int(m.group(1)), m.group(2)
        head = f"#{new[i]}" if i in new else f"#{i}"
        if consistent:
            body = _REF_RE.sub(sub_ref, body)
        out.append(f"{head}={body}")
    sf.statements = out
    return sf.render()


def _k_wrong_type(data, rng, sf):
    """Change the entity type of some instances (arity and meaning no longer match)."""
    ents = [k for k in _entities(sf) if _TYPE_RE.match(_ENTITY_RE.match(sf.statements[k]).group(2))]
    if not ents:
        return None
    for k in rng.sample(ents, min(len(ents), rng.choice((1, 3, 10)))):
        m = _ENTITY_RE.match(sf.statements[k])
        body = _TYPE_RE.sub(rng.choice(ENTITY_TYPES) + "(", m.group(2), count=1)
        sf.statements[k] = f"#{m.group(1)}={body}"
    return sf.render()


def _k_drop_params(data, rng, sf):
    """Remove the last parameter of some entities, or empty their parameter list, or add
    a parameter."""
    ents = _entities(sf)
    if not ents:
        return None
    for k in rng.sample(ents, min(len(ents), rng.choice((1, 3, 10)))):
        s = sf.statements[k]
        op = rng.randrange(3)
        close = s.rfind(")")
        if close < 0:
            continue
        if op == 0:
            comma = s.rfind(",", 0, close)
            if comma > 0:
                s = s[:comma] + s[close:]
        elif op == 1:
            opn = s.find("(")
            if 0 <= opn < close:
                s = s[: opn + 1] + s[close:]
        else:
            s = s[:close] + ",#1,3.5,'x',.T." + s[close:]
        sf.statements[k] = s
    return sf.render()


def _k_break_structure(data, rng, sf):
    """Break the section structure: no HEADER, no ENDSEC, no END-ISO, no DATA, a doubled
    DATA section, a garbled FILE_SCHEMA, a statement without its ';'."""
    text = data.decode("latin-1")
    op = rng.randrange(8)
    if op == 0:
        a, b = text.find("HEADER;"), text.find("ENDSEC;")
        text = text[:a] + text[b + 7:] if 0 <= a < b else text.replace("HEADER;", "")
    elif op == 1:
        text = text.replace("ENDSEC;", "", rng.choice((1, 2, -1)))
    elif op == 2:
        text = text.replace("END-ISO-10303-21;", "")
    elif op == 3:
        text = _DATA_RE.sub("", text, count=1)
    elif op == 4:
        m = _DATA_RE.search(text)
        if m is None:
            return None
        text = text + "\nDATA;\n" + text[m.end(): m.end() + 2000] + "\nENDSEC;\nEND-ISO-10303-21;\n"
    elif op == 5:
        text = re.sub(r"FILE_SCHEMA\s*\(.*?\)\s*\)\s*;", "FILE_SCHEMA(('NO_SUCH_SCHEMA'));", text,
                      count=1, flags=re.DOTALL)
    elif op == 6:
        if sf is None or not sf.statements:
            return None
        k = rng.randrange(len(sf.statements))
        sf.statements[k] = sf.statements[k] + " " + sf.statements[(k + 1) % len(sf.statements)]
        del sf.statements[(k + 1) % len(sf.statements)]
        return sf.render()
    else:
        text = text.replace("ISO-10303-21;", "ISO-10303-21;\nISO-10303-21;", 1)
    return text.encode("latin-1")


def _k_garbage_bytes(data, rng, sf):
    """Insert NUL bytes, invalid UTF-8, control characters or a long run of one byte."""
    b = bytearray(data)
    for _ in range(rng.choice((1, 5))):
        i = rng.randrange(len(b) + 1)
        b[i:i] = rng.choice((b"\x00", b"\xff\xfe", b"\xc3\x28", b"\x1a", b"\r", b"(" * 5000,
                             b"'" , b"#" * 100, b"9" * 5000))
    return bytes(b)


def _k_empty(data, rng, sf):
    return rng.choice((b"", b" ", b"\n\n\n", b"\x00" * 64, b"\xef\xbb\xbf"))


def _k_binary(data, rng, sf):
    n = rng.choice((16, 1000, 20000))
    junk = bytes(rng.getrandbits(8) for _ in range(n))
    if rng.random() < 0.5:  # junk behind a real header and before a real trailer
        return b"ISO-10303-21;\nHEADER;\nENDSEC;\nDATA;\n" + junk + b"\nENDSEC;\nEND-ISO-10303-21;\n"
    return junk


def _k_header_only(data, rng, sf):
    """A well-formed file with an empty DATA section, or with only non-geometry entities."""
    if sf is None:
        return None
    if rng.random() < 0.5:
        sf.statements = []
    else:
        sf.statements = [s for s in sf.statements if "CARTESIAN_POINT" not in s]
    return sf.render()


#: kind -> function(data, rng, parsed StepFile or None) -> bytes or None (not applicable).
KINDS = {
    "truncate": _k_truncate,
    "truncate_keep_trailer": _k_truncate_keep_trailer,
    "flip_bytes": _k_flip_bytes,
    "delete_bytes": _k_delete_bytes,
    "drop_lines": _k_drop_lines,
    "duplicate_lines": _k_duplicate_lines,
    "drop_entities": _k_drop_entities,
    "duplicate_entities": _k_duplicate_entities,
    "absurd_reals": _k_absurd_reals,
    "nonfinite": _k_nonfinite,
    "huge_ints": _k_huge_ints,
    "missing_refs": _k_missing_refs,
    "self_refs": _k_self_refs,
    "huge_ids": _k_huge_ids,
    "wrong_type": _k_wrong_type,
    "drop_params": _k_drop_params,
    "break_structure": _k_break_structure,
    "garbage_bytes": _k_garbage_bytes,
    "header_only": _k_header_only,
}
#: kinds made from nothing (the source is irrelevant): generated once per seed.
SOURCELESS = {"empty": _k_empty, "binary": _k_binary}
#: kinds needing the parsed DATA section
_NEEDS_PARSE = {"drop_entities", "duplicate_entities", "absurd_reals", "nonfinite", "huge_ints",
                "missing_refs", "self_refs", "huge_ids", "wrong_type", "drop_params", "header_only"}


def mutate(data: bytes, kind: str, seed: int, parsed: StepFile | None = None) -> bytes | None:
    """The bytes of mutation ``kind`` of ``data`` with ``seed``; None when the kind does
    not apply (say, no entity to drop).  ``parsed``: ``parse_step(data)`` if already
    known (it is not modified)."""
    fn = KINDS.get(kind) or SOURCELESS[kind]
    rng = random.Random(f"{kind}:{seed}")
    sf = parse_step(data) if parsed is None else parsed
    if sf is not None:
        sf = StepFile(sf.head, list(sf.statements), sf.tail)
    if sf is None and kind in _NEEDS_PARSE:
        return None
    out = fn(data, rng, sf)
    if out is None or out == data:
        return None
    return out


def mutations(source: Path, seeds, kinds=None, *, tag: str | None = None) -> list[Mutation]:
    """Every applicable mutation of ``source`` for each kind in ``kinds`` (default: all
    of :data:`KINDS`) and each seed in ``seeds``; names are ``<tag>.<kind>.<seed>``."""
    data = Path(source).read_bytes()
    tag = tag or Path(source).stem
    parsed = parse_step(data)
    out = []
    for kind in kinds or KINDS:
        for seed in seeds:
            b = mutate(data, kind, seed, parsed)
            if b is not None:
                out.append(Mutation(name=f"{tag}.{kind}.{seed}", kind=kind, data=b))
    return out


def special_inputs(valid: Path, seeds=(0,)) -> list[Mutation]:
    """Inputs that are not mutations of a STEP file: empty and binary files, a valid file
    renamed ``.txt``, a directory named ``x.step``."""
    out = []
    for seed in seeds:
        for kind, fn in SOURCELESS.items():
            out.append(Mutation(name=f"special.{kind}.{seed}", kind=kind,
                                data=fn(b"", random.Random(f"{kind}:{seed}"), None)))
    out.append(Mutation(name=f"special.renamed.{Path(valid).stem}", kind="renamed_txt",
                        data=Path(valid).read_bytes(), suffix=".txt"))
    out.append(Mutation(name="special.directory", kind="directory", suffix=".step", directory=True))
    return out


# --------------------------------------------------------------------------- sources

SMALL_BYTES = 200_000  #: corpus files below this size are fuzzed (each run stays quick)
TINY_BYTES = 30_000  #: sources below this size get more seeds (their runs are quickest)


def sources(samples: Path, corpus: Path | None) -> list[Path]:
    """The sample STEP files and the corpus files smaller than :data:`SMALL_BYTES`
    (read in place, never copied), sorted by size then name."""
    files = sorted(Path(samples).glob("*.step"))
    if corpus is not None and Path(corpus).is_dir():
        files += [p for p in sorted(Path(corpus).rglob("*")) if p.suffix.lower() in (".stp", ".step")
                  and p.is_file() and p.stat().st_size < SMALL_BYTES]
    return sorted(files, key=lambda p: (p.stat().st_size, p.name))


def full_set(samples: Path, corpus: Path | None, *, tiny_seeds=(0, 1), other_seeds=(0,),
             originals: bool = True) -> list[Mutation]:
    """Every kind of :data:`KINDS` for every source (``tiny_seeds`` for sources below
    :data:`TINY_BYTES`, ``other_seeds`` otherwise; a source with no seeds is left out),
    with the unmutated source (kind ``original``) unless ``originals`` is False, plus
    :func:`special_inputs`.  Names are unique (``<source stem>.<kind>.<seed>``)."""
    out: list[Mutation] = []
    srcs = sources(samples, corpus)
    for src in srcs:
        seeds = tiny_seeds if src.stat().st_size < TINY_BYTES else other_seeds
        if not seeds:
            continue
        if originals:  # the unmutated file: a reference run (and a guard against screens that reject good files)
            out.append(Mutation(name=f"{src.stem}.original.0", kind="original", data=src.read_bytes()))
        out += mutations(src, seeds, tag=src.stem)
    out += special_inputs(srcs[0], seeds=(0, 1, 2))
    names = [m.name for m in out]
    if len(set(names)) != len(names):
        raise ValueError("mutation names collide")
    return out


# --------------------------------------------------------------------------- outcomes


def violations(inp: Path, out: Path, rc: int | None, stderr: str) -> list[str]:
    """What is wrong with one CLI run on ``inp`` writing ``out`` (alone in its folder):
    ``rc`` None means it timed out.  Empty list: the run behaved (exit 0 with a loadable
    mesh, or exit 2 with exactly one ``ratess: error:`` line naming the file and nothing
    left in the output folder)."""
    bad = []
    if rc is None:
        return ["timed out"]
    if "Traceback" in stderr:
        bad.append("traceback on stderr")
    if rc not in (0, 2):
        bad.append(f"exit code {rc}" + (" (killed by a signal)" if rc < 0 else ""))
    left = sorted(p.name for p in out.parent.iterdir() if p != out)
    if left:
        bad.append(f"files left in the output folder: {left}")
    if rc == 2:
        lines = [l for l in stderr.splitlines() if l.strip()]
        if len(lines) != 1:
            bad.append(f"{len(lines)} lines on stderr, expected one")
        if not lines or not lines[-1].startswith("ratess: error:"):
            bad.append("the error line does not start with 'ratess: error:'")
        elif str(inp) not in lines[-1]:
            bad.append("the error line does not name the file")
        if out.exists():
            bad.append("an output file was written despite the error")
    if rc == 0:
        if not out.is_file():
            bad.append("exit 0 but no output file")
        else:
            import trimesh

            try:
                m = trimesh.load(out, force="mesh")
                if len(m.faces) == 0:
                    bad.append("exit 0 but the output mesh has no triangles")
            except Exception as exc:  # noqa: BLE001 - any failure to load is the finding
                bad.append(f"exit 0 but trimesh cannot load the output: {exc!r}"[:200])
    return bad


def run_one(ratess: str, inp: Path, out: Path, timeout: float, extra=("--tol-rel", "1e-2")) -> tuple[int | None, str, float]:
    """Run ``ratess mesh inp -o out`` with a timeout; ``(exit code or None, stderr,
    seconds)``."""
    import subprocess
    import time

    t0 = time.perf_counter()
    try:
        p = subprocess.run([ratess, "mesh", str(inp), "-o", str(out), *extra], capture_output=True,
                           timeout=timeout, stdin=subprocess.DEVNULL)
        return p.returncode, p.stderr.decode("utf-8", "replace"), time.perf_counter() - t0
    except subprocess.TimeoutExpired as exc:
        err = (exc.stderr or b"").decode("utf-8", "replace")
        return None, err, time.perf_counter() - t0


def _forked_runs(work, jobs: int, timeout: float):
    """Run ``ratess_cli.main.main(argv)`` for each ``(key, argv)`` of ``work`` in a child
    forked from this process after the conversion stack is imported (no interpreter
    start per run), ``jobs`` at a time; yields ``(key, exit code or None on timeout,
    stderr, seconds)``.  A child killed by a signal gives ``-signal``, as subprocess
    does; an exception escaping ``main`` prints its traceback, as the interpreter would."""
    import os
    import signal
    import tempfile
    import time
    import traceback

    import ratess.api  # noqa: F401 - preload everything the children need
    import ratess.export  # noqa: F401
    import ratess.occ.read  # noqa: F401
    import ratess.occ.topology  # noqa: F401
    import ratess_cli.mesh  # noqa: F401
    from ratess_cli.main import main

    pending = list(work)
    running: dict[int, tuple] = {}
    while pending or running:
        while pending and len(running) < jobs:
            key, argv = pending.pop(0)
            err = tempfile.TemporaryFile()
            pid = os.fork()
            if pid == 0:  # the child: behave like the ratess command
                code = 1
                try:
                    os.dup2(err.fileno(), 2)
                    devnull = os.open(os.devnull, os.O_WRONLY)
                    os.dup2(devnull, 1)
                    code = main(argv)
                except SystemExit as exc:
                    code = exc.code if isinstance(exc.code, int) else 1
                except BaseException:  # noqa: BLE001 - what the interpreter would print
                    traceback.print_exc()
                finally:
                    sys.stderr.flush()
                    os._exit(code)
            running[pid] = (key, time.perf_counter(), err)
        time.sleep(0.02)
        for pid, (key, t0, err) in list(running.items()):
            done, status = os.waitpid(pid, os.WNOHANG)
            timed_out = not done and time.perf_counter() - t0 > timeout
            if timed_out:
                os.kill(pid, signal.SIGKILL)
                os.waitpid(pid, 0)
            elif not done:
                continue
            del running[pid]
            err.seek(0)
            text = err.read().decode("utf-8", "replace")
            err.close()
            rc = None if timed_out else (os.waitstatus_to_exitcode(status))
            yield key, rc, text, time.perf_counter() - t0


def hunt(folder: Path, samples: Path, corpus: Path, *, jobs: int = 2, timeout: float = 120.0,
         names: set[str] | None = None):
    """Write the full set (or the mutations called ``names``) into ``folder`` and run each
    through the command's ``main()`` in forked children (see :func:`_forked_runs`),
    ``jobs`` at a time; print one line per run; write ``hunt.json``; return the rows."""
    import json

    folder = Path(folder)
    (folder / "in").mkdir(parents=True, exist_ok=True)
    work, kinds = [], {}
    for mut in full_set(samples, corpus):
        if names is not None and mut.name not in names:
            continue
        inp = folder / "in" / f"{mut.name}{mut.suffix}"
        if not inp.exists():
            write_mutation(mut, folder / "in")
        od = folder / "out" / mut.name
        if od.exists():
            for p in od.iterdir():
                p.unlink()
        od.mkdir(parents=True, exist_ok=True)
        work.append((str(inp), ["mesh", str(inp), "-o", str(od / "out.stl"), "--tol-rel", "1e-2"]))
        kinds[str(inp)] = mut.kind
    random.Random(0).shuffle(work)  # an interrupted hunt has still seen every source and kind
    rows = []
    for inp, rc, err, sec in _forked_runs(work, jobs, timeout):
        out = folder / "out" / Path(inp).name[: -len(Path(inp).suffix)] / "out.stl"
        bad = violations(Path(inp), out, rc, err)
        last = err.strip().splitlines()[-1] if err.strip() else ""
        rows.append({"input": inp, "kind": kinds[inp], "rc": rc, "seconds": round(sec, 2),
                     "violations": bad, "stderr": err[-3000:]})
        print(f"{'BAD ' if bad else 'ok  '}{rc!s:>4} {sec:6.1f}s {Path(inp).name}: {'; '.join(bad) or last[:150]}",
              flush=True)
        (folder / "hunt.json").write_text(json.dumps(rows, indent=1))
    return rows


if __name__ == "__main__":  # a local hunt: python tests/fuzzing.py FOLDER [JOBS]
    root = Path(__file__).resolve().parent.parent
    hunt(Path(sys.argv[1]), root / "samples", root.parent / "shared" / "corpus",
         jobs=int(sys.argv[2]) if len(sys.argv) > 2 else 2)
