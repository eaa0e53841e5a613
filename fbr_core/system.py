"""Model + spatial scheme -> a system of ODEs (method of lines).

The scheme is any :class:`~fbr_core.spatial.base.SpatialScheme` (the
contract is written there, item by item).  The state vector is
``x = [xi1.ravel(), xi2.ravel()]`` with xi1 of shape (n1, M) and xi2 of
shape (n2, M): component-major.

The right-hand side has two parts: the kinetics (``network.source_terms``,
node by node) and the linear part of the flowing components' balance,
listed once in :attr:`DiscreteSystem.linear_terms` and assembled by
:class:`LinearTransport`.  Every path reads that one description: the
vectorised :meth:`~DiscreteSystem.rhs`, the node-major
:meth:`~DiscreteSystem.rhs_node_major`, the Jacobians, the sparsity
pattern, :meth:`~DiscreteSystem.flow_derivative`, the plain-float kernels
of :mod:`fbr_core.solvers.kernels` and the spectrum's triangular shortcut
(:mod:`fbr_core.analysis.stability`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np
import scipy.sparse as sp

from fbr_core.model.network import ReactionNetwork
from fbr_core.spatial.base import SpatialScheme, dispersion_operator

__all__ = ["DiscreteSystem", "LinearTerm", "LinearTransport"]


@dataclass(frozen=True, eq=False)
class LinearTerm:
    """One linear term of every flowing component's balance: ``c(F) (D xi2 + d0 xi2_in)``.

    Attributes
    ----------
    name : str
        What the term models ("advection", "dispersion").
    D : ndarray or scipy sparse matrix, shape (M, M)
        The operator on the state nodes.
    d0 : ndarray, shape (M,)
        Its column of the inlet value.
    flow_scaled : bool
        True: ``c(F) = -(F/A)`` and ``D``, ``d0`` are in 1/m (advection, ``D`` the
        scheme's d/dz).  False: ``c = 1`` and ``D``, ``d0`` are in 1/h (an
        F-independent term, e.g. axial dispersion ``Dax (D2 xi2 + d20 xi2_in)``
        gives ``D = Dax D2``, ``d0 = Dax d20``).
    """

    name: str
    D: Any
    d0: np.ndarray
    flow_scaled: bool = True


class _Operator:
    """``xi2 -> D xi2 + d0 xi2_in`` for every flowing component, applied the cheapest way for D's structure."""

    def __init__(self, terms, sparse: bool):
        if len(terms) == 1:
            D, d0 = terms[0].D, np.asarray(terms[0].d0, float)
        else:
            D, d0 = sum(_matrix(t.D, sparse) for t in terms), sum(np.asarray(t.d0, float) for t in terms)
        self.D, self.d0 = _matrix(D, sparse), d0
        self.bands = _bands_of(self.D) if sparse else None
        self._DT = None if sparse else np.ascontiguousarray(self.D.T)

    def apply(self, xi2: np.ndarray, xi2_in: np.ndarray) -> np.ndarray:
        """``D xi2 + d0 xi2_in`` at the state nodes, shape (n2, M), for xi2 (n2, M) and xi2_in (n2,)."""
        if self.bands is not None:
            out = np.zeros(xi2.shape)
            M = xi2.shape[1]
            for k, d in self.bands:
                if k == 0:
                    out += d * xi2
                elif k > 0:
                    out[:, k:] += d * xi2[:, : M - k]
                else:
                    out[:, : M + k] += d * xi2[:, -k:]
        elif self._DT is not None:
            out = xi2 @ self._DT
        else:
            out = (self.D @ xi2.T).T
        out += xi2_in[:, None] * self.d0
        return out


def _matrix(D, sparse: bool):
    """D as CSR (``sparse``) or as a float ndarray."""
    if sparse:
        return D.tocsr() if sp.issparse(D) else sp.csr_matrix(D)
    return np.asarray(D.toarray() if sp.issparse(D) else D, float)


def _bands_of(D: sp.csr_matrix) -> list:
    """D as diagonals ``[(k, d_k)]``: ``D[i, i - k] = d_k[min(i, i - k)]`` (k < 0 above the diagonal).

    A finite-difference operator has a few diagonals; applying it by slicing
    avoids the per-call overhead of a sparse product.
    """
    coo = D.tocoo()
    M = D.shape[0]
    lags = coo.row - coo.col
    bands = []
    for k in np.unique(lags):
        sel = lags == k
        d = np.zeros(M - abs(int(k)))
        d[np.minimum(coo.row[sel], coo.col[sel])] = coo.data[sel]
        bands.append((int(k), d))
    return bands


class LinearTransport:
    """The linear part of every flowing component's balance: ``-(F/A) (Df xi2 + df xi2_in) + (Dc xi2 + dc xi2_in)``.

    ``Df``, ``df`` sum the flow-scaled :class:`LinearTerm` s (advection),
    ``Dc``, ``dc`` the others (axial dispersion when ``network.Dax > 0``, else absent).  The same operator acts on
    each flowing component.

    Parameters
    ----------
    terms : sequence of LinearTerm
        At least one flow-scaled term (the flowing components flow).
    A : float
        Cross-section, m^2.
    """

    def __init__(self, terms, A: float):
        terms = tuple(terms)
        flow = [t for t in terms if t.flow_scaled]
        fixed = [t for t in terms if not t.flow_scaled]
        if not flow:
            raise ValueError("the linear terms need a flow-scaled one (advection)")
        self.terms, self.A = terms, float(A)
        self.sparse = all(sp.issparse(t.D) for t in terms)
        self.flow = _Operator(flow, self.sparse)
        self.fixed = _Operator(fixed, self.sparse) if fixed else None
        #: (flow_scaled, operator) of every group present
        self.groups = ((True, self.flow),) + (((False, self.fixed),) if fixed else ())

    def __call__(self, xi2: np.ndarray, xi2_in: np.ndarray, F: float) -> np.ndarray:
        """The linear part of ``d xi2/dt`` at flow F (m^3/h), shape (n2, M), g/l/h."""
        out = self.flow.apply(xi2, xi2_in)
        out *= self.scale(True, F)
        if self.fixed is not None:
            out += self.fixed.apply(xi2, xi2_in)
        return out

    def scale(self, flow_scaled: bool, F: float) -> float:
        """The coefficient of a group at flow F (m^3/h): ``-(F/A)`` (m/h) for the flow-scaled terms, else 1."""
        return -(F / self.A) if flow_scaled else 1.0

    def flow_derivative(self, xi2: np.ndarray, xi2_in: np.ndarray) -> np.ndarray:
        """d/dF of :meth:`__call__`: ``-(1/A) (Df xi2 + df xi2_in)``, shape (n2, M), g/l/h per m^3/h."""
        return -(1.0 / self.A) * self.flow.apply(xi2, xi2_in)

    def matrix(self, F: float):
        """The (M, M) operator on each flowing component at flow F (m^3/h), 1/h: dense, or CSR when sparse."""
        L = self.scale(True, F) * self.flow.D
        return L if self.fixed is None else L + self.fixed.D

    @cached_property
    def pattern(self) -> sp.csr_matrix:
        """Nonzero pattern (1.0 entries) of the operator, the union over the terms, (M, M)."""
        P = sum((sp.csr_matrix(op.D) != 0).astype(float) for _, op in self.groups)
        return (P != 0).astype(float) if len(self.groups) > 1 else P

    @cached_property
    def lower_triangular(self) -> bool:
        """True when no term couples a node to a downstream one (the operator is lower triangular)."""
        return sp.triu(self.pattern, k=1).nnz == 0

    @cached_property
    def lags(self) -> tuple[int, int] | None:
        """(lowest, highest) diagonal ``i - j`` of the operator, or None when it is dense."""
        if not self.sparse:
            return None
        ks = [k for _, op in self.groups for k, _ in op.bands] or [0]
        return min(min(ks), 0), max(max(ks), 0)


@dataclass(frozen=True, eq=False)
class DiscreteSystem:
    """The network discretised in space by ``scheme``.

    Parameters
    ----------
    network : ReactionNetwork
        The model.
    scheme : SpatialScheme
        The spatial method (its H must equal the network's).
    """

    network: ReactionNetwork
    scheme: SpatialScheme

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
    def layout(self) -> tuple[int, int, int, int, int]:
        """The sizes of the state vector (read-only, computed once): ``(n1, n2, M, n1 * M, n)``.

        ``n1`` fixed and ``n2`` flowing components, ``M`` nodes per
        component; the flowing components' states start at index ``n1 * M``
        and the vector has ``n`` entries.
        """
        net = self.network
        return net.n1, net.n2, self.M, net.n1 * self.M, self.n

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

    # --- the linear part: declared once, read by every path ---
    @cached_property
    def linear_terms(self) -> tuple[LinearTerm, ...]:
        """The linear terms of the flowing components' balance: the one place such a model term is added.

        Today the advection ``-(F/A) d xi2/dz`` with the scheme's ``D``,
        ``d0``.  An F-independent term (axial dispersion ``Dax (D2 xi2 +
        d20 xi2_in)``) is one more ``LinearTerm(..., flow_scaled=False)``
        here; :attr:`transport_operator` carries it to every path.  With
        ``network.Dax > 0`` it is there: the scheme's dispersion operator
        (:func:`~fbr_core.spatial.base.dispersion_operator`, Danckwerts
        conditions, F-independent; the inlet's flow-coupled part stays in the
        advection's ``d0``).
        """
        advection = LinearTerm("advection", self.scheme.D, self.scheme.d0, flow_scaled=True)
        Dax = self.network.Dax
        if Dax == 0:
            return (advection,)
        D2, d20 = dispersion_operator(self.scheme)
        return advection, LinearTerm("dispersion", Dax * D2, Dax * np.asarray(d20, float), flow_scaled=False)

    @cached_property
    def transport_operator(self) -> LinearTransport:
        """:attr:`linear_terms` assembled (see :class:`LinearTransport`)."""
        return LinearTransport(self.linear_terms, self.network.A)

    @cached_property
    def inlet_side_weights(self) -> np.ndarray | None:
        """w (M,) with ``xi2(0+) = xi2 @ w`` inside the bed (dimensionless), or None when it is the feed.

        None for plug flow (``Dax = 0``, the value at z = 0 is the feed) and for a
        scheme without the contract's dispersive inlet; else the scheme's F-independent
        weights (Danckwerts' inlet jump, collocation).
        """
        make = getattr(self.scheme, "dispersive_inlet_weights", None)
        if self.network.Dax == 0 or not callable(make):
            return None
        return np.asarray(make(), float)

    @cached_property
    def fixed_outlet_weights(self) -> np.ndarray | None:
        """w (1 + M,) with the F-independent linear terms at the outlet ``= w @ [xi2_in, xi2]`` (1/h), or None.

        The outlet row of the non-flow-scaled group of :attr:`transport_operator`
        (axial dispersion: ``Dax [d20[-1], D2[-1, :]]``), the term the outlet's
        balance adds to ``-(F/A) G`` and the kinetics; None in plug flow (no such term).
        """
        fixed = self.transport_operator.fixed
        if fixed is None:
            return None
        D = fixed.D
        row = np.asarray(D[[-1]].toarray()).ravel() if sp.issparse(D) else np.asarray(D, float)[-1]
        return np.concatenate([[float(fixed.d0[-1])], row])

    def transport(self, xi2: np.ndarray, xi2_in: np.ndarray) -> np.ndarray:
        """The flow-scaled terms without their factor ``-(F/A)``: discrete ``d xi2/dz``, shape (n2, M), g/l/m."""
        return self.transport_operator.flow.apply(xi2, xi2_in)

    def flow_derivative(self, x: np.ndarray, xi2_in) -> np.ndarray:
        """d(rhs)/dF at state x, (n,), g/l/h per m^3/h: ``-(1/A) d xi2/dz`` on the flowing rows, 0 elsewhere."""
        _, xi2 = self.unpack(x)
        dF = np.zeros(self.n)
        dF[self.layout[3] :] = self.transport_operator.flow_derivative(xi2, np.asarray(xi2_in, float)).ravel()
        return dF

    # --- right-hand side ---
    def rhs(self, t: float, x: np.ndarray, F: float, xi2_in: np.ndarray) -> np.ndarray:
        """dx/dt, g/l/h, for flow ``F`` (m^3/h) and inlet concentrations ``xi2_in`` (n2,), g/l."""
        n1, n2, M, k, n = self.layout
        xi2 = x[k:].reshape(n2, M)
        s1, s2 = self.network.source_terms(x[:k].reshape(n1, M), xi2)
        out = np.empty(n)
        out[:k] = s1.ravel()
        d2 = self.transport_operator(xi2, np.asarray(xi2_in, float), F)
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
        """(lower, upper) bandwidths of the Jacobian in node-major order, or None if the operator is dense."""
        lags = self.transport_operator.lags
        if lags is None:
            return None
        c = self.network.n1 + self.network.n2
        return max(lags[1] * c, c - 1), max(-lags[0] * c, c - 1)

    def rhs_node_major(self, y: np.ndarray, F: float, xi2_in: np.ndarray) -> np.ndarray:
        """:meth:`rhs` for a node-major state ``y = x[node_order]``, returned node-major."""
        n1, n2, M, _, _ = self.layout
        Y = y.reshape(M, n1 + n2)
        xi2 = Y[:, n1:].T
        s1, s2 = self.network.source_terms(Y[:, :n1].T, xi2)
        out = np.empty((M, n1 + n2))
        out[:, :n1] = s1.T
        d2 = self.transport_operator(xi2, xi2_in, F)
        d2 += s2
        out[:, n1:] = d2.T
        return out.ravel()

    @cached_property
    def _banded_index(self):
        """Flat indices into the (ml + mu + 1, n) LAPACK band storage of the reaction and linear entries.

        Returns ``(shape, reac, linear)`` with ``linear`` a list of
        ``(flow_scaled, index, values)``, one per diagonal and flowing component.
        """
        n1, n2, M, _, width = self.layout
        c = n1 + n2
        ml, mu = self.band_widths
        node = np.arange(M)
        reac = np.empty((c, c, M), dtype=np.intp)
        for a in range(c):
            for b in range(c):
                row, col = node * c + a, node * c + b
                reac[a, b] = (row - col + mu) * width + col
        linear = []
        for flow_scaled, op in self.transport_operator.groups:
            for k, d in op.bands:
                i = np.arange(max(k, 0), M + min(k, 0))
                for comp in range(n2):
                    row, col = i * c + n1 + comp, (i - k) * c + n1 + comp
                    linear.append((flow_scaled, (row - col + mu) * width + col, d))
        return (ml + mu + 1, width), reac, linear

    def jacobian_banded(self, y: np.ndarray, F: float) -> np.ndarray:
        """d(rhs)/dx in node-major order at a node-major state y, as LAPACK band storage.

        ``J[i - j + mu, j] = d rhs_i / d y_j`` with ``(ml, mu) = band_widths``;
        shape (ml + mu + 1, n).
        """
        n1, n2, M, _, _ = self.layout
        Y = y.reshape(M, n1 + n2)
        blocks = self._reaction_blocks(Y[:, :n1].T, Y[:, n1:].T)
        shape, reac, linear = self._banded_index
        out = np.zeros(shape)
        flat = out.reshape(-1)
        flat[reac.ravel()] = blocks.ravel()
        scale = self.transport_operator.scale
        for flow_scaled, idx, d in linear:
            flat[idx] += scale(flow_scaled, F) * d
        return out

    def _reaction_blocks(self, xi1, xi2):
        """Per node, the (n1+n2) x (n1+n2) block ``[K1; K2] @ [J1 J2]``, shape (c, c, M)."""
        net = self.network
        J1, J2 = net.jacobian_of_rates(xi1, xi2)
        K = np.vstack([net.K1, net.K2])
        Jr = np.concatenate([J1, J2], axis=1)  # (m, n1+n2, M)
        return np.einsum("ar,rbj->abj", K, Jr)

    def jacobian(self, x: np.ndarray, F: float):
        """d(rhs)/dx at x: dense ndarray for a dense operator (collocation), CSC sparse for a sparse one."""
        n1, n2, M, _, n = self.layout
        xi1, xi2 = self.unpack(x)
        blocks = self._reaction_blocks(xi1, xi2)  # (n1+n2, n1+n2, M)
        ncomp = n1 + n2
        L = self.transport_operator.matrix(F)
        if sp.issparse(L):
            idx = np.arange(M)
            rows = [a * M + idx for a in range(ncomp) for b in range(ncomp)]
            cols = [b * M + idx for a in range(ncomp) for b in range(ncomp)]
            Jreac = sp.csr_matrix((blocks.reshape(-1), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n))
            T = sp.block_diag([sp.csr_matrix((n1 * M, n1 * M))] + [L] * n2, format="csr")
            return (Jreac + T).tocsc()
        J = np.zeros((n, n))
        for a in range(ncomp):
            for b in range(ncomp):
                J[a * M : (a + 1) * M, b * M : (b + 1) * M] = np.diag(blocks[a, b])
        for c in range(n2):
            s = (n1 + c) * M
            J[s : s + M, s : s + M] += L
        return J

    @cached_property
    def jac_sparsity(self):
        """Sparsity pattern of the Jacobian (for SciPy's finite-difference Jacobian)."""
        n1, n2, M, _, _ = self.layout
        ncomp = n1 + n2
        eye = sp.identity(M, format="csr")
        P = self.transport_operator.pattern
        blocks = [[eye for _ in range(ncomp)] for _ in range(ncomp)]
        for c in range(n2):
            blocks[n1 + c][n1 + c] = ((eye + P) != 0).astype(float)
        return sp.bmat(blocks, format="csr")

    # --- evaluation along the bed ---
    def inlet_side(self, values: np.ndarray, inlet_values: np.ndarray, F=None) -> np.ndarray:
        """Value of a flowing field inside the bed at z = 0+, g/l, shape ``values.shape[:-1]``.

        The feed ``inlet_values`` in plug flow (and for a scheme without the contract's dispersive inlet).
        With dispersion, at flow F (m^3/h, scalar or shape ``values.shape[:-2]``)
        Danckwerts' ``v (u0 - u_in) = Dax (a0 u0 + a @ u)`` solved for u0 with the
        interpolant's inlet slope (``v - Dax a0 > 0``: a0 < 0 for increasing nodes);
        without F the F-independent :attr:`inlet_side_weights`.
        """
        inlet_values = np.asarray(inlet_values, float)
        slope = getattr(self.scheme, "inlet_slope_weights", None)
        if self.inlet_side_weights is None or not callable(slope):
            return inlet_values
        if F is None:
            return values @ self.inlet_side_weights
        a0, a = slope()
        Dax = self.network.Dax
        v = np.asarray(F, float) / self.network.A
        v = v.reshape(v.shape + (1,) * (inlet_values.ndim - v.ndim))
        return (v * inlet_values + Dax * (values @ a)) / (v - Dax * a0)

    def profile(self, values: np.ndarray, inlet_values: np.ndarray | None, z_eval: np.ndarray, F=None) -> np.ndarray:
        """Continuous profile through the scheme's interpolant.

        Parameters
        ----------
        values : ndarray, shape (..., M)
            Values at the state nodes.
        inlet_values : ndarray, shape (...) or None
            Values at z = 0 (the feed of a flowing component).  None for a fixed
            component, whose inlet value is extrapolated from the interpolant of
            the state nodes.  With :attr:`inlet_side_weights` (dispersion) the
            interpolant reads the value inside the bed at 0+ instead (:meth:`inlet_side`).
        F : float or ndarray or None
            Flow rate(s), m^3/h (scalar, or shape ``values.shape[:-2]``): with
            dispersion, the inlet-side value from Danckwerts' condition.
        z_eval : ndarray, shape (nz,)
            Positions, m.

        Returns
        -------
        ndarray, shape (..., nz)
        """
        values = np.asarray(values, float)
        if inlet_values is None:
            inlet_values = self.extrapolate_inlet(values)
        else:
            inlet_values = self.inlet_side(values, inlet_values, F)
        full = np.concatenate([np.asarray(inlet_values, float)[..., None], values], axis=-1)
        L = self.scheme.interpolation_matrix(z_eval)
        flat = full.reshape(-1, full.shape[-1])
        if sp.issparse(L):
            out = _apply_sparse_rows(sp.csr_matrix(L), flat)
        else:
            out = flat @ np.asarray(L).T
        return out.reshape(values.shape[:-1] + (-1,))

    def extrapolate_inlet(self, values: np.ndarray) -> np.ndarray:
        """Value at z = 0 of a field known only at the state nodes (fixed components): the scheme's extrapolation."""
        return self.scheme.extrapolate_inlet(values)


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
