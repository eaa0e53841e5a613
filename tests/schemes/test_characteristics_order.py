"""The characteristics reference's order where reaction and transport do not commute, against a closed form.

Problem: a fixed component X(z) = exp(z) (K1 = 0, so it keeps its profile) and a flowing one consumed
at the rate ``k X(z) S^2``::

    S_t + v S_z = -k X(z) S^2,   S(t, 0) = g(t) = 1 + 0.5 sin(2 pi t / T).

The rate depends on z, so a shift by one cell and a reaction step do not commute: the Strang splitting
(react dt/2, shift, react dt/2) integrates X along a characteristic by the trapezoidal rule (order 2), a
Lie splitting (react dt, shift) by a rectangle rule (order 1).  (With X linear in z the trapezoidal
rule would be exact and the RK4 steps would show order 4: X must be curved.)  Along the characteristic that entered
at time s = t - z/v::

    1/S(t, z) = 1/g(s) + (k / v) int_0^z X = 1/g(s) + (k / v) (e^z - 1).
"""

import numpy as np
import pytest

from fbr_core.inputs import Constant, Inputs
from fbr_core.model.network import ReactionNetwork
from fbr_core.solvers.characteristics import characteristics_simulate

V, KR, T_PERIOD, A, H, T_END = 0.1, 0.15, 10.0, 0.02, 1.0, 25.0


class Sine:
    breakpoints = ()

    def __call__(self, t):
        return 1.0 + 0.5 * np.sin(2 * np.pi * np.asarray(t) / T_PERIOD)


def exact(t, z):
    return 1.0 / (1.0 / Sine()(t - z / V) + KR / V * np.expm1(z))


def network():
    return ReactionNetwork(fixed=("X",), flowing=("S",), K1=[[0.0]], K2=[[-1.0]],
                           rates=lambda x1, x2: KR * x1[:1] * x2[:1] ** 2, A=A, H=H, name="z-dependent")


def outlet_error(N):
    z = np.linspace(0.0, H, N + 1)
    res = characteristics_simulate(network(), Inputs(F=Constant(V * A), inlet=(Sine(),)),
                                   np.exp(z)[None], exact(0.0, z)[None], T_END, 0.5, N=N)
    return np.max(np.abs(res.S_out - exact(res.t, H)))


def test_reaction_and_transport_do_not_commute_here():
    # the splitting error is visible: a coarse run is off by far more than round-off
    assert outlet_error(20) > 1e-5


def test_observed_order_two_against_the_closed_form():
    err = np.array([outlet_error(N) for N in (20, 40, 80, 160, 320)])
    rates = np.log2(err[:-1] / err[1:])
    np.testing.assert_allclose(rates, 2.0, atol=0.1, err_msg=f"errors {err}")


def test_fixed_profile_is_kept_and_the_outlet_is_the_last_cell():
    N = 40
    z = np.linspace(0.0, H, N + 1)
    res = characteristics_simulate(network(), Inputs(F=Constant(V * A), inlet=(Sine(),)),
                                   np.exp(z)[None], exact(0.0, z)[None], 5.0, 0.5, N=N)
    assert res.info["dt"] == pytest.approx(H / N / V)
    np.testing.assert_array_equal(res.xi1[-1, 0], np.exp(z[1:]))
    np.testing.assert_allclose(res.S_out[0], exact(0.0, H), rtol=1e-15)


def test_reaction_steps_are_fourth_order_where_transport_is_exact():
    # X' = a X in the bed and S' = -b S in the fluid from the steady S = exp(-b z / v) with a constant inlet:
    # the shift is exact, so only the RK4 half steps err, at order 4 in dt (X after 10 h, S at the outlet)
    a, b = 0.3, 0.3
    net = ReactionNetwork(fixed=("X",), flowing=("S",), K1=[[1.0, 0.0]], K2=[[0.0, -1.0]],
                          rates=lambda x1, x2: np.vstack([a * x1[:1], b * x2[:1]]), A=A, H=H, name="decays")
    errX, errS = [], []
    for N in (10, 20, 40, 80):
        z = np.linspace(0.0, H, N + 1)
        res = characteristics_simulate(net, Inputs(F=Constant(V * A), inlet=(Constant(1.0),)),
                                       np.ones((1, N + 1)), np.exp(-b * z / V)[None], 10.0, 1.0, N=N)
        errX.append(np.max(np.abs(res.xi1[-1, 0] - np.exp(a * 10.0))))
        errS.append(np.max(np.abs(res.S_out - np.exp(-b * H / V))))
    for err in (errX, errS):
        rates = np.log2(np.array(err[:-1]) / np.array(err[1:]))
        np.testing.assert_allclose(rates, 4.0, atol=0.1, err_msg=f"errors {err}")


def test_a_flow_of_zero_is_refused():
    with pytest.raises(ValueError, match="F must be > 0"):
        characteristics_simulate(network(), Inputs(F=Constant(0.0), inlet=(Sine(),)), np.ones((1, 11)),
                                 np.ones((1, 11)), 1.0, 0.5, N=10)
