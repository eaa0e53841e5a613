"""Observed convergence orders: upwind1 ~ 1, upwind2 ~ 2, characteristics reference ~ 2.

Manufactured problem: advection with first-order decay, u_t + v u_z = -k u, inlet
g(t) = 1 + 0.5 sin(2 pi t / T). Exact: u(t, z) = g(t - z/v) exp(-k z / v) for t > z/v,
started from the exact solution on the bed.
"""

import numpy as np
import pytest

from fbr_core.errors import SimulationError
from fbr_core.inputs import Constant, Inputs
from fbr_core.model.network import ReactionNetwork
from fbr_core.solvers.characteristics import characteristics_simulate
from fbr_core.solvers.open_loop import simulate
from fbr_core.spatial.finite_differences import FiniteDifferences
from fbr_core.system import DiscreteSystem

V, K, T_PERIOD, A, H = 0.1, 0.2, 10.0, 0.02, 1.0


def g(t):
    return 1.0 + 0.5 * np.sin(2 * np.pi * np.asarray(t) / T_PERIOD)


class Sine:
    breakpoints = ()

    def __call__(self, t):
        return g(t)


def exact(t, z):
    return g(t - z / V) * np.exp(-K * z / V)


def decay_network():
    # one dummy fixed component (held constant: K1 = 0) and one decaying flowing component
    return ReactionNetwork(fixed=("X",), flowing=("S",), K1=[[0.0]], K2=[[-1.0]],
                           rates=lambda x1, x2: K * x2[:1], A=A, H=H, name="decay")


INPUTS = Inputs(F=Constant(V * A), inlet=(Sine(),))
T_END = 25.0


def fd_outlet_error(scheme, N):
    sys_ = DiscreteSystem(decay_network(), FiniteDifferences(scheme, N=N, H=H))
    z = sys_.scheme.z
    x0 = sys_.pack(np.ones((1, N)), exact(0.0, z)[None])
    res = simulate(sys_, INPUTS, x0, T_END, 0.1, rtol=1e-10, atol=1e-12)
    return np.max(np.abs(res.S_out - exact(res.t, H)))


class TestUpwind1:
    order = 1.0
    scheme = "upwind1"
    grids = (100, 200, 400, 800)

    def test_observed_order(self):
        err = np.array([fd_outlet_error(self.scheme, N) for N in self.grids])
        rates = np.log2(err[:-1] / err[1:])
        assert np.all(rates > self.order - 0.15), rates
        assert np.all(rates < self.order + 0.5), rates


class TestUpwind2(TestUpwind1):
    order = 2.0
    scheme = "upwind2"


def test_upwind2_more_accurate_than_upwind1_at_same_N():
    assert fd_outlet_error("upwind2", 100) < 0.2 * fd_outlet_error("upwind1", 100)


class TestCharacteristics:
    order = 2.0

    def outlet_error(self, N):
        net = decay_network()
        zg = np.linspace(0, H, N + 1)
        res = characteristics_simulate(net, INPUTS, np.ones((1, N + 1)), exact(0.0, zg)[None], T_END, 0.1, N=N)
        return np.max(np.abs(res.S_out - exact(res.t, H)))

    def test_observed_order_on_exact_solution(self):
        err = np.array([self.outlet_error(N) for N in (20, 40, 80, 160)])
        rates = np.log2(err[:-1] / err[1:])
        assert np.all(rates > self.order - 0.15), (err, rates)

    def test_observed_order_on_digester_ramp(self):
        """Self-convergence on the paper's nonlinear model with a smooth Sin ramp (5 -> 6 over 5 h)."""
        from fbr_core.inputs import Ramp
        from fbr_core.model.presets import Digester

        d = Digester()
        net = d.network()
        inputs = Inputs(F=Constant(0.002), inlet=(Ramp(5.0, 6.0, 5.0, 10.0),))
        out = {}
        for N in (50, 100, 200, 400):
            zg = np.linspace(0, 1, N + 1)
            X, S = d.exact_steady_state(zg, 0.002, 5.0)
            out[N] = characteristics_simulate(net, inputs, X[None], S[None], 30.0, 0.1, N=N).S_out
        d1 = np.max(np.abs(out[50] - out[100]))
        d2 = np.max(np.abs(out[100] - out[200]))
        d3 = np.max(np.abs(out[200] - out[400]))
        rates = np.log2([d1 / d2, d2 / d3])
        assert np.all(rates > 1.85), rates


def test_characteristics_refuses_varying_flow():
    from fbr_core.inputs import Step

    net = decay_network()
    inputs = Inputs(F=Step(0.002, 0.003, 1.0), inlet=(Constant(1.0),))
    with pytest.raises(ValueError, match="constant flow"):
        characteristics_simulate(net, inputs, np.ones((1, 11)), np.ones((1, 11)), 1.0, 0.1, N=10)


def test_characteristics_reports_a_solution_that_blows_up():
    # biomass growing at 1000 1/h overflows within a few steps (dt = 0.5 h): one SimulationError naming the solver
    net = ReactionNetwork(fixed=("X",), flowing=("S",), K1=[[1.0]], K2=[[0.0]],
                          rates=lambda xi1, xi2: 1000.0 * xi1[:1])
    N = 20
    with np.errstate(over="ignore", invalid="ignore"):
        with pytest.raises(SimulationError, match=r"characteristics N=20: the solution became non-finite"):
            characteristics_simulate(net, INPUTS, np.ones((1, N + 1)), np.ones((1, N + 1)), T_END, 0.1, N=N)
