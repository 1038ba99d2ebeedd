"""`ratess mesh` on several files and folders: isolated workers (crash, timeout, memory
limit), names, --skip-existing, summary JSON, exit codes, determinism across job counts,
Ctrl-C.  The failures are produced by the test hooks of ratess.batch (RATESS_TEST_*)."""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ratess.batch import SUMMARY_KEYS, FileResult, batch_exit_code, plan_jobs
from ratess_cli.main import main

pytestmark = pytest.mark.occ

TOL = ["--tol-rel", "1e-2"]


def run(args, capsys):
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def leftovers(folder: Path) -> list[Path]:
    return [p for p in folder.rglob("*") if p.name.endswith(".tmp")]


@pytest.fixture
def small_dir(tmp_path, samples_dir):
    """Two small samples in a folder (one in a subfolder)."""
    d = tmp_path / "in"
    (d / "sub").mkdir(parents=True)
    shutil.copy(samples_dir / "sphere.step", d / "sphere.step")
    shutil.copy(samples_dir / "torus.step", d / "sub" / "torus.STP")
    (d / "readme.txt").write_text("not a STEP file\n")
    return d


def test_folder_recursive_summary_and_report_dir(tmp_path, small_dir, capsys):
    out, reps, summ = tmp_path / "out", tmp_path / "reps", tmp_path / "s.json"
    code, stdout, err = run(["mesh", small_dir, "-o", out, *TOL, "--jobs", "2", "--summary", summ,
                             "--report-dir", reps], capsys)
    assert code == 0, err
    assert stdout == ""
    assert sorted(p.relative_to(out).as_posix() for p in out.rglob("*.stl")) == ["sphere.stl", "sub/torus.stl"]
    assert (reps / "sub" / "torus.json").exists() and json.loads((reps / "sphere.json").read_text())["certified"]
    s = json.loads(summ.read_text())
    assert s["exit_code"] == 0 and len(s["files"]) == 2
    for f in s["files"]:
        assert tuple(f) == SUMMARY_KEYS
        assert f["status"] == "ok" and f["exit_code"] == 0 and f["faces"] == 1 and f["triangles"] > 0
        assert f["bound"] <= 1e-2 * 1000 and f["seconds"] > 0 and f["deviation"] is None
        assert Path(f["output"]).exists()
    # the summary table on stderr
    assert "2/2 files ok, exit code 0" in err and "sub/torus.STP" in err


def test_name_collisions_are_avoided(tmp_path, samples_dir):
    d = tmp_path / "in"
    (d / "a").mkdir(parents=True)
    (d / "b").mkdir()
    for p in (d / "a" / "x.step", d / "a" / "x.stp", d / "b" / "x.step", d / "X.Step"):
        shutil.copy(samples_dir / "sphere.step", p)
    other = tmp_path / "other"
    other.mkdir()
    shutil.copy(samples_dir / "sphere.step", other / "x.step")
    jobs = plan_jobs([d, other / "x.step", d / "a" / "x.step"], tmp_path / "out")
    rel = [Path(j.output).relative_to(tmp_path / "out").as_posix() for j in jobs]
    # a/x.step and a/x.stp keep their suffix; X.Step (folder) and x.step (file) collide
    # case-insensitively and keep theirs, then get a number; the repeated file is dropped
    assert rel == ["X.Step.stl", "a/x.step.stl", "a/x.stp.stl", "b/x.stl", "x.step-2.stl"]
    assert len({r.lower() for r in rel}) == len(rel)
    # two folders: each one's files under its own name
    jobs = plan_jobs([d / "a", d / "b"], tmp_path / "out2")
    assert [Path(j.output).relative_to(tmp_path / "out2").as_posix() for j in jobs] == [
        "a/x.step.stl", "a/x.stp.stl", "b/x.stl"]


def test_outputs_identical_across_runs_and_job_counts(tmp_path, samples_dir, capsys):
    files = [samples_dir / "sphere.step", samples_dir / "torus.step", samples_dir / "bracket.step"]
    outs = []
    for n in ("1", "2"):
        out = tmp_path / f"out{n}"
        code, _, err = run(["mesh", *files, "-o", out, *TOL, "--jobs", n], capsys)
        assert code == 0, err
        outs.append(out)
    single = tmp_path / "single.stl"
    code, _, err = run(["mesh", samples_dir / "bracket.step", "-o", single, *TOL], capsys)
    assert code == 0, err
    for f in files:
        a = (outs[0] / f"{f.stem}.stl").read_bytes()
        assert a == (outs[1] / f"{f.stem}.stl").read_bytes()
    assert single.read_bytes() == (outs[0] / "bracket.stl").read_bytes()


def test_skip_existing_resumes(tmp_path, small_dir, capsys):
    out, summ = tmp_path / "out", tmp_path / "s.json"
    (out).mkdir()
    shutil.copy(small_dir / "readme.txt", out / "sphere.stl")  # pretend a previous run wrote it
    code, _, err = run(["mesh", small_dir, "-o", out, *TOL, "--skip-existing", "--summary", summ], capsys)
    assert code == 0, err
    files = {Path(f["input"]).name: f for f in json.loads(summ.read_text())["files"]}
    assert files["sphere.step"]["status"] == "skipped" and files["sphere.step"]["exit_code"] == 0
    assert (out / "sphere.stl").read_text() == "not a STEP file\n"  # left alone
    assert files["torus.STP"]["status"] == "ok" and (out / "sub" / "torus.stl").exists()


def hooked_dir(tmp_path, samples_dir, bad_name):
    d = tmp_path / "in"
    d.mkdir()
    shutil.copy(samples_dir / "sphere.step", d / "good.step")
    shutil.copy(samples_dir / "sphere.step", d / bad_name)
    return d


def summary_by_name(path):
    s = json.loads(path.read_text())
    return s["exit_code"], {Path(f["input"]).name: f for f in s["files"]}


def test_segfault_fails_that_file_only(tmp_path, samples_dir, capsys, monkeypatch):
    monkeypatch.setenv("RATESS_TEST_SEGFAULT", "crash.step")
    d = hooked_dir(tmp_path, samples_dir, "crash.step")
    out, summ = tmp_path / "out", tmp_path / "s.json"
    code, _, err = run(["mesh", d, "-o", out, *TOL, "--jobs", "2", "--summary", summ], capsys)
    assert code == 2
    code_s, files = summary_by_name(summ)
    assert code_s == 2
    assert files["crash.step"]["status"] == "crashed" and files["crash.step"]["message"] == "crashed (signal 11)"
    assert files["crash.step"]["exit_code"] == 2 and not (out / "crash.stl").exists()
    assert files["good.step"]["status"] == "ok" and (out / "good.stl").exists()
    assert "crash.step: crashed (signal 11)" in err
    assert leftovers(out) == []


def test_timeout_fails_that_file_only(tmp_path, samples_dir, capsys, monkeypatch):
    monkeypatch.setenv("RATESS_TEST_HANG", "hang.step")
    d = hooked_dir(tmp_path, samples_dir, "hang.step")
    out, summ = tmp_path / "out", tmp_path / "s.json"
    t0 = time.monotonic()
    # the timeout leaves the good file (0.4-1.6 s on a loaded machine) a wide margin
    code, _, err = run(["mesh", d, "-o", out, *TOL, "--jobs", "2", "--timeout", "6", "--summary", summ], capsys)
    assert time.monotonic() - t0 < 60
    assert code == 3, err
    _, files = summary_by_name(summ)
    assert files["hang.step"]["status"] == "timeout" and files["hang.step"]["message"] == "timed out after 6 s"
    assert files["hang.step"]["exit_code"] == 3
    assert files["good.step"]["status"] == "ok"
    assert leftovers(out) == []


def vm_size_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmSize:"):
            return int(line.split()[1]) / 1024
    pytest.skip("no /proc/self/status")


def test_memory_limit_fails_that_file_only(tmp_path, samples_dir, capsys, monkeypatch):
    import ratess.batch

    ratess.batch.preload()
    limit = int(vm_size_mb() + 1500)  # the forked worker starts with this process's mappings
    monkeypatch.setenv("RATESS_TEST_ALLOCATE", "big.step")
    d = hooked_dir(tmp_path, samples_dir, "big.step")
    out, summ = tmp_path / "out", tmp_path / "s.json"
    code, _, err = run(["mesh", d, "-o", out, *TOL, "--max-memory", limit, "--summary", summ], capsys)
    assert code == 3, err
    _, files = summary_by_name(summ)
    assert files["big.step"]["status"] == "out of memory"
    assert files["big.step"]["message"] == f"out of memory (limit {limit} MB)"
    assert files["good.step"]["status"] == "ok"


def test_bad_inputs_in_a_batch_exit_2_each(tmp_path, samples_dir, capsys):
    d = tmp_path / "in"
    d.mkdir()
    shutil.copy(samples_dir / "sphere.step", d / "good.step")
    (d / "text.step").write_text("hello, I am not a STEP file\n")
    (d / "empty.stp").write_bytes(b"")
    src = (samples_dir / "bracket.step").read_bytes()
    (d / "truncated.step").write_bytes(src[: len(src) // 3])
    out, summ = tmp_path / "out", tmp_path / "s.json"
    code, _, err = run(["mesh", d, "-o", out, *TOL, "--summary", summ], capsys)
    assert code == 2
    _, files = summary_by_name(summ)
    assert {n: f["exit_code"] for n, f in files.items()} == {
        "empty.stp": 2, "good.step": 0, "text.step": 2, "truncated.step": 2}
    for n, f in files.items():
        if n != "good.step":
            assert f["status"] == "failed" and n in f["message"] and "\n" not in f["message"]
            assert not Path(f["output"]).exists()
    assert sorted(p.name for p in out.iterdir()) == ["good.stl"]


def test_batch_exit_code_is_the_largest():
    def r(code):
        return FileResult(input="a", output="b", status="x", exit_code=code)

    assert batch_exit_code([]) == 0
    assert batch_exit_code([r(0), r(1)]) == 1
    assert batch_exit_code([r(1), r(2), r(0)]) == 2
    assert batch_exit_code([r(3), r(2)]) == 3


def test_batch_check_reports_deviation(tmp_path, samples_dir, capsys):
    out, summ = tmp_path / "out", tmp_path / "s.json"
    code, _, err = run(["mesh", samples_dir / "sphere.step", samples_dir / "torus.step", "-o", out, *TOL,
                        "--check", "--summary", summ], capsys)
    assert code == 0, err
    for f in json.loads(summ.read_text())["files"]:
        assert f["deviation"] is not None and 0 < f["deviation"] <= f["bound"] * 1.0001
    assert "deviation" in err.splitlines()[0]


def test_single_file_segfault_is_one_line_exit_2(tmp_path, samples_dir, capsys, monkeypatch):
    src = tmp_path / "crash.step"
    shutil.copy(samples_dir / "sphere.step", src)
    monkeypatch.setenv("RATESS_TEST_SEGFAULT", "crash.step")
    out, summ = tmp_path / "o.stl", tmp_path / "s.json"
    code, _, err = run(["mesh", src, "-o", out, *TOL, "--summary", summ], capsys)
    assert code == 2
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert lines == [f"ratess: error: {src}: crashed (signal 11)"]
    assert not out.exists()
    s = json.loads(summ.read_text())
    assert s["exit_code"] == 2 and tuple(s["files"][0]) == SUMMARY_KEYS and s["files"][0]["status"] == "crashed"


def test_single_file_skip_existing(tmp_path, samples_dir, capsys):
    out = tmp_path / "o.stl"
    out.write_bytes(b"previous")
    code, _, err = run(["mesh", samples_dir / "sphere.step", "-o", out, *TOL, "--skip-existing"], capsys)
    assert code == 0 and "skipped" in err and out.read_bytes() == b"previous"


def test_single_file_timeout_exit_3(tmp_path, samples_dir, capsys, monkeypatch):
    src = tmp_path / "hang.step"
    shutil.copy(samples_dir / "sphere.step", src)
    monkeypatch.setenv("RATESS_TEST_HANG", "hang.step")
    code, _, err = run(["mesh", src, "-o", tmp_path / "o.stl", *TOL, "--timeout", "0.5"], capsys)
    assert code == 3
    assert err.strip() == f"ratess: error: {src}: timed out after 0.5 s"


def test_hooks_are_inert_without_their_variable(tmp_path, samples_dir, capsys, monkeypatch):
    for var in ("RATESS_TEST_SEGFAULT", "RATESS_TEST_HANG", "RATESS_TEST_ALLOCATE", "RATESS_TEST_KILL_WORKER"):
        monkeypatch.delenv(var, raising=False)
    src = tmp_path / "crash.step"
    shutil.copy(samples_dir / "sphere.step", src)
    code, _, err = run(["mesh", src, "-o", tmp_path / "o.stl", *TOL, "--no-isolation"], capsys)
    assert code == 0, err


def test_verbose_logs_and_quiet(tmp_path, samples_dir, capsys):
    code, _, err = run(["-v", "mesh", samples_dir / "sphere.step", "-o", tmp_path / "o.stl", *TOL], capsys)
    assert code == 0 and "ratess: INFO: ratess.batch: started" in err
    code, _, err = run(["mesh", samples_dir / "sphere.step", "-o", tmp_path / "o.stl", *TOL, "-q"], capsys)
    assert code == 0 and "INFO" not in err


def test_progress_callback_reaches_the_total(samples_dir):
    from ratess.api import convert

    calls = []
    conv = convert(samples_dir / "bracket.step", tol_rel=1e-2, progress=lambda d, n: calls.append((d, n)))
    n = len(conv.model.faces)
    assert calls[-1] == (n, n) and len(calls) > n // 2
    assert all(c[1] == n for c in calls) and [c[0] for c in calls] == sorted(c[0] for c in calls)


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.slow
def test_ctrl_c_stops_cleanly(tmp_path, samples_dir):
    d = hooked_dir(tmp_path, samples_dir, "hang.step")
    out, summ = tmp_path / "out", tmp_path / "s.json"
    env = dict(os.environ, RATESS_TEST_HANG="hang.step")
    # Ctrl-C's default action in the child, whatever this process inherited: a test run
    # started in the background by a shell without job control has SIGINT ignored, the
    # CLI then inherits that, and Python installs no KeyboardInterrupt for it (session 17)
    proc = subprocess.Popen([sys.executable, "-m", "ratess_cli", "mesh", str(d), "-o", str(out), *TOL,
                             "--jobs", "2", "--summary", str(summ)], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=_default_sigint)
    try:
        deadline = time.monotonic() + 120
        while not (out / "good.stl").exists() and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.1)
        assert (out / "good.stl").exists()
        time.sleep(1.0)  # let the supervisor collect good.step's result
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    code, files = summary_by_name(summ)
    assert code == 130
    assert files["hang.step"]["status"] == "interrupted" and files["good.step"]["status"] == "ok"
    assert sorted(p.name for p in out.iterdir()) == ["good.stl"]


def test_a_real_occ_crash_is_one_line_exit_2(tmp_path, samples_dir, capsys):
    # bracket.step with 20 bytes replaced: OCC's STEP transfer segfaults on it (seen with
    # cadquery-ocp-novtk 8.0.1.1); isolated, it is one line and exit code 2 (also if a
    # later OCC reads it without crashing and ratess rejects it)
    import random

    rnd = random.Random(1)
    b = bytearray((samples_dir / "bracket.step").read_bytes())
    for _ in range(20):
        k = rnd.randrange(len(b))
        b[k] = rnd.randrange(32, 127)
    src = tmp_path / "fuzz0.step"
    src.write_bytes(bytes(b))
    out = tmp_path / "o.stl"
    code, _, err = run(["mesh", src, "-o", out, *TOL], capsys)
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert code == 2 and len(lines) == 1 and lines[0].startswith("ratess: error:") and "fuzz0.step" in lines[0]
    assert not out.exists()


def test_fork_server_launcher(tmp_path, samples_dir, monkeypatch):
    # the launcher of Dask tasks: a single-threaded fork server subprocess forks the workers
    from ratess.batch import Job, Options, run_local, stop_fork_server

    stop_fork_server()
    monkeypatch.setenv("RATESS_TEST_SEGFAULT", "crash.step")
    monkeypatch.setenv("RATESS_TEST_HANG", "hang.step")
    jobs = []
    for name in ("crash.step", "hang.step", "good.step"):
        shutil.copy(samples_dir / "sphere.step", tmp_path / name)
        jobs.append(Job(str(tmp_path / name), str(tmp_path / name.replace(".step", ".stl"))))
    try:
        res = run_local(jobs, Options(tol_rel=1e-2, timeout=6.5), n_jobs=2, launcher="server")
    finally:
        stop_fork_server()
    assert [(r.status, r.exit_code, r.message) for r in res] == [
        ("crashed", 2, "crashed (signal 11)"), ("timeout", 3, "timed out after 6.5 s"), ("ok", 0, "")]
    assert sorted(p.name for p in tmp_path.iterdir() if p.suffix == ".stl") == ["good.stl"]
    # the same bytes as a forked worker gives
    ref = tmp_path / "ref.stl"
    assert run_local([Job(jobs[2].input, str(ref))], Options(tol_rel=1e-2))[0].status == "ok"
    assert ref.read_bytes() == (tmp_path / "good.stl").read_bytes()


def test_a_failed_check_is_exit_1_and_a_worse_file_wins(tmp_path, samples_dir, capsys, monkeypatch):
    # simulate a measurement above the tolerance (the forked workers inherit the patch)
    import dataclasses

    import ratess.verify

    real = ratess.verify.measure

    def inflated(*a, **kw):
        dev = real(*a, **kw)
        return dataclasses.replace(dev, mesh_to_brep_max=dev.mesh_to_brep_max * 1000)

    monkeypatch.setattr(ratess.verify, "measure", inflated)
    d = tmp_path / "in"
    d.mkdir()
    shutil.copy(samples_dir / "sphere.step", d / "a.step")
    out, summ = tmp_path / "out", tmp_path / "s.json"
    code, _, err = run(["mesh", d, "-o", out, *TOL, "--check", "--summary", summ], capsys)
    assert code == 1, err
    _, files = summary_by_name(summ)
    f = files["a.step"]
    assert f["status"] == "verify failed" and f["exit_code"] == 1 and f["deviation"] > f["bound"]
    assert (out / "a.stl").exists()  # the mesh is written; the check only measures it
    (d / "bad.step").write_text("not STEP\n")
    code, _, err = run(["mesh", d, "-o", tmp_path / "out2", *TOL, "--check"], capsys)
    assert code == 2, err


def test_bad_arguments_stop_a_batch_before_any_work(tmp_path, small_dir, capsys):
    for args in (["--tol", "0"], ["--tol-rel", "nan"], ["--tol", "1", "--method", "nope"], ["--tol", "1", "--timeout", "-1"]):
        out = tmp_path / "out"
        code, _, err = run(["mesh", small_dir, "-o", out, *args], capsys)
        assert code == 2 and len(err.strip().splitlines()) == 1 and err.startswith("ratess: error:"), err
        assert not out.exists()
    code, _, err = run(["mesh", small_dir, "-o", tmp_path / "out.stl", *TOL], capsys)
    assert code == 2 and "names a folder" in err and not (tmp_path / "out.stl").exists()
    code, _, err = run(["mesh", small_dir, tmp_path / "missing.step", "-o", tmp_path / "out", *TOL], capsys)
    assert code == 2 and "missing.step" in err and not (tmp_path / "out").exists()
