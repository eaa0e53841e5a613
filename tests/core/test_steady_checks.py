"""Discrete steady states against independent values: rhs = 0, the paper's X = 15 S, Newton's quadratic
convergence, the root from other starts, a rich feed and a fine grid.
"""

import numpy as np
import pytest

from fbr_core.analysis.steady import discrete_steady_state, exact_steady_state
from fbr_core.model.presets import Digester, TwoStepDigester
from fbr_core.spatial.base import make_scheme
from fbr_core.spatial.collocation import Collocation
from fbr_core.system import DiscreteSystem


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
