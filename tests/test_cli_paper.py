"""Tests of `ratess paper ...` through ratess_cli.main.main."""
from __future__ import annotations

import csv
import io
import json

import pytest

import ratess_cli.paper as cli_paper
from ratess_cli.main import main
from ratess.steps.curves import CURVE_METHODS


def run(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def test_table1_json(capsys):
    rc, out, err = run(capsys, "paper", "table1", "--format", "json")
    assert rc == 0 and err == ""
    t1 = json.loads(out)
    assert t1["eps"] == 0.1
    assert set(t1["measured"]) == set(CURVE_METHODS)
    assert all(len(v) == 8 for v in t1["measured"].values())
    assert t1["printed"]["new"][1] == 0.0549
    assert set(t1["within_printed"]) == set(CURVE_METHODS)


def test_table1_csv_and_text(capsys):
    rc, out, _ = run(capsys, "paper", "table1", "--format", "csv")
    assert rc == 0
    rows = list(csv.DictReader(io.StringIO(out)))
    assert len(rows) == 8 * len(CURVE_METHODS)
    row = next(r for r in rows if r["method"] == "new-tw" and r["curve"] == "C2")
    assert row["printed"] == "0.0551" and row["within_printed"] == "True"
    assert abs(float(row["measured"]) - 0.0551) < 5e-5
    rc, out, _ = run(capsys, "paper", "table1")
    assert rc == 0 and "rel. diff" in out and "exact-D" in out
    rc, out, _ = run(capsys, "paper", "table1", "--eps", "0.5", "--format", "json")
    assert json.loads(out)["rel_diff"] is None


def test_table2_json_csv(capsys):
    rc, out, err = run(capsys, "paper", "table2", "--trials", "30", "--seed", "4", "--format", "json")
    assert rc == 0 and err == ""
    t2 = json.loads(out)
    assert len(t2) == 4
    for r in t2:
        assert r["trials"] == 30 and r["seed"] == 4 and r["cheng_variant"] == "cheng-printed"
        for key in ("new-tw/cheng", "new-tw/approx-D"):
            assert set(r[key]) >= {"mean", "median", "ci95", "printed", "printed_in_ci"}
            assert len(r[key]["ci95"]) == 2
    rc, out, _ = run(capsys, "paper", "table2", "--trials", "30", "--seed", "4", "--format", "csv")
    rows = list(csv.DictReader(io.StringIO(out)))
    assert rc == 0 and len(rows) == 4 * 3
    assert {r["seed"] for r in rows} == {"4"}
    rc, out, _ = run(capsys, "paper", "table2", "--trials", "30")
    assert rc == 0 and "new-tw/approx-D" in out and "seed = 0" in out


def test_paper_alone_prints_both(capsys, monkeypatch):
    monkeypatch.setattr(cli_paper, "DEFAULT_TRIALS", 20)
    rc, out, _ = run(capsys, "paper")
    assert rc == 0
    assert "Table 1" in out and "Table 2" in out and "trials = 20" in out


def test_exact_d(capsys):
    rc, out, _ = run(capsys, "paper", "exact-d", "--format", "json")
    assert rc == 0 and len(json.loads(out)) == 8


@pytest.mark.parametrize("argv", [
    ["paper", "table1", "--eps", "-1"],
    ["paper", "table1", "--eps", "0"],
    ["paper", "table1", "--eps", "nan"],
    ["paper", "table2", "--trials", "1"],
    ["paper", "table2", "--seed", "-3", "--trials", "5"],
])
def test_bad_values_one_line_exit_2(capsys, argv):
    rc, out, err = run(capsys, *argv)
    assert rc == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("ratess: error:")


@pytest.mark.parametrize("argv", [
    ["paper", "table2", "--trials", "x"],
    ["paper", "table1", "--format", "xml"],
    ["paper", "table3"],
])
def test_argparse_errors_exit_2(capsys, argv):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert "error:" in capsys.readouterr().err
