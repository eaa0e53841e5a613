"""Parts from outside the repository, found through the ``fbr.parts`` entry points by the installed ``fbr``.

The toy distribution (:mod:`tests.plugin_toy`) is written into ``tmp_path``;
the installed console script finds it when that folder is on ``PYTHONPATH``
and only then.  The loader's own promises (once, thread-safe, a broken
plug-in reported in one line and undone) are checked in this process with a
loader of its own, so the process's :func:`fbr_core.load_plugins` is left
untouched.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import shutil
import subprocess
import sys
import textwrap
import threading
from pathlib import Path

import numpy as np
import pytest

from tests.plugin_toy import TOY_MODULE, TOY_PARTS, write_distribution, write_toy_distribution

import fbr_core
from fbr_core.plugins import Plugin, PluginLoader, PluginWarning

#: the installed console script, next to this interpreter
FBR = Path(sys.executable).with_name("fbr")

BROKEN = "raise RuntimeError('boom: the plug-in is broken')\n"


def _fbr(*args, path=None, timeout=120):
    """(exit code, stdout, stderr) of the installed ``fbr args``, with ``path`` (or nothing) as PYTHONPATH."""
    assert FBR.exists(), f"the console script {FBR} is not installed (pip install -e .)"
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    if path is not None:
        env["PYTHONPATH"] = os.pathsep.join(str(p) for p in ([path] if isinstance(path, (str, Path)) else path))
    proc = subprocess.run([str(FBR), *map(str, args)], capture_output=True, text=True, timeout=timeout, env=env)
    return proc.returncode, proc.stdout, proc.stderr


def _python(code, path, timeout=120):
    """(exit code, stdout, stderr) of ``python -c code`` with ``path`` as PYTHONPATH."""
    env = {**os.environ, "PYTHONPATH": str(path)}
    proc = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                          timeout=timeout, env=env, cwd=path)
    return proc.returncode, proc.stdout, proc.stderr


def _columns(csv_text):
    rows = list(csv.reader(io.StringIO(csv_text)))
    header, data = rows[0], np.array(rows[1:], float)
    return {k: data[:, i] for i, k in enumerate(header)}


@pytest.fixture(scope="module")
def toy(tmp_path_factory):
    """A folder holding the toy plug-in distribution."""
    return write_toy_distribution(tmp_path_factory.mktemp("toy_site"))


# ---------------------------------------------------------------- the installed fbr finds the parts


def test_importing_fbr_core_loads_no_plugin_and_load_plugins_loads_it_once(toy):
    code, out, err = _python("""
        import json, sys
        import fbr_core
        from fbr_core import CONTROLLERS, MEASURES, MODELS, SCENARIOS, SCHEMES
        before = [TOY in sys.modules, "plugin_upwind" in SCHEMES]
        first = fbr_core.load_plugins()
        second = fbr_core.load_plugins()
        import toy_fbr_plugin
        print(json.dumps({
            "before": before,
            "first": [[p.name, p.value, p.distribution, p.error] for p in first],
            "same": first == second,
            "imports": toy_fbr_plugin.IMPORTS,
            "registered": {k: [n in r for n in names] for k, r, names in (
                ("SCHEMES", SCHEMES, PARTS["SCHEMES"]), ("CONTROLLERS", CONTROLLERS, PARTS["CONTROLLERS"]),
                ("MODELS", MODELS, PARTS["MODELS"]), ("MEASURES", MEASURES, PARTS["MEASURES"]),
                ("SCENARIOS", SCENARIOS, PARTS["SCENARIOS"]))},
            "origins": [TOY in r.origins() for r in (SCHEMES, CONTROLLERS, MODELS, MEASURES)],
        }))
    """.replace("TOY", repr(TOY_MODULE)).replace("PARTS", repr(TOY_PARTS)), toy)
    assert code == 0, err
    got = json.loads(out)
    assert got["before"] == [False, False]
    assert got["first"] == [["toy", TOY_MODULE, f"{TOY_MODULE} 0.1", None]]
    assert got["same"] and got["imports"] == 1
    assert all(all(v) for v in got["registered"].values()), got["registered"]
    assert got["origins"] == [True] * 4


def test_fbr_simulate_runs_the_plugin_scheme_as_the_built_in_upwind1(toy, tmp_path):
    args = ("simulate", "--scenario", "fig3", "--set", "t_end=30", "--set", "dt_out=0.5")
    code, out, err = _fbr(*args, "--set", "method=plugin_upwind", "--set", "plugin_cells=60", path=toy)
    assert code == 0 and err == "", err
    code, ref_out, err = _fbr(*args, "--set", "method=upwind1", "--set", "N=60")
    assert code == 0, err
    got, ref = _columns(out), _columns(ref_out)
    assert list(got) == list(ref) and len(got["t"]) == 61
    np.testing.assert_allclose(got["S_out"], ref["S_out"], rtol=1e-6, atol=1e-9)
    # the discrete steady outlet at Sin = 5 g/l: the exact one (0.2519 g/l) plus first-order upwind's O(h) error
    assert got["S_out"][0] == pytest.approx(0.2519, rel=0.1) and got["S_out"][0] > 0.2519
    assert got["S_out"][-1] > got["S_out"][0] + 0.01  # the Sin step at 5 h raises it


def test_fbr_simulate_closes_the_loop_with_the_plugin_controller(toy, tmp_path):
    out = tmp_path / "p.json"
    code, _, err = _fbr("simulate", "--scenario", "fig8", "--set", "controller=plugin_p", "--set", "plugin_gain=0.002",
                        "--set", "t_end=20", "--set", "dt_out=0.5", "--out", out, path=toy)
    assert code == 0 and err == "", err
    run = json.loads(out.read_text())
    assert run["info"]["controller"] == "plugin P gain=0.002"
    cols = {k: np.array(v, float) for k, v in run["columns"].items()}
    assert {"t", "S_out", "F", "S_star", "e"} <= set(cols) and all(np.isfinite(v).all() for v in cols.values())
    assert cols["t"][-1] == 20.0 and np.abs(cols["e"]).max() < 0.01  # e = S* - S_out as last sampled (Ts = 0.5 h)
    np.testing.assert_allclose(cols["F"], cols["F"][0] + 0.002 * (cols["e"] - cols["e"][0]), rtol=1e-6, atol=1e-9)


def test_fbr_simulate_runs_the_plugin_model_preset_and_its_setting(toy):
    args = ("simulate", "--set", "t_end=10", "--set", "dt_out=1", "--set", "Sin_t0=2", "--set", "Sin_t1=2")
    code, plugin, err = _fbr(*args, "--set", "model=plugin_digester", path=toy)
    assert code == 0 and err == "", err
    code, paper, err = _fbr(*args, "--set", "model=digester")
    assert code == 0, err
    np.testing.assert_allclose(_columns(plugin)["S_out"], _columns(paper)["S_out"], rtol=1e-9)
    code, faster, err = _fbr(*args, "--set", "model=plugin_digester", "--set", "plugin_mumax=0.5", path=toy)
    assert code == 0, err
    assert _columns(faster)["S_out"][0] < _columns(paper)["S_out"][0] - 0.01  # faster growth: less substrate left


def test_fbr_runs_the_plugin_scenario_and_lists_the_plugin_parts(toy):
    code, out, err = _fbr("simulate", "--scenario", "plugin_short", path=toy)
    assert code == 0 and err == "", err
    cols = _columns(out)
    assert cols["t"][-1] == 10.0 and len(cols["t"]) == 21
    assert cols["Sin"][0] == 5.0 and cols["Sin"][-1] == 6.0 and cols["S_out"][-1] > cols["S_out"][0]
    code, text, err = _fbr("simulate", "--help", path=toy)
    assert code == 0, err
    for word in ("plugin_short", "plugin_upwind", "plugin_p", "model=plugin_digester: plugin_mumax"):
        assert word in " ".join(text.split()), word


def test_fbr_spectrum_and_sweep_use_the_plugin_parts_and_measure(toy, tmp_path):
    code, out, err = _fbr("spectrum", "--set", "method=plugin_upwind", "--set", "plugin_cells=30",
                          "--set", "controller=plugin_p", "--json", path=toy)
    assert code == 0, err
    payload = json.loads(out)
    assert payload["stable"] and payload["closed_loop_stable"] is not None
    table = tmp_path / "sweep.csv"
    code, _, err = _fbr("sweep", "--set", "method=plugin_upwind", "--vary", "plugin_cells=20,40",
                        "--measures", "max_real,plugin_decay", "--workers", "2", "--quiet", "--out", table, path=toy)
    assert code == 0, err
    rows = list(csv.DictReader(table.open()))
    assert [r["status"] for r in rows] == ["ok", "ok"], rows
    for r in rows:
        assert float(r["plugin_decay"]) == pytest.approx(-float(r["max_real"])) and float(r["max_real"]) < 0


# ---------------------------------------------------------------- a broken plug-in, and none at all


def test_a_broken_plugin_is_one_warning_line_and_the_others_still_load(toy, tmp_path):
    broken = write_distribution(tmp_path / "broken_site", "broken_fbr_plugin", BROKEN)
    code, out, err = _fbr("collocation", "--p", "2", "--json", path=[broken, toy])
    assert code == 0, err
    assert len(json.loads(out)["nodes"]) == 4
    lines = err.splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    line = lines[0]
    assert line.startswith("fbr: warning: plug-in broken_fbr_plugin = broken_fbr_plugin")
    assert "broken_fbr_plugin 0.1" in line and "RuntimeError: boom: the plug-in is broken" in line
    code, out, err = _fbr("simulate", "--set", "method=plugin_upwind", "--set", "t_end=1", path=[broken, toy])
    assert code == 0 and len(err.splitlines()) == 1, err
    assert math.isfinite(_columns(out)["S_out"][-1])


def test_without_the_plugin_its_part_is_refused_in_one_line(toy):
    code, out, err = _fbr("simulate", "--set", "method=plugin_upwind", "--set", "t_end=1")
    assert code == 2 and out == ""
    assert err.splitlines() == [err.strip()] and err.startswith("fbr: method='plugin_upwind' is not allowed: one of ")
    code, _, err = _fbr("simulate", "--scenario", "plugin_short")
    assert code == 2 and "plugin_short" in err and len(err.splitlines()) == 1


# ---------------------------------------------------------------- the loader, in this process


@pytest.fixture
def site(tmp_path, monkeypatch):
    """A folder on sys.path; afterwards, the parts and modules its plug-ins added are gone."""
    from fbr_core.plugins import _part_registries

    registries, scenarios = _part_registries()
    before = [(r, set(r.names())) for r in registries], set(scenarios), set(sys.modules)
    monkeypatch.syspath_prepend(str(tmp_path))
    yield tmp_path
    for r, names in before[0]:
        for n in set(r.names()) - names:
            r.unregister(n)
    for n in set(scenarios) - before[1]:
        del scenarios[n]
    for m in set(sys.modules) - before[2]:
        del sys.modules[m]


def test_the_loader_loads_each_entry_point_once_from_many_threads(site):
    write_toy_distribution(site)
    loader, results, errors = PluginLoader(), [], []

    def load():
        try:
            results.append(loader.load())
        except Exception as exc:  # pragma: no cover - the assertion below shows it
            errors.append(exc)

    threads = [threading.Thread(target=load) for _ in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors and len({r for r in results}) == 1
    assert results[0] == (Plugin("toy", TOY_MODULE, f"{TOY_MODULE} 0.1"),) and results[0][0].loaded
    assert sys.modules[TOY_MODULE].IMPORTS == 1 and "plugin_upwind" in fbr_core.SCHEMES


def test_a_callable_entry_point_is_called_once_and_a_later_plugin_is_found_later(site):
    write_distribution(site, "called_fbr_plugin", textwrap.dedent("""
        from fbr_core import MEASURES, Measure
        CALLS = []
        def register():
            CALLS.append(1)
            MEASURES.register(Measure("plugin_called", "a measure registered by a callable", lambda p: 1.0))
    """), {"called": "called_fbr_plugin:register"})
    loader = PluginLoader()
    first = loader.load()
    assert [p.value for p in first] == ["called_fbr_plugin:register"] and first[0].loaded
    assert "plugin_called" in fbr_core.MEASURES and "called_fbr_plugin" in fbr_core.MEASURES.origins()
    write_toy_distribution(site / "later")
    sys.path.insert(0, str(site / "later"))
    try:
        second = loader.load()
    finally:
        sys.path.remove(str(site / "later"))
    assert [p.name for p in second] == ["called", "toy"] and all(p.loaded for p in second)
    assert sys.modules["called_fbr_plugin"].CALLS == [1]


def test_a_plugin_that_fails_half_way_leaves_none_of_its_parts_and_warns_once(site):
    write_distribution(site, "half_fbr_plugin", textwrap.dedent("""
        from fbr_core import SCHEMES, SCENARIOS
        from fbr_core.experiment.scenarios import Scenario
        import toy_fbr_plugin  # registers the toy's parts, then this module fails
        SCENARIOS["plugin_half"] = Scenario("plugin_half", "none", "half", {})
        SCHEMES.register(SCHEMES["upwind1"])  # the same name twice: refused
    """), {"half": "half_fbr_plugin"})
    shutil.rmtree(write_toy_distribution(site / "toy") / f"{TOY_MODULE}-0.1.dist-info")  # the module alone
    sys.path.insert(0, str(site / "toy"))
    try:
        with pytest.warns(PluginWarning) as caught:
            (plugin,) = PluginLoader().load()
        assert not plugin.loaded and plugin.error == "ValueError: a scheme named 'upwind1' is already registered"
        assert len(caught) == 1 and str(caught[0].message) == plugin.failure_message()
        assert str(caught[0].message).startswith("plug-in half = half_fbr_plugin (from half_fbr_plugin 0.1) was "
                                                 "not loaded: ValueError: ")
        for kind, names in TOY_PARTS.items():
            assert not any(n in getattr(fbr_core, kind) for n in names), kind
        assert "plugin_half" not in fbr_core.SCENARIOS and "plugin_cells" not in fbr_core.FIELDS.keys()
        assert "plugin_upwind" not in fbr_core.FIELDS.spec("method").choices
        assert TOY_MODULE not in sys.modules and "half_fbr_plugin" not in sys.modules
        import toy_fbr_plugin  # noqa: F401  (imported again, it registers its parts again)

        assert "plugin_upwind" in fbr_core.SCHEMES
    finally:
        sys.path.remove(str(site / "toy"))


def test_a_report_callback_takes_the_place_of_the_warning(site):
    write_distribution(site, "broken_fbr_plugin", BROKEN)
    loader, lines = PluginLoader(), []
    (plugin,) = loader.load(on_failure=lines.append)
    assert lines == [plugin.failure_message()] and plugin.error == "RuntimeError: boom: the plug-in is broken"
    assert loader.load(on_failure=lines.append) == (plugin,) and len(lines) == 1  # reported once, not retried


# ---------------------------------------------------------------- parts inside the repository


def test_every_part_module_in_fbr_core_is_registered_by_importing_fbr_core(tmp_path):
    """A part module of fbr_core whose import line its package's ``__init__`` lacks would register late."""
    code, out, err = _python("""
        import importlib, pkgutil
        import fbr_core
        from fbr_core.plugins import _part_registries
        registries, scenarios = _part_registries()
        state = lambda: ([r.names() for r in registries], tuple(scenarios))
        before, late = state(), []
        for m in pkgutil.walk_packages(fbr_core.__path__, "fbr_core."):
            importlib.import_module(m.name)
            if state() != before:
                late.append(m.name)
                before = state()
        print(late)
    """, tmp_path)
    assert code == 0, err
    assert out.strip() == "[]", f"these modules register parts but importing fbr_core does not import them: {out}"
