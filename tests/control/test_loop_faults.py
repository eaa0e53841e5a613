"""The sampled loop's pump rate limit, analyser faults (drift, dropouts) and plant schedule, on both kernels."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fbr_core.compiled import kernel_mode
from fbr_core.control.base import CONTROLLERS
from fbr_core.control.digital import Digital
from fbr_core.control.faults import DROPOUT_BEHAVIOURS, AnalyserFaults
from fbr_core.control.held import HeldFlow
from fbr_core.control.sensor import Sensor
from fbr_core.experiment.build import controller_of, initial_state, inputs_of, plant_of, system_of
from fbr_core.experiment.settings import Settings
from fbr_core.inputs import Constant
from fbr_core.solvers.closed_loop import ClosedLoop, SolverOptions
from fbr_core.solvers.plant_schedule import PlantSchedule

BASE = dict(plant="upwind2", plant_N=40, init="exact", Ts=0.5, Fmin=0.0, Fmax=0.01, noise=0.002, delay=0.5, seed=3,
            Sin0=5.0, Sin1=6.0, Sin_t0=5.0, Sin_t1=6.0, t_end=30.0, dt_out=0.5)


def _loop(controller: str, faults=None, plants_kd=None, rate=np.inf, **more):
    s = Settings.from_mapping({**BASE, "controller": "pi" if controller == "held" else controller, **more})
    model, plant = system_of(s), plant_of(s)
    schedule = None
    if plants_kd is not None:
        shocked = plant_of(dataclasses.replace(s, kd=plants_kd))
        schedule = PlantSchedule((0.0, 10.0, 16.0), (plant, shocked, plant))
    digital = Digital(Ts=s.Ts, Fmin=s.Fmin, Fmax=s.Fmax, noise=s.noise, delay=s.delay, seed=s.seed, rate=rate,
                      F_before=s.F0)
    ctrl = HeldFlow(s.F0) if controller == "held" else controller_of(s, model)
    loop = ClosedLoop(plant, Sensor(plant, model.scheme.z), ctrl, inputs_of(s),
                      Constant(0.25), digital, SolverOptions(), faults=faults, plants=schedule)
    res = loop.run(initial_state(s, plant), s.t_end, s.dt_out)
    return loop, res


def test_limit_keeps_the_bounds_and_the_rate():
    d = Digital(Ts=0.5, Fmin=0.0, Fmax=0.01, rate=0.004)
    assert d.max_move == pytest.approx(0.002)
    assert d.limit(0.009, 0.002) == pytest.approx(0.004)
    assert d.limit(-1.0, 0.001) == 0.0
    assert d.limit(0.02, 0.0095) == 0.01
    assert d.limit(0.003, None) == 0.003
    with pytest.raises(ValueError):
        Digital(Ts=0.0, rate=1.0)
    with pytest.raises(ValueError):
        Digital(Ts=0.5, Fmax=0.01, F_before=0.02)


def test_the_rate_limit_is_never_violated_and_binds():
    free, _ = _loop("pi", Kp=0.1, Ti=2.0)
    loop, _ = _loop("pi", rate=0.001, Kp=0.1, Ti=2.0)
    moves = np.abs(np.diff(np.concatenate([[0.002], loop.samples.F])))
    assert np.max(moves) <= 0.001 * 0.5 + 1e-15
    assert np.sum(moves >= 0.0005 - 1e-15) >= 3  # it binds
    assert np.max(np.abs(np.diff(free.samples.F))) > 0.0005  # and without it the law moves faster


def test_drift_scales_the_readings_and_noise_does_not_depend_on_faults():
    clean, _ = _loop("pi", noise=0.0, Kp=0.002, Ti=5.0)
    drifted, _ = _loop("pi", faults=AnalyserFaults(gain=((0.0, 30.0), (1.0, 1.3))), noise=0.0, Kp=0.002, Ti=5.0)
    k = 10  # t = 5 h, gain 1.05; the first sample is identical
    assert np.allclose(drifted.samples.m[0], clean.samples.m[0])
    ratio = drifted.samples.m[k, -1] / clean.samples.m[k, -1]
    assert abs(ratio - 1.05) < 0.01  # the plants differ a little once the flows do
    a, _ = _loop("held")
    b, _ = _loop("held", faults=AnalyserFaults(dropouts=((5.0, 7.0),)))
    assert np.array_equal(a.samples.m[:10], b.samples.m[:10])
    assert np.array_equal(a.samples.m[14:], b.samples.m[14:])  # the same noise after the dropout
    assert np.all(b.samples.m[10:14] == b.samples.m[9])  # held through it


def test_a_holding_controller_holds_flow_and_states_through_a_dropout():
    loop, res = _loop("pi", faults=AnalyserFaults(dropouts=((10.0, 12.0),)), Kp=0.1, Ti=2.0)
    assert loop.controller.dropout == "hold"
    ks = np.arange(20, 24)  # the samples at 10, 10.5, 11, 11.5 h
    assert np.all(loop.samples.F[ks] == loop.samples.F[19])
    xc = res.info["controller_states"]
    inside = (res.t >= 10.0) & (res.t <= 12.0)
    assert np.ptp(xc[inside]) == 0.0
    assert np.ptp(xc[(res.t >= 4.0) & (res.t <= 6.0)]) > 0  # the integrator moves outside the dropout
    assert loop.samples.F[24] != loop.samples.F[19]


def test_a_predicting_controller_runs_its_samples_on_its_model_in_a_dropout():
    loop, _ = _loop("mpc", faults=AnalyserFaults(dropouts=((10.0, 12.0),)))
    held, _ = _loop("mpc")
    assert loop.controller.dropout == "predict"
    ks = np.arange(20, 24)
    assert np.ptp(loop.samples.F[ks]) > 0  # it keeps acting
    assert not np.allclose(loop.samples.m[ks, -1], held.samples.m[ks, -1])  # on predictions, not readings
    assert np.array_equal(loop.samples.F[:20], held.samples.F[:20])


def test_every_registered_controller_states_its_dropout():
    for name in CONTROLLERS.names(lambda c: c.closed_loop):
        s = Settings.from_mapping({**BASE, "controller": name})
        assert controller_of(s, system_of(s)).dropout in DROPOUT_BEHAVIOURS, name


@pytest.mark.parametrize("controller", ["pi", "mpc"])
def test_the_compiled_and_the_python_kernel_agree_on_shock_and_faults(controller):
    faults = AnalyserFaults(gain=((0.0, 30.0), (1.0, 1.1)), dropouts=((12.0, 14.0),))
    params = dict(Kp=0.002, Ti=5.0) if controller == "pi" else {}
    _, compiled = _loop(controller, faults=faults, plants_kd=0.1, rate=0.004, **params)
    assert compiled.info["method"] == "Radau (banded, compiled)"
    with kernel_mode("python"):
        _, python = _loop(controller, faults=faults, plants_kd=0.1, rate=0.004, **params)
    assert python.info["method"] == "Radau (banded)"
    assert np.max(np.abs(compiled.S_out - python.S_out)) < 1e-6
    assert np.max(np.abs(compiled.F - python.F)) < 1e-8
    _, unshocked = _loop(controller, faults=faults, rate=0.004, **params)
    assert np.max(np.abs(unshocked.S_out - compiled.S_out)) > 1e-3  # the shock acts


def test_a_plant_schedule_needs_one_layout_and_a_sampled_loop():
    s = Settings.from_mapping({**BASE, "controller": "pi"})
    other = plant_of(dataclasses.replace(s, plant_N=50))
    with pytest.raises(ValueError, match="layout"):
        PlantSchedule((0.0, 1.0), (plant_of(s), other))
    with pytest.raises(ValueError, match="begin at 0"):
        PlantSchedule((1.0,), (plant_of(s),))
    model, plant = system_of(s), plant_of(s)
    with pytest.raises(ValueError, match="sampled"):
        ClosedLoop(plant, Sensor(plant, model.scheme.z), controller_of(s, model), inputs_of(s), Constant(0.25),
                   Digital(), faults=AnalyserFaults(gain=1.1))
