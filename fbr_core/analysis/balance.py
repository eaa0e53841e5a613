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

With axial dispersion (an F-independent term ``Dax (D2 xi2 + d20 xi2_in)``
of :attr:`~fbr_core.system.DiscreteSystem.linear_terms`) the same weights
add its flux through the ends, ``c^T Dax (D2 xi2 + d20 xi2_in)``.  In the
continuum it is ``Dax (xi2'(H) - xi2'(0+))`` (the dispersive fluxes at the
ends) plus ``Dax xi2'(0+) = (F/A) (xi2(0+) - xi2_in)`` (the Danckwerts jump the
advection rows, which read ``xi2_in``, leave to the dispersion rows): zero,
since ``xi2'(H) = 0`` and the total flux entering is ``(F/A) xi2_in``.  On the
grid it is the scheme's boundary error, of its order (the tests measure it),
and it closes the discrete balance to rounding.  Global collocation has none:
its weights integrate the dispersion polynomial's ``u''`` (degree p - 1) exactly,
``c^T D2 u = (q'(H) - q'(0+)) + q'(0+) = 0``; on elements it is the interface
error (falling as E^-3 for p = 3, ``tests/test_collocation_dispersion.py``).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from fbr_core.system import DiscreteSystem

__all__ = ["balance_weights", "flowing_balance", "boundary_fluxes"]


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
        The sum of :func:`boundary_fluxes` (``v (xi2_in - xi2_out)``, plus the
        dispersive term with ``Dax > 0``) and ``sum_j c_j (-K2 phi)_j``.
    """
    net = system.network
    xi1, xi2 = system.unpack(np.asarray(x, float))
    through = sum(boundary_fluxes(system, x, F, xi2_in).values())
    c = balance_weights(system.scheme)
    consumed = -(net.K2 @ net.rates(xi1, xi2)) @ c
    return through, consumed


def boundary_fluxes(system: DiscreteSystem, x: np.ndarray, F: float, xi2_in) -> dict:
    """Net inflow through the bed's ends of each linear term, g/l * m/h, by name: each an ndarray (n2,).

    ``"advection"``: ``v (xi2_in - xi2_out)`` (v = F/A, m/h); each F-independent
    term (``"dispersion"``): ``c^T (D xi2 + d0 xi2_in)`` with the balance weights c
    (see the module docstring for its meaning).
    """
    _, xi2 = system.unpack(np.asarray(x, float))
    xin = np.asarray(xi2_in, float)
    out = {"advection": F / system.network.A * (xin - xi2[:, -1])}
    c = balance_weights(system.scheme)
    for term in system.linear_terms:
        if not term.flow_scaled:
            rows = np.asarray((term.D @ xi2.T).T) + xin[:, None] * np.asarray(term.d0, float)
            out[term.name] = rows @ c
    return out
