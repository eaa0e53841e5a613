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
    assert (ours.nfev, ours.njev, ours.nlu) == (ref.nfev, ref.njev, ref.nlu)  # measured 1458, 3, 50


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


#: the name the result gives the banded Radau of each kernel
RADAU = {"compiled": "Radau (banded, compiled)", "python": "Radau (banded)"}


@pytest.mark.parametrize("kernel", sorted(RADAU))
@pytest.mark.parametrize("extra", [{}, {"delay": 0.75}, {"noise": 0.002}])
def test_sampled_loop_on_a_banded_plant_agrees_with_bdf(extra, kernel):
    """The banded path (auto) against solve_ivp's BDF on every held segment: the same loop to the tolerance."""
    s = scenario_settings("fig8", {"plant": "upwind1", "plant_N": 100, "t_end": 80.0, "Kp": 0.0017, "Ti": 6.3,
                                   "kernel": kernel, **extra})
    auto, bdf = _with_method("auto", s), _with_method("BDF", s)
    assert auto.info["method"] == RADAU[kernel] and bdf.info["method"] == "BDF"
    assert np.max(np.abs(auto.S_out - bdf.S_out)) < 2e-5  # measured 7.3e-6 to 7.5e-6 g/l
    assert np.max(np.abs(auto.F - bdf.F)) < 4e-8  # measured 1.0e-8 to 1.2e-8 m^3/h


@pytest.mark.parametrize("kernel", sorted(RADAU))
@pytest.mark.parametrize("controller, ds, dF", [("gmv", 6e-5, 4e-8), ("mpc", 1.2e-4, 6e-7)])
def test_gmv_and_mpc_loops_agree_with_bdf(controller, ds, dF, kernel):
    """GMV's continuous estimator states (integrated apart, by LSODA) and MPC's discrete ones (held) on upwind2."""
    s = scenario_settings("fig5", {"plant": "upwind2", "plant_N": 100, "t_end": 130.0, "Ts": 0.5,
                                   "controller": controller, "kernel": kernel})
    auto, bdf = _with_method("auto", s), _with_method("BDF", s)
    assert auto.info["method"] == RADAU[kernel]
    assert np.max(np.abs(auto.S_out - bdf.S_out)) < ds  # measured 2.2e-5 (gmv), 4.0e-5 (mpc) g/l
    assert np.max(np.abs(auto.F - bdf.F)) < dF  # measured 9.9e-9, 1.6e-7 m^3/h


def _banded(A, ml, mu):
    """A dense matrix in LAPACK band storage ``ab[mu + i - j, j]``."""
    n = A.shape[0]
    ab = np.zeros((ml + mu + 1, n), A.dtype)
    for j in range(n):
        for i in range(max(0, j - mu), min(n, j + ml + 1)):
            ab[mu + i - j, j] = A[i, j]
    return ab


@pytest.mark.parametrize("c", [7.5, 7.5 - 2.0j])
@pytest.mark.parametrize("ml,mu", [(2, 1), (1, 3), (0, 0)])
def test_the_band_factors_solve_c_i_minus_j(c, ml, mu):
    from fbr_core.solvers.radau import _BandLU

    n, rng = 9, np.random.default_rng(4)
    J = np.triu(np.tril(rng.normal(size=(n, n)), mu), -ml)
    lu = _BandLU(c, _banded(J, ml, mu), ml, mu)
    b = rng.normal(size=n) + (1j * rng.normal(size=n) if isinstance(c, complex) else 0.0)
    np.testing.assert_allclose(lu.solve(b), np.linalg.solve(c * np.eye(n) - J, b), rtol=1e-12, atol=1e-12)


def _fun_two_sided(t, y):
    """Diffusion and upwind advection with a cubic sink: a Jacobian with one lower and one upper diagonal."""
    left = np.concatenate(([np.sin(t)], y[:-1]))
    right = np.concatenate((y[1:], [y[-1]]))
    return 400.0 * (left - 2 * y + right) + 30.0 * (left - y) - y ** 3


def _jac_two_sided_dense(t, y):
    n = y.size
    J = np.diag(-800.0 - 30.0 - 3 * y ** 2) + np.diag(np.full(n - 1, 430.0), -1) + np.diag(np.full(n - 1, 400.0), 1)
    J[-1, -1] += 400.0
    return J


def test_banded_radau_takes_scipys_steps_on_an_upper_band_too():
    y0 = np.linspace(1.0, 0.2, 40)
    ref = Radau(_fun_two_sided, 0.0, y0, 1.0, rtol=1e-6, atol=1e-9, jac=_jac_two_sided_dense, first_step=1e-3)
    ours = BandedRadau(1, 1, 1e-6, 1e-9, first_step=1e-3)
    ours.restart(_fun_two_sided, lambda t, y: _banded(_jac_two_sided_dense(t, y), 1, 1), 0.0, y0, 1.0)
    while ref.status == "running":
        ref.step()
        ours.step()
        # the band LU and SciPy's sparse LU round differently: measured 1.3e-11 relative in t, 3.7e-12 in y
        assert ours.t == pytest.approx(ref.t, rel=1e-9)
        assert np.max(np.abs(ours.y - ref.y)) < 1e-9
    assert ours.t == 1.0 and ours.nsteps > 5


def _fun_rejecting(t, y):
    """The test problem with a fast, rectified inflow sin(20 t)^2 and a stronger sink: steps get rejected."""
    up = np.concatenate(([np.sin(20 * t) ** 2], y[:-1]))
    return V * N * (up - y) - 50.0 * y / (1.0 + y * y)


def _jac_rejecting_band(t, y):
    band = np.zeros((2, N))
    band[0] = -V * N - 50.0 * (1 - y * y) / (1 + y * y) ** 2
    band[1, :-1] = V * N
    return band


def test_banded_radau_rejects_and_retries_steps_as_scipys_radau():
    # a first step of 0.5 h and an inflow oscillating at 20 rad/h: 39 of 2234 steps are rejected (measured), so
    # the refined error estimate after a rejection and the step-size factor are exercised
    def dense(t, y):
        band = _jac_rejecting_band(t, y)
        return np.diag(band[0]) + np.diag(band[1, :-1], -1)

    y0 = np.linspace(1.0, 0.0, N)
    ref = Radau(_fun_rejecting, 0.0, y0, 3.0, rtol=1e-7, atol=1e-10, jac=dense, first_step=0.5)
    ours = BandedRadau(1, 0, 1e-7, 1e-10, first_step=0.5)
    ours.restart(_fun_rejecting, _jac_rejecting_band, 0.0, y0, 3.0)
    while ref.status == "running":
        ref.step()
        ours.step()
        assert ours.t == pytest.approx(ref.t, rel=1e-8)  # measured 1.2e-10
        assert np.max(np.abs(ours.y - ref.y)) < 1e-7  # measured 3.8e-9
    assert (ours.nfev, ours.njev, ours.nlu) == (ref.nfev, ref.njev, ref.nlu)  # measured 15955, 5, 224
    assert ours.nsteps > 2000
