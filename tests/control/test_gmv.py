"""The discrete GMV law (controller=gmv): its minimiser, its limits, its verdict against simulation, its refusals."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import minimize_scalar

from fbr_core.control.adaptive import AdaptiveLinearizingController
from fbr_core.control.digital import Digital
from fbr_core.control.sensor import Sensor
from fbr_core.errors import InputError
from fbr_core.experiment.build import control_context, controller_of, initial_state, inputs_of, system_of
from fbr_core.experiment.runner import run
from fbr_core.experiment.scenarios import scenario_settings
from fbr_core.experiment.settings import Settings
from fbr_core.experiment.verdicts import after_disturbance, closed_loop_verdict_of
from fbr_core.inputs import Constant
from fbr_core.solvers.closed_loop import simulate_closed_loop


def _settings(**over):
    return scenario_settings("fig5", dict({"controller": "gmv", "Ts": 0.5}, **over))


def _controller(**over):
    s = _settings(**over)
    return controller_of(s, system_of(s)), s


def _states(ctrl, s):
    """A few (xc, m, r): the start of Fig. 5 and perturbations of every measurement and estimate."""
    model = system_of(s)
    m0 = Sensor(model, model.scheme.z).measure(initial_state(s, model), s.Sin0)
    xc0 = ctrl.initial_state(m0, 0.26)
    rng = np.random.default_rng(5)
    out = [(xc0, m0, 0.26)]
    for _ in range(3):
        xc = xc0 * (1 + 0.1 * rng.standard_normal(xc0.size))
        out.append((xc, m0 * (1 + 0.05 * rng.standard_normal(m0.size)), 0.26 + 0.02 * rng.standard_normal()))
    return out


@pytest.mark.parametrize("q", [0.0, 50.0, 3e4])
def test_closed_form_minimiser_is_the_brute_force_minimum_of_J(q):
    ctrl, s = _controller(q=q)
    lam_d = np.exp(-s.lam * s.Ts)
    for xc, m, r in _states(ctrl, s):
        alpha, beta = ctrl.prediction(xc, m)

        def J(F, alpha=alpha, beta=beta, r=r, Y=m[-1], F_prev=xc[-1]):  # J written out, from the prediction alone
            return ((r - (alpha + beta * F)) - lam_d * (r - Y)) ** 2 + q * (F - F_prev) ** 2

        best = minimize_scalar(J, bracket=(0.0, 0.01), tol=1e-12)
        F = float(ctrl.law(0.0, xc, m, r))
        assert F == pytest.approx(best.x, rel=1e-6, abs=1e-10)
        assert J(F) <= best.fun + 1e-14
        assert ctrl.cost(xc, m, r, F) == pytest.approx(J(F), rel=1e-12, abs=1e-18)


def test_prediction_is_the_exact_solution_of_the_linearised_outlet_equation():
    ctrl, s = _controller()
    xc, m, _ = _states(ctrl, s)[1]
    Y, Zh, rho, Fp = m[-1], xc[0], ctrl.inner.theta(xc[:-1])[0], xc[-1]
    F = 0.0025
    f_k = -(F / s.A) * (ctrl.w @ m) - rho * Y * (Zh - Y)
    a = -(Fp / s.A) * ctrl.w[-1] - rho * (Zh - 2 * Y)
    sol = solve_ivp(lambda t, y: [f_k + a * (y[0] - Y)], (0, s.Ts), [Y], rtol=1e-12, atol=1e-14)
    assert ctrl.predict(xc, m, F) == pytest.approx(sol.y[0, -1], rel=1e-9)
    # explicit Euler would overstate the effect of F by about 2x on the paper's 4-point model
    assert ctrl.horizon(xc, m) < 0.6 * s.Ts


def test_q0_is_the_sampled_linearizing_law_with_the_sampled_reference_model():
    ctrl, s = _controller(q=0.0)
    for xc, m, r in _states(ctrl, s):
        tau = float(ctrl.horizon(xc, m))
        lam_eq = (1 - np.exp(-s.lam * s.Ts)) / tau
        lin = AdaptiveLinearizingController(ctrl.w, s.A, lam_eq, 0.05, 0.0, theta=ctrl.inner.theta(xc[:-1]))
        assert float(ctrl.law(0.0, xc, m, r)) == pytest.approx(float(lin.law(0.0, xc[:1], m, r)), rel=1e-12)


def _gap_to_adaptive(Ts):
    kw = {"t_end": 40.0, "Ts": Ts, "lam": 2.0}
    g = run(_settings(q=0.0, **kw))
    a = run(scenario_settings("fig5", dict(kw, controller="adaptive")))
    return np.max(np.abs(g.S_out - a.S_out)), np.max(np.abs(g.F - a.F))


def test_q0_run_approaches_the_sampled_adaptive_law_as_Ts_shrinks():
    # measured: max |S_out gap| 5.2e-3 g/l at Ts = 0.5 h, 2.8e-4 at 0.05 h (first order in Ts);
    # F gap 5.4e-4 and 2.9e-5 m^3/h
    coarse, fine = _gap_to_adaptive(0.5), _gap_to_adaptive(0.05)
    assert fine[0] < 4e-4 and fine[1] < 4e-5  # g/l, m^3/h
    assert fine[0] < 0.1 * coarse[0] and fine[1] < 0.1 * coarse[1]


def _largest_move(q):
    res = run(_settings(q=q, t_end=60.0))
    return np.max(np.abs(np.diff(res.F)))


def test_a_larger_q_gives_smaller_flow_moves():
    moves = [_largest_move(q) for q in (0.0, 3e4, 3e5)]
    assert moves[0] > 3 * moves[1] > 9 * moves[2] > 0


def test_F_prev_is_the_flow_actually_applied():
    s = _settings(t_end=30.0, q=0.0, Fmax=0.0021, Fmin=0.0018)
    res = run(s)
    F_prev = res.info["controller_states"][:, -1]
    k = (res.t > 1.0) & (np.abs(res.t / s.Ts - np.round(res.t / s.Ts)) > 0.1)  # inside a hold
    held = np.floor(res.t[k] / s.Ts + 1e-9) * s.Ts
    assert np.allclose(F_prev[k], np.interp(held, res.t, res.F), rtol=0, atol=1e-15)
    assert res.F.max() == pytest.approx(0.0021) and res.F.min() >= 0.0018


def test_defaults_are_stable_on_a_faithful_plant_where_the_linearizing_law_is_not():
    s = _settings(plant="upwind2", plant_N=100)
    for sc in (s, after_disturbance(s)):
        assert closed_loop_verdict_of(sc).stable
        assert not closed_loop_verdict_of(_settings(plant="upwind2", plant_N=100, q=0.0)).stable
    res = run(s)
    e = np.abs(res.S_out - res.signals["S_star"])
    assert not res.info["failure"]
    assert np.max(e[res.t > 60]) < 0.1 and np.max(e[res.t > 200]) < 0.01


def _simulated_growth(s):
    """(max |S_out - S*| over the last 50 h / that over [100, 150) h, the former in g/l) of a 250-h run."""
    res = run(s)
    assert not res.info["failure"]
    e = np.abs(res.S_out - res.signals["S_star"])
    late, mid = np.max(e[res.t >= 200]), np.max(e[(res.t >= 100) & (res.t < 150)])
    return late / mid, late


@pytest.mark.parametrize("plant", [{}, {"plant": "upwind2", "plant_N": 100}])
def test_sampled_verdict_agrees_with_simulation(plant):
    quiet = dict(plant, Sin1=5.0)  # only the setpoint step at 24 h
    for q, stable in ((3e4, True), (1e3, False)):
        s = _settings(q=q, **quiet)
        v = closed_loop_verdict_of(s)  # at S* = 0.26 g/l, where the run ends
        assert v.stable is stable and v.multipliers is not None
        growth, late = _simulated_growth(s)
        # measured: q = 3e4 decays to ~1e-7 g/l (growth ~3e-3); q = 1e3 settles on a limit cycle of 0.10-0.15 g/l
        if stable:
            assert growth < 0.05 and late < 1e-5
        else:
            assert growth > 0.5 and late > 0.02


def test_Ts_0_is_refused_naming_Ts():
    s = scenario_settings("fig5", {"controller": "gmv"})
    with pytest.raises(InputError, match="Ts") as exc:
        run(s)
    assert exc.value.key == "Ts" and "> 0" in exc.value.allowed
    with pytest.raises(InputError, match="Ts"):
        closed_loop_verdict_of(s)


def test_a_discrete_controller_in_a_continuous_loop_is_refused():
    s = _settings()
    plant = system_of(s)
    ctrl = controller_of(s, plant)
    with pytest.raises(ValueError, match="Ts > 0"):
        simulate_closed_loop(plant, Sensor(plant, plant.scheme.z), ctrl, inputs_of(s), Constant(0.26),
                             initial_state(s, plant), 10.0, 1.0, Digital())


@pytest.mark.parametrize("q", [-1.0, float("nan"), float("inf")])
def test_a_bad_q_is_refused_naming_q(q):
    with pytest.raises(InputError) as exc:
        Settings(controller="gmv", Ts=0.5, q=q)
    assert exc.value.key == "q"


def test_the_context_carries_Ts():
    s = _settings(Ts=0.25)
    assert control_context(s, system_of(s)).Ts == 0.25


def test_only_the_discrete_law_updates_at_samples():
    from fbr_core.control.base import updates_at_samples

    s = _settings()
    model = system_of(s)
    xc = np.array([1.0, 2.0])
    for name in ("adaptive", "pi"):
        ctrl = controller_of(scenario_settings("fig9", {"controller": name}), model)
        assert not updates_at_samples(ctrl) and ctrl.update(0.0, xc, None, 0.26, 0.003) is xc
    gmv = controller_of(s, model)
    x = gmv.initial_state(np.full(6, 0.3), 0.26)
    assert updates_at_samples(gmv) and x[-1] == s.F0
    assert np.array_equal(gmv.update(0.0, x, None, 0.26, 0.003), np.append(x[:-1], 0.003)) and x[-1] == s.F0
