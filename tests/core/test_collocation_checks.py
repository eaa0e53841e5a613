"""Collocation against independent values: derivatives of polynomials (closed form), SciPy's Jacobi roots, a
polynomial through nodes 1e-6 m apart, the 64-node dense/sparse rule, element_gain against a dense search and
SciPy's optimiser, and the hint given for an unstable choice.
"""

import numpy as np
import pytest
from scipy.optimize import minimize_scalar
from scipy.special import roots_jacobi

from fbr_core.spatial.collocation import (
    Collocation,
    ElementCollocation,
    differentiation_matrix,
    _unstable_hint,
    element_gain,
    jacobi_recurrence_roots,
    lagrange_matrix,
)


def test_differentiation_matrix_is_exact_on_polynomials_of_its_degree():
    # p + 2 nodes: the derivative of z^k, k <= p + 1, is exact (closed form k z^(k-1))
    c = Collocation(p=5, alpha=1.0, beta=2.0, H=2.0)
    z = c.nodes
    for k in range(1, 7):
        assert np.allclose(c.full_matrix @ z**k, k * z ** (k - 1), rtol=1e-9, atol=1e-9)
    assert np.allclose(differentiation_matrix(np.array([0.0, 1.0])), [[-1.0, 1.0], [-1.0, 1.0]])


# --- collocation: the nodes, the barycentric weights, dense or sparse storage ---
@pytest.mark.parametrize("p,alpha,beta", [(2, 0.0, 4.0), (2, 1.5, 0.5), (3, 2.0, 1.0)])
def test_the_paper_recurrence_gives_scipys_jacobi_roots_for_two_and_three_nodes(p, alpha, beta):
    # p = 2 is the first p with a g_n from the general formula (g_1 is the special one)
    x, _ = roots_jacobi(p, alpha, beta)
    np.testing.assert_allclose(jacobi_recurrence_roots(p, alpha, beta), np.sort((x + 1) / 2), atol=1e-13)


def test_lagrange_basis_on_micrometre_nodes_reproduces_a_polynomial():
    # 32 nodes 1e-6 m apart at most: prod |x_j - x_k| ~ 1e-200, so the weights must be rescaled before exp
    z = Collocation(p=30, alpha=0.0, beta=0.0, H=1e-6).nodes
    ze = np.linspace(0.0, 1e-6, 7) + 1.3e-8
    f = lambda v: (v / 1e-6) ** 5 - 2 * (v / 1e-6) ** 2  # noqa: E731
    L = lagrange_matrix(z, ze)
    assert np.all(np.isfinite(L))
    np.testing.assert_allclose(L @ f(z), f(ze), atol=1e-9)
    c = ElementCollocation(p=30, H=1e-4, elements=100)  # elements 1e-6 m long
    zq = np.linspace(0.0, 1e-4, 11)[1:-1] + 2e-8
    np.testing.assert_allclose(c.interpolation_matrix(zq) @ np.sin(1e4 * c.nodes), np.sin(1e4 * zq), atol=1e-9)


def test_element_collocation_is_dense_up_to_64_nodes_and_labels_every_element_count():
    # DENSE_NODES = 64 state nodes per component: 16 elements of p = 3 (64 nodes) dense, 17 (68) sparse
    assert not ElementCollocation(p=3, elements=16).sparse and ElementCollocation(p=3, elements=17).sparse
    assert isinstance(ElementCollocation(p=3, elements=16).D, np.ndarray)
    assert not ElementCollocation(p=7, elements=8).sparse and ElementCollocation(p=7, elements=9).sparse
    assert ElementCollocation(p=3, elements=2).label.endswith(", E=2")
    assert "E=" not in ElementCollocation(p=3, elements=1).label


@pytest.mark.parametrize("p,alpha,beta", [(1, 0.0, 0.0), (2, 0.0, 4.0), (3, 2.0, 2.0), (4, 0.0, 4.0)])
def test_element_gain_is_the_supremum_of_the_element_transfer_on_the_imaginary_axis(p, alpha, beta):
    # an independent search: |R(i y)| = |outlet of (i y I + D)^-1 (-d0)| on 200001 frequencies up to
    # 4 max|mu| + 50, then SciPy's bounded scalar optimiser between the best sample's neighbours
    c = Collocation(p=p, alpha=alpha, beta=beta, H=1.0)
    eye = np.eye(p + 1)

    def gain(y):
        return abs(np.linalg.solve(1j * y * eye + c.D, -c.d0)[-1])

    mu = np.linalg.eigvals(c.D)
    y = np.linspace(0.0, 4 * np.max(np.abs(mu)) + 50.0, 200001)
    g = np.abs(np.linalg.solve(1j * y[:, None, None] * eye + c.D, np.broadcast_to(-c.d0[:, None], (y.size, p + 1, 1)))
               [:, -1, 0])
    k = int(np.argmax(g))
    best = minimize_scalar(lambda v: -gain(v), bounds=(y[max(k - 1, 0)], y[min(k + 1, y.size - 1)]),
                           method="bounded", options={"xatol": 1e-12})
    want = max(g[k], -best.fun)
    assert element_gain(p, alpha, beta) == pytest.approx(want, rel=5e-7)
    assert want >= 1.0 - 1e-12


def test_the_unstable_hint_never_suggests_the_exponents_in_use():
    assert "alpha=0, beta=0" in _unstable_hint({"alpha": 1.0, "beta": 1.0}, 0)
    for a, b in ((0.0, 4.0), (1.1, 1.0), (1.0, 1.1), (0.0, 0.0)):
        hint = _unstable_hint({"alpha": a, "beta": b}, 3)
        assert "alpha=1, beta=1" in hint and hint.startswith("use p <= 3")
