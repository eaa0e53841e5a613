"""The study engine (``fbr_core.studies.evaluate``), the registries the studies and the CLI read, the flat API."""

from __future__ import annotations

import importlib
import inspect
import json
import pickle
import pkgutil
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

import fbr_core
import fbr_core.experiment.runner as runner_module
import fbr_core.studies.evaluate as evaluate_module
from fbr_core.cli import main
from fbr_core.control.base import CONTROLLERS
from fbr_core.experiment.runner import run
from fbr_core.experiment.scenarios import scenario_settings
from fbr_core.experiment.settings import FIELDS, Settings
from fbr_core.model.base import MODELS
from fbr_core.model.files import is_file_reference
from fbr_core.experiment.verdicts import closed_loop_verdict_of, zero_dynamics_of
from fbr_core.spatial.base import SCHEMES, SchemeSpec
from fbr_core.spatial.finite_differences import GRID_FIELD, FiniteDifferences
from fbr_core.studies import bench as B
from fbr_core.studies.compare import FD_SCHEMES
from fbr_core.studies.evaluate import MEASURES, Study, evaluate, evaluate_many, relative_rms
from fbr_core.studies.reproduce import minimum_phase_table


@pytest.fixture
def integrations(monkeypatch):
    """Count every time integration (open loop, closed loop, reference solver) the engine could start."""
    calls = []

    def counting(name, fn):
        def wrapped(*args, **kwargs):
            calls.append(name)
            return fn(*args, **kwargs)
        return wrapped

    monkeypatch.setattr(evaluate_module, "simulate", counting("simulate", evaluate_module.simulate))
    monkeypatch.setattr(evaluate_module, "run_closed_loop", counting("closed", evaluate_module.run_closed_loop))
    monkeypatch.setattr(evaluate_module, "run_open_loop", counting("open", evaluate_module.run_open_loop))
    monkeypatch.setattr(runner_module, "simulate", counting("runner.simulate", runner_module.simulate))
    monkeypatch.setattr(runner_module, "simulate_closed_loop",
                        counting("runner.closed", runner_module.simulate_closed_loop))
    return calls


def test_evaluate_gives_the_bench_error_of_a_case():
    base = B.base_settings()
    case = B.Case("collocation", p=4, alpha=0.0, beta=4.0)
    row = B.run_case(case, base, repeats=1)
    t_ref, S_ref = B.reference_outlet(base)
    ev = evaluate(Settings.from_mapping(case.overrides(), base), ("stable", "error", "result"),
                  reference=(t_ref, S_ref))
    assert ev["status"] == "ok" and ev["stable"] is True
    assert ev["error"] == row.error == pytest.approx(2.502e-2, rel=5e-3)
    # the engine's open loop is run(): same outlet to the last bit
    assert np.array_equal(ev["result"].S_out, run(Settings.from_mapping(case.overrides(), base)).S_out)
    assert ev["error"] == relative_rms(ev["result"].S_out, S_ref)


def test_an_unstable_case_is_refused_without_integrating(integrations):
    base = B.base_settings()
    row = evaluate({"method": "collocation", "p": 9, "alpha": 2.0, "beta": 2.0}, ("stable", "error", "seconds"),
                   base=base, reference=B.reference_outlet(base))
    assert row["status"] == "refused" and row["stable"] is False
    assert "unstable" in row["message"] and "error" not in row and "seconds" not in row
    assert integrations == []


def test_a_refused_point_names_the_key_and_the_sweep_goes_on():
    rows = evaluate_many([{"p": 0}, {"bogus": 1}, {"p": 5}], measures=("stable", "max_real"))
    assert [r["status"] for r in rows] == ["refused", "refused", "ok"]
    assert rows[0]["message"].startswith("p=0 is not allowed")
    assert rows[1]["message"].startswith("bogus=1 is not allowed: unknown key")
    assert rows[2]["stable"] is True and rows[2]["max_real"] < 0
    assert rows[0]["point"] == {"p": 0}
    worded = evaluate({"p": 0}, ("stable",), describe=lambda exc: f"[{type(exc).__name__}] {exc}")
    assert worded["message"].startswith("[InputError] p=0")


def test_verdict_measures_run_no_time_integration(integrations):
    s = scenario_settings("fig9")
    row = evaluate(s, ("stable", "zero_dynamics_max_real", "minimum_phase", "closed_loop_max_real",
                       "closed_loop_stable", "verdicts"))
    assert row["status"] == "ok", row["message"]
    assert integrations == []
    assert row["zero_dynamics_max_real"] == zero_dynamics_of(s).max_real and row["minimum_phase"] is True
    assert row["closed_loop_max_real"] == closed_loop_verdict_of(s).max_real
    assert set(row["verdicts"].closed_loop) == set(CONTROLLERS.names(lambda c: c.linearised is not None))
    assert {"adaptive", "pi"} <= set(row["verdicts"].closed_loop)
    assert row["closed_loop_stable"] == (row["closed_loop_max_real"] < -1e-9)
    # a run is one integration, shared by every measure that reads it
    row = evaluate(s, ("result", "failure", "performance"))
    assert row["status"] == "ok" and row["failure"] == "" and row["performance"]["IAE"] > 0
    assert integrations == ["closed", "runner.closed"]


def test_no_measure_claims_no_integration_while_running_one():
    assert {m.name for m in MEASURES.values() if m.integrates} == {"result", "seconds", "error", "failure",
                                                                   "performance"}
    assert not Study(("stable", "verdicts")).integrates and Study(("seconds",)).integrates


def test_a_broken_loop_is_truncated_or_a_failed_row():
    s = replace(scenario_settings("fig5"), alpha=0.0, beta=0.0)
    row = evaluate(s, ("failure", "result"))
    assert row["status"] == "ok" and "outlet gradient" in row["failure"]
    assert row["result"].t[-1] < s.t_end
    row = evaluate(s, ("failure",), on_failure="raise")
    assert row["status"] == "failed" and "outlet gradient" in row["message"] and "failure" not in row
    with pytest.raises(fbr_core.SimulationError):
        evaluate(s, ("failure",), on_failure="raise", strict=True)


def test_seconds_are_the_median_of_the_repeats_and_points_pickle():
    study = Study(("seconds", "stable"), repeats=2)
    rows = study.run([{"p": 3}, Settings(p=5, t_end=10.0)])
    assert all(r["status"] == "ok" and r["seconds"] > 0 for r in rows)
    assert pickle.loads(pickle.dumps(study)) == study
    assert pickle.loads(pickle.dumps([{k: v for k, v in r.items()} for r in rows]))[1]["point"] == Settings(p=5,
                                                                                                            t_end=10.0)


def test_unknown_measure_and_bad_on_failure_are_refused():
    with pytest.raises(ValueError, match="unknown measure 'colour'"):
        Study(("colour",))
    with pytest.raises(ValueError, match="on_failure"):
        Study(("result",), on_failure="ignore")


def test_minimum_phase_table_is_the_zero_dynamics_of_each_point():
    table = minimum_phase_table(pairs=((0, 4), (0, 0)), ps=(3, 4))
    for (a, b, p), value in table.items():
        s = Settings(method="collocation", alpha=float(a), beta=float(b), p=p)
        assert value == zero_dynamics_of(s).max_real
    assert table[(0, 4, 4)] < 0 < table[(0, 0, 4)]


def test_bench_cases_come_from_the_schemes_work_precision():
    cases = B.quick_cases()
    assert [c.method for c in cases] == ["collocation"] * 6 + ["upwind1"] * 3 + ["upwind2"] * 3
    for name in B.study_methods():
        spec = SCHEMES[name]
        assert [c.overrides() for c in B.all_cases([name])] == [{"method": name, **p} for p in spec.work_precision]
    assert B.COLLOCATION_FAMILIES == ((0.0, 0.0), (2.0, 2.0), (0.0, 4.0), (1.0, 1.0), (1.0, 0.0))
    assert B.P_RANGE == tuple(range(2, 13)) and B.FD_GRIDS == (25, 50, 100, 200, 500, 1000, 2000)


@pytest.fixture
def toy_fd_scheme():
    """A third finite-difference scheme, registered from the tests only (upwind1's matrices under a new name)."""
    spec = SchemeSpec(name="toyfd", doc="upwind1 under another name", family="finite differences",
                      fields=(GRID_FIELD,), build=lambda v, H: FiniteDifferences(scheme="upwind1", N=v["N"], H=H),
                      nodes=lambda v: v["N"], plant_changes=SCHEMES["upwind1"].plant_changes,
                      work_precision=({"N": 30},), work_precision_quick=({"N": 30},))
    SCHEMES.register(spec)
    try:
        yield spec
    finally:
        SCHEMES.unregister("toyfd")


def test_the_comparison_and_the_bench_follow_the_scheme_registry(toy_fd_scheme, capsys):
    assert "toyfd" in FD_SCHEMES and tuple(FD_SCHEMES) == ("upwind1", "upwind2", "toyfd")
    assert [c.overrides() for c in B.quick_cases(["toyfd"])] == [{"method": "toyfd", "N": 30}]
    assert main(["bench", "--json", "--quick", "--repeats", "1", "--method", "toyfd"]) == 0
    (row,) = json.loads(capsys.readouterr().out)
    upwind1 = B.run_case(B.Case("upwind1", N=30), repeats=1)
    assert row["method"] == "toyfd" and row["N"] == 30 and row["error"] == upwind1.error


def test_fd_schemes_view_is_gone_with_the_scheme(toy_fd_scheme):
    SCHEMES.unregister("toyfd")
    try:
        assert tuple(FD_SCHEMES) == ("upwind1", "upwind2") and FD_SCHEMES == ("upwind1", "upwind2")
        assert "toyfd" not in FD_SCHEMES
    finally:
        SCHEMES.register(toy_fd_scheme)  # the fixture unregisters it


def _keys_only_model_files_read() -> set:
    """Keys this process knows only because a model file was loaded here (a fresh process has not)."""
    def read(files: bool) -> set:
        return {f.key for name in MODELS if is_file_reference(name) == files for f in MODELS[name].fields}
    return read(True) - read(False)


def test_cli_help_lists_every_settings_key():
    out = subprocess.run([sys.executable, "-m", "fbr_core.cli", "simulate", "--help"], capture_output=True,
                         text=True, timeout=120).stdout
    words = set(out.replace("=", " ").replace("|", " ").split())
    assert {f.key for f in FIELDS} - _keys_only_model_files_read() <= words
    assert "model=two_step:" in out and "S2in" in out


@pytest.mark.parametrize("extra", [(), ("--set", "controller=pi"), ("--set", "controller=adaptive")])
def test_two_step_runs_through_simulate_and_spectrum(capsys, extra):
    argv = ["--set", "model=two_step", *extra]
    assert main(["simulate", *argv, "--set", "t_end=10", "--set", "dt_out=5"]) == 0
    header = capsys.readouterr().out.splitlines()[0].split(",")
    assert {"S_out", "S2_out", "S2_in"} <= set(header)
    assert main(["spectrum", *argv, "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["stable"] is True and d["minimum_phase"] is not None
    assert ("closed_loop_stable" in d) == bool(extra)


def test_no_public_name_shadows_a_module():
    submodules = {m.name for m in pkgutil.iter_modules(fbr_core.__path__)}
    for name in submodules:
        importlib.import_module(f"fbr_core.{name}")
    assert not set(fbr_core.__all__) & submodules
    assert not [n for n in fbr_core.__all__ if inspect.ismodule(getattr(fbr_core, n))]
    for name in ("run", "simulate", "zero_dynamics"):
        assert inspect.isfunction(getattr(fbr_core, name))


def test_the_flat_api_has_the_readme_names_and_the_contracts():
    readme = ("Settings", "run", "scenario_settings", "spectrum_of", "ReactionNetwork", "TwoStepDigester",
              "DiscreteSystem", "Collocation", "simulate")
    contracts = ("SCHEMES", "SchemeSpec", "SpatialScheme", "CONTROLLERS", "ControllerSpec", "Controller",
                 "ControllerBase", "MODELS", "ModelSpec", "FieldSpec", "Registry", "evaluate", "Study")
    for name in readme + contracts:
        assert name in fbr_core.__all__ and hasattr(fbr_core, name)
    assert fbr_core.SCHEMES is SCHEMES and fbr_core.MEASURES is MEASURES


def test_a_runner_replaces_the_integration(integrations):
    calls = []

    def cached(s):
        calls.append(s)
        return run(s)

    s = Settings(t_end=5.0, dt_out=1.0)
    row = evaluate(s, ("result", "failure"), runner=cached)
    assert row["status"] == "ok" and calls == [s] and row["failure"] == ""
    assert "simulate" not in integrations and "closed" not in integrations
