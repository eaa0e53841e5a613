"""fbr sweep and fbr_core.sweep: SPEC parsing, grid and samples, rows and faults, workers, files, resume, Dask.

The Dask tests start their own scheduler and workers, every one bound to 127.0.0.1.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import fbr_core
from fbr_core.cli import main
from fbr_core.errors import InputError
from fbr_core.experiment.scenarios import scenario_settings
from fbr_core.studies.evaluate import MEASURES, Measure
from fbr_core.studies.sweep import parse_spec, points_of, read_rows, sweep, write_plot, write_rows
from tests.helpers import local_dask_cluster

ROOT = Path(__file__).resolve().parents[2]
FBR = [sys.executable, "-m", "fbr_core.cli"]
VERDICTS = ("stable", "max_real", "minimum_phase", "zero_dynamics_max_real", "closed_loop_stable",
            "closed_loop_max_real")
RUN_MEASURES = ("S_out_final", "iae", "iae_after", "max_dev_after", "settling_after", "F_tv")


@pytest.fixture(scope="module")
def fig5():
    return scenario_settings("fig5")


# --- SPEC -----------------------------------------------------------------------------------------------------

def test_linear_log_and_list_specs():
    assert parse_spec("lam", "0.5:5:10").values == tuple(np.linspace(0.5, 5, 10))
    log = parse_spec("Kp", "0.01:1:3:log")
    assert np.allclose(log.values, [0.01, 0.1, 1.0]) and log.log
    assert parse_spec("p", "3,4,5").values == (3, 4, 5) and all(type(v) is int for v in parse_spec("p", "3,4,5").values)
    assert parse_spec("p", "3:5:3").values == (3, 4, 5)
    assert parse_spec("method", "collocation,upwind1").values == ("collocation", "upwind1")
    sampled = parse_spec("kd", "0.01:0.1:log", sampled=True)
    assert (sampled.lo, sampled.hi, sampled.log) == (0.01, 0.1, True)


@pytest.mark.parametrize("key, spec, sampled", [
    ("lam", "1:2:x", False), ("lam", "1:2", False), ("lam", "1:2:0", False), ("lam", "0:1:3:log", False),
    ("lam", "1,2", True), ("lam", "a:b", True), ("nokey", "1,2", False), ("lam", ",", False),
])
def test_a_bad_spec_or_key_is_an_input_error(key, spec, sampled):
    with pytest.raises(InputError):
        parse_spec(key, spec, sampled=sampled)


def test_grid_is_the_full_product_last_key_fastest_and_samples_are_seeded():
    axes = [parse_spec("lam", "1,2"), parse_spec("p", "3,4,5")]
    assert points_of(axes) == [{"lam": a, "p": b} for a in (1.0, 2.0) for b in (3, 4, 5)]
    sampled = [parse_spec("kd", "0.01:0.1:log", sampled=True), parse_spec("p", "2:6", sampled=True)]
    a, b, c = points_of(sampled, 50, seed=1), points_of(sampled, 50, seed=1), points_of(sampled, 50, seed=2)
    assert a == b and a != c and len(a) == 50
    assert all(0.01 <= r["kd"] <= 0.1 and type(r["p"]) is int and 2 <= r["p"] <= 6 for r in a)


# --- rows ----------------------------------------------------------------------------------------------------

def test_rows_have_keys_measures_status_message_and_verdicts_do_not_integrate(fig5, monkeypatch):
    from fbr_core.studies import evaluate as ev

    def no_integration(*a, **k):
        raise AssertionError("a verdict measure ran a time integration")

    monkeypatch.setattr(ev, "run_closed_loop", no_integration)
    monkeypatch.setattr(ev, "simulate", no_integration)
    table = fbr_core.sweep(fig5, {"lam": "1,2", "p": "3,4"}, VERDICTS, workers=1)
    assert list(table.columns) == ["lam", "p", *VERDICTS, "status", "message"]
    assert table[["lam", "p"]].values.tolist() == [[1, 3], [1, 4], [2, 3], [2, 4]]
    assert (table["status"] == "ok").all() and (table["message"] == "").all()
    assert table["minimum_phase"].tolist() == [True] * 4


def test_every_measure_of_the_issue_is_a_number_or_a_flag(fig5):
    table = sweep(fig5, {"lam": "2"}, (*RUN_MEASURES, *VERDICTS, "seconds"), workers=1)
    row = table.iloc[0]
    assert row["status"] == "ok", row["message"]
    assert abs(row["S_out_final"] - 0.26) < 1e-3 and row["iae"] > row["iae_after"] > 0 and row["F_tv"] > 0
    assert row["seconds"] > 0 and row["settling_after"] >= 0 and row["max_dev_after"] > 0


def test_error_measure_uses_the_bases_reference_and_refuses_a_varied_model_key():
    base = scenario_settings("fig3", {"t_end": 20.0})
    table = sweep(base, {"p": "3,5"}, ("error",), workers=1)
    assert (table["status"] == "ok").all() and 0 < table["error"].iloc[1] < table["error"].iloc[0] < 0.2
    with pytest.raises(InputError):
        sweep(base, {"kd": "0.04,0.05"}, ("error",), workers=1)


def _boom(p):
    if p.s.lam > 3:
        raise KeyError("a bug in a measure")
    return 1.0


def test_a_refused_a_failed_and_an_unexpected_point_each_give_their_row(fig5):
    MEASURES.register(Measure("boom", "raises KeyError for lam > 3 (test)", _boom))
    try:
        faithful = replace(fig5, plant="upwind2", plant_N=50)
        table = sweep(faithful, {"lam": "-1,2,4"}, ("boom", "S_out_final"), workers=1)
    finally:
        MEASURES.unregister("boom")
    assert table["status"].tolist() == ["refused", "failed", "failed"]
    assert "lam" in table["message"][0]
    assert "linearizing law is undefined" in table["message"][1]
    assert "internal error (KeyError)" in table["message"][2]


def test_one_and_two_local_workers_give_identical_rows(fig5):
    vary = {"lam": "0.5:5:4", "p": "3,4,5"}
    one = sweep(fig5, vary, ("S_out_final", "iae_after", "closed_loop_max_real"), workers=1)
    two = sweep(fig5, vary, ("S_out_final", "iae_after", "closed_loop_max_real"), workers=2, chunk=2)
    pd.testing.assert_frame_equal(one, two)


@pytest.mark.parametrize("ext", [".csv", ".json", ".parquet"])
def test_files_round_trip(fig5, tmp_path, ext):
    table = sweep(fig5, {"lam": "-1,2", "p": "3,4"}, ("S_out_final", "stable"), workers=1)
    path = str(tmp_path / f"s{ext}")
    write_rows(table, path)
    back = read_rows(path)
    assert back["status"].tolist() == table["status"].tolist()
    assert np.allclose(back["S_out_final"].astype(float), table["S_out_final"].astype(float), equal_nan=True)
    again = sweep(fig5, {"lam": "-1,2", "p": "3,4"}, ("S_out_final", "stable"), workers=1, done=back)
    assert again.attrs["computed"] == 0
    with pytest.raises(InputError):  # a file of another sweep
        sweep(fig5, {"lam": "-1,2", "p": "3,4"}, ("iae",), workers=1, done=back)


# --- CLI -----------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("argv", [
    ["--vary", "lam=1:2:x"], ["--vary", "nokey=1,2"], ["--vary", "lam=1,2", "--measures", "nope"],
    ["--vary", "lam"], ["--vary", "lam=1,2", "--measures", "result"], ["--vary", "lam=1,2", "--workers", "0"],
    ["--vary", "lam=1,2", "--plot", "x.png"], ["--vary", "lam=1,2", "--plot-measure", "iae"],
    ["--vary", "lam=1,2", "--timeout", "0"], ["--vary", "lam=1,2", "--workers", "2", "--scheduler", "tcp://127.0.0.1:9"],
])
def test_cli_bad_input_is_exit_2_with_one_line(tmp_path, capsys, argv):
    assert main(["sweep", "--scenario", "fig5", *argv, "--out", str(tmp_path / "s.csv"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_cli_unreachable_scheduler_is_exit_2_quickly(tmp_path, capsys):
    t0 = time.perf_counter()
    code = main(["sweep", "--scenario", "fig5", "--vary", "lam=1,2", "--scheduler", "tcp://127.0.0.1:9",
                 "--timeout", "2", "--out", str(tmp_path / "s.csv"), "--quiet"])
    assert code == 2 and time.perf_counter() - t0 < 10
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "scheduler" in err


def test_cli_writes_rows_and_shows_progress(tmp_path):
    out = tmp_path / "s.json"
    done = subprocess.run([*FBR, "sweep", "--scenario", "fig5", "--vary", "lam=1,2", "--vary", "p=3,4",
                           "--workers", "1", "--out", str(out)], cwd=ROOT, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    rows = json.loads(out.read_text())
    assert [(r["lam"], r["p"]) for r in rows] == [(1, 3), (1, 4), (2, 3), (2, 4)]
    assert "4/4" in done.stderr and "failed=0" in done.stderr and "4 computed" in done.stderr


def test_resume_after_a_kill_computes_only_the_missing_points(tmp_path):
    args = ["sweep", "--scenario", "fig5", "--vary", "lam=0.5:5:30", "--vary", "p=3,4",
            "--measures", "S_out_final,iae_after", "--workers", "1", "--quiet"]
    full = tmp_path / "full.csv"
    subprocess.run([*FBR, *args, "--out", str(full)], cwd=ROOT, check=True)
    part = tmp_path / "part.csv"
    proc = subprocess.Popen([*FBR, *args, "--out", str(part)], cwd=ROOT)
    try:
        deadline = time.monotonic() + 60
        while not part.exists() and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.05)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    first = len(pd.read_csv(part))
    assert 0 < first < 60, "the run was not interrupted mid-sweep"
    loud = args[:-1]
    done = subprocess.run([*FBR, *loud, "--resume", "--out", str(part)], cwd=ROOT, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert f"{60 - first} computed" in done.stderr
    assert part.read_bytes() == full.read_bytes()
    again = subprocess.run([*FBR, *loud, "--resume", "--out", str(part)], cwd=ROOT, capture_output=True, text=True)
    assert "; 0 computed" in again.stderr and part.read_bytes() == full.read_bytes()


def test_plots_heat_map_line_and_histogram(fig5, tmp_path):
    out, html = tmp_path / "m.csv", tmp_path / "m.html"
    assert main(["sweep", "--scenario", "fig5", "--vary", "alpha=0,2", "--vary", "beta=0,4", "--measures",
                 "minimum_phase,zero_dynamics_max_real", "--workers", "1", "--out", str(out), "--plot", str(html),
                 "--quiet"]) == 0
    assert "the base settings" in html.read_text()
    line = sweep(fig5, {"lam": "1,2,3"}, ("closed_loop_max_real",), workers=1)
    write_plot(line, ["lam"], "closed_loop_max_real", str(tmp_path / "l.html"))
    drawn = sweep(fig5, {"kd": "0.04:0.06"}, ("minimum_phase",), samples=5, workers=1)
    write_plot(drawn, ["kd"], "minimum_phase", str(tmp_path / "h.html"), sampled=True)
    assert (tmp_path / "l.html").stat().st_size > 1000 and (tmp_path / "h.html").stat().st_size > 1000


# --- Dask ----------------------------------------------------------------------------------------------------

@pytest.fixture
def cluster(tmp_path):
    """A dask scheduler and two workers on 127.0.0.1 (started here, stopped after the test)."""
    with local_dask_cluster(tmp_path, ROOT) as running:
        yield running


@pytest.mark.slow
def test_a_local_dask_cluster_gives_the_local_rows_and_survives_a_killed_worker(fig5, tmp_path, cluster):
    address, workers = cluster
    vary = {"lam": "0.5:5:10", "p": "3,4,5"}
    measures = ("S_out_final", "iae_after", "closed_loop_max_real")
    local = sweep(fig5, vary, measures, workers=1)
    remote = sweep(fig5, vary, measures, scheduler=address)
    pd.testing.assert_frame_equal(local, remote)

    seen = []

    def kill_one(rows):
        seen.extend(rows)
        if len(seen) >= 4 and workers[0].poll() is None:
            workers[0].send_signal(signal.SIGKILL)

    many = {"lam": "0.5:5:20", "p": "3,4,5"}
    killed = sweep(fig5, many, measures, scheduler=address, chunk=1, progress=kill_one)
    assert workers[0].poll() is not None, "the worker was not killed during the sweep"
    assert len(seen) == 60 and len(killed) == 60 and not killed["message"].str.contains("worker lost").any()
    assert not killed.duplicated(["lam", "p"]).any()
    pd.testing.assert_frame_equal(killed, sweep(fig5, many, measures, workers=1))

    out = tmp_path / "s.csv"
    assert main(["sweep", "--scenario", "fig5", "--vary", "lam=1,2", "--scheduler", address,
                 "--out", str(out), "--quiet"]) == 0
    assert len(pd.read_csv(out)) == 2
