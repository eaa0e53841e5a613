"""The characteristics solver's steps: the number of Courant-1 steps ``t_end F / (dz A)``, an output time just
past a step, the wall time against the caller's clock, a run withdrawn before its first step, and the fixed
component at the inlet node on a linear problem with a closed-form solution and a growing feed.
"""

import time
import numpy as np
import pytest

from fbr_core.cancel import CancelToken, cancellable
from fbr_core.errors import Cancelled
from fbr_core.inputs import Constant, Inputs
from fbr_core.model.network import ReactionNetwork
from fbr_core.solvers.characteristics import characteristics_simulate


# --- characteristics ---
def _decay_network(A=1.0, H=1.0):
    """Fixed X (K1 = 0) and a flowing S consumed at k X S."""
    return ReactionNetwork(fixed=("X",), flowing=("S",), K1=[[0.0]], K2=[[-1.0]],
                           rates=lambda x1, x2: 0.1 * x1[:1] * x2[:1], A=A, H=H, name="decay")


def _decay_run(N, F, t_end, dt_out, A=1.0):
    net = _decay_network(A=A)
    ones = np.ones((1, N + 1))
    return characteristics_simulate(net, Inputs(F=Constant(F), inlet=(Constant(1.0),)), ones, ones, t_end, dt_out,
                                    N=N)


@pytest.mark.parametrize("N,F,A,t_end,steps", [
    (128, 0.125, 1.0, 1.0, 16),  # dt = (1/128) / (1/8) = 1/16 h exactly
    (100, 0.002, 0.02, 25.0, 250),  # dt = 0.1 h, t_end / dt = 250.00000000000003 in floating point
])
def test_step_count_is_the_closed_form(N, F, A, t_end, steps):
    # Courant 1: dt = dz A / F, and the run takes the fewest steps reaching t_end (to round-off)
    assert _decay_run(N, F, t_end, t_end / 4, A=A).info["steps"] == steps


@pytest.mark.parametrize("N,F,k,frac,steps", [
    (128, 0.125, 16, 1.05e-9, 17),  # dt = (1/128) / (1/8) = 1/16 h; t_end = (16 + 1.05e-9) dt: a 17th step
    (16, 1.0 / 256, 4, 5e-10, 4),  # dt = (1/16) / (1/256) = 16 h; t_end = (4 + 5e-10) dt: within step 4's slack
])
def test_an_end_just_past_a_step_is_still_written(N, F, k, frac, steps):
    # the step count (ceil(t_end / dt - 1e-9)) and the output test (t <= t_step + 1e-9 dt) share one slack:
    # every output is written, within frac of a step of its time, so it equals the run ending on the step
    dt = 1.0 / N / F
    late = _decay_run(N, F, (k + frac) * dt, (k + frac) * dt)  # one output, at the end: nothing pending before
    exact = _decay_run(N, F, k * dt, k * dt)
    assert late.info["steps"] == steps and late.t.size == exact.t.size
    np.testing.assert_allclose(late.S_out, exact.S_out, rtol=1e-8)


def test_wall_time_is_within_the_callers_clock():
    start = time.perf_counter()
    res = _decay_run(64, 0.125, 2.0, 0.5)
    elapsed = time.perf_counter() - start
    assert 0.0 <= res.info["wall_time"] <= elapsed


def test_a_run_withdrawn_before_it_starts_takes_no_step():
    token = CancelToken()
    token.cancel()
    with cancellable(token), pytest.raises(Cancelled):
        _decay_run(16, 1.0, 1.0 / 16, 1.0 / 16)  # one step (dt = dz A / F = 1/16 h)


# linear growth on the substrate and consumption by the fixed component, fed exp(lam t):
#   X_t = a S,  S_t + v S_z = -b X  has the solution S = exp(lam t - kap z), X = (a / lam) S,
#   kap = (lam + a b / lam) / v
# the fixed component at the inlet node z = 0 grows with the feed: a step that reacts it with an old feed
# value is second order too, but 85 times less accurate (measured 6.1e-3 against 7.1e-5 at N = 100)
LA, LB, LAM, V, AREA = 0.2, 0.1, 0.2, 0.1, 0.02
KAP = (LAM + LA * LB / LAM) / V


def _growing(t, z):
    return np.exp(LAM * np.asarray(t) - KAP * np.asarray(z))


class _Feed:
    breakpoints = ()

    def __call__(self, t):
        return _growing(t, 0.0)


def _linear_outlet_error(N):
    net = ReactionNetwork(fixed=("X",), flowing=("S",), K1=[[LA, 0.0]], K2=[[0.0, -LB]],
                          rates=lambda x1, x2: np.concatenate([x2[:1], x1[:1]]), A=AREA, H=1.0, name="linear")
    z = np.linspace(0.0, 1.0, N + 1)
    res = characteristics_simulate(net, Inputs(F=Constant(V * AREA), inlet=(_Feed(),)),
                                   (LA / LAM * _growing(0.0, z))[None], _growing(0.0, z)[None], 20.0, 0.5, N=N)
    exact = _growing(res.t, 1.0)
    return np.max(np.abs(res.S_out - exact) / exact)


def test_inlet_node_reacts_with_the_current_feed():
    e50, e100 = _linear_outlet_error(50), _linear_outlet_error(100)
    assert np.log2(e50 / e100) == pytest.approx(2.0, abs=0.05)  # measured 2.00
    assert e100 < 1e-4  # measured 7.1e-5
