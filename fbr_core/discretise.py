"""Model + spatial scheme -> a system of ODEs (method of lines).

A spatial scheme is any object with this contract (``Collocation`` and
``FiniteDifferences`` both satisfy it):

1. ``z``: positions of the M state nodes (inlet excluded), m; the last is the outlet.
2. ``D`` (M x M, dense or sparse) and ``d0`` (M,): ``d xi/dz ~ D xi + d0 xi_in``, 1/m.
3. ``nodes``: all M + 1 positions including the inlet, m.
4. ``interpolation_matrix(z_eval)``: (nz, M+1) matrix mapping values at
   ``nodes`` to values at ``z_eval`` (the Lagrange interpolant, or linear).
5. ``quadrature_weights``: (M+1,) weights for integrals over [0, H], m.
6. ``sparse`` (bool), ``name`` and ``label`` (str).

The state vector is ``x = [xi1.ravel(), xi2.ravel()]`` with xi1 of shape
(n1, M) and xi2 of shape (n2, M): component-major.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from .collocation import Collocation
from .finite_differences import FiniteDifferences
from .model import ReactionNetwork

__all__ = ["DiscreteSystem", "make_scheme", "METHODS"]

METHODS = ("collocation", "upwind1", "upwind2", "characteristics")


def make_scheme(method: str, H: float, p: int = 4, alpha: float = 0.0, beta: float = 4.0, N: int = 100):
    """Build the spatial scheme named ``method`` ("collocation", "upwind1" or "upwind2")."""
    if method == "collocation":
        return Collocation(p=p, alpha=alpha, beta=beta, H=H)
    if method in ("upwind1", "upwind2"):
        return FiniteDifferences(scheme=method, N=N, H=H)
    raise ValueError(f"method must be one of collocation, upwind1, upwind2 for a method-of-lines scheme, got {method!r}")


@dataclass(frozen=True, eq=False)
class DiscreteSystem:
    """The network discretised in space by ``scheme``.

    Parameters
    ----------
    network : ReactionNetwork
        The model.
    scheme : Collocation or FiniteDifferences
        The spatial method (its H must equal the network's).
    """

    network: ReactionNetwork
    scheme: object

    def __post_init__(self):
        if abs(self.scheme.nodes[-1] - self.network.H) > 1e-12 * self.network.H:
            raise ValueError(
                f"the scheme spans {self.scheme.nodes[-1]:g} m but the bed is H = {self.network.H:g} m"
            )

    @property
    def M(self) -> int:
        """Number of state nodes per component."""
        return len(self.scheme.z)

    @property
    def n(self) -> int:
        """Length of the state vector."""
        return (self.network.n1 + self.network.n2) * self.M

    @property
    def label(self) -> str:
        return self.scheme.label

    # --- state layout ---
    def unpack(self, x: np.ndarray):
        """Split a state vector (n,) or (n, k) into xi1 (n1, M[, k]) and xi2 (n2, M[, k])."""
        n1, n2, M = self.network.n1, self.network.n2, self.M
        tail = x.shape[1:]
        xi1 = x[: n1 * M].reshape((n1, M) + tail)
        xi2 = x[n1 * M :].reshape((n2, M) + tail)
        return xi1, xi2

    def pack(self, xi1: np.ndarray, xi2: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`unpack`."""
        return np.concatenate([np.asarray(xi1, float).ravel(), np.asarray(xi2, float).ravel()])

    def outlet_index(self, component: int = 0) -> int:
        """Index in x of flowing component ``component`` at the outlet."""
        return self.network.n1 * self.M + component * self.M + self.M - 1

    @cached_property
    def _D(self):
        D = self.scheme.D
        return D.tocsr() if sp.issparse(D) else np.asarray(D)

    # --- right-hand side ---
    def transport(self, xi2: np.ndarray, xi2_in: np.ndarray) -> np.ndarray:
        """Discrete ``d xi2/dz`` at the state nodes, shape (n2, M), g/l/m."""
        D = self._D
        grad = (D @ xi2.T).T if not sp.issparse(D) else (D @ xi2.T).T
        return grad + np.outer(xi2_in, self.scheme.d0)

    def rhs(self, t: float, x: np.ndarray, F: float, xi2_in: np.ndarray) -> np.ndarray:
        """dx/dt, g/l/h, for flow ``F`` (m^3/h) and inlet concentrations ``xi2_in`` (n2,), g/l."""
        net = self.network
        xi1, xi2 = self.unpack(x)
        r = net.rates(xi1, xi2)
        d1 = net.K1 @ r
        d2 = -(F / net.A) * self.transport(xi2, np.asarray(xi2_in, float)) + net.K2 @ r
        return np.concatenate([d1.ravel(), d2.ravel()])

    def jacobian(self, x: np.ndarray, F: float):
        """d(rhs)/dx at x: dense ndarray for collocation, CSC sparse for finite differences."""
        net = self.network
        n1, n2, M = net.n1, net.n2, self.M
        xi1, xi2 = self.unpack(x)
        J1, J2 = net.jacobian_of_rates(xi1, xi2)
        # reaction part: per node, (n1+n2) x (n1+n2) block  [K1; K2] @ [J1 J2]
        K = np.vstack([net.K1, net.K2])
        Jr = np.concatenate([J1, J2], axis=1)  # (m, n1+n2, M)
        blocks = np.einsum("ar,rbj->abj", K, Jr)  # (n1+n2, n1+n2, M)
        ncomp = n1 + n2
        if self.scheme.sparse:
            rows, cols, vals = [], [], []
            idx = np.arange(M)
            for a in range(ncomp):
                for b in range(ncomp):
                    rows.append(a * M + idx)
                    cols.append(b * M + idx)
                    vals.append(blocks[a, b])
            Jreac = sp.csr_matrix(
                (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(self.n, self.n)
            )
            T = sp.block_diag([sp.csr_matrix((n1 * M, n1 * M))] + [-(F / net.A) * self._D] * n2, format="csr")
            return (Jreac + T).tocsc()
        J = np.zeros((self.n, self.n))
        for a in range(ncomp):
            for b in range(ncomp):
                J[a * M : (a + 1) * M, b * M : (b + 1) * M] = np.diag(blocks[a, b])
        for c in range(n2):
            s = (n1 + c) * M
            J[s : s + M, s : s + M] -= (F / net.A) * self._D
        return J

    @cached_property
    def jac_sparsity(self):
        """Sparsity pattern of the Jacobian (for SciPy's finite-difference Jacobian)."""
        n1, n2, M = self.network.n1, self.network.n2, self.M
        ncomp = n1 + n2
        eye = sp.identity(M, format="csr")
        D = self._D
        Dp = (sp.csr_matrix(D) != 0).astype(float)
        blocks = [[eye for _ in range(ncomp)] for _ in range(ncomp)]
        for c in range(n2):
            blocks[n1 + c][n1 + c] = ((eye + Dp) != 0).astype(float)
        return sp.bmat(blocks, format="csr")

    # --- evaluation along the bed ---
    def profile(self, values: np.ndarray, inlet_values: np.ndarray | None, z_eval: np.ndarray) -> np.ndarray:
        """Continuous profile through the scheme's interpolant.

        Parameters
        ----------
        values : ndarray, shape (..., M)
            Values at the state nodes.
        inlet_values : ndarray, shape (...) or None
            Values at z = 0.  None for a fixed component, whose inlet value is
            extrapolated from the interpolant of the state nodes.
        z_eval : ndarray, shape (nz,)
            Positions, m.

        Returns
        -------
        ndarray, shape (..., nz)
        """
        values = np.asarray(values, float)
        if inlet_values is None:
            inlet_values = self.extrapolate_inlet(values)
        full = np.concatenate([np.asarray(inlet_values, float)[..., None], values], axis=-1)
        L = self.scheme.interpolation_matrix(z_eval)
        return np.asarray((L @ full.reshape(-1, full.shape[-1]).T).T).reshape(values.shape[:-1] + (-1,))

    def extrapolate_inlet(self, values: np.ndarray) -> np.ndarray:
        """Value at z = 0 of a field known only at the state nodes (fixed components)."""
        z = self.scheme.z
        if self.scheme.sparse:
            # linear extrapolation from the first two grid points
            return 2.0 * values[..., 0] - values[..., 1]
        from .collocation import lagrange_matrix

        w = lagrange_matrix(z, np.array([0.0]))[0]
        return values @ w
