"""`ratess mesh --scheduler`: the same batch on a Dask cluster (a LocalCluster of two worker
processes here), with a file whose conversion segfaults (the subprocess dies, not the
Dask worker) and a file whose task kills its Dask worker (test hooks of ratess.batch)."""
from __future__ import annotations

import json
import logging
import os
import shutil
from pathlib import Path

import dask
import pytest
from distributed import LocalCluster

from ratess_cli.main import main

pytestmark = [pytest.mark.occ, pytest.mark.slow]

HOOKS = {"RATESS_TEST_SEGFAULT": "crash.step", "RATESS_TEST_KILL_WORKER": "killer.step"}


@pytest.fixture(scope="module")
def cluster():
    # the workers inherit the hooks' variables from this process when they are spawned
    saved = {k: os.environ.get(k) for k in HOOKS}
    os.environ.update(HOOKS)
    # allowed-failures 1: a task whose worker dies twice is given up (KilledWorker), which
    # keeps the test short (the default 3 means four worker restarts); worker-saturation
    # 1.0: a worker holds only the task it runs, so a dying worker takes no other task with it
    cfg = {"distributed.scheduler.allowed-failures": 1, "distributed.scheduler.worker-saturation": 1.0}
    try:
        with dask.config.set(cfg), LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                                dashboard_address=None, silence_logs=logging.CRITICAL) as c:
            yield c
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def test_dask_batch_survives_a_crash_and_a_dying_worker(tmp_path, samples_dir, cluster, capsys):
    d = tmp_path / "in"
    d.mkdir()
    shutil.copy(samples_dir / "sphere.step", d / "good.step")
    shutil.copy(samples_dir / "sphere.step", d / "crash.step")
    shutil.copy(samples_dir / "sphere.step", d / "killer.step")
    out, summ = tmp_path / "out", tmp_path / "s.json"
    code = main(["mesh", str(d), "-o", str(out), "--tol-rel", "1e-2", "--scheduler", cluster.scheduler_address,
                 "--summary", str(summ)])
    err = capsys.readouterr().err
    assert code == 2, err
    s = json.loads(summ.read_text())
    assert s["exit_code"] == 2
    files = {Path(f["input"]).name: f for f in s["files"]}
    assert list(files) == ["crash.step", "good.step", "killer.step"]
    assert files["good.step"]["status"] == "ok" and files["good.step"]["triangles"] > 0
    assert files["crash.step"]["status"] == "crashed" and files["crash.step"]["message"] == "crashed (signal 11)"
    assert files["killer.step"]["status"] == "worker died" and files["killer.step"]["exit_code"] == 2
    assert "KilledWorker" in files["killer.step"]["message"]
    assert sorted(p.name for p in out.iterdir()) == ["good.stl"]
    assert "1/3 files ok, exit code 2" in err
    # the same bytes as a local run
    local = tmp_path / "local.stl"
    assert main(["mesh", str(samples_dir / "sphere.step"), "-o", str(local), "--tol-rel", "1e-2"]) == 0
    assert local.read_bytes() == (out / "good.stl").read_bytes()
