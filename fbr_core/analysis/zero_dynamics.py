"""Zero dynamics of a discretised bed with the outlet held: the minimum-phase test (paper condition C5).

The linearizing law forces dY/dt = lam (S* - Y); once Y = S* it holds the
outlet there and the other states follow the *zero dynamics*: the model with
the output frozen and F whatever keeps it frozen.  For relative degree one
(F enters dY/dt directly, through -(F/A) G) and x = (x_r, y),

    0 = A_yr dx_r + B_y dF    =>   dF = -(A_yr / B_y) dx_r
    d(dx_r)/dt = (A_rr - B_r A_yr / B_y) dx_r

with A the Jacobian of the discretised model and B = d rhs/dF at the
operating point.  The model is minimum phase there when every eigenvalue of
that matrix has a negative real part.  Works for any discretisation
(collocation, upwind1, upwind2) and any network, for the outlet of any
flowing component.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from fbr_core.analysis.operating import flow_derivative
from fbr_core.analysis.stability import STABILITY_MARGIN
from fbr_core.analysis.steady import discrete_steady_state
from fbr_core.system import DiscreteSystem

__all__ = ["ZeroDynamics", "zero_dynamics", "zero_dynamics_matrix"]


@dataclass(frozen=True)
class ZeroDynamics:
    """Spectrum of the zero dynamics at an operating point.

    Attributes
    ----------
    eigenvalues : ndarray complex (n - 1,)
        1/h.
    max_real : float
        Largest real part, 1/h.
    minimum_phase : bool
        ``max_real < -STABILITY_MARGIN``.
    label : str
        The discretisation.
    F : float
        Flow at the operating point, m^3/h.
    """

    eigenvalues: np.ndarray
    max_real: float
    minimum_phase: bool
    label: str
    F: float

    @property
    def verdict(self) -> str:
        word = "minimum phase" if self.minimum_phase else "NOT minimum phase"
        return (f"{self.label}: {word} (zero dynamics max Re lambda = {self.max_real:.4g} 1/h); "
                + ("the linearizing law can be used" if self.minimum_phase
                   else "the linearizing law would drive the remaining states unstable"))


def zero_dynamics_matrix(system: DiscreteSystem, x: np.ndarray, F: float, xi2_in, component: int = 0) -> np.ndarray:
    """The (n-1) x (n-1) Jacobian of the zero dynamics at state x, flow F (m^3/h), inlet xi2_in (g/l)."""
    A = system.jacobian(x, F)
    A = A.toarray() if sp.issparse(A) else np.asarray(A, float)
    B = flow_derivative(system, x, xi2_in)
    iy = system.outlet_index(component)
    if not abs(B[iy]) > 0:
        raise ValueError(f"{system.label}: the flow does not act on the outlet (d rhs/dF = 0 there): "
                         "the output has no relative degree one")
    keep = np.delete(np.arange(system.n), iy)
    return A[np.ix_(keep, keep)] - np.outer(B[keep], A[iy, keep]) / B[iy]


def zero_dynamics(system: DiscreteSystem, F: float, xi2_in, x: np.ndarray | None = None,
                  component: int = 0) -> ZeroDynamics:
    """Zero-dynamics spectrum at the discrete steady state for flow F (m^3/h) and inlet xi2_in (g/l).

    Parameters
    ----------
    system : DiscreteSystem
    F : float
        Flow at the operating point, m^3/h.
    xi2_in : array_like (n2,)
        Inlet concentrations, g/l.
    x : ndarray, optional
        The operating point (default: the discrete steady state at F, xi2_in).
    component : int
        The controlled flowing component (its outlet value is the output).
    """
    if x is None:
        x = discrete_steady_state(system, F, xi2_in)
    ev = np.linalg.eigvals(zero_dynamics_matrix(system, x, F, xi2_in, component))
    mr = float(np.max(ev.real))
    return ZeroDynamics(ev, mr, bool(mr < -STABILITY_MARGIN), system.label, float(F))
