"""What a sweep or a tuning may cost: grids counted before they are built, processes capped by the work.

A grid beyond the limit is refused with exit 2 within seconds, naming its axes and a length that fits; a sweep
starts no more processes than it has chunks of points or the machine has cores.
"""

import os
import time

import pytest

import fbr_core.studies.sweep as sweep_module
from fbr_core.errors import InputError
from fbr_core.experiment.scenarios import scenario_settings
from fbr_core.studies.sweep import MAX_POINTS, check_grid, parse_spec, points_of, sweep
from fbr_core.studies.tune import MAX_TUNE_POINTS, tune
from tests.helpers import cli


def test_a_grid_of_1e10_points_is_refused_before_it_is_built():
    axes = [parse_spec("lam", "0.5:5:100000"), parse_spec("omega", "0.1:1:100000")]
    t0 = time.perf_counter()
    with pytest.raises(InputError, match=r"at most 1000000 points \(this one has 1e\+10\): fewer values of lam, "
                                         r"at most 10 "):
        points_of(axes)
    assert time.perf_counter() - t0 < 1.0
    assert check_grid(axes[:1]) == 100000 <= MAX_POINTS


def test_fbr_sweep_refuses_the_huge_grid_with_exit_2_in_seconds(tmp_path):
    t0 = time.perf_counter()
    code, _, err = cli("sweep", "--vary", "lam=0.5:5:100000", "--vary", "omega=0.1:1:100000",
                       "--out", str(tmp_path / "r.csv"), "--quiet")
    assert code == 2 and time.perf_counter() - t0 < 5.0
    assert "lam (100000 values) x omega (100000 values)" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "r.csv").exists()


def test_fbr_tune_refuses_two_1e5_grids_with_exit_2_in_seconds():
    t0 = time.perf_counter()
    code, _, err = cli("tune", "--scenario", "fig5", "--controller", "pi", "--vary", "Kp=0.001:1:100000",
                       "--vary", "Ti=1:10:100000", "--quiet")
    assert code == 2 and time.perf_counter() - t0 < 5.0
    assert f"at most {MAX_TUNE_POINTS} points" in err and "at most 64 each" in err
    assert len(err.strip().splitlines()) == 1


def test_tune_counts_its_grid_before_judging_a_point():
    t0 = time.perf_counter()
    with pytest.raises(InputError, match=r"--vary=.*at most 4096 points \(this one has 1e\+04\): fewer values of"):
        tune(scenario_settings("fig5"), controller="pi", vary={"Kp": "0.001:1:100:log", "Ti": "1:10:100"},
             refine=0, workers=1)
    assert time.perf_counter() - t0 < 5.0


def test_a_sweep_starts_no_more_processes_than_chunks_or_cores(monkeypatch):
    started = []
    real = sweep_module.ProcessPoolExecutor

    def recording(max_workers=None, **kwargs):
        started.append(max_workers)
        return real(max_workers=max_workers, **kwargs)

    monkeypatch.setattr(sweep_module, "ProcessPoolExecutor", recording)
    s = scenario_settings("fig3")
    table = sweep(s, [parse_spec("p", "3,4,5,6")], ("stable",), workers=512)
    assert list(table["status"]) == ["ok"] * 4
    assert started and max(started) <= min(4, os.cpu_count() or 1)
