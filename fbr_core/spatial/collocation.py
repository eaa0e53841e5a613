"""Orthogonal collocation on Jacobi nodes (paper §3, eqs 6-9).

The interior nodes are the roots of the Jacobi polynomial P_p^(alpha, beta)
orthogonal on [0, 1] for the weight ``z**beta * (1 - z)**alpha`` (paper §5);
the inlet z = 0 and the outlet z = 1 are added, and everything is scaled by
the bed height H.  The Lagrange differentiation matrix is built from
barycentric weights (Berrut & Trefethen 2004), which is stable for any node
set, with the diagonal taken as minus the off-diagonal row sum so that the
derivative of a constant is exactly zero.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from scipy.special import roots_jacobi

from fbr_core.fields import integer, number
from fbr_core.spatial.base import SCHEMES, SchemeSpec

__all__ = [
    "jacobi_roots",
    "jacobi_recurrence_roots",
    "barycentric_weights",
    "differentiation_matrix",
    "lagrange_matrix",
    "Collocation",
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


def _unstable_hint(v, best) -> str:
    """What to change when collocation is unstable: a smaller p if one is stable, else other exponents."""
    other = "alpha=0, beta=0" if (v["alpha"], v["beta"]) == (1.0, 1.0) else "alpha=1, beta=1"
    if best:
        return f"use p <= {best} or other alpha, beta (e.g. {other})"
    return f"use other alpha, beta (e.g. {other})"


#: (alpha, beta) families and p of the work-precision study (``fbr bench``)
_WP_FAMILIES = ((0.0, 0.0), (2.0, 2.0), (0.0, 4.0), (1.0, 1.0), (1.0, 0.0))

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
    ),
    build=lambda v, H: Collocation(p=v["p"], alpha=v["alpha"], beta=v["beta"], H=H),
    nodes=lambda v: v["p"] + 1,
    order_key="p",
    hint=_unstable_hint,
    work_precision=tuple({"p": p, "alpha": a, "beta": b} for a, b in _WP_FAMILIES for p in range(2, 13)),
    work_precision_quick=tuple({"p": 4, "alpha": a, "beta": b} for a, b in _WP_FAMILIES)
    + ({"p": 10, "alpha": 0.0, "beta": 0.0},),
))
