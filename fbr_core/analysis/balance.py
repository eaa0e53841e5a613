"""Mass balances of a discretised bed: inflow - outflow = net consumption.

For a scheme ``d xi/dz ~ D xi + d0 xi_in`` that differentiates constants
exactly (``D 1 + d0 = 0``) there is one set of weights ``c`` on the state
nodes with ``c^T (D u + d0 u_in) = u_out - u_in`` for every u:
``c = D^{-T} e_M``.  They are the scheme's own quadrature:

* collocation: the interpolatory rule on the p + 1 state nodes (exact for
  degree p, the degree of the derivative of the interpolant);
* upwind1: the right-point rule, ``c_j = dz``;
* upwind2: ``dz`` away from the ends, with boundary corrections.

With them, the steady discrete equations ``(F/A)(D xi2 + d0 xi2_in) = K2 phi``
give ``v (xi2_in - xi2_out) = sum_j c_j (-K2 phi)_j`` for every flowing
component: what goes in minus what comes out is what the bed consumes.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from fbr_core.system import DiscreteSystem

__all__ = ["balance_weights", "flowing_balance"]


def balance_weights(scheme) -> np.ndarray:
    """Weights c (m) on the state nodes with ``c^T (D u + d0 u_in) = u_out - u_in``."""
    D = scheme.D
    e = np.zeros(len(scheme.z))
    e[-1] = 1.0
    if sp.issparse(D):
        return np.asarray(spla.spsolve(sp.csc_matrix(D.T), e))
    return np.linalg.solve(np.asarray(D).T, e)


def flowing_balance(system: DiscreteSystem, x: np.ndarray, F: float, xi2_in) -> tuple[np.ndarray, np.ndarray]:
    """Both sides of the balance of each flowing component, g/l * m/h (i.e. g/(m^2 h) per unit area).

    Parameters
    ----------
    system : DiscreteSystem
    x : ndarray (n,)
        A state (the balance holds exactly at a discrete steady state).
    F : float
        Flow rate, m^3/h.
    xi2_in : array_like (n2,)
        Inlet concentrations, g/l.

    Returns
    -------
    through, consumed : ndarray (n2,)
        ``v (xi2_in - xi2_out)`` and ``sum_j c_j (-K2 phi)_j``.
    """
    net = system.network
    xi1, xi2 = system.unpack(np.asarray(x, float))
    v = F / net.A
    through = v * (np.asarray(xi2_in, float) - xi2[:, -1])
    c = balance_weights(system.scheme)
    consumed = -(net.K2 @ net.rates(xi1, xi2)) @ c
    return through, consumed
