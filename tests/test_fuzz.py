"""Inputs that cannot break it: mutated STEP files through the real command line.

Every mutation (tests/fuzzing.py: truncation, flipped and deleted bytes, dropped or
duplicated lines and entities, absurd numbers, NaN/INF, huge integers and ids, missing
and cyclic references, changed entity types, broken sections, empty and binary files, a
valid file renamed .txt, a directory named x.step) is run through ``ratess mesh`` in a
subprocess with a timeout.  Each must end with exit 0 and a mesh trimesh loads, or exit 2
with exactly one ``ratess: error: <file>: ...`` line and nothing left in the output
folder — never a traceback, a signal, or a hang.

Two parts: ~70 individual CLI runs (parametrized; xdist spreads them over the cores),
and the full set (several hundred) through the batch mode ``ratess mesh DIR -o OUTDIR
--jobs 2``, which runs only when the CLI has ``--jobs``.
"""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import fuzzing  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
SAMPLES = ROOT / "samples"
CORPUS = ROOT.parent / "shared" / "corpus"
RATESS = str(Path(sys.executable).parent / "ratess")
TIMEOUT = 60.0

#: Mutations that kill the process inside OpenCASCADE (a signal, not an exception): they
#: can only become exit 2 once the conversion runs in an isolated worker (branch batch).
#: Kept out of the individual runs until then; the batch part runs them.  All 13 of the
#: full set (python tests/fuzzing.py DIR, 618 runs) die in ``STEPCAFControl_Reader.Transfer``
#: on a reference to a missing entity or one of the wrong type, which the transfer
#: dereferences: bolt-colored-faces.truncate_keep_trailer.0, bracket.drop_entities.0,
#: bug24283_spheres.{drop_entities.1, drop_lines.0, header_only.1},
#: bug25169_box-openshell.{drop_entities.1, missing_refs.1},
#: bug28414_bug_toroidal_surface.drop_params.1 (a unit entity cut short),
#: freeform.{drop_lines.0, missing_refs.0}, torus.missing_refs.0, vase.drop_entities.{0,1}.
#: Only torus.missing_refs.0 is in the individual set.  Every CLI conversion runs in an
#: isolated worker process (ratess/batch.py), so these end as one line "crashed (signal
#: 11)" with exit 2 like any other bad input, and nothing needs to be left out here.
NEEDS_ISOLATION: set[str] = set()

#: The individual runs: every kind on the smallest sample, plus every kind on one other
#: small source (rotating through them), plus the special inputs.
_INDIVIDUAL_SOURCES = ("sphere", "torus", "vase", "bug24283_spheres", "bug25169_box-openshell",
                       "bug28414_bug_toroidal_surface", "freeform", "bug28366_fuselage")


def _individual_set() -> list[fuzzing.Mutation]:
    srcs = {p.stem: p for p in fuzzing.sources(SAMPLES, CORPUS)}
    others = [s for s in _INDIVIDUAL_SOURCES[1:] if s in srcs]
    out = []
    for k, kind in enumerate(fuzzing.KINDS):
        out += fuzzing.mutations(srcs["sphere"], (0,), (kind,), tag="sphere")
        for j, seed in ((k, 1), (k + 3, 0)):
            other = others[j % len(others)]
            out += fuzzing.mutations(srcs[other], (seed,), (kind,), tag=other)
    out += fuzzing.special_inputs(SAMPLES / "sphere.step", seeds=(0, 1, 2))
    return [m for m in out if m.name not in NEEDS_ISOLATION]


INDIVIDUAL = _individual_set()


def _run(mut: fuzzing.Mutation, tmp_path: Path):
    inp = fuzzing.write_mutation(mut, tmp_path / "in")
    outdir = tmp_path / "out"
    outdir.mkdir()
    out = outdir / "out.stl"
    rc, err, _ = fuzzing.run_one(RATESS, inp, out, TIMEOUT)
    return inp, out, rc, err


@pytest.mark.slow
@pytest.mark.parametrize("mut", INDIVIDUAL, ids=[m.name for m in INDIVIDUAL])
def test_mutation_through_cli(mut, tmp_path):
    (tmp_path / "in").mkdir()
    inp, out, rc, err = _run(mut, tmp_path)
    bad = fuzzing.violations(inp, out, rc, err)
    assert not bad, f"{mut.name} ({mut.kind}): {bad}; exit {rc}; stderr:\n{err[-2000:]}"


def test_generator_is_deterministic_and_covers_every_kind():
    a = fuzzing.full_set(SAMPLES, CORPUS)
    b = fuzzing.full_set(SAMPLES, CORPUS)
    assert [(m.name, m.data) for m in a] == [(m.name, m.data) for m in b]
    kinds = {m.kind for m in a}
    assert set(fuzzing.KINDS) | {"empty", "binary", "renamed_txt", "directory"} <= kinds
    assert len(a) >= 300
    src = (SAMPLES / "sphere.step").read_bytes()
    for kind in fuzzing.KINDS:  # each kind changes the bytes of a real file
        m = fuzzing.mutate(src, kind, 0)
        assert m is not None and m != src, kind


def test_step_parser_round_trips_the_samples():
    for p in fuzzing.sources(SAMPLES, None):
        sf = fuzzing.parse_step(p.read_bytes())
        assert sf is not None and len(sf.statements) > 10
        assert sf.head.rstrip().endswith(";") and sf.tail.startswith("ENDSEC")
        again = fuzzing.parse_step(sf.render())
        assert again.statements == sf.statements


def test_output_equal_to_input_is_refused(tmp_path):
    inp = tmp_path / "part.stl"  # a STEP file whose name is the output's
    data = (SAMPLES / "sphere.step").read_bytes()
    inp.write_bytes(data)
    p = subprocess.run([RATESS, "mesh", str(inp), "-o", str(inp), "--tol-rel", "1e-2"],
                       capture_output=True, text=True, timeout=TIMEOUT)
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("ratess: error:") and "Traceback" not in p.stderr
    assert inp.read_bytes() == data
    assert sorted(x.name for x in tmp_path.iterdir()) == ["part.stl"]


def test_output_hard_linked_to_the_input_is_refused(tmp_path):
    inp = tmp_path / "part.step"
    data = (SAMPLES / "sphere.step").read_bytes()
    inp.write_bytes(data)
    out = tmp_path / "mesh.stl"
    out.hardlink_to(inp)
    p = subprocess.run([RATESS, "mesh", str(inp), "-o", str(out), "--tol-rel", "1e-2"],
                       capture_output=True, text=True, timeout=TIMEOUT)
    assert p.returncode == 2 and p.stderr.startswith("ratess: error:"), p.stderr
    assert inp.read_bytes() == data and out.read_bytes() == data


def _bad_inputs():
    """Inputs that must fail, each at a different stage: the header check, the id screen,
    the parser's check list, the geometry screen after the transfer."""
    sphere = (SAMPLES / "sphere.step").read_bytes()
    return {
        "truncated": sphere[: len(sphere) // 2],
        "cycle": sphere.replace(b"#18 = FACE_BOUND('',#19,.T.);", b"#18 = FACE_BOUND('',#18,.T.);"),
        "nan": sphere.replace(b"#12 = CARTESIAN_POINT('',(0.,0.,0.));", b"#12 = CARTESIAN_POINT('',(0.,NaN,0.));"),
        "zero_radius": sphere.replace(b"#22 = SPHERICAL_SURFACE('',#23,25.);", b"#22 = SPHERICAL_SURFACE('',#23,0.);"),
        "binary": bytes(range(256)) * 8,
    }


@pytest.mark.parametrize("kind", sorted(_bad_inputs()))
def test_failed_run_does_not_clobber_an_existing_output(tmp_path, kind):
    data = _bad_inputs()[kind]
    assert data != (SAMPLES / "sphere.step").read_bytes()  # the replacement took place
    inp = tmp_path / "bad.step"
    inp.write_bytes(data)
    outdir = tmp_path / "out"
    outdir.mkdir()
    out = outdir / "mesh.stl"
    out.write_bytes(b"sentinel: must survive a failed run\n")
    rc, err, _ = fuzzing.run_one(RATESS, inp, out, TIMEOUT)
    assert rc == 2, err
    assert len(err.strip().splitlines()) == 1 and err.startswith(f"ratess: error: {inp}:"), err
    assert out.read_bytes() == b"sentinel: must survive a failed run\n"
    assert [p.name for p in outdir.iterdir()] == ["mesh.stl"]


@pytest.mark.occ
def test_vertex_normals_at_a_pole_are_not_zero():
    """bug28366's fuselage nose is a collapsed edge where the surface normal vanishes:
    the vertex normals there came out zero and writing any format failed."""
    import numpy as np

    from ratess.api import convert

    conv = convert(CORPUS / "occt" / "bug28366_fuselage.stp", tol_rel=1e-2, allow_partial=True)
    for b in conv.result.bodies:
        assert np.all(np.linalg.norm(b.normals, axis=1) > 0.5)


def _has_batch_mode() -> bool:
    p = subprocess.run([RATESS, "mesh", "--help"], capture_output=True, text=True, timeout=TIMEOUT)
    return "--jobs" in p.stdout


#: the batch part: every kind for the sources below fuzzing.TINY_BYTES with two seeds and
#: one seed for the others, plus the special inputs (the count is asserted below).
BATCH_TIMEOUT = 60


@pytest.mark.slow
def test_full_set_through_batch_mode(tmp_path):
    if not _has_batch_mode():
        pytest.skip("`ratess mesh --help` has no --jobs: batch mode not merged yet")
    muts = [m for m in fuzzing.full_set(SAMPLES, CORPUS, tiny_seeds=(0, 1), other_seeds=())]
    assert len(muts) >= 300
    indir = tmp_path / "in"
    indir.mkdir()
    for m in muts:
        fuzzing.write_mutation(m, indir)
    outdir = tmp_path / "out"
    outdir.mkdir()
    summary = tmp_path / "s.json"
    cmd = [RATESS, "mesh", str(indir), "-o", str(outdir), "--jobs", "2", "--timeout", str(BATCH_TIMEOUT),
           "--summary", str(summary), "--tol-rel", "1e-2"]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=60 * 30)
    assert "Traceback" not in p.stderr, p.stderr[-3000:]
    assert p.returncode in (0, 2), p.stderr[-3000:]
    s = json.loads(summary.read_text())
    assert s["exit_code"] == p.returncode
    files = s["files"]
    step_inputs = {str(x.resolve()) for x in indir.iterdir() if x.is_file() and x.suffix in (".step", ".stp")}
    seen = {str(Path(f["input"]).resolve()) for f in files}
    assert step_inputs <= seen, sorted(step_inputs - seen)[:10]
    bad = []
    for f in files:
        msg = f.get("message") or ""
        if f["exit_code"] not in (0, 2):
            bad.append((f["input"], f"exit code {f['exit_code']}", msg[:200]))
        if "\n" in msg.strip() or "Traceback" in msg:
            bad.append((f["input"], "message is not one line", msg[:200]))
        if f["exit_code"] == 2:
            if f.get("output") and Path(f["output"]).exists():
                bad.append((f["input"], "output written despite the error", f["output"]))
        elif f["exit_code"] == 0:
            import trimesh

            out = Path(f["output"])
            if not out.is_file() or len(trimesh.load(out, force="mesh").faces) == 0:
                bad.append((f["input"], "exit 0 without a loadable mesh", str(out)))
    left = [x.name for x in outdir.rglob("*") if x.name.endswith(".tmp")]
    assert not left, left[:10]
    assert not bad, bad[:20]
