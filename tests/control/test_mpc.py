"""The linear offset-free MPC (controller=mpc): its minimiser, its box-constrained QP, offset-free tracking,
feedforward, its verdict against the fast verdict, its refusals."""

import numpy as np
import pytest

from fbr_core.loops.nyquist import _fd, controller_partials
from fbr_core.control.mpc import MPCController, _preset_with_death_rate
from fbr_core.control.sensor import Sensor
from fbr_core.errors import InputError
from fbr_core.experiment.build import (
    controller_of,
    digital_of,
    initial_state,
    inputs_of,
    plant_of,
    preset_of,
    setpoint_of,
    system_of,
)
from fbr_core.experiment.response import closed_loop_unstable_of
from fbr_core.experiment.runner import run
from fbr_core.experiment.scenarios import scenario_settings
from fbr_core.experiment.settings import Settings
from fbr_core.experiment.verdicts import after_disturbance, closed_loop_verdict_of
from fbr_core.solvers.closed_loop import simulate_closed_loop


def _settings(**over):
    return scenario_settings("fig5", dict({"controller": "mpc", "Ts": 0.5}, **over))


def _started(**over):
    """The controller of the settings, started on the model's initial state: (controller, xc0, m0, settings)."""
    s = _settings(**over)
    model = system_of(s)
    ctrl = controller_of(s, model)
    m0 = Sensor(model, model.scheme.z).measure(initial_state(s, model), s.Sin0)
    return ctrl, ctrl.initial_state(m0, 0.26), m0, s


def _perturbed(xc0, m0, seed=3):
    """(xc, m, r): estimates, measurements and setpoint moved off the design point."""
    rng = np.random.default_rng(seed)
    xc = xc0.copy()
    xc[:-2] += 0.01 * rng.standard_normal(xc.size - 2)
    xc[-2] = 0.003  # the disturbance estimate, g/l
    xc[-1] *= 1.05  # the previous flow
    m = m0 * (1 + 0.02 * rng.standard_normal(m0.size))
    return xc, m, 0.26 + 0.005 * rng.standard_normal()


def _simulated_cost(ctrl, xc, m, r, flows):
    """J of the module docstring by stepping the linear model with the flows held over their blocks."""
    plan = ctrl.plan
    lm = plan.model
    xa = ctrl.corrected(xc, m)
    x, d, ds = xa[:-1].copy(), xa[-1], m[0] - lm.Sin_lin
    Np = plan.Phi.shape[0]
    length = -(-Np // flows.size)
    J, F_prev = 0.0, xc[-1]
    for j in range(Np):
        F = flows[min(j // length, flows.size - 1)]
        if j % length == 0 and j // length < flows.size:
            J += ctrl.move_penalty * (F - F_prev) ** 2
            F_prev = F
        x = lm.Ad @ x + lm.bF * (F - lm.F_lin) + lm.bS * ds
        J += (lm.S_lin + lm.c @ x + d - r) ** 2
    return J


def test_the_closed_form_gain_is_the_minimiser_of_the_simulated_cost():
    ctrl, xc0, m0, _ = _started()
    xc, m, r = _perturbed(xc0, m0)
    flows = ctrl.flows(xc, m, r)
    assert ctrl.qp_solves == 0 and float(ctrl.law(0.0, xc, m, r)) == flows[0]
    J0 = _simulated_cost(ctrl, xc, m, r, flows)
    # the cost is quadratic: central differences of the simulated cost give its gradient exactly
    h = 1e-7 * flows[0]
    grad = [(_simulated_cost(ctrl, xc, m, r, flows + h * e) - _simulated_cost(ctrl, xc, m, r, flows - h * e)) / (2 * h)
            for e in np.eye(flows.size)]
    curvature = (_simulated_cost(ctrl, xc, m, r, flows + h * np.eye(flows.size)[0]) - J0) / h ** 2
    assert np.max(np.abs(grad)) < 1e-6 * curvature * abs(flows[0])
    rng = np.random.default_rng(0)
    for _ in range(5):
        assert _simulated_cost(ctrl, xc, m, r, flows * (1 + 0.01 * rng.standard_normal(flows.size))) > J0


def test_a_bound_active_gives_the_exact_box_constrained_optimum():
    ctrl, xc0, m0, _ = _started()
    xc, m, r = _perturbed(xc0, m0)
    free = ctrl.flows(xc, m, r)
    ctrl.Fmax = float(np.min(free) + 0.3 * (np.max(free) - np.min(free)))  # cuts the unconstrained plan
    flows = ctrl.flows(xc, m, r)
    assert ctrl.qp_solves == 1 and np.max(flows) <= ctrl.Fmax + 1e-15
    plan = ctrl.plan
    v = (flows - plan.model.F_lin) / plan.scale
    grad = plan.M.T @ (plan.M @ v - ctrl.problem(xc, m, r))
    top = np.abs(flows - ctrl.Fmax) < 1e-12 * ctrl.Fmax
    assert top.any() and not top.all()
    # KKT: zero gradient on the free flows, pushing outward (negative) on those at the upper bound
    scale = np.max(np.abs(grad))
    assert np.max(np.abs(grad[~top])) < 1e-8 * scale and np.all(grad[top] < 0)


def test_offset_free_with_the_death_rate_20_percent_wrong():
    s = _settings(kd_ctrl=0.06, plant="upwind2", plant_N=60, Sin_t0=40.0, Sin_t1=41.0, t_end=120.0)
    res = run(s)
    e = np.abs(res.S_out - res.signals["S_star"])
    assert not res.info["failure"]
    # measured: 2.8e-7 g/l at the end (0.26 g/l from 24 h, Sin 5 -> 6 g/l at 40 h on the way); the disturbance
    # estimate carries the model error, -0.030 g/l (-0.0055 with the right kd: 40 cells against the plant's 60)
    assert e[-1] < 1e-3 and abs(res.signals["d_hat"][-1]) > 1e-2


class _WithoutFeedforward(MPCController):
    """The MPC reading the inlet at its design value instead of the measured one (the comparison)."""

    def _blind(self, m):
        m = np.array(m, float)
        m[0] = self.plan.model.Sin_lin
        return m

    def law(self, t, xc, m, r):
        return super().law(t, xc, self._blind(m), r)

    def update(self, t, xc, m, r, F):
        return super().update(t, xc, self._blind(m), r, F)


def _ramp_deviation(feedforward: bool):
    s = _settings(plant="upwind2", plant_N=60, S_star1=None, S_star_t=0.0, Sin_t0=10.0, Sin_t1=11.0, t_end=50.0)
    model, plant = system_of(s), plant_of(s)
    ctrl = controller_of(s, model)
    if not feedforward:
        ctrl = _WithoutFeedforward(ctrl.system, ctrl.inlet, ctrl.F0, ctrl.Ts, ctrl.horizon, ctrl.move_penalty,
                                   ctrl.Fmin, ctrl.Fmax, ctrl.noise)
    x0 = initial_state(s, plant)
    r = setpoint_of(s, float(x0[plant.outlet_index()]))
    res = simulate_closed_loop(plant, Sensor(plant, model.scheme.z), ctrl, inputs_of(s), r, x0, s.t_end, 0.1,
                               digital_of(s))
    return float(np.max(np.abs(res.S_out - res.signals["S_star"])[res.t >= 10.0]))


def test_feedforward_of_the_measured_inlet_lowers_the_ramp_deviation():
    with_ff, without = _ramp_deviation(True), _ramp_deviation(False)
    # measured on upwind2 N = 60: 0.040 g/l with the measured inlet, 0.062 with the inlet held at its design value
    assert with_ff < 0.75 * without


def _unstable_multipliers(s) -> int:
    v = closed_loop_verdict_of(s)
    assert v.multipliers is not None
    return int(np.count_nonzero(np.abs(v.multipliers) >= 1 - 1e-12))


def test_linearised_verdict_is_stable_and_agrees_with_the_fast_verdict():
    s = _settings(plant="upwind2", plant_N=100)
    for sc in (s, after_disturbance(s)):
        assert closed_loop_verdict_of(sc).stable
        assert _unstable_multipliers(sc) == closed_loop_unstable_of(sc) == 0
    # measured: a move penalty of 100 (g/l)^2/(m^3/h)^2 inverts too much of the non-minimum-phase bed (+0.024 1/h)
    greedy = _settings(plant="upwind2", plant_N=100, move_penalty=100.0)
    assert _unstable_multipliers(greedy) == closed_loop_unstable_of(greedy) > 0


def test_the_law_is_affine_so_central_differences_are_exact():
    ctrl, xc0, m0, _ = _started()
    xc, m, r = _perturbed(xc0, m0)
    F = float(ctrl.law(0.0, xc, m, r))
    coarse = _fd(lambda v: ctrl.law(0.0, xc, v, r), m, h_rel=1e-3)
    fine = _fd(lambda v: ctrl.law(0.0, xc, v, r), m, h_rel=1e-6)
    assert np.allclose(coarse, fine, rtol=1e-6, atol=1e-9 * np.max(np.abs(fine)))
    part = controller_partials(ctrl, xc, m, r, F)
    assert part.u_c is not None and np.all(part.g_c == 0)


@pytest.mark.parametrize("delay", [0.0, 1.0])
def test_the_equilibrium_holds_the_flow(delay):
    ctrl, xc0, m0, s = _started(delay=delay)
    assert ctrl.lag == round(delay / s.Ts) and xc0.size == ctrl.system.n + 2 + ctrl.lag
    F = 1.02 * ctrl.plan.model.F_lin
    xe = ctrl.equilibrium(F)
    m = m0.copy()
    m[-1] = ctrl.plan.model.S_lin
    assert float(ctrl.law(0.0, xe, m, ctrl.plan.model.S_lin)) == pytest.approx(F, rel=1e-10)
    assert np.allclose(ctrl.update(0.0, xe, m, ctrl.plan.model.S_lin, F), xe, rtol=0, atol=1e-12)


def test_Ts_0_is_refused_naming_Ts():
    s = scenario_settings("fig5", {"controller": "mpc"})
    with pytest.raises(InputError) as exc:
        run(s)
    assert exc.value.key == "Ts" and "> 0" in exc.value.allowed
    with pytest.raises(InputError, match="Ts"):
        closed_loop_verdict_of(s)


@pytest.mark.parametrize("key, value", [("horizon", 0.0), ("horizon", float("nan")), ("move_penalty", -1.0),
                                        ("mpc_N", 2), ("mpc_N", 2.5), ("mpc_method", "collocation"),
                                        ("kd_ctrl", -0.1), ("mpc_drift", 0.0), ("mpc_drift", 2.0)])
def test_a_bad_value_is_refused_naming_its_key(key, value):
    with pytest.raises(InputError) as exc:
        Settings(controller="mpc", Ts=0.5, **{key: value})
    assert exc.value.key == key


@pytest.mark.parametrize("model", ["digester", "two_step"])
def test_kd_ctrl_sets_the_death_rate_of_the_prediction_model(model):
    preset = preset_of(Settings(model=model))
    changed = _preset_with_death_rate(preset, 0.06)
    assert changed.outlet_death_rate == 0.06 != preset.outlet_death_rate
    assert _preset_with_death_rate(preset, None) is preset


def test_a_run_against_the_upper_flow_bound_keeps_it_and_settles():
    s = _settings(Fmax=0.00205, Sin_t0=30.0, Sin_t1=31.0, t_end=150.0)
    res = run(s)
    e = np.abs(res.S_out - res.signals["S_star"])
    assert not res.info["failure"] and res.info["samples_at_bound"] > 0
    assert res.F.max() == pytest.approx(0.00205, rel=1e-12) and e[-1] < 1e-3


@pytest.mark.parametrize("noise, drift", [(0.002, 1e-7), (0.002, 1e-6), (0.0, 1e-7)])
def test_the_filter_gain_on_the_disturbance_is_the_random_walk_closed_form(noise, drift):
    """Without process noise on x its covariance vanishes: d^'s gain is that of a scalar random walk seen in
    white noise, L = P / (P + R) with P^2 - q P - q R = 0 (q = drift Ts, R = noise^2, QUIET_NOISE^2 if 0)."""
    from fbr_core.control.mpc import QUIET_NOISE

    ctrl, _, _, s = _started(noise=noise, mpc_drift=drift)
    plan = ctrl.plan
    n = plan.model.n
    q, R = drift * s.Ts, max(noise, QUIET_NOISE) ** 2
    P = 0.5 * (q + np.sqrt(q * q + 4 * q * R))
    assert plan.ca[n] == 1.0
    assert plan.L[n] == pytest.approx(P / (P + R), rel=1e-6)
    assert np.max(np.abs(plan.L[:n])) < 1e-6 * plan.L[n]


def test_a_smaller_drift_lets_the_analyser_noise_move_the_outlet_less():
    """Fig. 5 at Ts = 0.5 h on upwind2 N = 200 with noise 0.002 g/l: the IAE after the ramp falls with mpc_drift."""
    iae = {}
    for drift in (1e-6, 1e-7):
        s = _settings(noise=0.002, mpc_drift=drift, plant="upwind2", plant_N=200)
        res = run(s)
        from fbr_core.experiment.verdicts import performance_of

        iae[drift] = performance_of(s, res).IAE
    assert iae[1e-7] < iae[1e-6] - 0.005


def test_a_design_with_another_move_penalty_reuses_the_filter_gain_and_matches_a_fresh_one():
    """The Riccati equation does not read the move penalty: a second design takes the kept gain, equal to the
    gain solved afresh."""
    from fbr_core.control import mpc

    ctrl, _, _, s = _started(move_penalty=1e4)
    lm = ctrl.plan.model
    again = mpc.design(lm, s.Ts, s.horizon, 9e4, ctrl.noise, ctrl.lag, ctrl.drift)
    mpc._GAINS.items.clear()
    fresh = mpc.design(lm, s.Ts, s.horizon, 9e4, ctrl.noise, ctrl.lag, ctrl.drift)
    assert np.array_equal(again.L, fresh.L) and np.array_equal(again.L, ctrl.plan.L)
    assert len(mpc._GAINS.items) == 1
    again.L[0] += 1.0  # a design's gain is its own copy
    assert np.array_equal(mpc.design(lm, s.Ts, s.horizon, 1e4, ctrl.noise, ctrl.lag, ctrl.drift).L, fresh.L)
