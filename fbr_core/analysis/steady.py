"""Steady states: the exact profile along the bed and each discretisation's own.

At steady state with constant flow F the PDE becomes a differential-algebraic
system in z::

    0            = K1 phi(xi1, xi2)                  (the biomass is at rest)
    (F/A) dxi2/dz = K2 phi(xi1, xi2),   xi2(0) = xi2_in

:func:`exact_steady_state` integrates it in z (the algebraic part solved at
every z for the living root), which for the paper's digester gives
X = 15 S, S = Sin exp(-3 z).  :func:`discrete_steady_state` solves
``rhs(x) = 0`` of a discretised system by Newton's method.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from fbr_core.cancel import checkpoint
from fbr_core.errors import SteadyStateError
from fbr_core.model.profile import exact_steady_state, living_fixed_root
from fbr_core.system import DiscreteSystem

__all__ = ["exact_steady_state", "discrete_steady_state", "SteadyStateError", "living_fixed_root"]








def discrete_steady_state(system: DiscreteSystem, F: float, xi2_in, x0: np.ndarray | None = None,
                          tol: float = 1e-12, maxiter: int = 50) -> np.ndarray:
    """Steady state of the discretised system, ``rhs(x) = 0``, by damped Newton.

    Parameters
    ----------
    system : DiscreteSystem
    F : float
        Flow rate, m^3/h.
    xi2_in : array_like, shape (n2,)
        Inlet concentrations, g/l.
    x0 : ndarray, optional
        Initial guess; default the exact profile sampled at the nodes.
    tol : float
        Convergence on the scaled Newton step.

    Returns
    -------
    ndarray, shape (n,)
    """
    xin = np.asarray(xi2_in, float).reshape(-1)
    if x0 is None:
        # only a start for Newton, whose root does not depend on it: a 1e-8 profile is enough
        xi1, xi2 = exact_steady_state(system.network, F, xin, system.scheme.z, rtol=1e-8, atol=1e-11)
        x0 = system.pack(xi1, xi2)
    x = np.array(x0, float)
    scale = 1.0 + np.abs(x)
    f = system.rhs(0.0, x, F, xin)
    for it in range(maxiter):
        checkpoint()
        J = system.jacobian(x, F)
        if not (np.all(np.isfinite(f)) and np.all(np.isfinite(J.data if sp.issparse(J) else J))):
            where = "at its start" if it == 0 else f"after {it} steps"
            raise SteadyStateError(f"{system.label}: Newton's iteration for the discrete steady state is not finite "
                                   f"{where} (no discrete steady state near the start on this discretisation: "
                                   "change the model or refine the discretisation)")
        try:
            if sp.issparse(J):
                dx = spla.spsolve(J.tocsc(), f)
            else:
                dx = sla.solve(J, f)
        except (np.linalg.LinAlgError, RuntimeError) as exc:
            raise SteadyStateError(f"{system.label}: singular Jacobian at the steady state ({exc})") from exc
        if not np.all(np.isfinite(dx)):
            raise SteadyStateError(f"{system.label}: the Newton step is not finite (singular Jacobian)")
        lam = 1.0
        nf = np.linalg.norm(f)
        while True:
            xn = x - lam * dx
            fn = system.rhs(0.0, xn, F, xin)
            if np.linalg.norm(fn) < nf or lam < 1e-4:
                break
            lam /= 2.0
        x, f = xn, fn
        if np.max(np.abs(lam * dx) / scale) < tol or np.linalg.norm(f) < 1e-14:
            return x
    raise SteadyStateError(f"{system.label}: Newton's method for the discrete steady state did not converge in {maxiter} iterations")



