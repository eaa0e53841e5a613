"""The banded Radau IIA integrator of the sampled loops (fbr_core.solvers.radau) and the loops that use it."""

import numpy as np
import pytest
from scipy.integrate import Radau

import fbr_core.solvers.closed_loop as closed_loop
from fbr_core.experiment.runner import run
from fbr_core.experiment.scenarios import scenario_settings
from fbr_core.solvers.radau import BandedRadau

N = 60
V, K = 3.0, 2.0  # advection speed and reaction rate of the test problem


def _fun(t, y):
    """Upwind advection of u on N cells with inflow sin(t) and a saturating decay: banded, stiff, nonlinear."""
    up = np.concatenate(([np.sin(t)], y[:-1]))
    return V * N * (up - y) - K * y / (1.0 + y * y)


def _jac_dense(t, y):
    J = np.diag(-V * N - K * (1 - y * y) / (1 + y * y) ** 2) + np.diag(np.full(N - 1, V * N), -1)
    return J


def _jac_band(t, y):
    band = np.zeros((2, N))  # ml = 1, mu = 0: J[0 + i - j, j]
    band[0] = -V * N - K * (1 - y * y) / (1 + y * y) ** 2
    band[1, :-1] = V * N
    return band


def test_banded_radau_takes_scipys_radau_steps():
    """Same algorithm, same constants: the same steps to round-off (only the linear algebra differs)."""
    y0 = np.linspace(1.0, 0.0, N)
    ref = Radau(_fun, 0.0, y0, 2.0, rtol=1e-6, atol=1e-9, jac=_jac_dense, first_step=1e-3)
    ours = BandedRadau(1, 0, 1e-6, 1e-9, first_step=1e-3)
    ours.restart(_fun, _jac_band, 0.0, y0, 2.0)
    steps = 0
    while ref.status == "running":
        ref.step()
        ours.step()
        steps += 1
        assert ours.t == pytest.approx(ref.t, rel=1e-12, abs=1e-14)
        assert np.max(np.abs(ours.y - ref.y)) < 1e-12
    assert ours.t == 2.0 and steps == ours.nsteps and steps > 10


def test_restarts_keep_the_step_and_the_answer():
    """Ten restarts on the same smooth problem: the same solution to the tolerance, and few extra steps."""
    y0 = np.linspace(1.0, 0.0, N)
    one = BandedRadau(1, 0, 1e-8, 1e-11)
    one.restart(_fun, _jac_band, 0.0, y0, 5.0)
    while one.t < 5.0:
        one.step()
    many = BandedRadau(1, 0, 1e-8, 1e-11)
    y = y0
    for a in np.arange(10) * 0.5:
        many.restart(_fun, _jac_band, a, y, a + 0.5)
        while many.t < a + 0.5:
            many.step()
        y = many.y
    assert np.max(np.abs(many.y - one.y)) < 1e-7
    assert many.nsteps <= one.nsteps + 10  # at most one extra step per restart (the cut at each end)


def test_dense_output_is_the_collocation_polynomial():
    """Inside a step the dense output agrees with a tight reference to the method's accuracy, and ends on y."""
    y0 = np.linspace(1.0, 0.0, N)
    r = BandedRadau(1, 0, 1e-10, 1e-13)
    r.restart(_fun, _jac_band, 0.0, y0, 1.0)
    r.step()
    r.step()
    tight = Radau(_fun, 0.0, y0, 1.0, rtol=1e-12, atol=1e-15, jac=_jac_dense)
    tm = 0.5 * (r.t_old + r.t)
    while tight.t < tm:
        tight.step()
    assert np.max(np.abs(r.dense([tm])[0] - tight.dense_output()(tm))) < 1e-8
    assert np.array_equal(r.dense([r.t])[0], r.dense([r.t])[0])
    assert np.max(np.abs(r.dense([r.t])[0] - r.y)) < 1e-14


def _with_method(method, s):
    kw = closed_loop.simulate_closed_loop.__kwdefaults__
    old = kw["method"]
    kw["method"] = method
    try:
        return run(s, check=False)
    finally:
        kw["method"] = old


@pytest.mark.parametrize("extra", [{}, {"delay": 0.75}, {"noise": 0.002}])
def test_sampled_loop_on_a_banded_plant_agrees_with_bdf(extra):
    """The banded path (auto) against solve_ivp's BDF on every held segment: the same loop to the tolerance."""
    s = scenario_settings("fig8", {"plant": "upwind1", "plant_N": 100, "t_end": 80.0, "Kp": 0.0017, "Ti": 6.3,
                                   **extra})
    auto, bdf = _with_method("auto", s), _with_method("BDF", s)
    assert auto.info["method"] == "Radau (banded)" and bdf.info["method"] == "BDF"
    assert np.max(np.abs(auto.S_out - bdf.S_out)) < 2e-5  # measured 7.3e-6 to 7.5e-6 g/l
    assert np.max(np.abs(auto.F - bdf.F)) < 4e-8  # measured 1.0e-8 to 1.2e-8 m^3/h


@pytest.mark.parametrize("controller, ds, dF", [("gmv", 6e-5, 4e-8), ("mpc", 1.2e-4, 6e-7)])
def test_gmv_and_mpc_loops_agree_with_bdf(controller, ds, dF):
    """GMV's continuous estimator states (integrated apart, by LSODA) and MPC's discrete ones (held) on upwind2."""
    s = scenario_settings("fig5", {"plant": "upwind2", "plant_N": 100, "t_end": 130.0, "Ts": 0.5,
                                   "controller": controller})
    auto, bdf = _with_method("auto", s), _with_method("BDF", s)
    assert auto.info["method"] == "Radau (banded)"
    assert np.max(np.abs(auto.S_out - bdf.S_out)) < ds  # measured 2.2e-5 (gmv), 4.0e-5 (mpc) g/l
    assert np.max(np.abs(auto.F - bdf.F)) < dF  # measured 9.9e-9, 1.6e-7 m^3/h
