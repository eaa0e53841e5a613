"""The stability verdict on the margin: a spectrum whose largest real part is known in closed form."""

import numpy as np
import pytest

from fbr_core.analysis.stability import STABILITY_MARGIN, spectrum
from fbr_core.model.network import ReactionNetwork
from fbr_core.spatial.finite_differences import FiniteDifferences
from fbr_core.system import DiscreteSystem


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
