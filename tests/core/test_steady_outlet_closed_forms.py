"""The discrete steady outlet of the digester against closed forms of each scheme.

At rest mu(S, X) = kd node by node, so X = r S (r = (mumax - kd)/(kd Kc) = 15) and the substrate obeys the
linear ``v S' = -k1 kd r S``, i.e. ``S' = -lam S`` with ``lam H = 3`` for the paper's values.  A
discretisation turns this into a one-step (collocation) or multistep (upwind) method in z:

* collocation on the state nodes c (p interior and the outlet) is the collocation Runge-Kutta method with
  those stages, so ``S_out / Sin = R(-3)``, ``R(w) = 1 + w b^T (I - w A)^{-1} 1`` with the Butcher
  coefficients ``A_ij = int_0^{c_i} l_j``, ``b_j = int_0^1 l_j`` of the Lagrange basis l_j on c;
* upwind1 is implicit Euler: ``(1 + 3/N)^-N``;
* upwind2 is BDF2 started by one implicit Euler step.

The bench's steady biases (1.21e-2 for (0, 4), -3.98e-4 for (0, 0) at p = 4) follow.  The discrete steady
state itself comes from the damped Newton iteration on the full nonlinear model.
"""

import numpy as np
import pytest
from numpy.polynomial import polynomial as P

from fbr_core.analysis.steady import discrete_steady_state
from fbr_core.model.presets import Digester
from fbr_core.spatial.collocation import Collocation
from fbr_core.spatial.finite_differences import FiniteDifferences
from fbr_core.system import DiscreteSystem

D = Digester()
F0, SIN = 0.002, 5.0
LAM_H = D.k1 * D.kd * D.biomass_to_substrate * D.H * D.A / F0  # 3


def steady_outlet_ratio(scheme):
    system = DiscreteSystem(D.network(), scheme)
    x = discrete_steady_state(system, F0, [SIN])
    return x[system.outlet_index()] / SIN


def collocation_stability_function(c, w):
    s = c.size
    A, b = np.empty((s, s)), np.empty(s)
    for j in range(s):
        lj = P.polyfromroots(np.delete(c, j))
        lj = lj / P.polyval(c[j], lj)
        Lj = P.polyint(lj)
        A[:, j] = P.polyval(c, Lj) - P.polyval(0.0, Lj)
        b[j] = P.polyval(1.0, Lj) - P.polyval(0.0, Lj)
    return 1.0 + w * b @ np.linalg.solve(np.eye(s) - w * A, np.ones(s))


def test_the_decay_constant_is_three():
    assert LAM_H == pytest.approx(3.0, rel=1e-14)


@pytest.mark.parametrize("alpha,beta,p,bias", [(0.0, 4.0, 4, 1.21e-2), (0.0, 0.0, 4, -3.98e-4), (1.0, 1.0, 6, None),
                                               (2.0, 2.0, 3, None)])
def test_collocation_outlet_is_the_rk_stability_function(alpha, beta, p, bias):
    scheme = Collocation(p=p, alpha=alpha, beta=beta)
    R = collocation_stability_function(np.asarray(scheme.z) / scheme.H, -LAM_H)
    assert steady_outlet_ratio(scheme) == pytest.approx(R, rel=1e-10)
    if bias is not None:
        assert R / np.exp(-LAM_H) - 1.0 == pytest.approx(bias, rel=1e-2)


@pytest.mark.parametrize("N", [5, 25, 200])
def test_upwind1_outlet_is_implicit_euler(N):
    assert steady_outlet_ratio(FiniteDifferences("upwind1", N=N)) == pytest.approx((1 + LAM_H / N) ** -N, rel=1e-10)


@pytest.mark.parametrize("N", [5, 25, 200])
def test_upwind2_outlet_is_bdf2_started_by_implicit_euler(N):
    q = LAM_H / N
    u = [1.0, 1.0 / (1.0 + q)]
    for _ in range(N - 1):
        u.append((4 * u[-1] - u[-2]) / (3 + 2 * q))
    assert steady_outlet_ratio(FiniteDifferences("upwind2", N=N)) == pytest.approx(u[-1], rel=1e-10)
