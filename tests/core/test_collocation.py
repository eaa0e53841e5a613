"""Orthogonal collocation: the paper's table, exactness on polynomials, Jacobi roots."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from fbr_core.spatial.collocation import (
    Collocation,
    differentiation_matrix,
    jacobi_recurrence_roots,
    jacobi_roots,
    lagrange_matrix,
)

# Dochain et al. (1992), §5: interior nodes and b_ij for alpha = 0, beta = 4, p = 4,
# as printed (rows i = 1..5, columns j = 0..5).
PAPER_NODES = [0.31213, 0.5789, 0.81289, 0.9627]
PAPER_B = [
    [-0.42276, -5.53249, 11.9772, -13.95651, 21.36328, -13.42872],
    [0.07134, -1.17311, -3.77846, 9.34809, -11.33316, 6.86530],
    [-0.02323, 0.28574, -1.95405, -4.51751, 13.27289, -7.06384],
    [0.00986, -0.11059, 0.59899, -3.35601, -14.97153, 17.82928],
    [-0.01429, 0.15738, -0.82149, 4.04364, -40.36524, 37.0],
]
# The scan shows "- 6.86530" in row 2, column 5; rows of a differentiation matrix sum to
# zero, which fixes that entry at +6.86530 (the minus is a scanning artefact).


def _decimals(x: float) -> int:
    s = repr(x)
    return len(s.split(".")[1]) if "." in s else 0


def _truncate(x: float, d: int) -> float:
    return np.trunc(x * 10**d) / 10**d


def test_nodes_match_paper_to_printed_digits():
    """Every printed digit agrees; the paper truncates z1 = 0.3121355 to 0.31213 (rounding gives 0.31214)."""
    c = Collocation(p=4, alpha=0, beta=4)
    for z, printed in zip(c.nodes[1:-1], PAPER_NODES):
        d = _decimals(printed)
        assert _truncate(z, d) == pytest.approx(printed, abs=1e-12), (z, printed)
        assert abs(z - printed) < 10.0**-d


def test_b_matrix_matches_paper_to_printed_digits():
    B = Collocation(p=4, alpha=0, beta=4).B
    assert B.shape == (5, 6)
    for i in range(5):
        for j in range(6):
            printed = PAPER_B[i][j]
            d = max(_decimals(printed), 0) if printed != 37.0 else 0
            assert round(B[i, j], d) == pytest.approx(printed, abs=1e-9), (i, j, B[i, j], printed)


def test_paper_row_two_sign_follows_from_zero_row_sums():
    B = Collocation(p=4, alpha=0, beta=4).B
    assert_allclose(B.sum(axis=1), 0.0, atol=1e-12)
    assert B[1, 5] > 0


def test_nodes_scale_with_height():
    c1 = Collocation(p=3, alpha=1, beta=2, H=1.0)
    c2 = Collocation(p=3, alpha=1, beta=2, H=2.5)
    assert_allclose(c2.nodes, 2.5 * c1.nodes)
    assert_allclose(c2.B, c1.B / 2.5)


@pytest.mark.parametrize("p,alpha,beta", [(1, 0, 0), (4, 0, 4), (6, 2, 2), (9, 1, 0), (12, -0.5, 0.7), (20, 1, 1)])
def test_roots_agree_with_paper_recurrence(p, alpha, beta):
    assert_allclose(jacobi_roots(p, alpha, beta), jacobi_recurrence_roots(p, alpha, beta), atol=1e-12)


@pytest.mark.parametrize("p,alpha,beta", [(3, 0, 0), (5, 2, 2), (4, 0, 4)])
def test_roots_are_orthogonal_polynomial_zeros(p, alpha, beta):
    """The monic polynomial with these roots is orthogonal to lower degrees for z^beta (1-z)^alpha."""
    r = jacobi_roots(p, alpha, beta)
    xg, wg = np.polynomial.legendre.leggauss(60)
    z = (xg + 1) / 2
    w = wg / 2 * z**beta * (1 - z) ** alpha
    P = np.prod(z[:, None] - r[None, :], axis=1)
    for k in range(p):
        assert abs(np.sum(w * P * z**k)) < 1e-12


@pytest.mark.parametrize("p,alpha,beta", [(1, 0, 0), (2, 1, 1), (4, 0, 4), (8, 2, 2), (12, 1, 0)])
def test_differentiation_exact_for_polynomials_up_to_degree_p_plus_1(p, alpha, beta):
    c = Collocation(p=p, alpha=alpha, beta=beta, H=1.0)
    z = c.nodes
    for k in range(p + 2):
        exact = k * z ** (k - 1) if k else np.zeros_like(z)
        assert_allclose(c.full_matrix @ z**k, exact, atol=1e-9 * (1 + k) ** 2)


def test_differentiation_not_exact_beyond_degree_p_plus_1():
    c = Collocation(p=3, alpha=0, beta=0)
    z = c.nodes
    k = c.p + 2
    assert np.max(np.abs(c.full_matrix @ z**k - k * z ** (k - 1))) > 1e-3


def test_lagrange_interpolant_reproduces_polynomials_and_nodes():
    c = Collocation(p=5, alpha=0, beta=4)
    zf = np.linspace(0, 1, 37)
    L = c.interpolation_matrix(zf)
    assert_allclose(L.sum(axis=1), 1.0, atol=1e-13)
    f = lambda z: 1 - 2 * z + 3 * z**4 - z**6
    assert_allclose(L @ f(c.nodes), f(zf), atol=1e-11)
    assert_allclose(lagrange_matrix(c.nodes, c.nodes), np.eye(c.p + 2), atol=1e-15)


def test_quadrature_weights_integrate_interpolant():
    c = Collocation(p=4, alpha=0, beta=4, H=2.0)
    f = lambda z: np.exp(-z)
    approx = c.quadrature_weights @ f(c.nodes)
    assert approx == pytest.approx(1 - np.exp(-2.0), rel=1e-3)
    assert c.quadrature_weights.sum() == pytest.approx(2.0, rel=1e-13)


def test_differentiation_matrix_stable_for_many_nodes():
    z = np.concatenate(([0.0], jacobi_roots(40, 0, 0), [1.0]))
    D = differentiation_matrix(z)
    assert np.all(np.isfinite(D))
    assert_allclose(D @ z**3, 3 * z**2, atol=1e-8)


@pytest.mark.parametrize("kw", [dict(p=0), dict(p=2.5), dict(alpha=-1.0), dict(beta=-3), dict(H=0.0), dict(alpha=np.nan)])
def test_bad_collocation_parameters_refused(kw):
    with pytest.raises(ValueError):
        Collocation(**kw)
