"""The fbr CLI for closed loops (new keys, spectrum verdicts) and `fbr reproduce`."""

import csv
import io
import json
import os

import pytest

from fbr_core.cli import main
from fbr_core.control.base import CONTROLLERS
from fbr_core.experiment.scenarios import SCENARIOS, scenario_settings


def _run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("name,figure,controller", [
    ("fig5", "Fig. 5", "adaptive"), ("fig6", "Fig. 6", "adaptive"), ("fig7", "Fig. 7", "adaptive"),
    ("fig8", "Fig. 8", "pi"), ("fig9", "Fig. 9", "pi"), ("fig3", "Fig. 3", "open"), ("fig4", "Fig. 4", "open"),
])
def test_scenarios_name_their_figure(name, figure, controller):
    sc = SCENARIOS[name]
    assert sc.figure == figure and scenario_settings(name).controller == controller
    assert len(sc.description) > 60


def test_scenario_choices_of_the_unpublished_constants():
    s5, s8, s9 = (scenario_settings(n) for n in ("fig5", "fig8", "fig9"))
    assert (s5.lam, s5.omega, s5.gamma, s5.Gamma0, s5.Ts, s5.rho0, s5.Z0) == (2.0, 0.5, 0.1, 1.0, 0.0, 0.181, 1.59)
    assert scenario_settings("fig7").kd_ctrl == 0.06
    assert (s8.Kp, s8.Ti, s8.Ts, s8.Sin_t0, s8.Sin_t1) == (0.1, 2.0, 0.5, 39.0, 40.0)
    assert (s9.Kp, s9.Ti, s9.Ts) == (0.15, 0.8, 0.5)


def test_simulate_adaptive_writes_controller_columns(capsys, tmp_path):
    out = tmp_path / "f5.csv"
    code, _, err = _run(capsys, "simulate", "--scenario", "fig5", "--set", "t_end=30", "--set", "dt_out=1",
                        "--out", str(out))
    assert code == 0, err
    rows = list(csv.DictReader(io.StringIO(out.read_text())))
    assert len(rows) == 31
    for key in ("t", "S_out", "F", "Sin", "S_star", "rho_hat", "Z_hat", "Z_true"):
        assert key in rows[0]
    assert float(rows[0]["rho_hat"]) == 0.181 and float(rows[0]["Z_hat"]) == 1.59
    assert float(rows[-1]["S_star"]) == 0.26


def test_simulate_with_plant_and_pi_keys(capsys):
    code, out, err = _run(capsys, "simulate", "--set", "controller=pi", "--set", "plant=upwind2", "--set",
                          "plant_N=60", "--set", "Kp=0.05", "--set", "Ti=3", "--set", "Ts=0.5", "--set", "t_end=10",
                          "--set", "dt_out=1", "--set", "Fmax=0.003", "--set", "noise=0.001", "--set", "seed=4",
                          "--set", "delay=0.5")
    assert code == 0, err
    rows = list(csv.DictReader(io.StringIO(out)))
    assert len(rows) == 11 and "e" in rows[0] and "I" in rows[0]
    assert all(0.0 <= float(r["F"]) <= 0.003 for r in rows)


@pytest.mark.parametrize("assignment,key", [
    ("Kp=-1", "Kp"), ("Ti=0", "Ti"), ("lam=0", "lam"), ("omega=-2", "omega"), ("Gamma0=0", "Gamma0"),
    ("gamma=-0.1", "gamma"), ("Ts=-1", "Ts"), ("controller=mpc", "controller"), ("plant=spectral", "plant"),
    ("plant_N=1", "plant_N"), ("Fmin=-0.001", "Fmin"), ("kd_ctrl=0", "kd_ctrl"), ("seed=1.5", "seed"),
])
def test_bad_controller_keys_exit_2_with_one_line(capsys, assignment, key):
    code, out, err = _run(capsys, "simulate", "--set", "controller=pi", "--set", assignment)
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and key in err


def test_noise_without_sampling_is_refused(capsys):
    code, _, err = _run(capsys, "simulate", "--scenario", "fig8", "--set", "Ts=0", "--set", "noise=0.01")
    assert code == 2 and "noise" in err and "Ts > 0" in err


def test_failing_loop_exits_3(capsys):
    code, out, err = _run(capsys, "simulate", "--scenario", "fig5", "--set", "alpha=0", "--set", "beta=0")
    assert code == 3 and out == "" and "outlet gradient" in err and len(err.strip().splitlines()) == 1


def test_spectrum_reports_zero_dynamics_and_closed_loop(capsys):
    code, out, _ = _run(capsys, "spectrum", "--scenario", "fig9", "--set", "Sin0=6", "--set", "S_star0=0.2489",
                        "--json")
    d = json.loads(out)
    assert code == 0
    assert d["minimum_phase"] is True and d["zero_dynamics_max_real"] < -0.03
    assert d["closed_loop_stable"] is False and d["closed_loop_max_real"] > 0.1
    code, out, _ = _run(capsys, "spectrum", "--set", "alpha=0", "--set", "beta=0", "--json")
    d = json.loads(out)
    assert d["minimum_phase"] is False and d["zero_dynamics_max_real"] > 0.05
    assert "closed_loop_stable" not in d
    code, out, _ = _run(capsys, "spectrum", "--scenario", "fig8")
    assert "minimum phase" in out and "closed loop (pi, Ts = 0.5 h): stable" in out


def test_reproduce_writes_every_figure(capsys, tmp_path):
    out = tmp_path / "paper"
    code, stdout, err = _run(capsys, "reproduce", "--out", str(out), "--faithful-N", "60")
    assert code == 0, err
    assert "fbr reproduce" in err and "9/9" in err and "minimum phase" in err  # the progress bar, every stage
    names = set(os.listdir(out))
    for k in range(3, 10):
        assert f"fig{k}.html" in names and f"fig{k}.csv" in names
    assert "summary.md" in names and stdout.strip().endswith("summary.md")
    html = (out / "fig5.html").read_text()
    assert "<script src=" not in html and "<link" not in html and "Bokeh" in html
    summary = (out / "summary.md").read_text()
    for k in range(3, 10):
        assert f"## Fig. {k}" in summary
    assert "faithful plant" in summary and "omega = 0.5" in summary and "Ts = 0.5 h" in summary
    rows = list(csv.DictReader(io.StringIO((out / "fig9.csv").read_text())))
    assert max(abs(float(r["S_out_sampled"]) - float(r["S_star"])) for r in rows) > 0.03
    rows = list(csv.DictReader(io.StringIO((out / "fig6.csv").read_text())))
    assert set(rows[0]) == {"z", "S_t0", "S_t40", "S_t250"}
    # every controller on the model and on the faithful plant, side by side
    assert "controllers.html" in names and "controllers.csv" in names
    section = summary.split("## Every controller")[1].split("\n## ")[0]
    lines = {tuple(c.strip() for c in row.split("|")[1:3]): row for row in section.splitlines()
             if row.startswith("| ") and "---" not in row and "controller |" not in row}
    names_ = CONTROLLERS.names(lambda c: c.closed_loop)
    assert set(lines) == {(c, w) for c in names_ for w in ("model", "faithful")}
    assert "runs to the end" in lines[("mpc", "faithful")] and "fails at t =" in lines[("adaptive", "faithful")]
    assert "| 0 |" in lines[("mpc", "faithful")] and "| 0 |" not in lines[("adaptive", "faithful")]


def test_reproduce_refuses_an_unwritable_directory(capsys, tmp_path):
    target = tmp_path / "file"
    target.write_text("x")
    code, _, err = _run(capsys, "reproduce", "--out", str(target / "sub"))
    assert code == 2 and "--out" in err
