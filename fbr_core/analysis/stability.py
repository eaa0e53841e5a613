"""Spectrum of a discretised system linearised at its discrete steady state.

When the system's whole linear operator (every term of
:attr:`~fbr_core.system.DiscreteSystem.linear_terms`, as
:attr:`~fbr_core.system.LinearTransport.lower_triangular` reports it) couples
each node only to itself and to upstream nodes, as upwind finite
differences do, the Jacobian in node-major order is block lower triangular
and its eigenvalues are those of the (n1+n2) x (n1+n2) diagonal blocks:
exact and O(N).  (A dense eigensolver would be wrong here, not only slow:
the upwind transport matrix is nearly a Jordan block, and LAPACK's
eigenvalues of it scatter by about 1 1/h for N = 30.)  Otherwise
(collocation: dense, a few dozen states; or a term that couples
downstream nodes, such as dispersion) the full eigenvalue problem is solved.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from fbr_core.analysis.steady import discrete_steady_state
from fbr_core.system import DiscreteSystem

__all__ = ["Spectrum", "spectrum", "STABILITY_MARGIN"]

#: a discretisation is called stable when max Re(lambda) < -STABILITY_MARGIN (1/h)
STABILITY_MARGIN = 1e-9


@dataclass(frozen=True)
class Spectrum:
    """Eigenvalues of the linearised discretised system.

    Attributes
    ----------
    eigenvalues : ndarray (n,) complex
        1/h.
    max_real : float
        Largest real part, 1/h.
    stable : bool
        ``max_real < -STABILITY_MARGIN``.
    label : str
        The discretisation.
    x_steady : ndarray
        The steady state it was linearised at.
    """

    eigenvalues: np.ndarray
    max_real: float
    stable: bool
    label: str
    x_steady: np.ndarray

    @property
    def verdict(self) -> str:
        word = "stable" if self.stable else "unstable"
        return f"{self.label}: {word} (max Re lambda = {self.max_real:.4g} 1/h)"


def eigenvalues_at(system: DiscreteSystem, x: np.ndarray, F: float) -> np.ndarray:
    """Eigenvalues of the Jacobian of ``system`` at state x and flow F (m^3/h)."""
    J = system.jacobian(x, F)
    if system.transport_operator.lower_triangular:
        n1, n2, M = system.network.n1, system.network.n2, system.M
        c = n1 + n2
        Js = sp.csr_matrix(J) if not sp.issparse(J) else J
        blocks = np.empty((M, c, c))
        for a in range(c):
            for b in range(c):
                k = (b - a) * M
                d = Js.diagonal(k)
                start = a * M if k >= 0 else b * M
                blocks[:, a, b] = d[start : start + M]
        return np.linalg.eigvals(blocks).ravel()
    Jd = J.toarray() if sp.issparse(J) else J
    return np.linalg.eigvals(Jd)


def spectrum(system: DiscreteSystem, F: float, xi2_in, x: np.ndarray | None = None) -> Spectrum:
    """Spectrum of ``system`` linearised at its discrete steady state for flow F (m^3/h) and inlet xi2_in (g/l)."""
    if x is None:
        x = discrete_steady_state(system, F, xi2_in)
    ev = eigenvalues_at(system, x, F)
    mr = float(np.max(ev.real))
    return Spectrum(eigenvalues=ev, max_real=mr, stable=bool(mr < -STABILITY_MARGIN), label=system.label,
                    x_steady=np.asarray(x))
