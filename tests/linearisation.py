"""Checks of a discretised system against central differences of its own ``rhs`` (shared by the tests).

Nothing here reads the analytic Jacobian, the flow derivative or the zero dynamics under test: the
linearisation comes from ``DiscreteSystem.rhs`` alone, so it is a second computation of what those give.
"""

import numpy as np
import scipy.linalg as sla


def fd_linearisation(system, x, F, xin):
    """``(A, B)``: d rhs/dx (1/h) and d rhs/dF (g/l per m^3) at ``(x, F, xin)`` by central differences."""
    f = lambda xx, FF: system.rhs(0.0, xx, FF, xin)  # noqa: E731
    n = system.n
    A = np.empty((n, n))
    for j in range(n):
        h = 1e-6 * max(abs(x[j]), 1e-3)
        e = np.zeros(n)
        e[j] = h
        A[:, j] = (f(x + e, F) - f(x - e, F)) / (2 * h)
    B = (f(x, 1.01 * F) - f(x, 0.99 * F)) / (0.02 * F)  # rhs is affine in F: exact to round-off
    return A, B


def transmission_zeros(system, x, F, xin):
    """Finite generalized eigenvalues (1/h) of ``[[A, B], [C, 0]] - s diag(I, 0)``, C the outlet row (QZ)."""
    A, B = fd_linearisation(system, x, F, xin)
    n = system.n
    C = np.zeros(n)
    C[system.outlet_index()] = 1.0
    M = np.block([[A, B[:, None]], [C[None, :], np.zeros((1, 1))]])
    E = np.zeros((n + 1, n + 1))
    E[:n, :n] = np.eye(n)
    z = sla.eig(M, E, right=False)
    return z[np.isfinite(z)]


def assert_derivatives_match_differences(system, x, F, xin):
    """The analytic Jacobian and flow derivative against central differences, and the node-major rhs
    against the component-major one permuted; returns the dense Jacobian."""
    J = system.jacobian(x, F)
    J = J.toarray() if hasattr(J, "toarray") else np.asarray(J)
    eps = 1e-6
    Jfd = np.column_stack([(system.rhs(0, x + eps * e, F, xin) - system.rhs(0, x - eps * e, F, xin)) / (2 * eps)
                           for e in np.eye(system.n)])
    np.testing.assert_allclose(J, Jfd, rtol=1e-5, atol=1e-6 * np.abs(J).max())
    dF = (system.rhs(0, x, F + 1e-7, xin) - system.rhs(0, x, F - 1e-7, xin)) / 2e-7
    np.testing.assert_allclose(system.flow_derivative(x, xin), dF, rtol=1e-6, atol=1e-6)
    perm = system.node_order
    np.testing.assert_allclose(system.rhs_node_major(x[perm], F, xin), system.rhs(0, x, F, xin)[perm],
                               rtol=1e-12, atol=1e-12)
    return J
