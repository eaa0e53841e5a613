"""The fused right-hand sides (continuous loop, open loop) compute what the plant, sensor and controller objects compute."""

from dataclasses import replace

import numpy as np
import pytest

from fbr_core.control.adaptive import AdaptiveLinearizingController
from fbr_core.control.digital import Digital
from fbr_core.control.pi import PIController
from fbr_core.control.sensor import Sensor
from fbr_core.experiment.build import (
    controller_of,
    digital_of,
    initial_state,
    inputs_of,
    plant_of,
    setpoint_of,
    system_of,
)
from fbr_core.experiment.runner import run
from fbr_core.experiment.scenarios import scenario_settings
from fbr_core.inputs import Constant, Inputs, Ramp
from fbr_core.model.network import ReactionNetwork
from fbr_core.model.presets import Digester, TwoStepDigester
from fbr_core.solvers.closed_loop import simulate_closed_loop
from fbr_core.solvers.kernels import fused_rhs, open_loop_rhs
from fbr_core.solvers.open_loop import segment_inlet, segment_input
from fbr_core.spatial.base import make_scheme
from fbr_core.system import DiscreteSystem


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
    "adaptive on its own dispersive model (the law's D term)": scenario_settings("fig5", {"method": "collocation",
                                                                                         "Dax": 0.01}),
    "adaptive on dispersive elements": scenario_settings("fig5", {"method": "collocation", "Dax": 0.01, "p": 3,
                                                                  "elements": 4, "alpha": 1.0, "beta": 0.0}),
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


def _product_network():
    """X on the bed turns S into P (Monod): two flowing components, with float kinetics."""
    mu, K, k, yp, kd = 0.4, 0.8, 10.0, 3.0, 0.05

    def rates(xi1, xi2):
        X, S = xi1[0], np.maximum(xi2[0], 0.0)
        return np.stack([mu * S / (K + S) * X, kd * X])

    def float_sources(x1, x2):
        M = len(x1)
        r = [mu * max(S, 0.0) / (K + max(S, 0.0)) * X for X, S in zip(x1, x2[:M])]
        return ([g - kd * X for g, X in zip(r, x1)], [-k * g for g in r] + [yp * g for g in r])

    return ReactionNetwork(fixed=("X",), flowing=("S", "P"), K1=[[1.0, -1.0]], K2=[[-k, 0.0], [yp, 0.0]],
                           rates=rates, float_sources=float_sources)


@pytest.mark.parametrize("p, alpha, beta", [(4, 0.0, 4.0), (7, 1.0, 1.0), (2, 0.0, 0.0)])
def test_open_loop_rhs_equals_the_system(p, alpha, beta):
    rng = np.random.default_rng(p)
    for network in (Digester().network(), _product_network()):
        system = DiscreteSystem(network, make_scheme("collocation", network.H, p=p, alpha=alpha, beta=beta))
        make = open_loop_rhs(system)
        assert make is not None
        inlet = [lambda t, c=c: 5.0 + c + 0.01 * t for c in range(network.n2)]
        fun = make(lambda t: 0.002 + 1e-5 * t, inlet)
        for _ in range(20):
            # negative values too: the kinetics clip them the same way in both paths
            y = np.abs(rng.normal(3.0, 3.0, system.n)) * rng.choice([1.0, 1.0, 1.0, -0.1], system.n)
            t = rng.uniform(0.0, 100.0)
            want = system.rhs(t, y, 0.002 + 1e-5 * t, np.array([f(t) for f in inlet]))
            got = fun(t, y)
            assert isinstance(got, list)
            np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-13 * np.max(np.abs(want)))


def test_open_loop_rhs_declines_finite_differences_and_array_kinetics():
    net = Digester().network()
    assert open_loop_rhs(DiscreteSystem(net, make_scheme("upwind1", net.H, N=30))) is None
    assert open_loop_rhs(DiscreteSystem(TwoStepDigester().network(), make_scheme("collocation", 1.0))) is None


def test_fused_loop_with_two_flowing_components_equals_the_objects():
    net = _product_network()
    plant = DiscreteSystem(net, make_scheme("collocation", net.H, p=5, alpha=1.0, beta=1.0))
    sensor = Sensor(plant, plant.scheme.z)
    ctrl = PIController(0.002, 0.1, 2.0)
    digital = Digital(Fmin=0.0, Fmax=0.004)
    inputs = Inputs(F=Constant(0.002), inlet=(Ramp(5.0, 6.0, 10.0, 20.0), Constant(0.5)))
    setpoint = Constant(0.3)
    make = fused_rhs(plant, sensor, ctrl, digital)
    assert make is not None
    rng = np.random.default_rng(7)
    for a, b in ((0.0, 10.0), (10.0, 20.0), (20.0, 50.0)):
        fast = make([segment_input(u, a, b)[0] for u in inputs.inlet], segment_input(setpoint, a, b)[0])
        ref = _object_rhs(plant, sensor, ctrl, digital, inputs, setpoint, a, b)
        for _ in range(20):
            y = np.abs(rng.normal(2.0, 2.0, plant.n + ctrl.n_states))
            t = rng.uniform(a, b)
            want = ref(t, y)
            np.testing.assert_allclose(fast(t, y), want, rtol=1e-12, atol=1e-13 * np.max(np.abs(want)))
