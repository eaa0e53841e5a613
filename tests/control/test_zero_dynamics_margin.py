"""Zero dynamics on the stability boundary: zeros exactly on the imaginary axis, and an eigenvalue exactly on the
stability margin, against closed forms and the transmission zeros of the pencil (QZ).
"""

import numpy as np
import pytest

from fbr_core.analysis.stability import STABILITY_MARGIN
from fbr_core.analysis.zero_dynamics import zero_dynamics
from fbr_core.model.network import ReactionNetwork
from fbr_core.spatial.finite_differences import FiniteDifferences
from fbr_core.system import DiscreteSystem
from tests.helpers import transmission_zeros


# --- zero dynamics on the stability boundary ---
F0, SIN = 0.002, 5.0


def test_zeros_on_the_imaginary_axis_are_not_minimum_phase():
    # an inert bed (K1 = 0): the fixed component neither grows nor decays, so the zero dynamics hold
    # eigenvalues exactly 0; the transmission zeros of (A, B, C) (pencil, QZ) say the same, and a zero with
    # Re = 0 is not in the open left half-plane: not minimum phase
    net = ReactionNetwork(fixed=("X",), flowing=("S",), K1=[[0.0]], K2=[[-1.0]],
                          rates=lambda x1, x2: 0.5 * x1[:1] * x2[:1], A=0.02, H=1.0, name="inert bed")
    system = DiscreteSystem(net, FiniteDifferences("upwind1", N=8))
    x = system.pack(np.ones((1, 8)), np.linspace(4.0, 2.0, 8)[None])
    zeros = transmission_zeros(system, x, F0, [SIN])
    assert np.sum(np.abs(zeros) < 1e-12) == 8 and np.max(zeros.real) == pytest.approx(0.0, abs=1e-12)
    zd = zero_dynamics(system, F0, [SIN], x=x)
    assert zd.max_real == pytest.approx(0.0, abs=1e-12) and not zd.minimum_phase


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
