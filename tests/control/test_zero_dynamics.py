"""Zero dynamics against a second algorithm: the transmission zeros of (A, B, C).

With A = d rhs/dx and B = d rhs/dF (both by central differences of ``DiscreteSystem.rhs``, not by the
analytic Jacobian or the flow derivative the zero dynamics read) and C the outlet row, the zeros are the
finite generalized eigenvalues of the pencil ``[[A, B], [C, 0]] - s diag(I, 0)`` (scipy's QZ).  They must
equal the eigenvalues of the reduced matrix of :mod:`fbr_core.analysis.zero_dynamics`, and so decide the
minimum-phase verdicts of docs/explanation/findings.md.
"""

import numpy as np
import pytest

from fbr_core.analysis.steady import discrete_steady_state
from fbr_core.analysis.zero_dynamics import zero_dynamics
from fbr_core.model.presets import Digester
from fbr_core.spatial.collocation import Collocation
from fbr_core.spatial.finite_differences import FiniteDifferences
from fbr_core.system import DiscreteSystem
from tests.helpers import transmission_zeros

F0, SIN = 0.002, 5.0


CASES = [(Collocation(p=4, alpha=0.0, beta=4.0), True), (Collocation(p=5, alpha=0.0, beta=4.0), False),
         (Collocation(p=4, alpha=0.0, beta=0.0), False), (Collocation(p=4, alpha=2.0, beta=2.0), False),
         (Collocation(p=3, alpha=0.0, beta=2.0), True), (FiniteDifferences("upwind2", N=15), None)]


@pytest.mark.parametrize("scheme,minimum_phase", CASES, ids=lambda c: getattr(c, "label", str(c)))
def test_zero_dynamics_are_the_transmission_zeros(scheme, minimum_phase):
    system = DiscreteSystem(Digester().network(), scheme)
    x = discrete_steady_state(system, F0, [SIN])
    zd = zero_dynamics(system, F0, [SIN], x=x)
    zeros = transmission_zeros(system, x, F0, [SIN])
    assert zeros.size == zd.eigenvalues.size == system.n - 1
    scale = np.max(np.abs(zeros))
    # match each zero-dynamics eigenvalue to its nearest transmission zero, one to one
    left = list(zeros)
    for ev in sorted(zd.eigenvalues, key=lambda v: (v.real, v.imag)):
        k = int(np.argmin(np.abs(np.array(left) - ev)))
        assert abs(left.pop(k) - ev) < 1e-5 * scale, (ev, zeros)
    if minimum_phase is not None:
        assert bool(np.max(zeros.real) < 0) is minimum_phase
        assert zd.minimum_phase is minimum_phase
