"""The upwind stencils row by row, and their observed orders on a closed-form nonlinear steady state.

* Stencil exactness: ``D u + d0 u(0)`` equals u' at the nodes for every quadratic u in the interior
  rows of upwind2 (i >= 2), for linear u in its first row (the first-order closure) and in every row of
  upwind1; the first row of upwind2 and every row of upwind1 are not exact on a quadratic, with the
  truncation error of the one-sided difference, ``-u'' h / 2``.
* Orders: the truncation error on a smooth function (interior max norm) and the discrete steady state of
  ``v u' = -k u^2`` (closed form ``u = u0 / (1 + k u0 z / v)``), whose outlet error converges at the
  scheme's global order: 2 for upwind2 despite the first-order row, 1 for upwind1.
"""

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from fbr_core.spatial.finite_differences import FiniteDifferences

H = 1.3


def derivative(scheme, u):
    """``D u(z_1..z_N) + d0 u(0)`` on the scheme's grid, for a function ``u`` of z."""
    z = scheme.nodes
    return scheme.D @ u(z[1:]) + scheme.d0 * u(z[0])


@pytest.mark.parametrize("N", [3, 7, 40])
def test_upwind2_interior_rows_are_exact_on_quadratics(N):
    s = FiniteDifferences("upwind2", N=N, H=H)
    z = s.z
    for a, b, c in [(0.7, -1.9, 2.3), (0.0, 0.0, 1.0), (1.0, 0.0, 0.0)]:
        got = derivative(s, lambda x, a=a, b=b, c=c: a + b * x + c * x * x)
        np.testing.assert_allclose(got[1:], b + 2 * c * z[1:], rtol=0, atol=1e-9 * N)


@pytest.mark.parametrize("stencil", ["upwind1", "upwind2"])
def test_first_row_is_the_first_order_closure(stencil):
    s = FiniteDifferences(stencil, N=10, H=H)
    h = s.dz
    lin = derivative(s, lambda x: 0.4 - 2.5 * x)
    assert lin[0] == pytest.approx(-2.5, abs=1e-12)
    # on u = z^2: (h^2 - 0) / h = h, while u'(h) = 2 h: the error is -u'' h / 2 = -h exactly
    quad = derivative(s, lambda x: x * x)
    assert quad[0] == pytest.approx(2 * h - h, rel=1e-12)
    # the row reads only u(0) and u(z_1)
    assert s.d0[0] == pytest.approx(-1.0 / h) and s.D[0].nnz == 1 and s.D[0, 0] == pytest.approx(1.0 / h)


def test_upwind1_is_exact_on_linears_and_first_order_on_quadratics():
    s = FiniteDifferences("upwind1", N=12, H=H)
    np.testing.assert_allclose(derivative(s, lambda x: 3.0 - 0.5 * x), -0.5, atol=1e-12)
    np.testing.assert_allclose(derivative(s, lambda x: x * x) - 2 * s.z, -s.dz, atol=1e-12)
    # state entries per row (the inlet column apart): two-point rows in upwind1, three-point ones in upwind2
    nnz1 = np.diff(s.D.indptr)
    nnz2 = np.diff(FiniteDifferences("upwind2", N=12, H=H).D.indptr)
    assert list(nnz1) == [1] + [2] * 11 and list(nnz2) == [1, 2] + [3] * 10


@pytest.mark.parametrize("stencil,order,rows", [("upwind1", 1, slice(None)), ("upwind2", 2, slice(1, None))])
def test_truncation_order_on_a_smooth_function(stencil, order, rows):
    err = []
    for N in (20, 40, 80, 160):
        s = FiniteDifferences(stencil, N=N, H=H)
        err.append(np.max(np.abs(derivative(s, np.sin)[rows] - np.cos(s.z[rows]))))
    rates = np.log2(np.array(err[:-1]) / np.array(err[1:]))
    np.testing.assert_allclose(rates, order, atol=0.1)


V, KR, U0 = 0.1, 0.8, 2.0


def steady_outlet(stencil, N):
    """Outlet of the discrete steady state of ``v u' = -k u^2``, u(0) = U0, by Newton."""
    s = FiniteDifferences(stencil, N=N, H=H)
    u = U0 / (1 + KR * U0 * s.z / V) * 1.1  # any start near the root
    for _ in range(30):
        r = V * (s.D @ u + s.d0 * U0) + KR * u * u
        du = spla.spsolve((V * s.D + sp.diags(2 * KR * u)).tocsc(), r)
        u = u - du
        if np.max(np.abs(du)) < 1e-14:
            break
    return u[-1]


@pytest.mark.parametrize("stencil,order", [("upwind1", 1.0), ("upwind2", 2.0)])
def test_global_order_on_a_nonlinear_steady_state(stencil, order):
    exact = U0 / (1 + KR * U0 * H / V)
    err = np.array([abs(steady_outlet(stencil, N) - exact) for N in (100, 200, 400, 800)])
    rates = np.log2(err[:-1] / err[1:])
    # upwind2's rates 2.16, 2.11, 2.07 fall to 2 as the next term fades; upwind1's are 0.994..0.998
    assert np.all(rates > order - 0.05) and np.all(rates < order + 0.2) and abs(rates[-1] - order) < 0.08, rates


@pytest.mark.parametrize("stencil", ["upwind1", "upwind2"])
def test_interpolation_quadrature_and_inlet_extrapolation_are_exact_on_linears(stencil):
    s = FiniteDifferences(stencil, N=9, H=H)
    lin = 0.3 + 1.7 * s.nodes
    ze = np.array([0.0, 0.01, 0.5, 0.77, H - 1e-9, H])
    np.testing.assert_allclose(s.interpolation_matrix(ze) @ lin, 0.3 + 1.7 * ze, rtol=1e-13)
    assert s.quadrature_weights @ lin == pytest.approx(0.3 * H + 0.85 * H * H, rel=1e-14)
    assert s.extrapolate_inlet(lin[1:]) == pytest.approx(0.3, rel=1e-13)
    np.testing.assert_allclose(s.nodes, np.arange(10) * H / 9, rtol=1e-15)


def test_trapezoid_weights_converge_at_order_two():
    err = [abs(FiniteDifferences("upwind1", N=N, H=H).quadrature_weights @ np.exp(np.linspace(0, H, N + 1))
               - np.expm1(H)) for N in (10, 20, 40)]
    np.testing.assert_allclose(np.log2(np.array(err[:-1]) / np.array(err[1:])), 2.0, atol=0.02)


def test_interpolation_of_a_quadratic_errs_by_at_most_h2_over_4():
    # piecewise-linear interpolation of z^2 is off by (z - z_k)(z_{k+1} - z) >= 0, at most h^2 / 4 (mid-cell)
    s = FiniteDifferences("upwind2", N=8, H=H)
    ze = np.linspace(0.0, H, 97)
    err = s.interpolation_matrix(ze) @ s.nodes**2 - ze**2
    assert np.all(err >= -1e-14) and err.max() == pytest.approx(s.dz**2 / 4, rel=1e-12)
