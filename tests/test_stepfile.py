"""The STEP text's screens (ratess.stepfile): the compiled pass against the regular
expressions it stands for, and the whole check against the reference (session 12).
No OCC here."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from ratess import stepfile as S
from ratess.errors import ReadError

CORPUS = Path(__file__).resolve().parent.parent.parent / "shared" / "corpus"
SAMPLES = Path(__file__).resolve().parent.parent / "samples"

needs_kernel = pytest.mark.skipif(not S.COMPILED, reason="ratess._cstepfile is not built")

# pieces of STEP-like text, chosen to meet every branch of the expressions: quotes alone
# and doubled, comment marks, "#" with and without digits and white space, "=" and ";",
# exponents, long digit runs, white space of every kind Python's \s knows
_PIECES = st.one_of(
    st.sampled_from([b"'", b"''", b"/*", b"*/", b"*", b"/", b"#", b"=", b";", b" ", b"\t", b"\n", b"\r", b"\x0b",
                     b"\x0c", b"e", b"E", b"+", b"-", b".", b"(", b")", b",", b"0", b"A", b"x", b"$", b"*/;"]),
    st.integers(0, 10**12).map(lambda i: b"#" + str(i).encode()),
    st.integers(0, 10**6).map(lambda i: str(i).encode()),
    st.integers(95, 110).map(lambda n: b"7" * n),
    st.sampled_from([b"1.0E+300", b"2.E+0100", b"3.5e99", b"1.E-300", b"#00000000012", b"# 12345678901"]),
)
_TEXTS = st.lists(_PIECES, max_size=40).map(b"".join)



def _outcome(fn, data: bytes) -> str:
    try:
        fn("f.stp", data)
    except ReadError as exc:
        return str(exc)
    return "accepted"


@needs_kernel
@given(_TEXTS)
def test_strip_is_the_regular_expression_substitution(data):
    from ratess import _cstepfile

    assert _cstepfile.strip(data) == S._STRING_OR_COMMENT_RE.sub(b"''", data)


@needs_kernel
@pytest.mark.parametrize("data", [b"'ab''", b"'a''b", b"'a''b''c", b"'x", b"x'", b"/* x", b"/*/", b"/**/", b"'/*'*/",
                                  b"/*'*/'", b"''''", b"'''", b"#1=A('a'';b');"])
def test_strip_on_the_backtracking_cases(data):
    # a string reaching the end of the text closes at its last doubled quote; an
    # unterminated string or comment leaves its first character as it is
    from ratess import _cstepfile

    assert _cstepfile.strip(data) == S._STRING_OR_COMMENT_RE.sub(b"''", data)


@needs_kernel
@given(_TEXTS)
def test_scan_finds_the_instances_and_references_or_says_unusual(data):
    from ratess import _cstepfile

    text = S._STRING_OR_COMMENT_RE.sub(b"''", data)
    unusual, ids, offs, refs = _cstepfile.scan(text)
    # whatever the reference could refuse for a number is noted as unusual
    if S._LONG_ID_RE.search(text) or S._BIG_REAL_RE.search(text) or S._may_have_big_real(text):
        assert unusual
    if unusual:
        return
    found = S._INSTANCE_RE.findall(text)
    assert ids.tolist() == [int(n) for n, _ in found]
    assert refs.tolist() == [int(r) for _, body in found for r in S._REF_RE.findall(body)]
    assert np.diff(offs).tolist() == [len(S._REF_RE.findall(body)) for _, body in found]


# whole files: instances with references among few numbers (so repeats and cycles happen),
# bodies with strings and comments holding the characters that matter; a reference is an
# int, other body pieces bytes
_BODY_PIECE = st.one_of(st.integers(1, 12),
                        st.sampled_from([b"'a;#3'", b"'it''s #2;'", b"/* #1; */", b"1.5", b"1.E+300", b",", b" ",
                                         b"\n", b"''", b"A(", b")"]))
_INSTANCES = st.lists(st.tuples(st.integers(1, 12), st.sampled_from([b"=", b" = ", b"\n=", b" ="]),
                                st.lists(_BODY_PIECE, max_size=6)), max_size=12)


def _file(instances, acyclic: bool) -> bytes:
    out = [b"ISO-10303-21;\nHEADER;\nENDSEC;\nDATA;\n"]
    for num, sep, pieces in instances:
        body = b"".join(b"#%d" % p if isinstance(p, int) else p for p in pieces
                        if not (acyclic and isinstance(p, int) and p <= num))
        out.append(b"#%d%sFOO(%s);\n" % (num, sep, body))
    out.append(b"ENDSEC;\nEND-ISO-10303-21;\n")
    return b"".join(out)


@given(_INSTANCES, st.booleans())
def test_the_check_refuses_what_the_reference_refuses(instances, acyclic):
    # acyclic: references only to larger numbers than the instance's own
    data = _file(instances, acyclic)
    assert _outcome(S.check_entity_ids, data) == _outcome(S.check_entity_ids_reference, data)
    if acyclic:
        assert "cycle" not in _outcome(S.check_entity_ids, data)


@given(_TEXTS)
def test_the_check_agrees_with_the_reference_on_any_text(data):
    assert _outcome(S.check_entity_ids, data) == _outcome(S.check_entity_ids_reference, data)


@pytest.mark.parametrize("text, what", [
    (b"#1=A(#2);#2=B(#1);", "cycle"),
    (b"#1=A(#1);", "cycle"),
    (b"#1=A(1.0);#1=A(2.0);", "defined twice"),
    (b"#2147483648=A();", "exceeds"),
    (b"#1=A(1.0E+300);", "beyond"),
])
def test_each_refusal_comes_with_the_references_message(text, what):
    msg = _outcome(S.check_entity_ids, text)
    assert what in msg and msg == _outcome(S.check_entity_ids_reference, text)


def test_accepted_texts():
    # identical repeats, references to undefined numbers, ";" and "#" inside strings and
    # comments, a self-reference inside a comment: nothing to refuse
    for text in (b"#1=A(#2);#1 = A( #2 );", b"#1=A(#99);", b"#1=A('#1;');#2=B(/* #2 */#1);", b""):
        assert _outcome(S.check_entity_ids, text) == "accepted" == _outcome(S.check_entity_ids_reference, text)


@needs_kernel
@given(st.integers(1, 40), st.lists(st.tuples(st.integers(0, 39), st.integers(0, 39)), max_size=80))
def test_has_cycle_is_the_level_by_level_check(n, edges):
    from ratess import _cstepfile

    edges = [(a % n, b % n) for a, b in edges]
    src = np.array([a for a, _ in edges], dtype=np.int64)
    dst = np.array([b for _, b in edges], dtype=np.int64)
    refs = {k: [b + 1 for a, b in edges if a == k] for k in range(n)}
    refs = {k + 1: v for k, v in refs.items()}
    assert _cstepfile.has_cycle(n, src, dst) == S._has_reference_cycle(refs)


def _corpus_files():
    files = sorted(SAMPLES.glob("*.step"))
    if CORPUS.exists():
        files += sorted(p for p in CORPUS.rglob("*") if p.suffix.lower() in (".stp", ".step"))
    return files


@needs_kernel
def test_corpus_files_the_same_either_way():
    from ratess import _cstepfile

    files = _corpus_files()
    assert files
    for f in files:
        data = f.read_bytes()
        text = S._STRING_OR_COMMENT_RE.sub(b"''", data)
        assert _cstepfile.strip(data) == text, f
        unusual, ids, _, refs = _cstepfile.scan(text)
        if not unusual:
            found = S._INSTANCE_RE.findall(text)
            assert ids.tolist() == [int(n) for n, _ in found], f
            assert len(refs) == sum(len(S._REF_RE.findall(b)) for _, b in found), f
        assert _outcome(S.check_entity_ids, data) == _outcome(S.check_entity_ids_reference, data), f
def _naive_cycle(refs):
    state = {}

    def visit(n):
        state[n] = 1
        for c in refs[n]:
            if c not in refs:
                continue
            if state.get(c) == 1 or (c not in state and visit(c)):
                return True
        state[n] = 2
        return False

    return any(n not in state and visit(n) for n in list(refs))


def test_reference_cycle_check_matches_a_naive_walk():
    # the vectorised (Kahn) check against a plain recursive walk, on random entity graphs
    # with and without cycles, references to undefined entities and repeated references
    from hypothesis import given
    from hypothesis import strategies as st

    from ratess.stepfile import _has_reference_cycle

    @given(st.dictionaries(st.integers(1, 40), st.lists(st.integers(1, 50), max_size=4), max_size=30),
           st.booleans())
    def check(refs, acyclic):
        if acyclic:  # keep only references to larger ids: no cycle possible
            refs = {k: [c for c in v if c > k] for k, v in refs.items()}
        assert _has_reference_cycle(refs) == _naive_cycle(refs)
        if acyclic:
            assert not _has_reference_cycle(refs)

    check()


def test_big_real_prefilter_never_hides_a_match():
    # the cheap necessary conditions (_may_have_big_real) against the full pattern, on
    # texts made of number-like pieces: whenever the pattern matches, the prefilter says so
    from hypothesis import given
    from hypothesis import strategies as st

    from ratess.stepfile import _BIG_REAL_RE, _may_have_big_real

    piece = st.one_of(st.sampled_from([b"e", b"E", b"+", b"-", b".", b"#", b"(", b",", b"0", b"x"]),
                      st.integers(0, 10**6).map(lambda i: str(i).encode()),
                      st.integers(95, 110).map(lambda n: b"7" * n))

    @given(st.lists(piece, max_size=30).map(b"".join))
    def check(text):
        if _BIG_REAL_RE.search(text):
            assert _may_have_big_real(text)

    check()
    assert _may_have_big_real(b"#5=(1.0E+300);") and _BIG_REAL_RE.search(b"#5=(1.0E+300);")
    assert not _may_have_big_real(b"#5=(1.0E+30,2.5E-300);")
