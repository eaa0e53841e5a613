"""Controllers on their own: estimator, observer, PI anti-windup, flow bounds, performance indices, minimum phase."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from fbr_core.analysis.performance import indices, performance
from fbr_core.control.adaptive import LeastSquaresEstimator
from fbr_core.control.digital import Digital
from fbr_core.control.pi import PIController
from fbr_core.control.sensor import Sensor
from fbr_core.errors import ControlLawError, InputError
from fbr_core.experiment.build import initial_state, inputs_of, plant_of, system_of
from fbr_core.experiment.runner import run
from fbr_core.experiment.scenarios import scenario_settings
from fbr_core.experiment.settings import Settings
from fbr_core.experiment.verdicts import zero_dynamics_of
from fbr_core.inputs import Step
from fbr_core.solvers.closed_loop import simulate_closed_loop


def test_vector_estimator_converges_to_known_parameters():
    # dY/dt = u + theta^T phi with theta = (0.3, -0.2), u = -Y, persistently exciting phi
    theta = np.array([0.3, -0.2])
    est = LeastSquaresEstimator(2, omega=1.0, gamma=0.05, Gamma0=10.0, theta0=[0.0, 0.0])

    def phi(t):
        return np.array([np.sin(t), 1.0 + 0.5 * np.cos(0.3 * t)])

    def f(t, z):
        Y, w = z[0], z[1:]
        u = -Y
        return np.concatenate([[u + theta @ phi(t)], est.derivative(w, Y, u, phi(t))])

    z0 = np.concatenate([[1.0], est.initial_state(1.0)])
    sol = solve_ivp(f, (0, 200), z0, rtol=1e-9, atol=1e-12)
    assert np.allclose(est.theta(sol.y[1:, -1]), theta, atol=1e-4)
    gain = est.gain(sol.y[1:, -1])
    assert np.allclose(gain, gain.T, atol=1e-9) and np.all(np.linalg.eigvalsh(gain) > 0)


def test_one_parameter_estimator_converges_to_true_rho_on_fig5():
    res = run(scenario_settings("fig5"))
    rho_hat, rho = res.signals["rho_hat"], res.signals["rho_true"]
    assert abs(rho_hat[0] - 0.181) < 1e-12 and abs(rho[0] - 0.05 / 0.2489) < 2e-3
    assert abs(rho_hat[-1] - rho[-1]) < 1e-3 * rho[-1]
    assert res.signals["Gamma"].min() > 0


def test_observer_error_decays_like_exp_minus_kd_t():
    # plant = the controller's model: the observer error obeys de/dt = -kd e exactly
    res = run(scenario_settings("fig5", {"t_end": 60.0}))
    e = res.signals["Z_hat"] - res.signals["Z_true"]
    assert abs(e[0] - (1.59 - 1.7425)) < 1e-3
    for t in (10.0, 30.0, 60.0):
        i = int(np.argmin(np.abs(res.t - t)))
        assert e[i] / e[0] == pytest.approx(np.exp(-0.05 * res.t[i]), rel=1e-3)


def _pi_step(anti_windup: bool, Fmax: float):
    s = Settings(init="discrete", Sin_t0=1e5, Sin_t1=1e5)
    plant = system_of(s)
    x0 = initial_state(s, plant)
    S0 = float(x0[plant.outlet_index()])
    # ask for an outlet the flow bound cannot reach, then return to the start
    sp = Step(0.60, S0, 30.0)
    pi = PIController(0.002, 0.1, 2.0, anti_windup=anti_windup)
    return simulate_closed_loop(plant, Sensor(plant, plant.scheme.z), pi, inputs_of(s), sp, x0, 80.0, 0.1,
                                Digital(Fmin=0.0, Fmax=Fmax)), S0


def test_pi_anti_windup_freezes_integral_and_recovers_faster():
    with_aw, S0 = _pi_step(True, 0.0024)
    without, _ = _pi_step(False, 0.0024)
    sat = (with_aw.t > 2) & (with_aw.t < 30)
    assert np.all(np.abs(with_aw.F[sat] - 0.0024) < 1e-12)
    I_aw, I_no = with_aw.signals["I"], without.signals["I"]
    assert np.ptp(I_aw[(with_aw.t > 5) & (with_aw.t < 30)]) < 1e-9
    assert I_no[np.argmin(np.abs(without.t - 29.9))] > 10 * abs(I_aw[np.argmin(np.abs(with_aw.t - 29.9))])

    p_aw, p_no = performance(with_aw, t_from=30.0), performance(without, t_from=30.0)
    assert p_aw.IAE < 0.1 * p_no.IAE
    assert p_aw.settling_time < 0.5 * p_no.settling_time


@pytest.mark.parametrize("extra", [
    {"controller": "pi", "Kp": 0.15, "Ti": 0.8, "Ts": 0.5, "Fmax": 0.003, "Fmin": 0.001},
    {"controller": "adaptive", "Fmax": 0.0021, "Fmin": 0.0018},
    {"controller": "pi", "Ts": 0.5, "noise": 0.01, "seed": 3, "Fmax": 0.0025, "Fmin": 0.0015},
])
def test_flow_never_leaves_its_bounds(extra):
    s = scenario_settings("fig9" if extra["controller"] == "pi" else "fig5", dict(extra, t_end=120.0))
    res = run(s)
    assert res.F.min() >= s.Fmin and res.F.max() <= s.Fmax
    assert res.F.min() == pytest.approx(s.Fmin) or res.F.max() == pytest.approx(s.Fmax)


def test_noise_is_reproducible_with_its_seed():
    a = run(scenario_settings("fig8", {"t_end": 30.0, "noise": 0.005, "seed": 7}))
    b = run(scenario_settings("fig8", {"t_end": 30.0, "noise": 0.005, "seed": 7}))
    c = run(scenario_settings("fig8", {"t_end": 30.0, "noise": 0.005, "seed": 8}))
    assert np.array_equal(a.F, b.F) and not np.array_equal(a.F, c.F)


def test_analyser_delay_shows_the_plant_delay_hours_earlier():
    # Kp = 0: F stays at F0, so the plant does not depend on the controller and the PI's error signal
    # e = S* - (measured outlet) can be compared sample by sample
    kw = {"t_end": 60.0, "Kp": 0.0}
    base = run(scenario_settings("fig8", kw))
    late = run(scenario_settings("fig8", dict(kw, delay=1.0)))
    assert np.allclose(base.S_out, late.S_out, rtol=0, atol=1e-12)
    samples = (base.t > 2) & (base.t < 60.0) & (np.abs(base.t / 0.5 - np.round(base.t / 0.5)) < 1e-9)
    ts = base.t[samples]
    e_late = late.signals["e"][samples]
    e_base_earlier = np.interp(ts - 1.0, base.t, base.signals["e"])
    assert np.allclose(e_late, e_base_earlier, atol=1e-12)
    assert np.max(np.abs(e_late - base.signals["e"][samples])) > 1e-4


def test_noise_and_delay_need_a_sampled_controller():
    with pytest.raises(InputError, match="noise"):
        Settings(controller="pi", noise=0.01)
    with pytest.raises(InputError, match="delay"):
        Settings(controller="adaptive", delay=0.5)
    with pytest.raises(InputError, match="Fmin"):
        Settings(Fmin=0.01, Fmax=0.005)


def test_performance_indices_against_hand_computation():
    t = [0.0, 1.0, 2.0, 3.0, 4.0]
    y = [1.0, 1.0, 2.0, 1.0, 1.0]
    F = [0.0, 1.0, 0.0, 1.0, 1.0]
    p = indices(t, y, 1.0, F)
    assert (p.IAE, p.ISE, p.max_deviation, p.settling_time, p.total_variation_F) == pytest.approx((1.0, 1.0, 1.0, 3.0, 3.0))
    assert p.settled
    q = indices(t, y, 1.0, F, t_from=1.0)
    assert (q.IAE, q.settling_time, q.total_variation_F) == pytest.approx((1.0, 2.0, 2.0))
    r = indices(t, [1.0, 1.0, 1.0, 1.0, 1.5], 1.0, F)
    assert not r.settled and r.settling_time == pytest.approx(4.0) and r.IAE == pytest.approx(0.25)


@pytest.mark.parametrize("alpha,beta,p,minimum_phase", [
    (0, 4, 4, True), (0, 4, 3, True), (0, 4, 5, False), (0, 0, 4, False), (1, 1, 4, False), (2, 2, 4, False),
    (0, 2, 3, True), (0, 0, 1, True),
])
def test_minimum_phase_verdict_of_collocation(alpha, beta, p, minimum_phase):
    zd = zero_dynamics_of(Settings(alpha=alpha, beta=beta, p=p))
    assert zd.minimum_phase is minimum_phase
    assert abs(zd.max_real) > 5e-3  # a clear verdict, not a borderline one


def test_paper_choice_is_minimum_phase_with_margin():
    zd = zero_dynamics_of(Settings())
    assert zd.max_real == pytest.approx(-0.0394, abs=1e-3)
    assert zd.eigenvalues.size == 2 * 5 - 1


def test_faithful_discretisation_is_not_minimum_phase():
    # the distributed plant: a chain of unstable zeros, real part about +0.044 1/h, spaced by 2 pi / 10 h
    zd = zero_dynamics_of(Settings(method="upwind2", N=200))
    assert 0.04 < zd.max_real < 0.05
    top = zd.eigenvalues[zd.eigenvalues.real > 0.04]
    freqs = np.sort(np.abs(top.imag))[::2]
    assert np.median(np.diff(freqs[:6])) == pytest.approx(2 * np.pi / 10.0, rel=0.05)


def test_adaptive_law_on_a_non_minimum_phase_model_fails():
    s = scenario_settings("fig5", {"alpha": 0.0, "beta": 0.0})
    assert not zero_dynamics_of(s).minimum_phase
    with pytest.raises(ControlLawError, match="outlet gradient"):
        run(s)
    assert plant_of(s).label == "collocation p=4, alpha=0, beta=0"
