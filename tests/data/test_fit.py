"""Fitting a bed to its log: recovery of parameters only the test knows, intervals, identifiability, the CLI.

The logs are written by the faithful plant (upwind2 on 400 cells) with the test's parameters and added noise;
the fit runs on its own default discretisation (collocation on 4 elements), so the recovery also checks that this
discretisation's bias is well inside the intervals.
"""

import json

import numpy as np
import pytest

from fbr_core.data import fit as fit_module
from fbr_core.data.driven import run_on_log
from fbr_core.data.fit import FIT_DISCRETISATION, fit, fit_settings, parse_sigma
from fbr_core.data.synthetic import default_inputs, synthetic_log
from fbr_core.errors import InputError
from fbr_core.experiment.settings import Settings, settings_from_json
from tests.helpers import cli

TRUTH = {"mumax": 0.30, "Kc": 0.5, "kd": 0.06}
KEYS = ("mumax", "Kc", "kd")


@pytest.fixture(scope="module")
def noisy_log():
    t, F, Sin = default_inputs(48.0)
    return synthetic_log(Settings.from_mapping(TRUTH), t, F, Sin, probes=(0.5,), probe_every=6, noise=0.004, seed=11)


@pytest.fixture(scope="module")
def three_key_fit(noisy_log):
    _, log = noisy_log
    return fit(fit_settings(Settings()), log, KEYS)


def test_the_fit_recovers_the_parameters_within_its_intervals(three_key_fit):
    r = three_key_fit
    for k in KEYS:
        lo, hi = r.ci95[k]
        assert lo < TRUTH[k] < hi, (k, r.estimates[k], r.ci95[k])
        assert r.identifiable[k]
        assert 0 < r.std[k] < 0.2 * r.estimates[k]
    assert r.label == "collocation p=4, alpha=1, beta=1, E=4"
    assert r.settings.mumax == pytest.approx(r.estimates["mumax"])


def test_sigma_is_estimated_from_the_residuals_near_the_noise(three_key_fit):
    r = three_key_fit
    assert set(r.sigma) == {"S_out", "S@0.5"} and not r.sigma_given
    for name in r.sigma:
        assert 0.003 < r.sigma[name] < 0.0055, (name, r.sigma[name])
        assert r.rmse[name] == pytest.approx(r.sigma[name], rel=0.2)
        assert -0.5 < r.lag1[name] < 0.5
    assert r.n_obs == {"S_out": 49, "S@0.5": 9}


def test_the_correlation_matrix_is_a_correlation_matrix(three_key_fit):
    c = three_key_fit.correlation
    assert c.shape == (3, 3)
    np.testing.assert_allclose(np.diag(c), 1.0)
    np.testing.assert_allclose(c, c.T, atol=1e-12)
    assert np.all(np.linalg.eigvalsh(c) > -1e-9)
    assert (("mumax", "Kc") in three_key_fit.correlated) == (abs(c[0, 1]) > 0.95)


def test_the_central_jacobian_matches_a_smaller_step(noisy_log, monkeypatch):
    _, log = noisy_log
    s = fit_settings(Settings.from_mapping(TRUTH))
    problem = fit_module._Problem(s, log, ("kd",), "linear", None)
    sig = {"S_out": 0.004, "S@0.5": 0.004}
    theta = np.log([TRUTH["kd"]])
    J = fit_module._jacobian(problem, theta, sig)
    monkeypatch.setattr(fit_module, "DIFF_STEP", 1e-2)
    J_wide = fit_module._jacobian(problem, theta, sig)
    assert np.linalg.norm(J - J_wide) < 1e-3 * np.linalg.norm(J)


def test_a_steady_log_cannot_separate_mumax_from_kc():
    # constant inputs at the steady state: the outlet depends on (mumax - kd) / Kc only
    t = np.arange(0.0, 25.0)
    F, Sin = np.full(t.size, 0.002), np.full(t.size, 5.0)
    _, log = synthetic_log(Settings.from_mapping(TRUTH), t, F, Sin, noise=0.004, seed=2)
    r = fit(fit_settings(Settings()), log, ("mumax", "Kc"))
    assert not r.identifiable["mumax"] and not r.identifiable["Kc"]
    assert ("mumax", "Kc") in r.correlated
    text = json.dumps(r.to_dict())  # an infinite std is written as null, never as Infinity
    assert "Infinity" not in text and "NaN" not in text


def test_the_profile_interval_of_one_key_agrees_with_gauss_newton(noisy_log):
    _, log = noisy_log
    r = fit(fit_settings(Settings.from_mapping({"mumax": 0.30, "Kc": 0.5})), log, ("kd",), profile=True)
    (lo, hi), (plo, phi) = r.ci95["kd"], r.profile_ci95["kd"]
    assert plo < TRUTH["kd"] < phi
    assert plo == pytest.approx(lo, rel=0.02) and phi == pytest.approx(hi, rel=0.02)
    assert r.identifiable["kd"]


def test_the_profile_of_an_unidentifiable_key_reaches_a_bound():
    t = np.arange(0.0, 13.0)
    _, log = synthetic_log(Settings.from_mapping(TRUTH), t, np.full(t.size, 0.002), np.full(t.size, 5.0),
                           noise=0.004, seed=3)
    r = fit(fit_settings(Settings(kd=0.06)), log, ("mumax", "Kc"), sigma={"S_out": 0.004}, profile=True)
    assert not r.identifiable["mumax"]
    assert any(end in (r.bounds["mumax"][0], r.bounds["mumax"][1]) or not np.isfinite(end)
               for end in r.profile_ci95["mumax"]) or r.relative_std["mumax"] > 0.5


def test_bad_keys_and_sigmas_are_refused(noisy_log):
    _, log = noisy_log
    s = fit_settings(Settings())
    with pytest.raises(InputError, match="numeric key of the model"):
        fit(s, log, ("lam",))
    with pytest.raises(InputError, match="start value is > 0"):
        fit(s, log, ("Dax",))
    with pytest.raises(InputError, match="each key once"):
        fit(s, log, ("kd", "kd"))
    with pytest.raises(InputError, match="measured column"):
        parse_sigma("S@0.9=0.1", ("S_out",))
    with pytest.raises(InputError, match="σ > 0"):
        parse_sigma("S_out=-1", ("S_out",))
    assert parse_sigma("S_out=0.004", ("S_out",)) == {"S_out": 0.004}


def test_a_given_sigma_is_used_as_given(noisy_log):
    _, log = noisy_log
    r = fit(fit_settings(Settings.from_mapping({"mumax": 0.30, "Kc": 0.5})), log, ("kd",),
            sigma={"S_out": 0.01})
    assert r.sigma["S_out"] == 0.01 and r.sigma_given == ("S_out",)
    assert r.sigma["S@0.5"] != 0.01


# ---------------------------------------------------------------- the command line

@pytest.fixture(scope="module")
def log_file(tmp_path_factory):
    t, F, Sin = default_inputs(24.0)
    text, _ = synthetic_log(Settings.from_mapping(TRUTH), t, F, Sin, probes=(0.5,), probe_every=6, noise=0.004,
                            seed=5)
    path = tmp_path_factory.mktemp("log") / "bed.csv"
    path.write_text(text.replace("t,F,Sin,S_out,S@0.5", "time_h,flow_m3h,inlet,outlet,probe"))
    return str(path)


COLUMNS = "t=time_h,F=flow_m3h,Sin=inlet,S_out=outlet,S@0.5=probe"


def test_fbr_fit_json_has_the_report_keys_and_its_settings_load(log_file, tmp_path):
    out = tmp_path / "fit.json"
    code, stdout, err = cli("fit", "--data", log_file, "--columns", COLUMNS, "--fit", "kd", "--set", "mumax=0.3",
                            "--set", "Kc=0.5", "--json", "--quiet", "--out", str(out))
    assert code == 0, err
    report = json.loads(stdout)
    for key in ("estimates", "std", "ci95", "correlation", "sigma", "rmse", "n_obs", "identifiable", "correlated",
                "settings", "runs", "seconds"):
        assert key in report, key
    assert report["correlation"]["keys"] == ["kd"] and report["correlation"]["matrix"] == [[1.0]]
    lo, hi = report["ci95"]["kd"]
    assert lo < 0.06 < hi
    assert json.loads(out.read_text()) == report
    s = settings_from_json(out.read_text())
    assert s.kd == pytest.approx(report["estimates"]["kd"])
    assert s.method == Settings().method  # the fitted bed on the user's discretisation, not the fit's
    for command in (["simulate", "--out", str(tmp_path / "run.csv")], ["spectrum"],
                    ["sweep", "--scenario", "fig5", "--vary", "lam=1,2", "--out", str(tmp_path / "sweep.csv"),
                     "--workers", "1", "--quiet"],
                    ["tune", "--scenario", "fig5", "--controller", "pi", "--grid", "2", "--refine", "0",
                     "--workers", "1", "--quiet"]):
        code, _, err = cli(*command, "--settings", str(out))
        assert code == 0, (command, err)


def test_fbr_fit_prints_a_table_with_the_verdicts(log_file):
    code, stdout, err = cli("fit", "--data", log_file, "--columns", COLUMNS, "--fit", "kd", "--quiet",
                            "--set", "mumax=0.3", "--set", "Kc=0.5")
    assert code == 0, err
    assert "collocation p=4, alpha=1, beta=1, E=4" in stdout and "kd" in stdout and "yes" in stdout
    assert "--set kd=" in stdout


@pytest.mark.parametrize("argv, message", [
    (["--fit", "lam"], "--fit='lam' is not allowed"),
    (["--fit", "kd", "--sigma", "S_in=1"], "--sigma='S_in=1' is not allowed"),
    (["--fit", "kd", "--discretisation", "upwind2"], "--discretisation='upwind2' is not allowed"),
    (["--fit", "kd", "--discretisation", "method=upwind2,N=1"], "N='1' is not allowed"),
    (["--fit", "kd", "--out", "fit.txt"], "--out='fit.txt' is not allowed"),
    (["--fit", "kd", "--columns", "t=time_h,Q=flow_m3h"], "--columns"),
])
def test_fbr_fit_refuses_bad_flags_with_one_line(log_file, argv, message):
    code, _, err = cli("fit", "--data", log_file, "--columns", COLUMNS, "--quiet", *argv)
    assert code == 2
    assert message in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


def test_ctrl_c_stops_a_fit_cleanly(log_file, monkeypatch):
    import fbr_core.cli_data as cli_data

    def interrupted(*args, progress, **kwargs):
        progress(3)
        raise KeyboardInterrupt

    monkeypatch.setattr(cli_data, "fit", interrupted)
    code, stdout, err = cli("fit", "--data", log_file, "--columns", COLUMNS, "--fit", "kd", "--quiet")
    assert code == 130 and stdout == ""
    assert "stopped after 3 model runs" in err


def test_fbr_simulate_is_driven_by_the_log(log_file, tmp_path):
    out = tmp_path / "run.csv"
    code, _, err = cli("simulate", "--data", log_file, "--columns", COLUMNS, "--out", str(out), "--set",
                       "method=upwind2", "--set", "N=50", *(f"--set={k}={v}" for k, v in TRUTH.items()))
    assert code == 0, err
    rows = np.genfromtxt(out, delimiter=",", names=True)
    log_rows = np.genfromtxt(log_file, delimiter=",", names=True)
    np.testing.assert_allclose(rows["t"], log_rows["time_h"])
    np.testing.assert_allclose(rows["F"], log_rows["flow_m3h"], rtol=1e-12)
    np.testing.assert_allclose(rows["Sin"], log_rows["inlet"], rtol=1e-12)
    assert np.max(np.abs(rows["S_out"] - log_rows["outlet"])) < 0.02  # the log's own bed, with 0.004 of noise


def test_a_run_on_a_log_starts_at_the_first_rows_steady_state(noisy_log):
    _, log = noisy_log
    s = fit_settings(Settings.from_mapping(TRUTH))
    run = run_on_log(s, log)
    x0 = run.result.S_out[0]
    steady = run_on_log(Settings.from_mapping({"F0": log.F[0], "Sin0": log.Sin[0]}, s), log).result.S_out[0]
    assert x0 == pytest.approx(steady, rel=1e-9)
    assert FIT_DISCRETISATION["elements"] > 1


def test_a_run_on_given_times_equals_the_run_on_the_uniform_grid_at_those_times():
    from fbr_core.experiment.build import initial_state, inputs_of, system_of
    from fbr_core.solvers.open_loop import simulate

    s = Settings(method="upwind2", N=50, t_end=10.0, dt_out=0.5)
    system = system_of(s)
    x0 = initial_state(s, system)
    uniform = simulate(system, inputs_of(s), x0, s.t_end, s.dt_out)
    times = np.array([0.0, 1.5, 5.0, 6.0, 10.0])
    given = simulate(system, inputs_of(s), x0, s.t_end, s.dt_out, times=times)
    np.testing.assert_array_equal(given.t, times)
    np.testing.assert_allclose(given.S_out, uniform.S_out[np.searchsorted(uniform.t, times)], rtol=1e-6)
    for bad in ([0.0, 2.0, 2.0, 10.0], [1.0, 10.0], [0.0, 5.0]):
        with pytest.raises(ValueError, match="increase strictly from 0 to t_end"):
            simulate(system, inputs_of(s), x0, s.t_end, s.dt_out, times=np.array(bad))
