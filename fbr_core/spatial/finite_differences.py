"""Upwind finite differences for the transport term (paper §5, Fig. 4).

The grid has N state points ``z_i = i H / N``, i = 1..N, and the inlet
``z_0 = 0`` where the flowing components are given.  The derivative is
``d xi2/dz ~ D xi2 + d0 xi2_in`` with a sparse D, the same contract as the
collocation scheme.

* ``upwind1``: ``(u_i - u_{i-1}) / dz``, first order.
* ``upwind2``: ``(3 u_i - 4 u_{i-1} + u_{i-2}) / (2 dz)``, second order, with
  the first-order formula at i = 1 (where u_{-1} does not exist); a one-point
  first-order closure keeps the global order two, which the tests check.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from fbr_core.fields import integer
from fbr_core.spatial.base import SCHEMES, SchemeSpec

__all__ = ["FiniteDifferences", "STENCILS", "GRID_FIELD"]

#: the stencils this module offers, with their meaning
_STENCIL_DOCS = {
    "upwind1": "first-order upwind differences (paper §5)",
    "upwind2": "second-order upwind-biased differences, first order at the first point",
}
STENCILS = tuple(_STENCIL_DOCS)


@dataclass(frozen=True)
class FiniteDifferences:
    """Upwind finite-difference scheme on N uniform points.

    Parameters
    ----------
    scheme : {"upwind1", "upwind2"}
        Stencil.
    N : int
        Number of state points (>= 2); the spacing is H / N.
    H : float
        Bed height, m.
    """

    scheme: str = "upwind1"
    N: int = 100
    H: float = 1.0

    def __post_init__(self):
        if self.scheme not in STENCILS:
            raise ValueError(f"scheme must be one of {', '.join(STENCILS)}, got {self.scheme!r}")
        if isinstance(self.N, bool) or int(self.N) != self.N or self.N < 2:
            raise ValueError(f"N must be an integer >= 2, got {self.N!r}")
        if not (np.isfinite(self.H) and self.H > 0):
            raise ValueError(f"H must be a finite number > 0 m, got {self.H!r}")
        object.__setattr__(self, "N", int(self.N))

    sparse = True

    @property
    def name(self) -> str:
        return self.scheme

    @property
    def label(self) -> str:
        return f"{self.scheme} N={self.N}"

    @property
    def dz(self) -> float:
        """Grid spacing, m."""
        return self.H / self.N

    @cached_property
    def nodes(self) -> np.ndarray:
        """All N + 1 grid points including the inlet, m."""
        return np.linspace(0.0, self.H, self.N + 1)

    @property
    def z(self) -> np.ndarray:
        """State points z_1 .. z_N, m."""
        return self.nodes[1:]

    @cached_property
    def _full(self) -> sp.csr_matrix:
        """N x (N+1) derivative on all points (column 0 = inlet), 1/m."""
        N, h = self.N, self.dz
        rows, cols, vals = [], [], []
        for i in range(1, N + 1):
            r = i - 1
            if self.scheme == "upwind1" or i == 1:
                rows += [r, r]
                cols += [i, i - 1]
                vals += [1.0 / h, -1.0 / h]
            else:
                rows += [r, r, r]
                cols += [i, i - 1, i - 2]
                vals += [1.5 / h, -2.0 / h, 0.5 / h]
        return sp.csr_matrix((vals, (rows, cols)), shape=(N, N + 1))

    @cached_property
    def D(self) -> sp.csr_matrix:
        """d/dz on the state points, sparse N x N, 1/m."""
        return sp.csr_matrix(self._full[:, 1:])

    @cached_property
    def d0(self) -> np.ndarray:
        """Coefficient of the inlet value in each row, 1/m."""
        return np.asarray(self._full[:, 0].toarray()).ravel()

    def interpolation_matrix(self, z_eval: np.ndarray) -> sp.csr_matrix:
        """Piecewise-linear interpolation on all N + 1 points, shape (nz, N+1)."""
        ze = np.clip(np.atleast_1d(np.asarray(z_eval, dtype=float)), 0.0, self.H)
        k = np.minimum((ze / self.dz).astype(int), self.N - 1)
        frac = ze / self.dz - k
        nz = ze.size
        rows = np.repeat(np.arange(nz), 2)
        cols = np.column_stack([k, k + 1]).ravel()
        vals = np.column_stack([1.0 - frac, frac]).ravel()
        return sp.csr_matrix((vals, (rows, cols)), shape=(nz, self.N + 1))

    @cached_property
    def quadrature_weights(self) -> np.ndarray:
        """Trapezoid weights on all N + 1 points, m."""
        w = np.full(self.N + 1, self.dz)
        w[0] = w[-1] = self.dz / 2.0
        return w

    def extrapolate_inlet(self, values: np.ndarray) -> np.ndarray:
        """Value at z = 0 by linear extrapolation from the first two grid points."""
        values = np.asarray(values, float)
        return 2.0 * values[..., 0] - values[..., 1]


#: the grid field every finite-difference scheme (and the characteristics reference) reads
GRID_FIELD = integer("N", 200, "", "finite-difference / characteristics grid points", 2, 20000,
                     group="Discretisation", ui=(10, 5000, 10))
#: grids of the work-precision study (``fbr bench``) and of its quick subset
_WP_GRIDS, _WP_QUICK = (25, 50, 100, 200, 500, 1000, 2000), (25, 50, 100)

for _name, _doc in _STENCIL_DOCS.items():
    SCHEMES.register(SchemeSpec(
        name=_name, doc=_doc, family="finite differences", fields=(GRID_FIELD,),
        build=lambda v, H, _n=_name: FiniteDifferences(scheme=_n, N=v["N"], H=H),
        nodes=lambda v: v["N"],
        plant_changes={"N": {"default": 400, "ui": (50, 5000, 10)}},
        hint="use another scheme or N",
        work_precision=tuple({"N": n} for n in _WP_GRIDS),
        work_precision_quick=tuple({"N": n} for n in _WP_QUICK),
    ))
