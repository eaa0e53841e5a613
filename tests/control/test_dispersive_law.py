"""The linearizing law's output equation with axial dispersion: dY/dt = -(F/A) G + D + theta^T phi.

On its own dispersive model (plant = the controller's model) the law must
make the outlet follow its reference model dY/dt = lam (S* - Y) exactly, as
in plug flow; without the F-independent term D of the outlet row it does not.
"""

import dataclasses

import numpy as np
import pytest

from fbr_core.analysis.steady import discrete_steady_state
from fbr_core.control.adaptive import AdaptiveLinearizingController
from fbr_core.control.base import CONTROLLERS
from fbr_core.control.digital import Digital
from fbr_core.control.sensor import Sensor
from fbr_core.experiment.build import control_context, controller_of, inlet_at_rest, system_of
from fbr_core.experiment.runner import run_closed_loop
from fbr_core.experiment.scenarios import scenario_settings
from fbr_core.experiment.verdicts import cached_operating_point
from fbr_core.inputs import Constant, Inputs
from fbr_core.model import kinetics
from fbr_core.model.presets import Digester
from fbr_core.solvers.closed_loop import simulate_closed_loop
from fbr_core.spatial.base import gradient_weights
from fbr_core.spatial.collocation import collocation_scheme
from fbr_core.system import DiscreteSystem

DIG = Digester()
F0, SIN, LAM = 0.002, 5.0, 2.0  # m^3/h, g COD/l, 1/h


def _outlet_reaction(Y, Z_hat, m):
    """phi = [-k1 mu(S, X) X] at the outlet with X = (Z^ - Y) / k1: theta = [1] makes the law's model exact."""
    X = (Z_hat - Y) / DIG.k1
    phi = -DIG.k1 * kinetics.contois(Y, X, DIG.mumax, DIG.Kc) * X
    return phi[None, ...] if np.ndim(Y) else np.array([phi])


def _model(Dax, **scheme):
    return DiscreteSystem(dataclasses.replace(DIG.network(), Dax=Dax), collocation_scheme(H=1.0, **scheme))


def _exact_law(model, x0, dispersive=True):
    """The non-adaptive law with the true outlet reaction and the true Z(0): its model of the outlet is exact."""
    wd = model.fixed_outlet_weights if dispersive else None
    Z0 = float(x0[model.outlet_index()] + DIG.k1 * x0[model.M - 1])
    return AdaptiveLinearizingController(gradient_weights(model.scheme), DIG.A, LAM, DIG.kd, Z0, theta=[1.0],
                                         regressor=_outlet_reaction, dispersion_weights=wd)


def _error_after_a_setpoint_step(model, law, x0, step=0.01, t_end=3.0):
    """e(t) = S* - S_out(t) on the model itself for S* = S_out(0) + step (g/l) from t = 0, at t = 0, 0.1 .. t_end h."""
    r = float(x0[model.outlet_index()]) + step
    res = simulate_closed_loop(model, Sensor(model, model.scheme.z), law, Inputs(F=F0, inlet=(Constant(SIN),)),
                               Constant(r), x0, t_end, 0.1, Digital(Fmin=0.0, Fmax=1.0), rtol=1e-10, atol=1e-13,
                               on_failure="truncate")
    return res.t, r - res.S_out, res


@pytest.mark.parametrize("scheme", [dict(p=4), dict(p=4, alpha=1.0, beta=1.0), dict(p=3, elements=4)])
def test_on_its_own_dispersive_model_the_outlet_error_decays_at_lam(scheme):
    model = _model(0.01, **scheme)  # Pe = 10
    x0 = discrete_steady_state(model, F0, np.array([SIN]))
    t, e, res = _error_after_a_setpoint_step(model, _exact_law(model, x0), x0)
    assert not res.info["failure"] and t[-1] == pytest.approx(3.0)
    # measured max |e - e0 exp(-lam t)| / e0: 8.6e-9, 1.7e-10, 3.1e-9 at rtol 1e-10 (the integrator's error)
    np.testing.assert_allclose(e, 0.01 * np.exp(-LAM * t), rtol=0, atol=1e-6 * 0.01)


@pytest.mark.parametrize("scheme", [dict(p=4), dict(p=4, alpha=1.0, beta=1.0), dict(p=3, elements=4)])
def test_without_the_dispersion_term_the_outlet_does_not_follow_the_reference_model(scheme):
    model = _model(0.01, **scheme)
    x0 = discrete_steady_state(model, F0, np.array([SIN]))
    t, e, res = _error_after_a_setpoint_step(model, _exact_law(model, x0, dispersive=False), x0)
    # the law then misses D = Dax (D2 S)_out in dY/dt (0.13 g/l/h at rest for p = 4, against lam e = 0.02 g/l/h):
    # measured, e leaves e0 exp(-lam t) by 7.3, 3.8 and 4.4 times the step e0, and the loop stops with the
    # named failure at 0.44 h (p = 4) and 0.19 h (p = 3, E = 4); on (1, 1) nodes it runs on, off the design
    assert np.max(np.abs(e - 0.01 * np.exp(-LAM * t))) > 0.01
    assert not res.info["failure"] or "outlet gradient G" in res.info["failure"]


def test_in_plug_flow_the_exact_law_follows_the_reference_model_too():
    model = _model(0.0, p=4)
    x0 = discrete_steady_state(model, F0, np.array([SIN]))
    assert model.fixed_outlet_weights is None
    t, e, res = _error_after_a_setpoint_step(model, _exact_law(model, x0), x0)
    np.testing.assert_allclose(e, 0.01 * np.exp(-LAM * t), rtol=0, atol=1e-6 * 0.01)


def test_the_dispersion_weights_are_the_outlet_row_of_the_dispersion_term():
    model = _model(0.01, p=4)
    x = discrete_steady_state(model, F0, np.array([SIN]))
    m = Sensor(model, model.scheme.z).measure(x, SIN)
    iy = model.outlet_index()
    rhs = model.rhs(0.0, x, F0, np.array([SIN]))[iy]
    reaction = model.rhs(0.0, x, 0.0, np.array([SIN]))[iy] - model.fixed_outlet_weights @ m  # F = 0: no advection
    G = gradient_weights(model.scheme) @ m
    assert rhs == pytest.approx(-(F0 / DIG.A) * G + model.fixed_outlet_weights @ m + reaction, rel=1e-12, abs=1e-15)


def test_the_built_law_and_its_linearisation_carry_the_term():
    s = scenario_settings("fig5", {"method": "collocation", "Dax": 0.01})
    ctrl = controller_of(s, system_of(s))
    np.testing.assert_array_equal(ctrl.wd, system_of(s).fixed_outlet_weights)
    assert controller_of(scenario_settings("fig5"), system_of(scenario_settings("fig5"))).wd is None
    gmv = controller_of(scenario_settings("fig5", {"method": "collocation", "Dax": 0.01, "controller": "gmv",
                                                   "Ts": 0.5}), system_of(s))
    np.testing.assert_array_equal(gmv.inner.wd, ctrl.wd)


def test_gmv_predicts_with_the_dispersive_outlet_equation():
    s = scenario_settings("fig5", {"method": "collocation", "Dax": 0.01, "controller": "gmv", "Ts": 0.5})
    model = system_of(s)
    gmv = controller_of(s, model)
    x = discrete_steady_state(model, F0, np.array([SIN]))
    m = Sensor(model, model.scheme.z).measure(x, SIN)
    Y = m[-1]
    Zh = float(Y + DIG.k1 * x[model.M - 1])
    xc = np.array([Zh, 0.0, Y, DIG.kd / Y, 1.0, F0])  # Z^, estimator (theta = kd / Y: mu = kd at rest), F_prev
    # at the model's rest, with its own flow the one-step prediction is the rest: dY/dt = 0
    assert gmv.predict(xc, m, F0) == pytest.approx(Y, rel=1e-9)


def test_the_paper_s_adaptive_law_on_its_own_dispersive_model_stops_at_the_setpoint_step():
    # with the term the law survives the paper's initial estimates (Z0 = 1.59, rho0 = 0.181, tuned to plug flow;
    # the Pe = 10 truth is 3.01 and 0.116) and stops, by name, when S* drops from 0.429 to 0.26 at 24 h: the
    # flow it asks is negative, F sits at Fmin = 0 and the outlet gradient collapses (measured t = 24.07 h;
    # without the term: 0.40 h)
    res = run_closed_loop(scenario_settings("fig5", {"method": "collocation", "Dax": 0.01, "t_end": 30.0,
                                                     "dt_out": 0.01}), on_failure="truncate")
    assert "outlet gradient G" in res.info["failure"]
    assert res.t[-1] == pytest.approx(24.07, abs=0.02)


@pytest.mark.parametrize("controller,Ts", [("adaptive", 0.0), ("gmv", 0.5)])
def test_the_linearised_law_rests_at_the_dispersive_operating_point(controller, Ts):
    # the verdicts linearise the law in equilibrium: Z^ = Y + (F (-G) / A + D) / kd must hold the flow there
    s = scenario_settings("fig5", {"method": "collocation", "Dax": 0.01, "controller": controller, "Ts": Ts})
    model = system_of(s)
    r, F, x = cached_operating_point(s, "plant")
    m = Sensor(model, model.scheme.z).measure(x, inlet_at_rest(s)[0])
    ctrl, xc = CONTROLLERS[controller].linearised(control_context(s, model), m, F)
    assert float(ctrl.law(0.0, xc, m, r)) == pytest.approx(F, rel=1e-12)
    np.testing.assert_allclose(ctrl.derivative(0.0, xc, m, r, F, F), 0.0, atol=1e-15)
