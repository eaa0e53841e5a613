"""Rate laws against closed forms, their partials and the digester's Jacobians against finite differences.

Finite differences are central, with the step h and h/2; the tolerance is a small multiple of the
difference of the two (their own truncation error) plus round-off, so it tracks the real FD error
(about 1e-9 relative here) and a 1 % error in a partial derivative fails by orders of magnitude.
The predicted slowest decay rate (largest real eigenvalue of the Jacobian at the discrete steady
state) is checked against the decay of a perturbed nonlinear run.
"""

import numpy as np
import pytest

from fbr_core.analysis.steady import discrete_steady_state
from fbr_core.inputs import Constant, Inputs
from fbr_core.model import kinetics as kin
from fbr_core.model.presets import Digester
from fbr_core.solvers.open_loop import simulate
from fbr_core.spatial.collocation import Collocation
from fbr_core.spatial.finite_differences import FiniteDifferences
from fbr_core.system import DiscreteSystem

EPS = np.finfo(float).eps


def central(f, x, h):
    return (f(x + h) - f(x - h)) / (2 * h)


def assert_matches_fd(analytic, f, x, scale=1.0):
    """``analytic`` equals the central difference of ``f`` at ``x`` within its estimated error."""
    h = 1e-4 * np.maximum(np.abs(x), scale)
    d1, d2 = central(f, x, h), central(f, x, h / 2)
    # Richardson: the error of d2 is about |d1 - d2| / 3; round-off about eps |f| / h
    tol = 10 * (np.abs(d1 - d2) + 10 * EPS * np.maximum(np.abs(f(x)), 1e-300) / h) + 1e-15
    assert np.all(np.abs(analytic - d2) <= tol), (analytic, d2, tol)


S = np.array([0.05, 0.4, 1.0, 2.0, 3.7, 8.0])
X = np.array([0.3, 6.0, 1.0, 30.0, 75.0, 2.0])


def test_closed_form_values():
    assert kin.monod(3.0, 0.5, 2.0) == pytest.approx(0.3, rel=1e-15)
    assert kin.monod_partials(3.0, 0.5, 2.0) == pytest.approx(0.04, rel=1e-15)
    assert kin.haldane(2.0, 1.0, 1.0, 4.0) == pytest.approx(0.5, rel=1e-15)
    assert kin.haldane_partials(1.0, 1.0, 1.0, 4.0) == pytest.approx(0.75 / 2.25**2, rel=1e-15)
    # the paper's steady bed X = 15 S: Contois gives mu = kd = 0.05 1/h at every S
    np.testing.assert_allclose(kin.contois(S, 15 * S, 0.35, 0.4), 0.05, rtol=1e-14)
    assert kin.contois(2.0, 3.0, 1.2, 0.5) == pytest.approx(1.2 * 2.0 / 3.5, rel=1e-15)
    assert kin.haldane_contois(2.0, 3.0, 1.2, 0.5, 4.0) == pytest.approx(1.2 * 2.0 / 4.5, rel=1e-15)


def test_haldane_peaks_at_the_geometric_mean():
    # d mu/dS = 0 at S = sqrt(Ks Ki), where mu = mumax / (1 + 2 sqrt(Ks / Ki))
    mumax, Ks, Ki = 0.8, 0.5, 8.0
    s_peak = np.sqrt(Ks * Ki)
    assert kin.haldane_partials(s_peak, mumax, Ks, Ki) == pytest.approx(0.0, abs=1e-15)
    assert kin.haldane(s_peak, mumax, Ks, Ki) == pytest.approx(mumax / (1 + 2 * np.sqrt(Ks / Ki)), rel=1e-14)
    grid = np.linspace(0.01, 20, 4001)
    assert abs(grid[np.argmax(kin.haldane(grid, mumax, Ks, Ki))] - s_peak) < 0.01


def test_haldane_contois_reduces_to_contois_and_haldane():
    np.testing.assert_allclose(kin.haldane_contois(S, X, 0.35, 0.4, 1e12), kin.contois(S, X, 0.35, 0.4), rtol=1e-11)
    # with Kc X = Ks it is Haldane
    np.testing.assert_allclose(kin.haldane_contois(S, 2.5 / 0.4, 0.35, 0.4, 3.0), kin.haldane(S, 0.35, 2.5, 3.0),
                               rtol=1e-14)


def test_monod_and_haldane_partials_against_finite_differences():
    assert_matches_fd(kin.monod_partials(S, 0.5, 0.7), lambda s: kin.monod(s, 0.5, 0.7), S)
    assert_matches_fd(kin.haldane_partials(S, 0.5, 0.7, 2.0), lambda s: kin.haldane(s, 0.5, 0.7, 2.0), S)


@pytest.mark.parametrize("law,args", [("contois", (0.35, 0.4)), ("haldane_contois", (0.9, 0.3, 2.5))])
def test_ratio_dependent_partials_against_finite_differences(law, args):
    f, partials = getattr(kin, law), getattr(kin, law + "_partials")
    dS, dX = partials(S, X, *args)
    assert_matches_fd(dS, lambda s: f(s, X, *args), S)
    assert_matches_fd(dX, lambda x: f(S, x, *args), X)


def test_negative_concentrations_are_clipped_and_the_origin_is_zero():
    assert kin.monod(-1.0, 0.5, 2.0) == 0.0 and kin.haldane(-1.0, 0.5, 2.0, 3.0) == 0.0
    assert kin.contois(-1.0, 2.0, 0.35, 0.4) == 0.0
    assert kin.contois(1.0, -2.0, 0.35, 0.4) == pytest.approx(0.35)  # X clipped to 0: mu = mumax
    with np.errstate(all="raise"):  # the origin is handled without a 0/0, not by a silenced warning
        assert kin.contois(0.0, 0.0, 0.35, 0.4) == 0.0 and kin.haldane_contois(0.0, 0.0, 0.35, 0.4, 2.0) == 0.0
        assert kin.contois_partials(0.0, 0.0, 0.35, 0.4) == (0.0, 0.0)
        assert kin.haldane_contois_partials(0.0, 0.0, 0.35, 0.4, 2.0) == (0.0, 0.0)


# --- the digester's Jacobians ---
DIGESTER = Digester()
F0, SIN = 0.002, 5.0


def systems():
    net = DIGESTER.network()
    return [DiscreteSystem(net, Collocation(p=4, alpha=0.0, beta=4.0)),
            DiscreteSystem(net, FiniteDifferences("upwind2", N=12))]


def off_steady_state(system, seed=0):
    X, Sz = DIGESTER.exact_steady_state(system.scheme.z, F0, SIN)
    rng = np.random.default_rng(seed)
    return system.pack(X[None] * rng.uniform(0.6, 1.4, X.size), Sz[None] * rng.uniform(0.6, 1.4, X.size))


def test_rates_jacobian_against_finite_differences():
    net = DIGESTER.network()
    J1, J2 = net.jacobian_of_rates(X[None], S[None])
    assert_matches_fd(J1[:, 0], lambda x: net.rates(x[None], S[None]), X)
    assert_matches_fd(J2[:, 0], lambda s: net.rates(X[None], s[None]), S)


@pytest.mark.parametrize("k", [0, 1])
def test_system_jacobian_against_finite_differences_of_the_rhs(k):
    system = systems()[k]
    x = off_steady_state(system)
    J = system.jacobian(x, F0)
    J = J.toarray() if hasattr(J, "toarray") else J
    for j in range(system.n):
        e = np.zeros(system.n)
        e[j] = 1.0
        assert_matches_fd(J[:, j], lambda a, e=e: system.rhs(0.0, x + a * e, F0, [SIN]), np.zeros(system.n),
                          scale=abs(x[j]))


def test_slowest_decay_rate_matches_a_perturbed_run():
    # the slowest mode of collocation p = 4 is a slow complex pair, -0.0443 +- 0.0032i 1/h: its modal
    # coordinate w^H (x - x*) (w the left eigenvector) of a nonlinear run started 1e-5 off the steady state
    # must evolve as exp(lambda t), in decay rate and in phase
    system = systems()[0]
    xs = discrete_steady_state(system, F0, [SIN])
    lam, W = np.linalg.eig(system.jacobian(xs, F0).T)  # left eigenvectors of J
    k = np.argmax(lam.real + 1e-9 * lam.imag)
    slowest, w = lam[k], W[:, k]
    assert -0.05 < slowest.real < -0.04 and 0.002 < slowest.imag < 0.005
    x0 = xs * (1 + 1e-5 * np.random.default_rng(1).uniform(-1, 1, xs.size))
    res = simulate(system, Inputs(F=Constant(F0), inlet=(Constant(SIN),)), x0, 100.0, 1.0, rtol=1e-12, atol=1e-16)
    states = np.hstack([res.xi1.reshape(res.t.size, -1), res.xi2.reshape(res.t.size, -1)])
    q = (states - xs) @ w
    t1, t2 = 20, 100
    observed = np.log(q[t2] / q[t1]) / (res.t[t2] - res.t[t1])
    # nonlinearity (a perturbation of relative size 1e-5) and the integrator (rtol 1e-12) bound the difference
    assert observed.real == pytest.approx(slowest.real, rel=1e-5)  # measured 5e-7
    assert observed.imag == pytest.approx(slowest.imag, rel=1e-4)  # measured 3e-6
