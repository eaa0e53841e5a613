"""Checks that kill the survivors of ``benchmarks/mutation.py`` in the numerical core beyond its first four modules.

Each test compares with an independent value, never with a number the code printed:

* collocation: derivatives of polynomials (closed form), SciPy's Jacobi roots, a polynomial through nodes
  1e-6 m apart, the 64-node dense/sparse rule, element_gain against a dense search and SciPy's optimiser;
* system: the balance written out by hand, Jacobians and the banded form against central differences, the
  flow derivative against differences in F, the operator pattern against numpy's nonzeros, Danckwerts'
  condition at the inlet with the derivative of the interpolant, exact profiles of polynomials and lines;
* steady states: rhs = 0, the paper's X = 15 S, Newton's quadratic convergence, the root from other starts;
* zero dynamics: an eigenvalue exactly on the stability margin (closed form), the transmission zeros (QZ);
* closed loops: a PI loop written out by hand (sampled with delay, noise and bounds; continuous) and
  integrated by SciPy's DOP853, the truncation of a failed run, the integrator's evaluation count.
"""

import dataclasses
from functools import cached_property

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.integrate import solve_ivp
from scipy.optimize import minimize_scalar
from scipy.special import roots_jacobi
from instrumented import CountingSystem
from linearisation import transmission_zeros

from fbr_core.analysis.stability import STABILITY_MARGIN, spectrum
from fbr_core.analysis.steady import discrete_steady_state, exact_steady_state
from fbr_core.analysis.zero_dynamics import zero_dynamics
from fbr_core.control.digital import Digital
from fbr_core.control.pi import PIController
from fbr_core.control.sensor import Sensor
from fbr_core.errors import SimulationError
from fbr_core.inputs import Constant, Inputs, Step
from fbr_core.model.network import ReactionNetwork
from fbr_core.model.presets import Digester, TwoStepDigester
from fbr_core.solvers.closed_loop import simulate_closed_loop
from fbr_core.spatial.base import make_scheme
from fbr_core.spatial.collocation import (Collocation, ElementCollocation, differentiation_matrix,
                                          _unstable_hint, element_gain, jacobi_recurrence_roots,
                                          lagrange_matrix)
from fbr_core.spatial.finite_differences import FiniteDifferences
from fbr_core.system import DiscreteSystem, LinearTerm


def test_differentiation_matrix_is_exact_on_polynomials_of_its_degree():
    # p + 2 nodes: the derivative of z^k, k <= p + 1, is exact (closed form k z^(k-1))
    c = Collocation(p=5, alpha=1.0, beta=2.0, H=2.0)
    z = c.nodes
    for k in range(1, 7):
        assert np.allclose(c.full_matrix @ z**k, k * z ** (k - 1), rtol=1e-9, atol=1e-9)
    assert np.allclose(differentiation_matrix(np.array([0.0, 1.0])), [[-1.0, 1.0], [-1.0, 1.0]])


# --- system: rhs, Jacobians, node-major and banded forms, against hand-written balances and differences ---
def _systems():
    """(system, state, F, inlet): two networks (1 + 1 and 2 + 2 components) on dense and sparse schemes."""
    one, two = Digester().network(), TwoStepDigester().network()
    cases = [(two, make_scheme("collocation", 1.0, p=4, alpha=1.0, beta=1.0)),
             (two, make_scheme("upwind2", 1.0, N=9)),
             (dataclasses.replace(one, Dax=0.02), make_scheme("upwind2", 1.0, N=9)),
             (dataclasses.replace(one, Dax=1.0), make_scheme("upwind1", 1.0, N=6)),  # Dax = 1 m^2/h: no special case
             (one, make_scheme("upwind1", 1.0, N=6)),  # the upper band is the reaction block's d(X')/dS alone
             (one, make_scheme("collocation", 1.0, p=3, elements=17))]  # 68 nodes: sparse element collocation
    rng = np.random.default_rng(7)
    for net, scheme in cases:
        sy = DiscreteSystem(net, scheme)
        yield sy, rng.uniform(0.5, 3.0, sy.n), 0.03, rng.uniform(1.0, 4.0, net.n2)


def _fd_jacobian(f, x, h=1e-6):
    return np.column_stack([(f(x + h * e) - f(x - h * e)) / (2 * h) for e in np.eye(x.size)])


def test_rhs_is_the_hand_written_balance_of_every_component():
    # xi1' = K1 phi, xi2' = -(F/A) (D xi2 + d0 xi2_in) + Dax (D2 xi2 + d20 xi2_in) + K2 phi, node by node
    for sy, x, F, xin in _systems():
        net, sc, M = sy.network, sy.scheme, sy.M
        xi1, xi2 = x[: net.n1 * M].reshape(net.n1, M), x[net.n1 * M:].reshape(net.n2, M)
        phi = net.rates(xi1, xi2)
        D = sc.D.toarray() if sp.issparse(sc.D) else sc.D
        want2 = -(F / net.A) * (xi2 @ D.T + np.outer(xin, sc.d0)) + np.einsum("ar,rj->aj", net.K2, phi)
        if net.Dax:
            D2, d20 = sc.dispersion()
            want2 += net.Dax * (xi2 @ D2.toarray().T + np.outer(xin, d20))
        want = np.concatenate([np.einsum("ar,rj->aj", net.K1, phi).ravel(), want2.ravel()])
        np.testing.assert_allclose(sy.rhs(0.0, x, F, xin), want, rtol=1e-11, atol=1e-11)
        # node-major: y[node * c + component] = x[component * M + node], built here by hand
        c = net.n1 + net.n2
        perm = np.array([k * M + j for j in range(M) for k in range(c)])
        np.testing.assert_array_equal(sy.node_order, perm)
        np.testing.assert_allclose(sy.rhs_node_major(x[perm], F, xin), want[perm], rtol=1e-11, atol=1e-11)
        assert sy.outlet_index(net.n2 - 1) == (net.n1 + net.n2) * M - 1
        assert sy.outlet_index(0) == (net.n1 + 1) * M - 1


def test_jacobians_and_flow_derivative_match_central_differences_of_the_rhs():
    for sy, x, F, xin in _systems():
        Jfd = _fd_jacobian(lambda v: sy.rhs(0.0, v, F, xin), x)
        J = sy.jacobian(x, F)
        J = J.toarray() if sp.issparse(J) else J
        tol = 1e-6 * np.abs(Jfd).max()
        np.testing.assert_allclose(J, Jfd, atol=tol)
        assert np.all((sy.jac_sparsity.toarray() != 0) | (np.abs(Jfd) < tol))
        dF = (sy.rhs(0.0, x, F + 1e-6, xin) - sy.rhs(0.0, x, F - 1e-6, xin)) / 2e-6
        np.testing.assert_allclose(sy.flow_derivative(x, xin), dF, atol=1e-6 * np.abs(dF).max())
        if sy.band_widths is None:
            continue
        ml, mu = sy.band_widths
        perm = sy.node_order
        Jn = Jfd[np.ix_(perm, perm)]
        i, j = np.nonzero(np.abs(Jn) > tol)
        assert np.all(i - j <= ml) and np.all(j - i <= mu)
        band = sy.jacobian_banded(x[perm], F)
        dense = np.zeros_like(Jn)
        for r in range(Jn.shape[0]):
            for k in range(max(0, r - ml), min(Jn.shape[0], r + mu + 1)):
                dense[r, k] = band[r - k + mu, k]
        np.testing.assert_allclose(dense, Jn, atol=tol)


# --- collocation: the nodes, the barycentric weights, dense or sparse storage ---
@pytest.mark.parametrize("p,alpha,beta", [(2, 0.0, 4.0), (2, 1.5, 0.5), (3, 2.0, 1.0)])
def test_the_paper_recurrence_gives_scipys_jacobi_roots_for_two_and_three_nodes(p, alpha, beta):
    # p = 2 is the first p with a g_n from the general formula (g_1 is the special one)
    x, _ = roots_jacobi(p, alpha, beta)
    np.testing.assert_allclose(jacobi_recurrence_roots(p, alpha, beta), np.sort((x + 1) / 2), atol=1e-13)


def test_lagrange_basis_on_micrometre_nodes_reproduces_a_polynomial():
    # 32 nodes 1e-6 m apart at most: prod |x_j - x_k| ~ 1e-200, so the weights must be rescaled before exp
    z = Collocation(p=30, alpha=0.0, beta=0.0, H=1e-6).nodes
    ze = np.linspace(0.0, 1e-6, 7) + 1.3e-8
    f = lambda v: (v / 1e-6) ** 5 - 2 * (v / 1e-6) ** 2  # noqa: E731
    L = lagrange_matrix(z, ze)
    assert np.all(np.isfinite(L))
    np.testing.assert_allclose(L @ f(z), f(ze), atol=1e-9)
    c = ElementCollocation(p=30, H=1e-4, elements=100)  # elements 1e-6 m long
    zq = np.linspace(0.0, 1e-4, 11)[1:-1] + 2e-8
    np.testing.assert_allclose(c.interpolation_matrix(zq) @ np.sin(1e4 * c.nodes), np.sin(1e4 * zq), atol=1e-9)


def test_element_collocation_is_dense_up_to_64_nodes_and_labels_every_element_count():
    # DENSE_NODES = 64 state nodes per component: 16 elements of p = 3 (64 nodes) dense, 17 (68) sparse
    assert not ElementCollocation(p=3, elements=16).sparse and ElementCollocation(p=3, elements=17).sparse
    assert isinstance(ElementCollocation(p=3, elements=16).D, np.ndarray)
    assert not ElementCollocation(p=7, elements=8).sparse and ElementCollocation(p=7, elements=9).sparse
    assert ElementCollocation(p=3, elements=2).label.endswith(", E=2")
    assert "E=" not in ElementCollocation(p=3, elements=1).label


# --- the spectrum on the margin ---
@pytest.mark.parametrize("rate,stable", [(1.0, False), (0.999, False), (1.001, True), (0.0, False)])
def test_a_spectrum_is_stable_only_beyond_the_margin(rate, stable):
    # X' = -r m X with m = STABILITY_MARGIN, decoupled from S (whose advection eigenvalues are -v/dz): the
    # largest real part is -r m exactly, and "stable" needs it below -m strictly (r = 0: a zero eigenvalue)
    m = STABILITY_MARGIN
    net = ReactionNetwork(fixed=("X",), flowing=("S",), K1=[[-rate * m]], K2=[[0.0]],
                          rates=lambda x1, x2: x1[:1] + 0.0 * x2[:1], A=0.02, H=1.0, name="decaying bed")
    system = DiscreteSystem(net, FiniteDifferences("upwind1", N=8))
    x = system.pack(np.ones((1, 8)), np.linspace(4.0, 2.0, 8)[None])
    spec = spectrum(system, 0.002, [5.0], x=x)
    assert spec.max_real == -rate * m and spec.stable is stable
    assert spec.eigenvalues.size == 16 and np.sum(spec.eigenvalues.real < -1e-3) == 8


# --- zero dynamics on the margin ---
def test_zero_dynamics_exactly_on_the_stability_margin_are_not_minimum_phase():
    # a bed whose fixed component only decays, at the rate STABILITY_MARGIN: X' = -m X, decoupled from S, so the
    # zero dynamics hold the eigenvalue -m (closed form) and "minimum phase" needs max Re < -m strictly
    m = STABILITY_MARGIN
    net = ReactionNetwork(fixed=("X",), flowing=("S",), K1=[[-m]], K2=[[0.0]],
                          rates=lambda x1, x2: x1[:1] + 0.0 * x2[:1], A=0.02, H=1.0, name="decaying bed")
    system = DiscreteSystem(net, FiniteDifferences("upwind1", N=8))
    x = system.pack(np.ones((1, 8)), np.linspace(4.0, 2.0, 8)[None])
    zd = zero_dynamics(system, 0.002, [5.0], x=x)
    assert zd.max_real == -m and not zd.minimum_phase
    assert "NOT minimum phase" in zd.verdict and zd.verdict.endswith("drive the remaining states unstable")
    # the other seven: the transmission zeros of the pencil (QZ on a difference linearisation)
    zeros = transmission_zeros(system, x, 0.002, [5.0])
    fast, zeros = zd.eigenvalues[zd.eigenvalues.real < -1e-3], zeros[zeros.real < -1e-3]
    assert fast.size == zeros.size == 7
    assert max(np.min(np.abs(zeros - ev)) for ev in fast) < 1e-6


@pytest.mark.parametrize("p,alpha,beta", [(1, 0.0, 0.0), (2, 0.0, 4.0), (3, 2.0, 2.0), (4, 0.0, 4.0)])
def test_element_gain_is_the_supremum_of_the_element_transfer_on_the_imaginary_axis(p, alpha, beta):
    # an independent search: |R(i y)| = |outlet of (i y I + D)^-1 (-d0)| on 200001 frequencies up to
    # 4 max|mu| + 50, then SciPy's bounded scalar optimiser between the best sample's neighbours
    c = Collocation(p=p, alpha=alpha, beta=beta, H=1.0)
    eye = np.eye(p + 1)

    def gain(y):
        return abs(np.linalg.solve(1j * y * eye + c.D, -c.d0)[-1])

    mu = np.linalg.eigvals(c.D)
    y = np.linspace(0.0, 4 * np.max(np.abs(mu)) + 50.0, 200001)
    g = np.abs(np.linalg.solve(1j * y[:, None, None] * eye + c.D, np.broadcast_to(-c.d0[:, None], (y.size, p + 1, 1)))
               [:, -1, 0])
    k = int(np.argmax(g))
    best = minimize_scalar(lambda v: -gain(v), bounds=(y[max(k - 1, 0)], y[min(k + 1, y.size - 1)]),
                           method="bounded", options={"xatol": 1e-12})
    want = max(g[k], -best.fun)
    assert element_gain(p, alpha, beta) == pytest.approx(want, rel=5e-7)
    assert want >= 1.0 - 1e-12


def test_the_unstable_hint_never_suggests_the_exponents_in_use():
    assert "alpha=0, beta=0" in _unstable_hint({"alpha": 1.0, "beta": 1.0}, 0)
    for a, b in ((0.0, 4.0), (1.1, 1.0), (1.0, 1.1), (0.0, 0.0)):
        hint = _unstable_hint({"alpha": a, "beta": b}, 3)
        assert "alpha=1, beta=1" in hint and hint.startswith("use p <= 3")


class _SplitAdvection(DiscreteSystem):
    """The advection declared as two flow-scaled halves: the same balance."""

    @cached_property
    def linear_terms(self):
        sc = self.scheme
        half = LinearTerm("half", 0.5 * sc.D, 0.5 * sc.d0)
        return (half, LinearTerm("other half", 0.5 * sc.D, 0.5 * sc.d0))


@pytest.mark.parametrize("method,params", [("collocation", dict(p=4)), ("upwind2", dict(N=10))])
def test_two_flow_scaled_terms_add_up_to_the_advection(method, params):
    # D/2 + D/2 = D: the rhs and the Jacobian are those of the hand-written balance -(F/A)(D S + d0 S_in) + K2 phi
    net = Digester().network()
    plain, split = DiscreteSystem(net, make_scheme(method, 1.0, **params)), \
        _SplitAdvection(net, make_scheme(method, 1.0, **params))
    x = np.random.default_rng(3).uniform(0.5, 3.0, plain.n)
    np.testing.assert_allclose(split.rhs(0.0, x, 0.02, [4.0]), plain.rhs(0.0, x, 0.02, [4.0]), rtol=1e-12, atol=1e-12)
    Jfd = _fd_jacobian(lambda v: plain.rhs(0.0, v, 0.02, [4.0]), x)
    J = split.jacobian(x, 0.02)
    np.testing.assert_allclose(J.toarray() if sp.issparse(J) else J, Jfd, atol=1e-6 * np.abs(Jfd).max())


# --- steady states: Newton's root and its quadratic convergence ---
@pytest.mark.parametrize("method,params", [("collocation", dict(p=5, alpha=1.0, beta=1.0)), ("upwind2", dict(N=12))])
def test_discrete_steady_state_of_two_substrates_is_a_root_reached_quadratically(method, params):
    # from the exact profile (off by the discretisation error, ~1e-3) Newton's error squares each step: five
    # iterations reach the 1e-12 step; the root does not depend on the start (a start 20 % off gives it too)
    net = TwoStepDigester().network()
    sy = DiscreteSystem(net, make_scheme(method, 1.0, **params))
    F, xin = 0.01, [4.0, 0.5]
    x = discrete_steady_state(sy, F, xin, maxiter=5)
    assert np.max(np.abs(sy.rhs(0.0, x, F, xin))) < 1e-11
    xi1, xi2 = exact_steady_state(net, F, np.array(xin), sy.scheme.z)
    far = discrete_steady_state(sy, F, xin, x0=1.2 * sy.pack(xi1, xi2))
    np.testing.assert_allclose(far, x, rtol=1e-11, atol=1e-12)
    # the inlet given as a column or a list: the same root
    np.testing.assert_allclose(discrete_steady_state(sy, F, np.array([[4.0], [0.5]]), x0=x), x, rtol=1e-13)


def test_the_operator_pattern_is_the_nonzeros_of_its_terms_and_advection_is_lower_triangular():
    # upwind couples a node only to upstream ones: D is lower triangular; element collocation (dense blocks)
    # and dispersion couple downstream too.  The pattern is the union of the nonzeros, read off the matrices
    for sy, _, _, _ in _systems():
        ops = [sy.scheme.D] + ([sy.scheme.dispersion()[0]] if sy.network.Dax else [])
        dense = [np.asarray(D.toarray() if sp.issparse(D) else D) for D in ops]
        union = np.any([D != 0 for D in dense], axis=0)
        np.testing.assert_array_equal(sy.transport_operator.pattern.toarray() != 0, union)
        assert np.all(sy.transport_operator.pattern.data == 1.0)  # 1.0 entries, also where two terms overlap
        assert sy.transport_operator.lower_triangular == (not np.triu(union, 1).any())
    for scheme in (make_scheme("upwind1", 1.0, N=7), make_scheme("upwind2", 1.0, N=7)):
        assert DiscreteSystem(Digester().network(), scheme).transport_operator.lower_triangular


# --- closed loops: a PI loop written out by hand, integrated by SciPy's DOP853 at tight tolerances ---
F0, KP, TI, SIN = 0.002, 0.004, 4.0, 5.0


def _pi_plant(method, params):
    plant = DiscreteSystem(Digester().network(), make_scheme(method, 1.0, **params))
    x0 = discrete_steady_state(plant, F0, [SIN])
    return plant, x0, Step(x0[plant.outlet_index()], 0.8 * x0[plant.outlet_index()], 1.3)


def _pi(e, I, Fmin, Fmax):
    """The PI law with clipping and anti-windup (the integral frozen while saturated in the error's direction)."""
    Fl = F0 + KP * (e + I / TI)
    F = min(max(Fl, Fmin), Fmax)
    return F, (0.0 if (Fl > F and e > 0) or (Fl < F and e < 0) else e)


def _sampled_by_hand(plant, x0, sp, dig, t_end, t_out):
    """At t_k = k Ts: the outlet seen delay h ago (plus the seeded noise, clipped at 0), the PI flow held."""
    K, iy, n = int(np.ceil(t_end / dig.Ts - 1e-9)), plant.outlet_index(), plant.n
    rng, y, I, segs, Fk = np.random.default_rng(dig.seed), x0.copy(), 0.0, [], []
    for k in range(K):
        a, b = k * dig.Ts, min((k + 1) * dig.Ts, t_end)
        tau = a - dig.delay
        seen = x0 if tau <= 0 else next(s(tau)[:n] for a_, b_, s in segs if a_ <= tau <= b_)
        m = plant.scheme.z.size + 1  # the identity sensor reads S_in and every node: its noise draws m values
        Y = seen[iy] if dig.noise == 0 else max(seen[iy] + rng.normal(0.0, dig.noise, m)[-1], 0.0)
        F, dI = _pi(sp(a) - Y, I, dig.Fmin, dig.Fmax)
        Fk.append(F)
        sol = solve_ivp(lambda t, v, F=F, dI=dI: np.append(plant.rhs(t, v[:n], F, [SIN]), dI), (a, b), np.append(y, I),
                        method="DOP853", rtol=1e-11, atol=1e-12, dense_output=True)
        segs.append((a, b, sol.sol))
        y, I = sol.y[:n, -1], sol.y[n, -1]
    k = np.minimum(np.floor(t_out / dig.Ts + 1e-9).astype(int), K - 1)
    return np.array([segs[j][2](t)[iy] for j, t in zip(k, t_out)]), np.array(Fk)[k], np.array(Fk)


@pytest.mark.parametrize("method,params", [("collocation", dict(p=4)), ("upwind2", dict(N=10))])
@pytest.mark.parametrize("noise,delay", [(0.0, 0.3), (0.02, 0.0)])
def test_sampled_pi_loop_is_the_loop_written_out_by_hand(method, params, noise, delay):
    plant, x0, sp = _pi_plant(method, params)
    dig = Digital(Ts=0.5, Fmin=0.0019, Fmax=0.00205, delay=delay, noise=noise, seed=4)
    inputs = Inputs(F=Constant(F0), inlet=(Constant(SIN),))
    res = simulate_closed_loop(plant, Sensor(plant, plant.scheme.z), PIController(F0, KP, TI), inputs, sp, x0, 11.8,
                               0.25, dig, rtol=1e-10, atol=1e-12)
    S, F, Fk = _sampled_by_hand(plant, x0, sp, dig, 11.8, res.t)
    np.testing.assert_allclose(res.t, np.append(np.arange(48) * 0.25, 11.8))
    np.testing.assert_allclose(res.S_out, S, atol=1e-8)
    np.testing.assert_allclose(res.F, F, rtol=1e-9)
    assert res.info["samples"] == Fk.size == 24
    assert res.info["samples_at_bound"] == np.sum((Fk <= dig.Fmin) | (Fk >= dig.Fmax)) > 0
    assert res.info["nfev"] > 0 and res.info["wall_time"] >= 0


@pytest.mark.parametrize("method,params,fused", [("collocation", dict(p=4), True), ("collocation", dict(p=4), False),
                                                 ("upwind2", dict(N=10), False)])
def test_continuous_pi_loop_is_the_joint_ode_written_out_by_hand(method, params, fused):
    # unbounded (a smooth right-hand side): plant and integral as one ODE, restarted at the step of S* (1.3 h)
    plant, x0, sp = _pi_plant(method, params)
    n, iy = plant.n, plant.outlet_index()

    def joint(t, v):
        F, dI = _pi(sp(t) - v[iy], v[n], 0.0, np.inf)
        return np.append(plant.rhs(t, v[:n], F, [SIN]), dI)

    t_out = np.arange(0.0, 6.01, 0.5)
    kw = dict(method="DOP853", rtol=1e-11, atol=1e-12, dense_output=True)
    first = solve_ivp(joint, (0.0, 1.3), np.append(x0, 0.0), **kw)
    second = solve_ivp(joint, (1.3, 6.0), first.y[:, -1], **kw)
    want = np.array([first.sol(t) if t <= 1.3 else second.sol(t) for t in t_out])
    res = simulate_closed_loop(plant, Sensor(plant, plant.scheme.z), PIController(F0, KP, TI),
                               Inputs(F=Constant(F0), inlet=(Constant(SIN),)), sp, x0, 6.0, 0.5, rtol=1e-10,
                               atol=1e-12, fused=fused)
    np.testing.assert_allclose(res.t, t_out)
    np.testing.assert_allclose(res.S_out, want[:, iy], atol=1e-7)
    np.testing.assert_allclose(res.info["controller_states"][:, 0], want[:, n], atol=1e-7)
    np.testing.assert_allclose(res.F, [_pi(sp(t) - w[iy], w[n], 0.0, np.inf)[0] for t, w in zip(t_out, want)],
                               rtol=1e-8)
    assert res.info["samples"] == res.info["samples_at_bound"] == 0 and res.info["nfev"] > 0


class _FailingPI(PIController):
    """The PI law, undefined from 3.2 h on (as a law that divides by a vanishing estimate)."""

    def law(self, t, xc, m, r):
        if np.max(t) >= 3.2:
            raise SimulationError("the law is undefined")
        return super().law(t, xc, m, r)


def test_a_failed_sample_truncates_the_sampled_loop_before_its_output():
    # the sample at 3.5 h fails: the rows kept are those held by the samples taken (t < 3.5 h), equal to the loop
    # written out by hand; the message is kept
    plant, x0, sp = _pi_plant("collocation", dict(p=4))
    dig = Digital(Ts=0.5, Fmin=0.0019, Fmax=0.00205)
    res = simulate_closed_loop(plant, Sensor(plant, plant.scheme.z), _FailingPI(F0, KP, TI),
                               Inputs(F=Constant(F0), inlet=(Constant(SIN),)), sp, x0, 6.0, 0.25, dig, rtol=1e-10,
                               atol=1e-12, on_failure="truncate")
    np.testing.assert_allclose(res.t, np.arange(14) * 0.25)
    S, F, _ = _sampled_by_hand(plant, x0, sp, dig, 6.0, res.t)
    np.testing.assert_allclose(res.S_out, S, atol=1e-8)
    np.testing.assert_allclose(res.F, F, rtol=1e-9)
    assert "undefined" in res.info["failure"]
    with pytest.raises(SimulationError):
        simulate_closed_loop(plant, Sensor(plant, plant.scheme.z), _FailingPI(F0, KP, TI),
                             Inputs(F=Constant(F0), inlet=(Constant(SIN),)), sp, x0, 6.0, 0.25, dig)


def test_the_profile_at_the_inlet_is_the_feed_in_plug_flow_and_danckwerts_value_with_dispersion():
    # plug flow: xi2(0) = xi2_in (SPEC); with Dax > 0 the value u0 inside the bed at 0+ obeys Danckwerts'
    # v (u0 - u_in) = Dax u'(0), u' the derivative of the polynomial through (0, u0) and the state nodes, taken
    # here with differentiation_matrix on those nodes
    sc = Collocation(p=5, alpha=1.0, beta=1.0)
    values = np.random.default_rng(2).uniform(1.0, 3.0, (1, 6))
    plug = DiscreteSystem(Digester().network(), sc)
    for F in (None, 0.02):
        assert plug.profile(values, np.array([4.0]), np.array([0.0]), F=F)[0, 0] == pytest.approx(4.0, abs=1e-12)
    net = dataclasses.replace(Digester().network(), Dax=0.05)
    sy = DiscreteSystem(net, sc)
    F = 0.02
    u0 = sy.profile(values, np.array([4.0]), np.array([0.0]), F=F)[0, 0]
    slope = differentiation_matrix(sc.nodes)[0] @ np.concatenate([[u0], values[0]])
    assert (F / net.A) * (u0 - 4.0) == pytest.approx(net.Dax * slope, rel=1e-10)
    assert abs(u0 - 4.0) > 1e-3  # a jump there is


def test_the_loop_reports_the_integrators_evaluations_it_made():
    # a sampled loop on a dense plant runs DOP853 segment by segment: its nfev is every call of the plant's
    # rhs (counted here), no Jacobian, no LU
    base, x0, sp = _pi_plant("collocation", dict(p=4))
    plant = CountingSystem(base.network, base.scheme)
    CountingSystem.reset()
    res = simulate_closed_loop(plant, Sensor(plant, plant.scheme.z), PIController(F0, KP, TI),
                               Inputs(F=Constant(F0), inlet=(Constant(SIN),)), sp, x0, 3.0, 0.5, Digital(Ts=0.5))
    assert res.info["nfev"] == CountingSystem.calls > 0
    assert res.info["njev"] == res.info["nlu"] == 0


def test_profiles_of_several_times_at_once_are_the_profiles_of_each():
    # values (nt, n2, M), feeds (nt, n2) and flows (nt,): each time's slice is its own Danckwerts profile, and
    # a polynomial of the interpolant's degree is reproduced exactly along the bed in plug flow
    sc = Collocation(p=4, alpha=0.0, beta=4.0)
    net = dataclasses.replace(Digester().network(), Dax=0.03)
    sy = DiscreteSystem(net, sc)
    rng = np.random.default_rng(5)
    values, feeds, flows = rng.uniform(1.0, 3.0, (3, 1, 5)), rng.uniform(3.0, 5.0, (3, 1)), np.array([0.01, 0.02, 0.04])
    z = np.linspace(0.0, 1.0, 4)
    both = sy.profile(values, feeds, z, F=flows)
    assert both.shape == (3, 1, 4)
    for k in range(3):
        np.testing.assert_allclose(both[k], sy.profile(values[k], feeds[k], z, F=flows[k]), rtol=1e-13)
        u0 = both[k, 0, 0]
        slope = differentiation_matrix(sc.nodes)[0] @ np.concatenate([[u0], values[k, 0]])
        assert (flows[k] / net.A) * (u0 - feeds[k, 0]) == pytest.approx(net.Dax * slope, rel=1e-10)
    plug = DiscreteSystem(Digester().network(), sc)
    f = lambda v: 1.0 + v - 2 * v**3 + v**5  # noqa: E731  (degree 5 = p + 1)
    got = plug.profile(np.stack([f(sc.z)[None], 2 * f(sc.z)[None]]), np.array([[1.0], [2.0]]), z)
    np.testing.assert_allclose(got, np.stack([f(z)[None], 2 * f(z)[None]]), atol=1e-12)


@pytest.mark.parametrize("method", ["upwind1", "upwind2"])
def test_finite_difference_profiles_reproduce_a_linear_field_between_the_nodes(method):
    # the sparse interpolant of the grid is piecewise linear: a + b z at the nodes (and a at the inlet) is
    # a + b z everywhere, for one field or a stack of them
    sy = DiscreteSystem(Digester().network(), make_scheme(method, 1.0, N=7))
    z = np.array([0.0, 0.05, 0.33, 0.5, 0.91, 1.0])
    a, b = np.array([[2.0], [1.0], [-3.0]]), np.array([[0.5], [-1.5], [4.0]])
    values = (a + b * sy.scheme.z)[:, None, :]  # (3, 1, M)
    got = sy.profile(values, a, z)
    assert got.shape == (3, 1, z.size)
    np.testing.assert_allclose(got[:, 0, :], a + b * z, atol=1e-12)


def test_discrete_steady_state_of_a_rich_feed_is_a_root():
    # S_in = 50 g/l: every state exceeds 1 g/l (S >= 50 e^-3 = 2.5, X = 15 S), so the step test's scale 1 + |x|
    # (not 1 - |x|) is what stops Newton, from a start off the root's direction (the rhs is homogeneous in the
    # states but for the feed: from a multiple of the root one Newton step lands on it); the root solves rhs = 0
    # to round-off and has the paper's ratio X = 15 S at the nodes
    sy = DiscreteSystem(Digester().network(), Collocation(p=6, alpha=0.0, beta=4.0))
    xi1, xi2 = exact_steady_state(sy.network, 0.002, np.array([50.0]), sy.scheme.z)
    start = sy.pack(xi1, xi2) * np.random.default_rng(1).uniform(0.8, 1.2, sy.n)  # not along the root: several steps
    x = discrete_steady_state(sy, 0.002, [50.0], x0=start)
    assert np.max(np.abs(sy.rhs(0.0, x, 0.002, [50.0]))) < 1e-9
    X, S = sy.unpack(x)
    assert np.min(x) > 1.0
    np.testing.assert_allclose(X, 15.0 * S, rtol=1e-10)


def test_discrete_steady_state_on_a_fine_grid_stops_on_the_step_not_the_residual():
    # 400 states: the residual's round-off floor (~1e-13) lies above the 1e-14 residual test, so Newton must stop
    # on its step; the root has the paper's ratio X = 15 S node by node
    sy = DiscreteSystem(Digester().network(), make_scheme("upwind2", 1.0, N=200))
    x = discrete_steady_state(sy, 0.002, [5.0])
    X, S = sy.unpack(x)
    np.testing.assert_allclose(X, 15.0 * S, rtol=1e-10)
    assert np.max(np.abs(sy.rhs(0.0, x, 0.002, [5.0]))) < 1e-11
