"""Spectra of the discretised systems at their steady states, and the stability verdicts."""

import numpy as np
import pytest

from fbr_core import Settings, spectrum_of
from fbr_core.analysis.stability import eigenvalues_at
from fbr_core.analysis.steady import discrete_steady_state
from fbr_core.experiment.build import system_of
from fbr_core.experiment.runner import largest_stable_p

# First unstable p (up to 12) found for the paper's digester at F = 0.002 m^3/h, Sin = 5 g COD/l
FIRST_UNSTABLE = {(0, 0): None, (2, 2): 9, (0, 4): 8, (1, 1): None, (1, 0): None}


@pytest.mark.parametrize("ab", list(FIRST_UNSTABLE))
def test_collocation_verdicts_p_1_to_12(ab):
    alpha, beta = ab
    verdicts = [spectrum_of(Settings(alpha=alpha, beta=beta, p=p)).stable for p in range(1, 13)]
    first = FIRST_UNSTABLE[ab]
    expected = [first is None or p < first for p in range(1, 13)]
    assert verdicts == expected


def test_paper_choice_is_stable_with_margin():
    sp = spectrum_of(Settings())
    assert sp.stable and sp.max_real == pytest.approx(-0.0443, abs=5e-4)


def test_unstable_case_has_growing_oscillatory_mode():
    sp = spectrum_of(Settings(p=10))
    top = sp.eigenvalues[np.argmax(sp.eigenvalues.real)]
    assert top.real > 0.1 and abs(top.imag) > 0.5


def test_largest_stable_p_for_paper_alpha_beta():
    assert largest_stable_p(Settings(alpha=0, beta=4), p_max=12) == 7


@pytest.mark.parametrize("method", ["upwind1", "upwind2"])
def test_block_triangular_eigenvalues_are_exact(method):
    """Each block eigenvalue makes J - lambda I singular (sigma_min ~ 0).

    A dense eigensolver is no yardstick here: the upwind transport matrix is far from normal
    (nearly a Jordan block), and LAPACK's eigenvalues of it scatter by ~1 1/h for N = 30.
    """
    s = Settings(method=method, N=30)
    sys_ = system_of(s)
    x = discrete_steady_state(sys_, s.F0, [s.Sin0])
    ev = eigenvalues_at(sys_, x, s.F0)
    J = sys_.jacobian(x, s.F0).toarray()
    assert ev.size == J.shape[0]
    scale = np.linalg.norm(J, 2)
    for lam in ev[:: 7]:
        smin = np.linalg.svd(J - lam * np.eye(J.shape[0]), compute_uv=False)[-1]
        assert smin < 1e-12 * scale
    # the dense solver's rightmost eigenvalue still lands close to the exact one
    dense = np.linalg.eigvals(J)
    assert abs(dense.real.max() - ev.real.max()) < 1e-3


@pytest.mark.parametrize("method,N", [("upwind1", 25), ("upwind1", 2000), ("upwind2", 25), ("upwind2", 2000)])
def test_upwind_schemes_stable(method, N):
    assert spectrum_of(Settings(method=method, N=N)).stable


def test_simulating_unstable_discretisation_is_refused_with_advice():
    from fbr_core import UnstableDiscretisation, run

    with pytest.raises(UnstableDiscretisation, match=r"p <= 7"):
        run(Settings(p=10))
