"""Sweep faults that must lose nothing and lie about nothing: a resume under other settings, a killed worker,
a killed parent.
"""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from fbr_core.experiment.scenarios import scenario_settings
from fbr_core.studies.evaluate import MEASURES, Measure
from fbr_core.studies.sweep import LOST, fingerprint_path, parse_spec, sweep
from tests.helpers import children, cli

ARGS = ["sweep", "--scenario", "fig5", "--vary", "lam=0.5:5:3", "--measures", "S_out_final,iae_after", "--quiet"]


def test_resume_under_other_settings_is_refused_naming_what_differs(tmp_path):
    out = str(tmp_path / "r.csv")
    assert cli(*ARGS, "--out", out)[0] == 0
    assert os.path.exists(fingerprint_path(out))
    before = Path(out).read_text()
    code, _, err = cli(*ARGS, "--set", "kd=0.06", "--out", out, "--resume")
    assert code == 2 and "kd=0.05 (now 0.06)" in err and len(err.strip().splitlines()) == 1
    code, _, err = cli(*ARGS[:-2], "S_out_final", "--quiet", "--out", out, "--resume")
    assert code == 2 and "measures ['S_out_final', 'iae_after'] (now ['S_out_final'])" in err
    code, _, err = cli(*[a if a != "fig5" else "fig3" for a in ARGS], "--out", out, "--resume")
    assert code == 2 and "Sin_t0=" in err
    assert Path(out).read_text() == before  # a refused resume writes nothing


def test_resume_with_the_same_settings_computes_nothing(tmp_path):
    out = str(tmp_path / "r.csv")
    assert cli(*ARGS, "--out", out)[0] == 0
    code, _, err = cli(*ARGS[:-1], "--out", out, "--resume")
    assert code == 0 and "0 computed" in err


def test_resume_of_a_file_without_its_fingerprint_is_refused(tmp_path):
    out = str(tmp_path / "r.csv")
    assert cli(*ARGS, "--out", out)[0] == 0
    os.remove(fingerprint_path(out))
    code, _, err = cli(*ARGS, "--out", out, "--resume")
    assert code == 2 and "fingerprint" in err


def test_resume_recomputes_a_row_whose_measure_cell_is_not_a_value(tmp_path):
    out = str(tmp_path / "r.csv")
    assert cli(*ARGS, "--out", out)[0] == 0
    table = pd.read_csv(out, dtype={"message": object})
    good = table.loc[2, "iae_after"]
    table["iae_after"] = table["iae_after"].astype(object)
    table.loc[2, "iae_after"] = "n/a"
    table.to_csv(out, index=False)
    code, _, err = cli(*ARGS[:-1], "--out", out, "--resume")
    assert code == 0 and "1 computed" in err
    again = pd.read_csv(out)
    assert again.loc[2, "iae_after"] == pytest.approx(good, rel=1e-9)


def test_resume_recomputes_rows_lost_with_their_worker(tmp_path):
    out = str(tmp_path / "r.csv")
    assert cli(*ARGS, "--out", out)[0] == 0
    table = pd.read_csv(out, dtype={"message": object})
    good = table.loc[1, "iae_after"]
    table.loc[1, ["S_out_final", "iae_after", "status", "message"]] = [None, None, "failed",
                                                                      f"{LOST} (BrokenProcessPool): gone"]
    table.to_csv(out, index=False)
    code, _, err = cli(*ARGS[:-1], "--out", out, "--resume")
    assert code == 0 and "1 computed" in err
    again = pd.read_csv(out)
    assert list(again["status"]) == ["ok"] * 3 and again.loc[1, "iae_after"] == pytest.approx(good, rel=1e-9)


@pytest.fixture
def dies_once(tmp_path):
    """A measure whose worker process is killed the first time it computes lam = 2.75 (a marker file says so)."""
    marker = tmp_path / "died"

    def compute(point):
        if point.s.lam == 2.75 and not marker.exists():
            marker.write_text(str(os.getpid()))
            os.kill(os.getpid(), signal.SIGKILL)
        return float(point.s.lam)

    MEASURES.register(Measure("dies_once", "the point's lam, after killing its worker once", compute))
    yield marker
    MEASURES.unregister("dies_once")


def test_a_killed_worker_loses_no_row(dies_once):
    s = scenario_settings("fig5")
    table = sweep(s, [parse_spec("lam", "0.5:5:9")], ("dies_once",), workers=2, chunk=1)
    assert dies_once.exists()  # a worker was killed
    assert list(table["status"]) == ["ok"] * 9
    assert list(table["dies_once"]) == pytest.approx([0.5 + 0.5625 * i for i in range(9)])


def test_a_point_that_always_kills_its_worker_is_a_failed_row_the_others_are_kept(monkeypatch):
    def compute(point):
        if point.s.lam == 2.75:
            os.kill(os.getpid(), signal.SIGKILL)
        return float(point.s.lam)

    MEASURES.register(Measure("kills", "the point's lam; lam = 2.75 kills its worker", compute))
    try:
        table = sweep(scenario_settings("fig5"), [parse_spec("lam", "0.5:5:9")], ("kills",), workers=2, chunk=1)
    finally:
        MEASURES.unregister("kills")
    status = list(table["status"])
    assert status.count("ok") == 8 and status[4] == "failed"
    assert table.loc[4, "message"].startswith(LOST)


def test_workers_exit_within_seconds_of_their_parents_death(tmp_path):
    proc = subprocess.Popen([sys.executable, "-m", "fbr_core.cli", "sweep", "--scenario", "fig5", "--vary",
                             "p=3:6:4", "--vary", "lam=0.5:5:50", "--measures", "iae_after", "--workers", "2",
                             "--quiet", "--out", str(tmp_path / "r.csv")])
    deadline = time.monotonic() + 60
    workers = []
    while time.monotonic() < deadline and len(workers) < 2:
        time.sleep(0.2)
        workers = children(proc.pid)
    assert len(workers) >= 2, "the sweep started no workers"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    t0 = time.monotonic()
    alive = workers
    while alive and time.monotonic() - t0 < 10:
        time.sleep(0.2)
        alive = [w for w in alive if Path(f"/proc/{w}").exists() and "Z" not in _state(w)]
    assert alive == [], f"workers {alive} outlived their parent by 10 s"
    assert time.monotonic() - t0 < 5


def _state(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return "gone"
