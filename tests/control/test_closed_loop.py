"""The paper's closed-loop experiments (Figs 5, 7, 8, 9) on its 4-point model, and on a faithful plant."""

from dataclasses import replace

import numpy as np
import pytest

from fbr_core.errors import ControlLawError
from fbr_core.experiment.runner import run, run_closed_loop
from fbr_core.experiment.scenarios import scenario_settings
from fbr_core.experiment.verdicts import closed_loop_verdict_of, performance_of


@pytest.fixture(scope="module")
def fig5():
    return run(scenario_settings("fig5"))


@pytest.fixture(scope="module")
def fig9():
    return run(scenario_settings("fig9"))


def _window(res, a, b):
    return (res.t >= a) & (res.t < b)


def test_fig5_tracks_the_setpoint_change(fig5):
    e = fig5.S_out - fig5.signals["S_star"]
    assert fig5.signals["S_star"][0] == pytest.approx(0.2489, abs=1e-4)
    assert fig5.signals["S_star"][-1] == 0.26
    # the wrong rho(0), Z(0) give an initial dip of a few mg/l, then the output returns
    assert -0.008 < e[fig5.t < 24].min() < -0.003
    assert np.max(np.abs(e[_window(fig5, 15, 24)])) < 1e-3
    assert np.max(np.abs(e[_window(fig5, 26, 99)])) < 2e-3
    assert abs(e[-1]) < 1e-6


def test_fig5_rejects_the_sin_ramp(fig5):
    after = fig5.t >= 99
    assert fig5.Sin[-1] == 6.0
    assert np.max(np.abs(fig5.S_out[after] - 0.26)) < 2e-4
    # F falls to give the richer feed a longer residence time
    assert fig5.F[-1] < fig5.F[np.argmin(np.abs(fig5.t - 98))] - 1e-4
    p = performance_of(scenario_settings("fig5"), fig5)
    assert p.max_deviation < 2e-4 and p.settled


def test_fig5_estimates_converge_to_the_truth(fig5):
    s = fig5.signals
    assert s["Z_hat"][0] == 1.59 and s["rho_hat"][0] == 0.181
    assert abs(s["Z_hat"][-1] - s["Z_true"][-1]) < 1e-3
    assert abs(s["rho_hat"][-1] - s["rho_true"][-1]) < 1e-3
    cols = fig5.columns()
    for key in ("rho_hat", "Z_hat", "Z_true", "S_star", "F"):
        assert key in cols


def test_fig7_is_robust_to_a_20_percent_error_on_kd(fig5):
    r7 = run(scenario_settings("fig7"))
    assert np.max(np.abs(r7.S_out - fig5.S_out)) < 5e-3
    assert abs(r7.S_out[-1] - 0.26) < 1e-6
    # the estimator absorbs the model error: rho^ settles away from the true rho
    assert r7.signals["rho_hat"][-1] > 1.1 * r7.signals["rho_true"][-1]


def test_fig8_pi_is_sluggish_but_stable():
    s = scenario_settings("fig8")
    r = run(s)
    e = r.S_out - r.signals["S_star"]
    assert 5e-4 < np.max(np.abs(e[r.t >= 39])) < 3e-3
    assert np.max(np.abs(e[r.t >= 180])) < 3e-4
    assert r.info["samples_at_bound"] == 0
    for sin in (5.0, 6.0):
        v = closed_loop_verdict_of(replace(s, Sin0=sin, S_star0=float(r.S_out[0])))
        assert v.stable and -0.03 < v.max_real < -0.02
    adaptive = run(replace(s, controller="adaptive", Ts=0.0))
    assert performance_of(s, adaptive).IAE < 0.5 * performance_of(s, r).IAE


def test_fig9_sampled_pi_goes_unstable_after_the_ramp(fig9):
    s = scenario_settings("fig9")
    e = fig9.S_out - fig9.signals["S_star"]
    assert np.max(np.abs(e[_window(fig9, 5, 39)])) < 1e-3
    assert np.max(np.abs(e[fig9.t >= 60])) > 0.03
    assert fig9.info["samples_at_bound"] > 10 and fig9.F.min() == 0.0
    S0 = float(fig9.S_out[0])
    assert closed_loop_verdict_of(replace(s, S_star0=S0)).stable
    v6 = closed_loop_verdict_of(replace(s, Sin0=6.0, S_star0=S0))
    assert not v6.stable and v6.max_real > 0.1


def test_fig9_gains_run_continuously_are_stable_on_the_4_point_plant():
    # so on the paper's plant the instability of Fig. 9 comes from the sampling (Ts = 0.5 h)
    s = scenario_settings("fig9", {"Ts": 0.0})
    r = run(s)
    e = r.S_out - r.signals["S_star"]
    assert np.max(np.abs(e[r.t >= 39])) < 2e-3
    assert np.max(np.abs(e[r.t >= 150])) < 1e-4
    for sin in (5.0, 6.0):
        assert closed_loop_verdict_of(replace(s, Sin0=sin, S_star0=float(r.S_out[0]))).stable


def test_sampling_threshold_of_fig9_gains_lies_near_half_an_hour():
    s = scenario_settings("fig9", {"Sin0": 6.0, "S_star0": 0.2489})
    assert closed_loop_verdict_of(replace(s, Ts=0.45)).stable
    assert not closed_loop_verdict_of(replace(s, Ts=0.5)).stable


def test_sampled_loop_tends_to_the_continuous_one():
    kw = {"t_end": 50.0, "dt_out": 0.4}
    cont = run(scenario_settings("fig8", dict(kw, Ts=0.0)))
    fine = run(scenario_settings("fig8", dict(kw, Ts=0.05)))
    coarse = run(scenario_settings("fig8", dict(kw, Ts=0.4)))
    d_fine = np.max(np.abs(fine.S_out - cont.S_out))
    d_coarse = np.max(np.abs(coarse.S_out - cont.S_out))
    assert d_fine < 0.4 * d_coarse and d_fine < 1e-4


def test_continuous_linearizing_law_spectrum_holds_the_observer_and_zero_dynamics():
    from fbr_core.experiment.verdicts import zero_dynamics_of

    s = scenario_settings("fig5")
    v = closed_loop_verdict_of(s)
    assert v.stable
    assert np.min(np.abs(v.eigenvalues + 0.05)) < 1e-6  # the observer's -kd
    assert v.max_real == pytest.approx(zero_dynamics_of(s).max_real, abs=0.01)


# --- the plant is not the model: the same designs on a faithful plant (upwind2, N = 400) ---

def test_fig5_on_a_faithful_plant_fails():
    s = scenario_settings("fig5", {"plant": "upwind2", "plant_N": 400})
    r = run_closed_loop(s, on_failure="truncate")
    assert "outlet gradient" in r.info["failure"]
    # the loop oscillates with growing amplitude until the 4-point gradient formula changes sign
    assert 30.0 < r.t[-1] < 45.0
    e = r.S_out - r.signals["S_star"]
    assert np.max(np.abs(e[_window(r, 25, 30)])) < np.max(np.abs(e[_window(r, 30, 40)]))
    assert np.max(np.abs(e[r.t > 24])) > 5e-3
    v = closed_loop_verdict_of(replace(s, plant_N=200))
    assert not v.stable and 0.05 < v.max_real < 0.12


def test_faithful_plant_failure_is_raised_by_run():
    with pytest.raises(ControlLawError, match="outlet gradient"):
        run(scenario_settings("fig5", {"plant": "upwind2", "plant_N": 100, "t_end": 80.0}))


def test_fig8_pi_drives_the_upwind2_plant_below_zero_and_says_so():
    """Bang-bang flow makes sharp fronts; upwind2 is not positivity-preserving: the run is refused, not shown.

    The cycle is irregular after the ramp (two tolerances part by O(1) g/l within tens of hours), so the first
    negative value comes at 92-114 h depending on the integrator and its tolerance (rtol 1e-9 to 1e-6); 150 h
    reaches it with all of them.
    """
    from fbr_core.errors import SimulationError

    s = scenario_settings("fig8", {"plant": "upwind2", "plant_N": 400, "t_end": 150.0})
    with pytest.raises(SimulationError, match="negative concentration"):
        run(s)


def test_fig8_pi_on_a_faithful_plant_is_unstable():
    # upwind1 is monotone: concentrations stay >= 0 whatever the flow does
    s = scenario_settings("fig8", {"plant": "upwind1", "plant_N": 400, "t_end": 100.0})
    r = run(s)
    assert r.xi2.min() > 0.1
    e = r.S_out - r.signals["S_star"]
    assert np.max(np.abs(e[r.t < 39])) < 5e-3
    assert np.max(np.abs(e[r.t > 80])) > 0.05
    assert r.info["samples_at_bound"] > 0
    # even run continuously, the PI pulls the closed-loop poles onto the plant's unstable zeros
    assert not closed_loop_verdict_of(replace(s, Ts=0.0, plant_N=200)).stable


@pytest.mark.parametrize("overrides", [{}, {"p": 3, "alpha": 1.0, "beta": 1.0}, {"method": "upwind2", "N": 100},
                                       {"plant": "upwind1", "plant_N": 400}, {"Sin0": 6.0}])
def test_operating_point_by_newton_equals_the_brent_search(overrides, monkeypatch):
    import fbr_core.analysis.operating as cl
    from fbr_core.experiment.build import plant_of
    from fbr_core.experiment.verdicts import operating_point_of

    s = scenario_settings("fig5", overrides)
    plant = plant_of(s)
    S_star, F, x = operating_point_of(s, plant)
    assert x[plant.outlet_index()] == pytest.approx(S_star, abs=1e-13)
    assert np.linalg.norm(plant.rhs(0.0, x, F, [s.Sin0])) < 1e-10
    monkeypatch.setattr(cl, "_operating_point_newton", lambda *a, **k: None)  # the fallback alone
    _, F_brent, x_brent = operating_point_of(s, plant)
    assert F == pytest.approx(F_brent, rel=1e-12)
    np.testing.assert_allclose(x, x_brent, rtol=1e-11, atol=1e-13)


def test_operating_point_newton_declines_a_flow_out_of_range():
    import fbr_core.analysis.operating as cl
    from fbr_core.experiment.build import plant_of

    s = scenario_settings("fig5")
    plant = plant_of(s)
    x = cl.discrete_steady_state(plant, s.F0, [s.Sin0])
    # an outlet of 4.9 g/l needs a flow far above 20 F0: Newton declines, the Brent search finds it
    assert cl._operating_point_newton(plant, 4.9, np.array([s.Sin0]), s.F0, x, plant.outlet_index()) is None
    F, xf = cl.operating_point(plant, 4.9, [s.Sin0], s.F0)
    assert F > 20 * s.F0 and xf[plant.outlet_index()] == pytest.approx(4.9, abs=1e-12)
    # above the inlet concentration no flow will do: both say so
    assert cl._operating_point_newton(plant, 5.5, np.array([s.Sin0]), s.F0, x, plant.outlet_index()) is None
    with pytest.raises(ValueError, match="no flow rate near"):
        cl.operating_point(plant, 5.5, [s.Sin0], s.F0)
