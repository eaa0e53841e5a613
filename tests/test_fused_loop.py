"""The fused right-hand side of the continuous loop computes what plant, sensor and controller compute."""

from dataclasses import replace

import numpy as np
import pytest

from fbr_core.closed_loop import simulate_closed_loop
from fbr_core.control import controller_of, digital_of, plant_of
from fbr_core.controllers import AdaptiveLinearizingController, PIController, Sensor
from fbr_core.fused import fused_rhs
from fbr_core.model import TwoStepDigester
from fbr_core.run import initial_state, inputs_of, run, setpoint_of, system_of
from fbr_core.scenarios import scenario_settings
from fbr_core.simulate import segment_inlet, segment_input


def _parts(s):
    model, plant = system_of(s), plant_of(s)
    x0 = initial_state(s, plant)
    sensor = Sensor(plant, model.scheme.z)
    ctrl = controller_of(s, model)
    inputs = inputs_of(s)
    return plant, sensor, ctrl, inputs, setpoint_of(s, float(x0[plant.outlet_index()])), x0


def _object_rhs(plant, sensor, ctrl, digital, inputs, setpoint, a, b):
    """The loop assembled from the public objects, as simulate_closed_loop(fused=False) does."""
    n, inlet, spf = plant.n, segment_inlet(inputs, a, b), segment_input(setpoint, a, b)[0]

    def fun(t, y):
        xin = inlet(t)
        m = sensor.measure(y[:n], xin[sensor.component])
        r = spf(t)
        Fl = ctrl.law(t, y[n:], m, r)
        F = digital.clip(Fl)
        return np.concatenate([plant.rhs(t, y[:n], F, xin), ctrl.derivative(t, y[n:], m, r, F, Fl)])

    return fun


CASES = {
    "fig5 (adaptive, plant = model)": scenario_settings("fig5"),
    "fig7 (kd error in the controller)": scenario_settings("fig7"),
    "adaptive on a p = 6 plant (interpolating sensor)": scenario_settings("fig5", {"plant": "collocation", "plant_p": 6,
                                                                                    "plant_alpha": 1.0, "plant_beta": 1.0}),
    "continuous PI": scenario_settings("fig9", {"Ts": 0.0}),
    "continuous PI, tight bounds": scenario_settings("fig9", {"Ts": 0.0, "Fmin": 0.0019, "Fmax": 0.0021}),
}


@pytest.mark.parametrize("name", list(CASES))
def test_fused_rhs_equals_the_objects(name):
    s = CASES[name]
    plant, sensor, ctrl, inputs, setpoint, x0 = _parts(s)
    digital = digital_of(s)
    rng = np.random.default_rng(3)
    xc0 = ctrl.initial_state(sensor.measure(x0, s.Sin0), s.S_star1)
    make = fused_rhs(plant, sensor, ctrl, digital)
    assert make is not None
    for a, b in ((0.0, 24.0), (99.0, 100.0), (100.0, 250.0)):
        fast = make([segment_input(u, a, b)[0] for u in inputs.inlet], segment_input(setpoint, a, b)[0])
        ref = _object_rhs(plant, sensor, ctrl, digital, inputs, setpoint, a, b)
        for _ in range(20):
            # states around the start, some pushing F onto its bounds (anti-windup branches of the PI)
            y = np.concatenate([x0, xc0]) * (1.0 + 0.3 * rng.standard_normal(plant.n + xc0.size))
            t = rng.uniform(a, b)
            want, got = ref(t, y), fast(t, y)
            assert isinstance(got, list)  # odeint converts it; cheaper than building an array per call
            got = np.asarray(got)
            assert got.shape == want.shape
            np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-15 * np.max(np.abs(want)))


def test_fused_rhs_declines_what_it_cannot_fuse():
    s = scenario_settings("fig5")
    plant, sensor, ctrl, inputs, setpoint, x0 = _parts(s)
    digital = digital_of(s)
    fd = plant_of(replace(s, plant="upwind2", plant_N=40))
    assert fused_rhs(fd, Sensor(fd, system_of(s).scheme.z), ctrl, digital) is None  # sparse plant
    custom = AdaptiveLinearizingController(ctrl.w, s.A, s.lam, s.kd, s.Z0, estimator=ctrl.estimator,
                                           regressor=lambda Y, Z, m: np.array([-Y * (Z - Y)]))
    assert fused_rhs(plant, sensor, custom, digital) is None  # a regressor it does not know
    two = system_of(s)
    two = type(two)(TwoStepDigester().network(), two.scheme)
    assert fused_rhs(two, Sensor(two, two.scheme.z), PIController(s.F0, 0.1, 2.0), digital) is None  # no float kinetics


@pytest.mark.parametrize("scenario", ["fig5", "fig7"])
def test_fused_run_is_as_accurate_as_the_object_run(scenario):
    s = scenario_settings(scenario)
    plant, sensor, ctrl, inputs, setpoint, x0 = _parts(s)

    def go(**kw):
        return simulate_closed_loop(plant, sensor, ctrl, inputs, setpoint, x0, s.t_end, s.dt_out, digital_of(s), **kw)

    truth = go(fused=False, rtol=1e-11, atol=1e-14)
    fast, ref = go(fused=True), go(fused=False)
    err_fast = np.max(np.abs(fast.S_out - truth.S_out))
    err_ref = np.max(np.abs(ref.S_out - truth.S_out))
    # both at LSODA's rtol = 1e-6 (0.26 g/l x 1e-6 = 2.6e-7 g/l): measured 3.9e-7 g/l for both
    assert err_fast < 5e-7 and err_ref < 5e-7
    assert err_fast <= 1.1 * err_ref
    np.testing.assert_allclose(fast.F, truth.F, rtol=0, atol=3e-5 * np.max(truth.F))
    for key in ("rho_hat", "Z_hat", "Gamma"):
        np.testing.assert_allclose(fast.signals[key], truth.signals[key], rtol=1e-6)
    assert abs(fast.info["nfev"] - ref.info["nfev"]) < 0.05 * ref.info["nfev"]


def test_fig5_numbers_are_those_of_the_object_loop():
    # pinned from the loop assembled from the objects before the fused path existed (LSODA, rtol 1e-6)
    res = run(scenario_settings("fig5"))
    at = {t: float(res.S_out[int(round(t / 0.1))]) for t in (10, 24, 30, 50, 99, 120, 200, 250)}
    want = {10: 0.2486322305747534, 24: 0.24964732312169527, 30: 0.26113585600590394, 50: 0.2607047823751882,
            99: 0.26007325852226565, 120: 0.26002466508321415, 200: 0.260000322099007, 250: 0.2600000190574077}
    for t, v in want.items():
        assert at[t] == pytest.approx(v, rel=1e-6, abs=2.6e-7), t
    assert res.signals["rho_hat"][-1] == pytest.approx(0.19230782920156939, rel=1e-6)
    assert res.signals["Z_hat"][-1] == pytest.approx(1.8199996442443551, rel=1e-6)
    assert float(res.F.min()) == pytest.approx(0.0016149844812846626, rel=1e-9)
    assert float(res.F.max()) == pytest.approx(0.00260727742836184, rel=1e-6)
