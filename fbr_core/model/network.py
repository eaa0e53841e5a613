"""The fixed-bed reaction network and the distributed model (paper §2, eqs 1-3).

::

    d xi1/dt = K1 phi(xi1, xi2)
    d xi2/dt = -(F/A) d xi2/dz + K2 phi(xi1, xi2),   0 < z <= H
    xi2(t, 0) = xi2_in(t)

xi1 (n1 fixed components) stays in the bed, xi2 (n2 flowing components)
moves with the superficial velocity F/A.  A network knows nothing of grids:
discretisations (:mod:`fbr_core.system`) turn it into ODEs.

The kinetics contract: ``rates(xi1, xi2)`` takes arrays of shape (n1, M)
and (n2, M) (M points along the bed) and returns the m rates, shape (m, M),
in g/l/h.  An optional ``rates_jacobian(xi1, xi2)`` returns
``(dphi/dxi1, dphi/dxi2)`` of shapes (m, n1, M) and (m, n2, M); without it a
central-difference Jacobian is used.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

__all__ = ["RateExpressions", "ReactionNetwork"]


@dataclass(frozen=True)
class RateExpressions:
    """The rates of a network written as arithmetic expressions: what its compiled kernel is generated from.

    Parameters
    ----------
    names : tuple of str
        The components, fixed then flowing, in the order of the state.
    parameters : tuple of str
        The names of the parameters the expressions read.
    values : tuple of float
        Their values (the compiled kernel takes them as an argument, so it does not depend on them).
    rates : tuple of str
        One expression per reaction, in g/l/h, in the syntax of
        :func:`fbr_core.model.expressions.parse_expression`; the concentrations
        they read are clipped to zero below zero, and 0/0 counts as 0.
    """

    names: tuple
    parameters: tuple
    values: tuple
    rates: tuple


@dataclass(frozen=True, eq=False)
class ReactionNetwork:
    """A fixed-bed reaction network.

    Parameters
    ----------
    fixed : tuple of str
        Names of the n1 fixed components (e.g. biomass), concentrations in g/l.
    flowing : tuple of str
        Names of the n2 flowing components (substrates, products), g/l.
    K1 : array_like, shape (n1, m)
        Yield matrix of the fixed components (dimensionless).
    K2 : array_like, shape (n2, m)
        Yield matrix of the flowing components (dimensionless).
    rates : callable
        ``rates(xi1, xi2) -> phi`` (see the module docstring), g/l/h.
    A : float
        Cross-section, m^2.
    H : float
        Bed height, m.
    rates_jacobian : callable, optional
        Analytical partial derivatives of ``rates``.
    fixed_steady : callable, optional
        ``fixed_steady(xi2) -> xi1`` solving ``K1 phi(xi1, xi2) = 0`` for the
        non-trivial (living) root; without it a Newton iteration from
        ``fixed_guess`` is used.
    fixed_guess : callable, optional
        ``fixed_guess(xi2) -> xi1`` initial guess for that Newton iteration.
    sources : callable, optional
        ``sources(xi1, xi2) -> (K1 phi, K2 phi)``, shapes (n1, M) and (n2, M),
        g/l/h: the same numbers as :meth:`source_terms` computes from ``rates``,
        fused into fewer array operations for speed (the right-hand side is
        the inner loop of every simulation).
    float_sources : callable, optional
        ``float_sources(x1, x2) -> (s1, s2)``: the same numbers as
        :meth:`source_terms` for plain lists of floats, ``x1`` (n1 M values)
        and ``x2`` (n2 M values) laid out component-major like the state
        vector, returning two lists in that layout, g/l/h.  Used by the
        fused right-hand side of the continuous closed loop
        (:mod:`fbr_core.fused`), where a handful of nodes makes plain-float
        arithmetic cheaper than NumPy calls.
    name : str
        Short label.
    Dax : float
        Axial dispersion coefficient of every flowing component, m^2/h (0: plug
        flow, the paper's model; > 0 adds ``Dax d^2 xi2/dz^2`` with Danckwerts
        conditions, :mod:`fbr_core.model.dispersion`).
    expressions : RateExpressions, optional
        The same rates as ``rates``, as expressions: the source of the
        compiled kernel (:mod:`fbr_core.compiled`); without them the network
        runs on the Python path only.
    """

    fixed: tuple
    flowing: tuple
    K1: np.ndarray
    K2: np.ndarray
    rates: Callable
    A: float = 0.02
    H: float = 1.0
    rates_jacobian: Callable | None = None
    fixed_steady: Callable | None = None
    fixed_guess: Callable | None = None
    sources: Callable | None = None
    float_sources: Callable | None = None
    name: str = "network"
    Dax: float = 0.0
    expressions: RateExpressions | None = None

    def __post_init__(self):
        K1 = np.atleast_2d(np.asarray(self.K1, dtype=float))
        K2 = np.atleast_2d(np.asarray(self.K2, dtype=float))
        object.__setattr__(self, "K1", K1)
        object.__setattr__(self, "K2", K2)
        object.__setattr__(self, "fixed", tuple(self.fixed))
        object.__setattr__(self, "flowing", tuple(self.flowing))
        if K1.shape[0] != len(self.fixed):
            raise ValueError(f"K1 has {K1.shape[0]} rows but there are {len(self.fixed)} fixed components")
        if K2.shape[0] != len(self.flowing):
            raise ValueError(f"K2 has {K2.shape[0]} rows but there are {len(self.flowing)} flowing components")
        if K1.shape[1] != K2.shape[1]:
            raise ValueError(f"K1 has {K1.shape[1]} reactions (columns) but K2 has {K2.shape[1]}")
        if len(self.flowing) < 1:
            raise ValueError("a fixed-bed network needs at least one flowing component")
        for key in ("A", "H"):
            v = getattr(self, key)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{key} must be a finite number > 0, got {v!r}")
        if not (np.isfinite(self.Dax) and self.Dax >= 0):
            raise ValueError(f"Dax must be a finite number >= 0 m^2/h, got {self.Dax!r}")

    @property
    def n1(self) -> int:
        return len(self.fixed)

    @property
    def n2(self) -> int:
        return len(self.flowing)

    @property
    def m(self) -> int:
        return self.K1.shape[1]

    def source_terms(self, xi1: np.ndarray, xi2: np.ndarray):
        """``(K1 phi, K2 phi)``, shapes (n1, M) and (n2, M), g/l/h."""
        if self.sources is not None:
            return self.sources(xi1, xi2)
        r = self.rates(xi1, xi2)
        return self.K1 @ r, self.K2 @ r

    def jacobian_of_rates(self, xi1: np.ndarray, xi2: np.ndarray):
        """``(dphi/dxi1 (m, n1, M), dphi/dxi2 (m, n2, M))``, analytical or by central differences."""
        if self.rates_jacobian is not None:
            return self.rates_jacobian(xi1, xi2)
        return _fd_rates_jacobian(self.rates, xi1, xi2)


def _fd_rates_jacobian(rates, xi1, xi2):
    xi1 = np.asarray(xi1, dtype=float)
    xi2 = np.asarray(xi2, dtype=float)
    cols = []
    for arr, other, first in ((xi1, xi2, True), (xi2, xi1, False)):
        J = []
        for k in range(arr.shape[0]):
            h = 1e-7 * np.maximum(1.0, np.abs(arr[k]))
            up = arr.copy()
            dn = arr.copy()
            up[k] += h
            dn[k] = np.maximum(dn[k] - h, 0.0)
            step = up[k] - dn[k]
            if first:
                d = (rates(up, other) - rates(dn, other)) / step
            else:
                d = (rates(other, up) - rates(other, dn)) / step
            J.append(d)
        cols.append(np.stack(J, axis=1) if J else np.zeros((0,)))
    return cols[0], cols[1]
