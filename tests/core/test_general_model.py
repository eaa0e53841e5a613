"""The general reaction network, end to end, with the second preset (two biomasses, two substrates)."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from fbr_core import (
    Collocation,
    Constant,
    DiscreteSystem,
    FiniteDifferences,
    Inputs,
    Step,
    TwoStepDigester,
    discrete_steady_state,
    exact_steady_state,
    simulate,
    spectrum,
)

F = 0.002
XIN = [5.0, 0.1]


@pytest.fixture(scope="module")
def net():
    return TwoStepDigester().network()


def test_shapes_of_the_network(net):
    assert (net.n1, net.n2, net.m) == (2, 2, 4)


def test_exact_steady_profile_satisfies_both_balances(net):
    z = np.linspace(0, 1, 401)
    xi1, xi2 = exact_steady_state(net, F, XIN, z)
    r = net.rates(xi1, xi2)
    assert np.max(np.abs(net.K1 @ r)) < 1e-9  # biomass at rest everywhere
    # transport balance: v dxi2/dz = K2 phi, checked with a spectral derivative of a fine interpolant
    v = F / net.A
    dz = np.gradient(xi2, z, axis=1, edge_order=2)
    assert_allclose(v * dz[:, 2:-2], (net.K2 @ r)[:, 2:-2], atol=1e-4)
    assert xi2[0, -1] < xi2[0, 0]  # S1 consumed
    assert xi2[1].max() > XIN[1]  # S2 produced by step 1


@pytest.mark.parametrize("scheme", [Collocation(p=6, alpha=1, beta=1), FiniteDifferences("upwind2", N=200)])
def test_discrete_steady_state_close_to_exact(net, scheme):
    sys_ = DiscreteSystem(net, scheme)
    x = discrete_steady_state(sys_, F, XIN)
    xi1, xi2 = sys_.unpack(x)
    e1, e2 = exact_steady_state(net, F, XIN, scheme.z)
    assert_allclose(xi2, e2, rtol=1e-2, atol=1e-4)  # S2 is steepest near the inlet: worst 0.6 %
    assert_allclose(xi1, e1, rtol=1e-2, atol=1e-3)
    assert spectrum(sys_, F, XIN, x=x).stable


def test_step_response_settles_at_new_discrete_steady_state(net):
    sys_ = DiscreteSystem(net, Collocation(p=6, alpha=1, beta=1))
    x0 = discrete_steady_state(sys_, F, XIN)
    inputs = Inputs(F=Constant(F), inlet=(Step(5.0, 6.0, 5.0), Constant(XIN[1])))
    res = simulate(sys_, inputs, x0, 400.0, 1.0)
    assert res.is_finite() and np.all(res.xi2 > -1e-9)
    x_new = discrete_steady_state(sys_, F, [6.0, XIN[1]])
    assert_allclose(res.xi2[-1].ravel(), sys_.unpack(x_new)[1].ravel(), rtol=5e-3)
    assert res.columns()["S2_out"].shape == res.t.shape


def test_jacobian_matches_finite_differences(net):
    for scheme in (Collocation(p=3, alpha=0, beta=4), FiniteDifferences("upwind2", N=12)):
        sys_ = DiscreteSystem(net, scheme)
        x = discrete_steady_state(sys_, F, XIN) * 1.03
        J = sys_.jacobian(x, F)
        J = J.toarray() if hasattr(J, "toarray") else J
        Jn = np.empty_like(J)
        for k in range(sys_.n):
            h = 1e-6 * max(1.0, abs(x[k]))
            e = np.zeros_like(x)
            e[k] = h
            Jn[:, k] = (sys_.rhs(0, x + e, F, XIN) - sys_.rhs(0, x - e, F, XIN)) / (2 * h)
        assert_allclose(J, Jn, atol=1e-5 * np.abs(Jn).max())
