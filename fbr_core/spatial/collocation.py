"""Orthogonal collocation on Jacobi nodes (paper §3, eqs 6-9), global or on equal finite elements of the bed.

The interior nodes are the roots of the Jacobi polynomial P_p^(alpha, beta)
orthogonal on [0, 1] for the weight ``z**beta * (1 - z)**alpha`` (paper §5);
the inlet z = 0 and the outlet z = 1 are added, and everything is scaled by
the bed height H.  The Lagrange differentiation matrix is built from
barycentric weights (Berrut & Trefethen 2004), which is stable for any node
set, with the diagonal taken as minus the off-diagonal row sum so that the
derivative of a constant is exactly zero.

With ``elements = E > 1`` (:class:`ElementCollocation`) the bed is cut into
E equal elements, each an instance of that global scheme on its own length,
chained by continuity: each element's inlet is the upstream element's outlet.

Both give the scheme contract's dispersion operator
(``dispersion()``, Danckwerts conditions, F-independent, the outlet still a
state): :mod:`fbr_core.spatial.collocation_dispersion` says how and why.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import scipy.sparse as sp
from scipy.special import roots_jacobi

from fbr_core.errors import InputError
from fbr_core.fields import integer, number
from fbr_core.spatial.base import SCHEMES, SchemeSpec
from fbr_core.spatial.collocation_dispersion import dispersion_matrices, inlet_side_weights

__all__ = [
    "jacobi_roots",
    "jacobi_recurrence_roots",
    "barycentric_weights",
    "differentiation_matrix",
    "lagrange_matrix",
    "Collocation",
    "ElementCollocation",
    "collocation_scheme",
    "element_gain",
]


def jacobi_roots(p: int, alpha: float, beta: float) -> np.ndarray:
    """Roots of P_p^(alpha, beta) on [0, 1] (weight ``z^beta (1-z)^alpha``).

    Computed by the Golub-Welsch eigenvalue method (``scipy.special.roots_jacobi``
    on [-1, 1], whose weight ``(1-x)^alpha (1+x)^beta`` maps to the paper's
    weight under ``z = (x + 1) / 2``).

    Parameters
    ----------
    p : int
        Number of roots, p >= 1.
    alpha, beta : float
        Jacobi exponents, both > -1.

    Returns
    -------
    ndarray, shape (p,)
        Increasing roots in (0, 1), dimensionless.
    """
    if int(p) != p or p < 1:
        raise ValueError(f"p must be an integer >= 1, got {p!r}")
    if not (alpha > -1 and beta > -1):
        raise ValueError(f"alpha and beta must be > -1, got alpha={alpha!r}, beta={beta!r}")
    return _jacobi_roots(int(p), float(alpha), float(beta)).copy()


@functools.lru_cache(maxsize=256)
def _jacobi_roots(p: int, alpha: float, beta: float) -> np.ndarray:
    # every run of the same settings builds its scheme again: the eigenvalue problem is solved once
    x, _ = roots_jacobi(p, alpha, beta)
    return np.sort((x + 1.0) / 2.0)


def jacobi_recurrence_roots(p: int, alpha: float, beta: float) -> np.ndarray:
    """Roots from the paper's three-term recurrence for monic Jacobi polynomials on [0, 1].

    ``P_n(z) = (z - g_n) P_{n-1}(z) - h_n P_{n-2}(z)``, n = 1..p, with
    ``h_n = (n-1)(n+a-1)(n+b-1)(n+a+b-1) / ((2n+a+b-1)(2n+a+b-2)^2(2n+a+b-3))``
    and ``g_n = (1 + (b^2 - a^2) / ((2n+a+b-1)^2 - 1)) / 2`` (``g_1 = (b+1)/(a+b+2)``),
    where b = beta is the exponent of z in the weight.  The scanned paper
    prints ``a^2 - b^2`` in g_n; taken literally that yields the nodes
    mirrored about z = 1/2 (0.037, 0.187, ...), not the nodes it tabulates
    (0.31213, ...), so the sign here is the one that reproduces the table.
    The roots are the eigenvalues of the symmetric tridiagonal matrix built
    from g_n and sqrt(h_n): an independent check of :func:`jacobi_roots`.
    """
    a, b = float(alpha), float(beta)
    n = np.arange(1, p + 1, dtype=float)
    g = np.empty(p)
    g[0] = (b + 1.0) / (a + b + 2.0)
    if p > 1:
        s = 2 * n[1:] + a + b
        g[1:] = 0.5 * (1.0 + (b * b - a * a) / ((s - 1.0) ** 2 - 1.0))
    m = n[1:]
    sm = 2 * m + a + b
    h = (m - 1) * (m + a - 1) * (m + b - 1) * (m + a + b - 1) / (
        (sm - 1) * (sm - 2) ** 2 * (sm - 3)
    )
    J = np.diag(g) + np.diag(np.sqrt(h), 1) + np.diag(np.sqrt(h), -1)
    return np.sort(np.linalg.eigvalsh(J))


def barycentric_weights(nodes: np.ndarray) -> np.ndarray:
    """Barycentric weights ``w_j = 1 / prod_{k != j} (x_j - x_k)``, rescaled to max |w| = 1."""
    x = np.asarray(nodes, dtype=float)
    diff = x[:, None] - x[None, :]
    np.fill_diagonal(diff, 1.0)
    # log-sum to avoid overflow for many nodes
    logabs = np.sum(np.log(np.abs(diff)), axis=1)
    sign = np.prod(np.sign(diff), axis=1)
    w = sign * np.exp(-(logabs - logabs.min()))
    return w / np.max(np.abs(w))


def differentiation_matrix(nodes: np.ndarray) -> np.ndarray:
    """Lagrange differentiation matrix ``D[i, j] = dl_j/dx (x_i)`` on the given nodes."""
    x = np.asarray(nodes, dtype=float)
    w = barycentric_weights(x)
    diff = x[:, None] - x[None, :]
    np.fill_diagonal(diff, 1.0)
    D = (w[None, :] / w[:, None]) / diff
    np.fill_diagonal(D, 0.0)
    np.fill_diagonal(D, -D.sum(axis=1))
    return D


def lagrange_matrix(nodes: np.ndarray, x_eval: np.ndarray) -> np.ndarray:
    """Matrix ``L[k, j] = l_j(x_eval[k])`` of the Lagrange basis (barycentric form 2)."""
    x = np.asarray(nodes, dtype=float)
    xe = np.atleast_1d(np.asarray(x_eval, dtype=float))
    w = barycentric_weights(x)
    diff = xe[:, None] - x[None, :]
    exact = diff == 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        terms = w[None, :] / diff
        L = terms / terms.sum(axis=1, keepdims=True)
    rows = exact.any(axis=1)
    if rows.any():
        L[rows] = exact[rows].astype(float)
    return L


@dataclass(frozen=True)
class Collocation:
    """Orthogonal collocation on p interior Jacobi nodes plus inlet and outlet.

    Parameters
    ----------
    p : int
        Number of interior collocation points (>= 1).
    alpha, beta : float
        Jacobi exponents (> -1); the weight on [0, 1] is ``z^beta (1-z)^alpha``.
    H : float
        Bed height, m.
    """

    p: int = 4
    alpha: float = 0.0
    beta: float = 4.0
    H: float = 1.0
    name: str = field(default="collocation", init=False)

    def __post_init__(self):
        if isinstance(self.p, bool) or int(self.p) != self.p or self.p < 1:
            raise ValueError(f"p must be an integer >= 1, got {self.p!r}")
        if not (np.isfinite(self.alpha) and self.alpha > -1):
            raise ValueError(f"alpha must be a finite number > -1, got {self.alpha!r}")
        if not (np.isfinite(self.beta) and self.beta > -1):
            raise ValueError(f"beta must be a finite number > -1, got {self.beta!r}")
        if not (np.isfinite(self.H) and self.H > 0):
            raise ValueError(f"H must be a finite number > 0 m, got {self.H!r}")
        object.__setattr__(self, "p", int(self.p))

    @cached_property
    def unit_nodes(self) -> np.ndarray:
        """All p + 2 nodes on [0, 1]: inlet, the Jacobi roots, outlet."""
        return np.concatenate(([0.0], jacobi_roots(self.p, self.alpha, self.beta), [1.0]))

    @cached_property
    def nodes(self) -> np.ndarray:
        """All p + 2 nodes z_0 .. z_{p+1}, m."""
        return self.unit_nodes * self.H

    @cached_property
    def full_matrix(self) -> np.ndarray:
        """(p+2) x (p+2) differentiation matrix on all nodes, 1/m."""
        return differentiation_matrix(self.unit_nodes) / self.H

    @cached_property
    def B(self) -> np.ndarray:
        """The paper's b_ij: rows i = 1..p+1, columns j = 0..p+1, 1/m."""
        return self.full_matrix[1:, :]

    # --- the spatial-scheme contract (fbr_core.spatial.base.SpatialScheme) ---
    @property
    def z(self) -> np.ndarray:
        """Positions of the state nodes z_1 .. z_{p+1}, m."""
        return self.nodes[1:]

    @property
    def D(self) -> np.ndarray:
        """d/dz on the state nodes (columns j = 1..p+1), 1/m."""
        return self.B[:, 1:]

    @property
    def d0(self) -> np.ndarray:
        """Inlet column b_i0, 1/m."""
        return self.B[:, 0]

    sparse = False

    @property
    def label(self) -> str:
        return f"collocation p={self.p}, alpha={self.alpha:g}, beta={self.beta:g}"

    def interpolation_matrix(self, z_eval: np.ndarray) -> np.ndarray:
        """Lagrange basis on all nodes evaluated at ``z_eval`` (m), shape (nz, p+2)."""
        return lagrange_matrix(self.nodes, z_eval)

    @cached_property
    def quadrature_weights(self) -> np.ndarray:
        """Weights w_j (m) with ``sum_j w_j f(z_j) = int_0^H f dz`` for the interpolant of f."""
        xg, wg = np.polynomial.legendre.leggauss(self.p + 4)
        zg = (xg + 1.0) / 2.0 * self.H
        return (wg * self.H / 2.0) @ self.interpolation_matrix(zg)

    @cached_property
    def _inlet_weights(self) -> np.ndarray:
        return lagrange_matrix(self.z, np.array([0.0]))[0]

    def extrapolate_inlet(self, values: np.ndarray) -> np.ndarray:
        """Value at z = 0 of the polynomial through the state nodes' ``values`` (..., p+1)."""
        return np.asarray(values, float) @ self._inlet_weights

    def dispersion(self):
        """The contract's dispersion operator ``(D2, d20)``, 1/m^2.

        See :func:`~fbr_core.spatial.collocation_dispersion.dispersion_matrices`.
        """
        return self._dispersion

    @cached_property
    def _dispersion(self):
        return dispersion_matrices(self.full_matrix, self.nodes, self.d0, 1, False)

    def dispersive_inlet_weights(self) -> np.ndarray:
        """The contract's dispersive inlet: w (p+1,) with ``u(0+) = w @ u`` under dispersion (dimensionless)."""
        return inlet_side_weights(self.full_matrix, self.nodes, 1)

    def inlet_slope_weights(self):
        """The contract's dispersive inlet: ``(a0, a)``, 1/m, the interpolant's slope at z = 0, ``a0 u(0) + a @ u``."""
        return float(self.full_matrix[0, 0]), self.full_matrix[0, 1:].copy()


@dataclass(frozen=True)
class ElementCollocation:
    """Orthogonal collocation on E equal finite elements of the bed.

    Each element [z_e, z_{e+1}] of length h = H / E carries the p interior
    Jacobi(alpha, beta) nodes of :class:`Collocation` mapped onto it plus its
    two ends, and the element's own differentiation matrix (the global one
    on [0, h]).  Without dispersion the balance is first-order hyperbolic:
    the value is continuous and each element's inlet is the outlet of the
    element upstream, so the state nodes are the p interior nodes of every
    element followed by its right end, M = E (p + 1) per component, and
    ``D`` is block lower bidiagonal.  E = 1 is :class:`Collocation`, to the bit.
    With dispersion the states stay these; value and slope are continuous
    across each interface (:meth:`dispersion`).

    Parameters
    ----------
    p : int
        Interior collocation points per element (>= 1).
    alpha, beta : float
        Jacobi exponents (> -1) of every element's nodes.
    H : float
        Bed height, m.
    elements : int
        Number of elements E (>= 1).
    """

    p: int = 4
    alpha: float = 0.0
    beta: float = 4.0
    H: float = 1.0
    elements: int = 1
    name: str = field(default="collocation", init=False)

    def __post_init__(self):
        E = self.elements
        if isinstance(E, bool) or int(E) != E or E < 1:
            raise ValueError(f"elements must be an integer >= 1, got {E!r}")
        object.__setattr__(self, "elements", int(E))
        object.__setattr__(self, "p", self.element.p)

    @cached_property
    def element(self) -> Collocation:
        """One element: global collocation on [0, h], h = H / E (checks p, alpha, beta, H)."""
        if not (np.isfinite(self.H) and self.H > 0):
            raise ValueError(f"H must be a finite number > 0 m, got {self.H!r}")
        return Collocation(p=self.p, alpha=self.alpha, beta=self.beta, H=self.H / self.elements)

    @property
    def h(self) -> float:
        """Element length, m."""
        return self.element.H

    @cached_property
    def edges(self) -> np.ndarray:
        """The E + 1 element ends z_0 = 0 .. z_E = H, m."""
        return np.linspace(0.0, self.H, self.elements + 1)

    @property
    def B(self) -> np.ndarray:
        """Every element's b_ij (the same for all): rows i = 1..p+1, columns j = 0..p+1 (j = 0 its inlet), 1/m."""
        return self.element.B

    @cached_property
    def nodes(self) -> np.ndarray:
        """The inlet, then each element's p interior nodes and right end: E (p + 1) + 1 positions, m."""
        inner = self.element.unit_nodes[1:-1]
        parts = [[0.0]]
        for e in range(self.elements):
            parts += [self.edges[e] + inner * self.h, [self.edges[e + 1]]]
        return np.concatenate(parts)

    @cached_property
    def element_nodes(self) -> np.ndarray:
        """(E, p + 2): element e's nodes, its left end first, m (rows of :attr:`nodes` overlapping by one)."""
        k = self.p + 1
        return self.nodes[np.arange(self.elements)[:, None] * k + np.arange(k + 1)[None, :]]

    @cached_property
    def _full(self) -> np.ndarray:
        """M x (M + 1) derivative on :attr:`nodes` (column 0 the inlet), block by element, 1/m."""
        k, M = self.p + 1, self.elements * (self.p + 1)
        full = np.zeros((M, M + 1))
        for e in range(self.elements):
            full[e * k:(e + 1) * k, e * k:(e + 1) * k + 1] = self.element.B
        return full

    # --- the spatial-scheme contract (fbr_core.spatial.base.SpatialScheme) ---
    @property
    def z(self) -> np.ndarray:
        """State nodes: each element's interior nodes and right end, m; the last is the outlet H."""
        return self.nodes[1:]

    @cached_property
    def D(self):
        """d/dz on the state nodes, block lower bidiagonal, 1/m: CSR when :attr:`sparse`, else dense."""
        D = self._full[:, 1:]
        return sp.csr_matrix(D) if self.sparse else D

    @property
    def d0(self) -> np.ndarray:
        """Inlet column: the first element's b_i0, zero below, 1/m."""
        return self._full[:, 0]

    @property
    def sparse(self) -> bool:
        """True beyond :data:`DENSE_NODES` state nodes: D is then banded and stored sparse."""
        return self.elements * (self.p + 1) > DENSE_NODES

    @property
    def label(self) -> str:
        tail = f", E={self.elements}" if self.elements > 1 else ""
        return f"collocation p={self.p}, alpha={self.alpha:g}, beta={self.beta:g}{tail}"

    def element_of(self, z_eval: np.ndarray) -> np.ndarray:
        """Index of the element each position (m) lies in; an end shared by two belongs to the downstream one."""
        e = np.searchsorted(self.edges, np.atleast_1d(np.asarray(z_eval, float)), side="right") - 1
        return np.clip(e, 0, self.elements - 1)

    def interpolation_matrix(self, z_eval: np.ndarray) -> np.ndarray:
        """Piecewise Lagrange interpolant: element by element on its p + 2 nodes, shape (nz, M + 1).

        Beyond [0, H] the first or last element's polynomial is extended.
        """
        ze = np.atleast_1d(np.asarray(z_eval, dtype=float))
        owner = self.element_of(ze)
        L = np.zeros((ze.size, self.nodes.size))
        k = self.p + 1
        for e in np.unique(owner):
            rows = np.nonzero(owner == e)[0]
            L[rows[:, None], e * k + np.arange(k + 1)[None, :]] = lagrange_matrix(self.element_nodes[e], ze[rows])
        return L

    @cached_property
    def quadrature_weights(self) -> np.ndarray:
        """Sum over the elements of each element's interpolatory weights on its p + 2 nodes, m.

        The weights integrate the piecewise interpolant exactly, hence every
        polynomial of degree p + 1 on each element (degree 2p + 1 when the
        interior nodes are Gauss-Lobatto, alpha = beta = 1).
        """
        k = self.p + 1
        w = np.zeros(self.nodes.size)
        for e in range(self.elements):
            w[e * k:e * k + k + 1] += self.element.quadrature_weights
        return w

    @cached_property
    def _inlet_weights(self) -> np.ndarray:
        return lagrange_matrix(self.z[:self.p + 1], np.array([0.0]))[0]

    @property
    def element_gain(self) -> float:
        """Largest factor by which one element amplifies a travelling wave: :func:`element_gain` (dimensionless)."""
        return element_gain(self.p, self.alpha, self.beta)

    @property
    def chain_gain(self) -> float:
        """``element_gain ** E``: the worst amplification of a wave crossing the bed (exact transport: 1)."""
        return self.element_gain ** self.elements

    def extrapolate_inlet(self, values: np.ndarray) -> np.ndarray:
        """Value at z = 0 of the first element's polynomial through its p + 1 state nodes' ``values`` (..., M)."""
        return np.asarray(values, float)[..., :self.p + 1] @ self._inlet_weights

    def dispersion(self):
        """The contract's dispersion operator ``(D2, d20)``, 1/m^2, CSR when :attr:`sparse`.

        Value and slope are continuous at the interfaces
        (:func:`~fbr_core.spatial.collocation_dispersion.dispersion_matrices`).
        """
        return self._dispersion

    @cached_property
    def _dispersion(self):
        d0 = np.zeros(self.elements * (self.p + 1))
        d0[:self.p + 1] = self.element.B[:, 0]  # = self.d0, without the dense M x (M + 1) matrix behind it
        return dispersion_matrices(self.element.full_matrix, self.element.nodes, d0, self.elements, self.sparse)

    def dispersive_inlet_weights(self) -> np.ndarray:
        """The contract's dispersive inlet: w (M,) with ``u(0+) = w @ u`` under dispersion (dimensionless)."""
        return inlet_side_weights(self.element.full_matrix, self.element.nodes, self.elements)

    def inlet_slope_weights(self):
        """The contract's dispersive inlet: ``(a0, a)``, 1/m, the interpolant's slope at z = 0, ``a0 u(0) + a @ u``."""
        A = self.element.full_matrix
        a = np.zeros(self.elements * (self.p + 1))
        a[:self.p + 1] = A[0, 1:]
        return float(A[0, 0]), a


@functools.lru_cache(maxsize=256)
def element_gain(p: int, alpha: float, beta: float) -> float:
    """max over real y of |R(i y)|, R the outlet/inlet transfer of one element under pure advection.

    On an element of unit length, ``s x + D x + d0 u = 0`` gives the outlet
    ``x_{p+1} = R(s) u``, a rational approximation of the exact delay
    ``exp(-s)`` (with s = i omega h / v for a wave of angular frequency omega,
    1/h, on an element of length h, m, at velocity v, m/h).  The exact delay
    has |R(i y)| = 1; nodes whose R exceeds 1 somewhere on the imaginary axis
    (Jacobi(0, 4) for p >= 2, Jacobi(1, 1) and (2, 2) for p >= 2) amplify that
    wave element after element, by ``gain ** E`` across the bed, although
    every eigenvalue is stable (the blocks are the single element's).
    Gauss (0, 0) and Radau IIA (1, 0) nodes keep |R(i y)| <= 1.

    Returns
    -------
    float
        The gain (dimensionless), >= |R(0)| = 1.
    """
    c = Collocation(p=p, alpha=alpha, beta=beta, H=1.0)
    mu = np.linalg.eigvals(c.D)  # R has its poles at -mu: its peaks lie near y = |Im mu|, |Re mu| wide
    near = np.abs(mu.imag)[:, None] + np.abs(mu.real)[:, None] * np.linspace(-4.0, 4.0, 81)[None, :]
    y = np.unique(np.clip(np.concatenate([np.linspace(0.0, 2.0 * np.max(np.abs(mu)) + 10.0, 2001), near.ravel()]),
                          0.0, None))
    g = np.concatenate([_transfer(c, y[i:i + 256]) for i in range(0, y.size, 256)])
    k = int(np.argmax(g))
    fine = np.linspace(y[max(k - 1, 0)], y[min(k + 1, y.size - 1)], 201)
    return float(max(g[k], np.max(_transfer(c, fine))))


def _transfer(c: Collocation, y: np.ndarray) -> np.ndarray:
    """|R(i y)| of the unit element ``c`` at the real frequencies ``y`` (dimensionless)."""
    k = c.p + 1
    A = 1j * y[:, None, None] * np.eye(k) + c.D
    b = np.broadcast_to(-c.d0[:, None], (y.size, k, 1))
    return np.abs(np.linalg.solve(A, b)[:, -1, 0])


#: state nodes per component up to which an element collocation keeps D dense (and the fused kernels)
DENSE_NODES = 64
#: most state nodes per component of collocation, E (p + 1): the ceiling of the finite-difference grid N
MAX_NODES = 20000


def collocation_scheme(p: int = 4, alpha: float = 0.0, beta: float = 4.0, H: float = 1.0, elements: int = 1):
    """The collocation of these fields: :class:`Collocation` for one element (the paper's), else :class:`ElementCollocation`."""
    if elements == 1:
        return Collocation(p=p, alpha=alpha, beta=beta, H=H)
    return ElementCollocation(p=p, alpha=alpha, beta=beta, H=H, elements=elements)


def _check_nodes(v, prefix: str = "") -> None:
    """Refuse more than :data:`MAX_NODES` state nodes, E (p + 1), naming ``elements`` (or its plant twin)."""
    if v["elements"] * (v["p"] + 1) > MAX_NODES:
        raise InputError(prefix + "elements", v["elements"],
                         f"an integer >= 1 and <= {MAX_NODES // (v['p'] + 1)} for p = {v['p']} (at most "
                         f"{MAX_NODES} collocation nodes, elements * (p + 1))")


def _unstable_hint(v, best) -> str:
    """What to change when collocation is unstable: a smaller p if one is stable, else other exponents."""
    other = "alpha=0, beta=0" if (v["alpha"], v["beta"]) == (1.0, 1.0) else "alpha=1, beta=1"
    if best:
        return f"use p <= {best} or other alpha, beta (e.g. {other})"
    return f"use other alpha, beta (e.g. {other})"


#: (alpha, beta) families and p of the work-precision study (``fbr bench``)
_WP_FAMILIES = ((0.0, 0.0), (2.0, 2.0), (0.0, 4.0), (1.0, 1.0), (1.0, 0.0))
#: the element rows of the study: Radau nodes (no wave amplification) and the paper's (0, 4); E = 1 is the global row
_WP_ELEMENT_FAMILIES = ((1.0, 0.0), (0.0, 4.0))
_WP_ELEMENTS = (2, 4, 8, 16, 32)

SCHEMES.register(SchemeSpec(
    name="collocation",
    doc="orthogonal collocation on p interior Jacobi(alpha, beta) nodes (paper §3)",
    family="collocation",
    fields=(
        integer("p", 4, "", "interior collocation points", 1, 30, group="Discretisation", ui=(1, 14, 1)),
        number("alpha", 0.0, "", "Jacobi exponent of (1 - z)", -1, 50, lo_open=True, group="Discretisation",
               ui=(-0.5, 8.0, 0.5)),
        number("beta", 4.0, "", "Jacobi exponent of z", -1, 50, lo_open=True, group="Discretisation",
               ui=(-0.5, 8.0, 0.5)),
        integer("elements", 1, "", "finite elements of the bed (1: the paper's global collocation)", 1, MAX_NODES // 2,
                group="Discretisation", ui=(1, 32, 1)),
    ),
    build=lambda v, H: collocation_scheme(v["p"], v["alpha"], v["beta"], H, v["elements"]),
    nodes=lambda v: v["elements"] * (v["p"] + 1),
    rules=_check_nodes,
    order_key="p",
    hint=_unstable_hint,
    work_precision=tuple({"p": p, "alpha": a, "beta": b} for a, b in _WP_FAMILIES for p in range(2, 13))
    + tuple({"p": p, "alpha": a, "beta": b, "elements": e} for a, b in _WP_ELEMENT_FAMILIES for p in (2, 3, 4)
            for e in _WP_ELEMENTS),
    work_precision_quick=tuple({"p": 4, "alpha": a, "beta": b} for a, b in _WP_FAMILIES)
    + ({"p": 10, "alpha": 0.0, "beta": 0.0},),
))
