"""The bench reference's own error, measured: Richardson combinations of characteristics runs on three grids.

The reference is ``R(800, 1600) = 2 S_1600 - S_800`` (:func:`fbr_core.studies.bench.reference_outlet`).
``R(200, 400)``, ``R(400, 800)`` and ``R(800, 1600)`` converge at an observed order p (2: the first-order
term is gone); the error of the last is then about ``|R(400, 800) - R(800, 1600)| / (2^p - 1)``, which is
what :data:`~fbr_core.studies.bench.REFERENCE_ERROR` must state (about 10 s: marked slow).
"""

import numpy as np
import pytest

from fbr_core.experiment.build import inputs_of, network_of, steady_profile_of
from fbr_core.solvers.characteristics import characteristics_simulate
from fbr_core.studies import bench as B


def outlet(base, N):
    xi1, xi2 = steady_profile_of(base, np.linspace(0.0, base.H, N + 1))
    return characteristics_simulate(network_of(base), inputs_of(base), xi1, xi2, base.t_end, base.dt_out,
                                    N=N, nz=2).S_out


@pytest.mark.slow
def test_reference_error_is_measured_by_richardson_on_three_grids():
    base = B.base_settings()
    assert B.REFERENCE_N == (800, 1600)
    S = {N: outlet(base, N) for N in (200, 400, 800, 1600)}
    R = [2 * S[2 * n] - S[n] for n in (200, 400, 800)]
    _, ref = B.reference_outlet()
    np.testing.assert_allclose(ref, R[-1], rtol=0, atol=1e-14)  # the reference is the finest combination
    d01, d12 = B.relative_rms(R[0], R[1]), B.relative_rms(R[1], R[2])
    order = np.log2(d01 / d12)
    assert 1.8 < order < 2.2, order
    estimate = d12 / (2**order - 1)
    assert abs(B.REFERENCE_ERROR - estimate) < 0.1 * estimate, (B.REFERENCE_ERROR, estimate)
    # and the plain finest run is first order after the front: it is off by ~ |S_1600 - S_800|
    assert B.relative_rms(S[1600], ref) > 30 * estimate
