"""Steady states: exact profile X = 15 S, S = Sin exp(-3z); discrete steady states; the paper's initial table."""

import dataclasses

import numpy as np
import pytest
from numpy.testing import assert_allclose

from fbr_core import Collocation, Digester, DiscreteSystem, FiniteDifferences
from fbr_core.analysis.steady import discrete_steady_state, exact_steady_state

F, SIN = 0.002, 5.0

# Dochain et al. (1992) §5: initial conditions X1..X5 (g VSS/l), S1..S5 (g COD/l) at the nodes
PAPER_X = [29.4026, 13.2069, 6.5457, 4.1758, 3.734]
PAPER_S = [1.9602, 0.8805, 0.4364, 0.2784, 0.2489]


def test_paper_values_give_ratio_15_and_decay_3():
    d = Digester()
    assert d.biomass_to_substrate == pytest.approx(15.0)
    X, S = d.exact_steady_state([0.0, 1.0], F, SIN)
    assert_allclose(S, [5.0, 5.0 * np.exp(-3.0)], rtol=1e-14)
    assert_allclose(X, 15 * S, rtol=1e-14)


def test_general_z_integration_matches_closed_form():
    d = Digester()
    z = np.linspace(0, 1, 21)
    xi1, xi2 = exact_steady_state(d.network(), F, [SIN], z)
    assert_allclose(xi2[0], SIN * np.exp(-3 * z), rtol=1e-9)
    assert_allclose(xi1[0], 15 * SIN * np.exp(-3 * z), rtol=1e-9)


def test_general_z_integration_without_closed_form_biomass_root():
    """The Newton path for K1 phi = 0 (no fixed_steady given) finds the same living root."""
    d = Digester()
    net = dataclasses.replace(d.network(), fixed_steady=None, fixed_guess=lambda xi2: 10.0 * np.ones_like(xi2))
    z = np.linspace(0, 1, 11)
    xi1, xi2 = exact_steady_state(net, F, [SIN], z)
    assert_allclose(xi2[0], SIN * np.exp(-3 * z), rtol=1e-8)
    assert_allclose(xi1[0], 15 * xi2[0], rtol=1e-8)


def test_paper_initial_table_is_exact_profile_at_nodes():
    c = Collocation(p=4, alpha=0, beta=4)
    X, S = Digester().exact_steady_state(c.z, F, SIN)
    assert_allclose(X, PAPER_X, atol=0.6e-4 * 10)  # the paper prints 4-5 significant digits
    for got, printed in zip(np.r_[X, S], PAPER_X + PAPER_S):
        digits = len(repr(printed).split(".")[1])
        assert abs(got - printed) <= 10.0**-digits, (got, printed)


@pytest.mark.parametrize("scheme", [Collocation(p=4, alpha=0, beta=4), Collocation(p=8, alpha=1, beta=1),
                                    FiniteDifferences("upwind1", N=200), FiniteDifferences("upwind2", N=100)])
def test_discrete_steady_state_solves_rhs_and_is_near_exact(scheme):
    net = Digester().network()
    sys_ = DiscreteSystem(net, scheme)
    x = discrete_steady_state(sys_, F, [SIN])
    assert np.max(np.abs(sys_.rhs(0.0, x, F, [SIN]))) < 1e-10
    X, S = sys_.unpack(x)
    assert_allclose(X[0], 15 * S[0], rtol=1e-10)  # mu = kd exactly at every node
    S_exact = SIN * np.exp(-3 * scheme.z)
    # worst here is upwind1 N=200: S_N/Sin = (1 + 3 dz)^-N vs exp(-3), relative error ~ 9/(2N) = 2.25 %
    assert np.max(np.abs(S[0] - S_exact) / S_exact) < 0.025


def test_discrete_steady_state_converges_to_exact_with_p():
    net = Digester().network()
    errs = []
    for p in (2, 4, 6, 8):
        sys_ = DiscreteSystem(net, Collocation(p=p, alpha=1, beta=1))
        _, S = sys_.unpack(discrete_steady_state(sys_, F, [SIN]))
        errs.append(abs(S[0, -1] - SIN * np.exp(-3.0)))
    assert errs[0] > errs[1] > errs[2] > errs[3]
    assert errs[-1] < 1e-6


def test_discrete_steady_state_balances_substrate():
    """Inflow - outflow = consumption, with the scheme's own quadrature (upwind: exactly, by summation)."""
    d = Digester()
    sys_ = DiscreteSystem(d.network(), FiniteDifferences("upwind1", N=400))
    X, S = sys_.unpack(discrete_steady_state(sys_, F, [SIN]))
    # upwind1: v (S_i - S_{i-1}) / dz = -k1 kd X_i, summed: v (Sin - S_N) = k1 kd dz sum X_i
    v = F / d.A
    lhs = v * (SIN - S[0, -1])
    rhs = d.k1 * d.kd * sys_.scheme.dz * X[0].sum()
    assert lhs == pytest.approx(rhs, rel=1e-10)
