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

from fbr_core.model.network import ReactionNetwork

__all__ = ["DiscreteSystem"]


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

    @cached_property
    def M(self) -> int:
        """Number of state nodes per component."""
        return len(self.scheme.z)

    @cached_property
    def n(self) -> int:
        """Length of the state vector."""
        return (self.network.n1 + self.network.n2) * self.M

    @cached_property
    def _layout(self):
        """(n1, n2, M, n1 * M, n, d0, A): the constants of the right-hand side, looked up once."""
        net = self.network
        return (net.n1, net.n2, self.M, net.n1 * self.M, self.n, np.asarray(self.scheme.d0, float), float(net.A))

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

    @cached_property
    def _bands(self):
        """D as diagonals ``[(k, d_k)]`` with ``D[i, i - k] = d_k[i - k]`` (k >= 0), or None when D is dense.

        A finite-difference D has a few sub-diagonals; applying it by slicing
        avoids the per-call overhead of a sparse product.
        """
        D = self._D
        if not sp.issparse(D):
            return None
        coo = D.tocoo()
        lags = coo.row - coo.col
        if np.any(lags < 0):
            return None
        bands = []
        for k in np.unique(lags):
            d = np.zeros(self.M - int(k))
            sel = lags == k
            d[coo.col[sel]] = coo.data[sel]
            bands.append((int(k), d))
        return bands

    @cached_property
    def _DT(self):
        D = self._D
        return None if sp.issparse(D) else np.ascontiguousarray(D.T)

    # --- right-hand side ---
    def transport(self, xi2: np.ndarray, xi2_in: np.ndarray) -> np.ndarray:
        """Discrete ``d xi2/dz`` at the state nodes, shape (n2, M), g/l/m."""
        bands = self._bands
        if bands is not None:
            grad = np.zeros(xi2.shape)
            for k, d in bands:
                if k == 0:
                    grad += d * xi2
                else:
                    grad[:, k:] += d * xi2[:, :-k]
        elif self._DT is not None:
            grad = xi2 @ self._DT
        else:
            grad = (self._D @ xi2.T).T
        grad += xi2_in[:, None] * self._layout[5]
        return grad

    def rhs(self, t: float, x: np.ndarray, F: float, xi2_in: np.ndarray) -> np.ndarray:
        """dx/dt, g/l/h, for flow ``F`` (m^3/h) and inlet concentrations ``xi2_in`` (n2,), g/l."""
        n1, n2, M, k, n, _, A = self._layout
        xi2 = x[k:].reshape(n2, M)
        s1, s2 = self.network.source_terms(x[:k].reshape(n1, M), xi2)
        out = np.empty(n)
        out[:k] = s1.ravel()
        d2 = self.transport(xi2, np.asarray(xi2_in, float))
        d2 *= -(F / A)
        d2 += s2
        out[k:] = d2.ravel()
        return out

    # --- node-major layout (for banded solvers) ---
    @cached_property
    def node_order(self) -> np.ndarray:
        """Permutation ``perm`` with ``x[perm]`` node-major: ``[comp 0..c-1 at node 1, at node 2, ...]``."""
        c = self.network.n1 + self.network.n2
        return np.arange(self.n).reshape(c, self.M).T.ravel()

    @cached_property
    def band_widths(self) -> tuple[int, int] | None:
        """(lower, upper) bandwidths of the Jacobian in node-major order, or None if D is not banded."""
        if self._bands is None:
            return None
        c = self.network.n1 + self.network.n2
        kmax = max(k for k, _ in self._bands)
        return max(kmax * c, c - 1), c - 1

    def rhs_node_major(self, y: np.ndarray, F: float, xi2_in: np.ndarray) -> np.ndarray:
        """:meth:`rhs` for a node-major state ``y = x[node_order]``, returned node-major."""
        n1, n2, M, _, _, _, A = self._layout
        Y = y.reshape(M, n1 + n2)
        xi2 = Y[:, n1:].T
        s1, s2 = self.network.source_terms(Y[:, :n1].T, xi2)
        out = np.empty((M, n1 + n2))
        out[:, :n1] = s1.T
        d2 = self.transport(xi2, xi2_in)
        d2 *= -(F / A)
        d2 += s2
        out[:, n1:] = d2.T
        return out.ravel()

    @cached_property
    def _banded_index(self):
        """Flat indices into the (ml + mu + 1, n) LAPACK band storage of the reaction and transport entries."""
        net = self.network
        n1, n2, M = net.n1, net.n2, self.M
        c = n1 + n2
        ml, mu = self.band_widths
        width = self.n
        node = np.arange(M)
        reac = np.empty((c, c, M), dtype=np.intp)
        for a in range(c):
            for b in range(c):
                row, col = node * c + a, node * c + b
                reac[a, b] = (row - col + mu) * width + col
        trans = []
        for k, d in self._bands:
            i = np.arange(k, M)
            for comp in range(n2):
                row, col = i * c + n1 + comp, (i - k) * c + n1 + comp
                trans.append(((row - col + mu) * width + col, d))
        return (ml + mu + 1, width), reac, trans

    def jacobian_banded(self, y: np.ndarray, F: float) -> np.ndarray:
        """d(rhs)/dx in node-major order at a node-major state y, as LAPACK band storage.

        ``J[i - j + mu, j] = d rhs_i / d y_j`` with ``(ml, mu) = band_widths``;
        shape (ml + mu + 1, n).
        """
        net = self.network
        n1, M = net.n1, self.M
        Y = y.reshape(M, n1 + net.n2)
        blocks = self._reaction_blocks(Y[:, :n1].T, Y[:, n1:].T)
        shape, reac, trans = self._banded_index
        out = np.zeros(shape)
        flat = out.reshape(-1)
        flat[reac.ravel()] = blocks.ravel()
        scale = -(F / net.A)
        for idx, d in trans:
            flat[idx] += scale * d
        return out

    def _reaction_blocks(self, xi1, xi2):
        """Per node, the (n1+n2) x (n1+n2) block ``[K1; K2] @ [J1 J2]``, shape (c, c, M)."""
        net = self.network
        J1, J2 = net.jacobian_of_rates(xi1, xi2)
        K = np.vstack([net.K1, net.K2])
        Jr = np.concatenate([J1, J2], axis=1)  # (m, n1+n2, M)
        return np.einsum("ar,rbj->abj", K, Jr)

    def jacobian(self, x: np.ndarray, F: float):
        """d(rhs)/dx at x: dense ndarray for collocation, CSC sparse for finite differences."""
        net = self.network
        n1, n2, M = net.n1, net.n2, self.M
        xi1, xi2 = self.unpack(x)
        blocks = self._reaction_blocks(xi1, xi2)  # (n1+n2, n1+n2, M)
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
        flat = full.reshape(-1, full.shape[-1])
        if sp.issparse(L):
            out = _apply_sparse_rows(sp.csr_matrix(L), flat)
        else:
            out = flat @ np.asarray(L).T
        return out.reshape(values.shape[:-1] + (-1,))

    def extrapolate_inlet(self, values: np.ndarray) -> np.ndarray:
        """Value at z = 0 of a field known only at the state nodes (fixed components)."""
        z = self.scheme.z
        if self.scheme.sparse:
            # linear extrapolation from the first two grid points
            return 2.0 * values[..., 0] - values[..., 1]
        from fbr_core.spatial.collocation import lagrange_matrix

        w = lagrange_matrix(z, np.array([0.0]))[0]
        return values @ w


def _apply_sparse_rows(L: sp.csr_matrix, V: np.ndarray) -> np.ndarray:
    """``V @ L.T`` for a sparse L with few entries per row, by gathering columns of V (shape (k, nz))."""
    counts = np.diff(L.indptr)
    width = int(counts.max()) if counts.size else 0
    rows = np.repeat(np.arange(L.shape[0]), counts)
    pos = np.arange(L.nnz) - np.repeat(L.indptr[:-1], counts)
    idx = np.zeros((L.shape[0], width), dtype=np.intp)
    w = np.zeros((L.shape[0], width))
    idx[rows, pos] = L.indices
    w[rows, pos] = L.data
    out = np.zeros((V.shape[0], L.shape[0]))
    for k in range(width):
        out += V[:, idx[:, k]] * w[:, k]
    return out
