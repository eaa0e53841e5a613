"""``fbr benchmark``: refusals, and the same files from one process, two processes and a Dask cluster."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from fbr_core.benchmark.report import ranking
from fbr_core.errors import SimulationError
from tests.helpers import cli, local_dask_cluster

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("argv, fault", [
    (["--controllers", "pi,nope"], "--controllers"),
    (["--controllers", "pi,"], "--controllers"),
    (["--workers", "0"], "--workers"),
    (["--workers", "2", "--scheduler", "tcp://127.0.0.1:8786"], "--workers"),
    (["--scheduler", "127.0.0.1:8786"], "--scheduler"),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path, argv, fault):
    code, out, err = cli("benchmark", "--quick", "--quiet", "--out", str(tmp_path / "b"), *argv)
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and fault in err
    assert not (tmp_path / "b").exists()  # refused before anything was made


def test_an_out_that_is_a_file_is_refused(tmp_path):
    (tmp_path / "f").write_text("x")
    code, _, err = cli("benchmark", "--quick", "--quiet", "--out", str(tmp_path / "f"))
    assert code == 2 and "a directory" in err


def test_a_failed_open_loop_cannot_be_normalised():
    runs = [{"entry": "open", "controller": "open", "params": {}, "scenario": "dilution", "plant": "plug",
             "status": "failed", "message": "boom", "iae": None},
            {"entry": "mpc", "controller": "mpc", "params": {}, "scenario": "dilution", "plant": "plug",
             "status": "ok", "message": "", "iae": 0.1}]
    with pytest.raises(SimulationError, match="open loop failed"):
        ranking(runs)


def _files(folder: Path) -> tuple:
    return (folder / "benchmark.md").read_text(), json.loads((folder / "benchmark.json").read_text())


@pytest.mark.slow
def test_the_same_numbers_here_on_two_processes_and_on_dask(tmp_path):
    args = ["benchmark", "--quick", "--quiet", "--controllers", "mpc"]
    code, out, _ = cli(*args, "--workers", "1", "--json", "--out", str(tmp_path / "one"))
    assert code == 0
    md, doc = _files(tmp_path / "one")
    assert json.loads(out) == doc
    assert [r["entry"] for r in doc["runs"]][::12] == ["open", "pi_reference", "mpc"]
    assert len(doc["runs"]) == 3 * 12 and all(r["status"] == "ok" for r in doc["runs"])
    rank = doc["ranking"]
    assert [r["overall"] for r in rank] == sorted(r["overall"] for r in rank)
    assert next(r for r in rank if r["entry"] == "open")["overall"] == pytest.approx(1.0)
    assert next(r for r in rank if r["entry"] == "pi_reference")["vs_pi"] == pytest.approx(1.0)
    html = (tmp_path / "one" / "benchmark.html").read_text()
    assert "<script src=" not in html and "dilution/Pe50" in html
    assert cli(*args, "--workers", "2", "--out", str(tmp_path / "two"))[0] == 0
    assert _files(tmp_path / "two") == (md, doc)
    with local_dask_cluster(tmp_path, ROOT) as (address, _):
        assert cli(*args, "--scheduler", address, "--out", str(tmp_path / "dask"))[0] == 0
    assert _files(tmp_path / "dask") == (md, doc)


@pytest.mark.slow
def test_tuned_adds_the_least_iae_grid_point_as_an_entry(tmp_path):
    code, out, err = cli("benchmark", "--quick", "--quiet", "--tuned", "--controllers", "pi", "--workers", "2",
                         "--json", "--out", str(tmp_path))
    assert code == 0
    assert "84 runs (48 scored, 36 of the tuning grids)" in err  # open, pi_reference, pi, pi_tuned
    doc = json.loads(out)
    (row,) = doc["tuning"]
    assert row["controller"] == "pi" and row["points"] == 36 and 0 < row["completed"] <= 36
    tuned = [r for r in doc["runs"] if r["entry"] == "pi_tuned"]
    assert len(tuned) == 12 and tuned[0]["params"] == row["best"]
    dry = next(r for r in tuned if r["scenario"] == "dry_weather" and r["plant"] == "plug")
    assert dry["iae"] == row["iae"]  # the same case as the grid's best point: the same number
    default = next(r for r in doc["runs"] if r["entry"] == "pi" and r["scenario"] == "dry_weather"
                   and r["plant"] == "plug")
    assert default["status"] == "failed" or default["iae"] >= row["iae"]
    assert "pi_tuned" in (tmp_path / "benchmark.md").read_text()
