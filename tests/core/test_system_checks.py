"""The discretised system against independent values: the balance written out by hand, Jacobians and the banded
form against central differences, the flow derivative against differences in F, the operator pattern against
numpy's nonzeros, Danckwerts' condition at the inlet with the derivative of the interpolant, exact profiles of
polynomials and lines.
"""

import dataclasses
from functools import cached_property
import numpy as np
import pytest
import scipy.sparse as sp

from fbr_core.model.presets import Digester, TwoStepDigester
from fbr_core.spatial.base import make_scheme
from fbr_core.spatial.collocation import Collocation, differentiation_matrix
from fbr_core.system import DiscreteSystem, LinearTerm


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


def test_the_profile_at_the_inlet_is_the_feed_in_plug_flow_and_danckwerts_value_with_dispersion():
    # plug flow: xi2(0) = xi2_in (the feed enters unchanged); with Dax > 0 the value u0 inside the bed at 0+ obeys Danckwerts'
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
