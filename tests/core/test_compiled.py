"""The compiled kernels (fbr_core.compiled) against the Python objects they replace."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import solve_banded

from fbr_core.compiled import kernel_mode, mode
from fbr_core.compiled.codegen import kernel_source
from fbr_core.compiled.plant import compiled_plant, warmed_module
from fbr_core.errors import InputError
from fbr_core.experiment.build import initial_state, network_of, system_of
from fbr_core.experiment.runner import run
from fbr_core.experiment.scenarios import scenario_settings
from fbr_core.experiment.settings import Settings
from fbr_core.studies import bench as B
from fbr_core.system import DiscreteSystem

ROOT = Path(__file__).resolve().parents[2]
TFBBR = f"file:{ROOT / 'models' / 'tfbbr.toml'}"

PLANTS = {
    "upwind1": dict(method="upwind1", N=40),
    "upwind2": dict(method="upwind2", N=40),
    "upwind2, dispersion": dict(method="upwind2", N=40, Dax=0.01),
    "two-step, upwind1": dict(model="two_step", method="upwind1", N=30),
    "TFBBR file, upwind2": dict(model=TFBBR, method="upwind2", N=30),
}
#: dense operators: the compiled plant keeps them in band storage (global collocation: every diagonal)
DENSE = {
    "collocation p=4": dict(method="collocation"),
    "collocation p=12, dispersion": dict(method="collocation", p=12, alpha=1, beta=1, Dax=0.01),
    "collocation on elements": dict(method="collocation", p=3, elements=5),
}


def _perturbed_state(s: Settings, system: DiscreteSystem) -> np.ndarray:
    x = initial_state(s, system) * (1 + 0.2 * np.random.default_rng(1).random(system.n))
    return x[system.node_order]


def _python_jacobian_banded(system: DiscreteSystem, y: np.ndarray, F: float, ml: int, mu: int) -> np.ndarray:
    """The system's own Jacobian (banded, or dense then put in band storage) at a node-major state."""
    if system.band_widths is not None:
        return system.jacobian_banded(y, F)
    perm = system.node_order
    J = np.asarray(system.jacobian(y[np.argsort(perm)], F))[np.ix_(perm, perm)]
    band = np.zeros((ml + mu + 1, system.n))
    for i, j in zip(*np.nonzero(J)):
        band[mu + i - j, j] = J[i, j]
    return band


@pytest.mark.parametrize("name", [*PLANTS, *DENSE])
def test_right_hand_side_and_jacobian_equal_the_python_objects(name):
    s = Settings(**{**PLANTS, **DENSE}[name])
    system = system_of(s)
    plant = compiled_plant(system)
    assert plant is not None
    y = _perturbed_state(s, system)
    xin = np.full(system.network.n2, 3.7)
    reference = system.rhs_node_major(y, 0.0031, xin)
    assert np.max(np.abs(plant.rhs(0.0, y, 0.0031, xin) - reference)) <= 1e-13 * np.max(np.abs(reference))
    J, J_ref = plant.jacobian_banded(y, 0.0031), _python_jacobian_banded(system, y, 0.0031, plant.ml, plant.mu)
    # the two-step preset's Python Jacobian is by central differences; every other one is analytic
    tol = 1e-6 if s.model == "two_step" else 1e-13
    assert J.shape == J_ref.shape
    assert np.max(np.abs(J - J_ref)) <= tol * np.max(np.abs(J_ref))


def test_the_built_in_presets_share_the_kernel_of_their_model_files():
    for preset, file in (("digester", "digester.toml"), ("two_step", "two_step.toml")):
        built_in = network_of(Settings(model=preset)).expressions
        from_file = network_of(Settings(model=f"file:{ROOT / 'models' / file}")).expressions
        assert kernel_source(built_in) == kernel_source(from_file)
        assert built_in.values == from_file.values


@pytest.mark.parametrize("dtype", [float, complex])
def test_band_factorisation_solves_like_lapack_with_pivoting(dtype):
    rng = np.random.default_rng(3)
    n, kl, ku = 60, 4, 1
    module = warmed_module(network_of(Settings()).expressions)
    JT = rng.normal(size=(n, kl + ku + 1))  # transposed band storage, diagonals ku..-kl
    cval = 0.3 if dtype is float else 0.3 - 0.2j  # small: the pivots must be searched for
    ab = np.empty((n, 2 * kl + ku + 1), dtype)
    piv = np.empty(n, np.int64)
    assert module.factor(JT, cval, ab, kl, ku, piv) == 0
    assert np.any(piv != np.arange(n))  # rows were exchanged
    b = rng.normal(size=n).astype(dtype)
    x = b.copy()
    module.band_solve(ab, kl, ku, piv, x)
    band = np.array(-JT.T, dtype)
    band[ku] += cval
    expected = solve_banded((kl, ku), band, b)
    assert np.max(np.abs(x - expected)) <= 1e-11 * np.max(np.abs(expected))


def test_a_sampled_loop_takes_the_python_radau_steps():
    """MPC on upwind2 N = 100 over Fig. 5's first 60 h: the same decisions, the same states to round-off."""
    runs = {k: run(scenario_settings("fig5", dict(plant="upwind2", plant_N=100, Ts=0.5, controller="mpc",
                                                  t_end=60.0, kernel=k))) for k in ("compiled", "python")}
    fast, slow = runs["compiled"], runs["python"]
    assert fast.info["method"] == "Radau (banded, compiled)" and slow.info["method"] == "Radau (banded)"
    assert (fast.info["nfev"], fast.info["njev"], fast.info["nlu"]) == (slow.info["nfev"], slow.info["njev"],
                                                                         slow.info["nlu"])
    assert np.max(np.abs(fast.S_out - slow.S_out)) < 1e-9
    assert np.max(np.abs(fast.F - slow.F)) < 1e-12


def test_a_delayed_noisy_pi_loop_agrees_on_both_paths():
    """The analyser's delay reads the plant inside a held interval (the dense output at the delayed times)."""
    over = dict(plant="upwind1", plant_N=80, Ts=0.5, delay=0.75, noise=0.01, seed=4, t_end=40.0)
    fast, slow = (run(scenario_settings("fig8", dict(over, kernel=k))) for k in ("compiled", "python"))
    assert fast.info["method"] == "Radau (banded, compiled)"
    assert np.max(np.abs(fast.S_out - slow.S_out)) < 1e-8
    assert np.max(np.abs(fast.F - slow.F)) < 1e-8


def test_the_open_loop_on_a_banded_plant_agrees_on_both_paths():
    fast, slow = (run(Settings(method="upwind2", N=200, Dax=0.005, kernel=k)) for k in ("compiled", "python"))
    assert fast.info["nfev"] > 100
    assert np.max(np.abs(fast.S_out - slow.S_out)) < 1e-8


def test_the_work_precision_figures_are_the_same_on_both_paths():
    """``fbr bench``'s quick rows: the finite-difference rows run on the kernel, and their errors do not move."""
    cases = B.quick_cases()
    assert any(c.method == "collocation" for c in cases)
    rows = {k: B.bench(cases, repeats=1, base=scenario_settings("fig3", dict(kernel=k))) for k in ("compiled", "python")}
    for fast, slow in zip(rows["compiled"], rows["python"]):
        assert (fast.method, fast.N) == (slow.method, slow.N)
        # collocation: LSODA on the band storage instead of dense, so the steps differ within its tolerance
        assert fast.error == pytest.approx(slow.error, rel=COLLOCATION_REL if fast.method == "collocation" else 1e-9)


#: how far a collocation row's error may move between the two paths (LSODA's tolerance, not round-off)
COLLOCATION_REL = 1e-4


@pytest.mark.parametrize("plant", [dict(plant="collocation", plant_p=4),
                                   dict(plant="collocation", plant_p=12, plant_alpha=1, plant_beta=1)])
def test_a_sampled_loop_on_a_collocation_plant_runs_on_the_kernel(plant):
    """The MPC of Fig. 5 (Ts = 0.5 h) on a dense plant: Radau on the kernel against LSODA on the objects."""
    fast, slow = (run(scenario_settings("fig5", dict(plant, controller="mpc", Ts=0.5, t_end=60.0, kernel=k)))
                  for k in ("compiled", "python"))
    assert fast.info["method"] == "Radau (banded, compiled)" and slow.info["method"] == "LSODA"
    # two integrators: they agree to their tolerance (rtol 1e-6 on S of about 0.26 g/l), not to round-off
    tol = 10 * fast.info["rtol"] * np.max(np.abs(slow.S_out))
    assert np.max(np.abs(fast.S_out - slow.S_out)) < tol
    assert np.max(np.abs(fast.F - slow.F)) < 10 * fast.info["rtol"] * np.max(slow.F)


def test_the_open_loop_on_a_collocation_plant_agrees_on_both_paths():
    fast, slow = (run(Settings(method="collocation", p=12, alpha=1, beta=1, kernel=k)) for k in ("compiled", "python"))
    assert np.max(np.abs(fast.S_out - slow.S_out)) < 1e-6


@pytest.mark.parametrize("kernel", ["compiled", "python"])
def test_a_run_that_runs_away_stops_with_a_message(kernel):
    """Collocation on 20 elements of (0, 4) at p = 4 grows without bound from about 10 h: it is stopped there."""
    from fbr_core.errors import SimulationError
    from fbr_core.experiment.build import inputs_of
    from fbr_core.solvers.open_loop import simulate

    s = Settings(method="collocation", p=4, elements=20, t_end=80.0, kernel=kernel)
    system = system_of(s)
    with kernel_mode(kernel), pytest.raises(SimulationError, match="ran away.*refine the grid"):
        simulate(system, inputs_of(s), initial_state(s, system), s.t_end, s.dt_out)


def test_kernel_setting_names_its_choices():
    with pytest.raises(InputError, match="compiled.*python"):
        Settings(kernel="numba")


def test_the_python_mode_and_a_network_without_expressions_take_the_python_path():
    system = system_of(Settings(method="upwind1", N=20))
    with kernel_mode("python"):
        assert mode() == "python" and compiled_plant(system) is None
    assert mode() == "compiled" and compiled_plant(system) is not None
    bare = dataclasses.replace(system, network=dataclasses.replace(system.network, expressions=None))
    assert compiled_plant(bare) is None
    dense = compiled_plant(system_of(Settings(method="collocation")))  # 2 components x 5 nodes, every diagonal
    assert (dense.ml, dense.mu) == (2 * 4, 2 * 4)
    on_elements = system_of(Settings(method="collocation", p=3, elements=5))
    rows, cols = np.nonzero(on_elements.scheme.D)
    elements = compiled_plant(on_elements)  # only the diagonals within an element and its inlet node
    assert (elements.ml, elements.mu) == (2 * np.max(rows - cols), 2 * np.max(cols - rows)) and elements.ml < 2 * 19
    with pytest.raises(ValueError, match="kernel must be one of compiled, python"):
        with kernel_mode("fortran"):
            pass


@pytest.mark.slow
def test_the_compile_is_reported_once_and_then_loaded_from_the_cache(tmp_path):
    """A fresh cache: the first run compiles and says so on stderr; the second loads the machine code."""
    env = dict(os.environ, HOME=str(tmp_path))
    argv = [sys.executable, "-m", "fbr_core.cli", "simulate", "--set", "method=upwind1", "--set", "N=30",
            "--set", "t_end=2", "--out", "-"]
    first = subprocess.run(argv, capture_output=True, text=True, env=env, cwd=ROOT, timeout=300)
    assert first.returncode == 0, first.stderr
    assert "fbr: compiling kernels, once:" in first.stderr
    assert any((tmp_path / ".cache" / "fbr" / "kernels").glob("fbr_kernel_*.py"))
    second = subprocess.run(argv, capture_output=True, text=True, env=env, cwd=ROOT, timeout=300)
    assert second.returncode == 0 and "compiling" not in second.stderr
    assert second.stdout == first.stdout


@pytest.mark.parametrize("model", ["digester", "two_step"])
def test_the_characteristics_reference_is_the_same_on_both_paths(model):
    """The reference solver's steps on the kernel: the same arithmetic per cell, the same numbers (measured equal)."""
    fast, slow = (run(Settings(model=model, method="characteristics", N=120, t_end=30.0, kernel=k))
                  for k in ("compiled", "python"))
    assert fast.info["steps"] == slow.info["steps"] > 100
    assert np.max(np.abs(fast.S_out - slow.S_out)) <= 1e-12 * np.max(np.abs(slow.S_out))
    assert np.max(np.abs(fast.xi1 - slow.xi1)) <= 1e-12 * np.max(np.abs(slow.xi1))


def test_every_entry_point_runs_on_the_kernel_its_settings_name():
    """run, run_closed_loop (the dashboard's runs) and a study's point (sweeps, tune) all read ``kernel``."""
    from fbr_core.experiment.runner import run_closed_loop
    from fbr_core.studies.evaluate import evaluate

    over = dict(plant="upwind1", plant_N=40, Ts=0.5, t_end=5.0)
    for kernel, method in (("compiled", "Radau (banded, compiled)"), ("python", "Radau (banded)")):
        s = scenario_settings("fig8", dict(over, kernel=kernel))
        assert run(s).info["method"] == method
        assert run_closed_loop(s).info["method"] == method
        assert evaluate(s, ("result",), strict=True)["result"].info["method"] == method


def test_a_compiled_plant_goes_with_its_system():
    # the compiled plants are kept by their system, weakly: one that held its system would keep every plant of a
    # long-lived process (the dashboard's server) alive for ever
    import gc
    import weakref

    from fbr_core.compiled import plant as compiled

    system = system_of(Settings(method="upwind1", N=300, kd=0.0512345))
    kernel = weakref.ref(compiled_plant(system))
    assert system in compiled._PLANTS and kernel() is not None
    del system
    gc.collect()
    assert kernel() is None
