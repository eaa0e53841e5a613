"""Upwind finite differences for the transport term (paper §5, Fig. 4).

The grid has N state points ``z_i = i H / N``, i = 1..N, and the inlet
``z_0 = 0`` where the flowing components are given.  The derivative is
``d xi2/dz ~ D xi2 + d0 xi2_in`` with a sparse D, the same contract as the
collocation scheme.

* ``upwind1``: ``(u_i - u_{i-1}) / dz``, first order.
* ``upwind2``: ``(3 u_i - 4 u_{i-1} + u_{i-2}) / (2 dz)``, second order, with
  the first-order formula at i = 1 (where u_{-1} does not exist); a one-point
  first-order closure keeps the global order two, which the tests check.

Both give the scheme contract's dispersion operator
(:meth:`FiniteDifferences.dispersion`: central second differences with the
Danckwerts conditions folded in F-independently), measured at orders one and
two with both boundary conditions (``tests/test_dispersion.py``).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from fbr_core.errors import InputError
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
        first = np.arange(1, N + 1) if self.scheme == "upwind1" else np.array([1])  # two-point rows
        wide = np.arange(2, N + 1) if self.scheme == "upwind2" else np.array([], int)  # three-point rows
        rows = np.concatenate([first - 1, first - 1, wide - 1, wide - 1, wide - 1])
        cols = np.concatenate([first, first - 1, wide, wide - 1, wide - 2])
        vals = np.concatenate([np.full(first.size, 1.0 / h), np.full(first.size, -1.0 / h), np.full(wide.size, 1.5 / h),
                               np.full(wide.size, -2.0 / h), np.full(wide.size, 0.5 / h)])
        return sp.csr_matrix((vals, (rows, cols)), shape=(N, N + 1))

    @cached_property
    def D(self) -> sp.csr_matrix:
        """d/dz on the state points, sparse N x N, 1/m."""
        return sp.csr_matrix(self._full[:, 1:])

    @cached_property
    def d0(self) -> np.ndarray:
        """Coefficient of the inlet value in each row, 1/m."""
        return np.asarray(self._full[:, 0].toarray()).ravel()

    def dispersion(self):
        """The contract's axial-dispersion operator with Danckwerts conditions, 1/m^2.

        Returns ``(D2, d20)``, D2 sparse N x N and d20 (N,) (zeros), such that
        ``-(F/A) (D u + d0 u_in) + Dax (D2 u + d20 u_in)`` approximates
        ``Dax u'' - (F/A) u'`` at z_1..z_N for a smooth u obeying both conditions
        ``(F/A) (u(0+) - u_in) = Dax u'(0+)`` and ``u'(H) = 0``, for every F:

        * rows 2..N-1: ``(u_{i-1} - 2 u_i + u_{i+1}) / dz^2`` (second order); row 1
          ``(u_1 - 2 u_2 + u_3) / dz^2`` (u'' at z_2: the central row would read
          ``u(0+)``, which depends on F);
        * outlet, ``u'(H) = 0`` by the ghost ``u_{N+1} = u_{N-1}``:
          ``2 (u_{N-1} - u_N) / dz^2``;
        * inlet: the advection rows read ``u_in`` where the upstream value is
          ``u(0+) = u_in + Dax u'(0+) / (F/A)``.  Danckwerts' condition makes the
          difference F-independent: ``(F/A) (u(0+) - u_in) = Dax u'(0+)``, so
          each advection row's inlet weight ``w = d0_i`` leaves ``- Dax w u'(0+)``
          to this operator, with ``u'(0+)`` from the first three state nodes,
          ``(-5 u_1 + 8 u_2 - 3 u_3) / (2 dz)``, added to the second-difference row.
          Row 1 (``w = -1/dz``) becomes ``(-3 u_1 + 4 u_2 - u_3) / (2 dz^2)``,
          i.e. ``u'(z_1) / dz``: the balance of the cell [0, z_1] with the
          Danckwerts flux ``(F/A) u_in`` entering and ``(F/A) u_1 - Dax u'(z_1)``
          leaving; upwind2's row 2 (``w = 1/(2 dz)``) becomes
          ``(9 u_1 - 16 u_2 + 7 u_3) / (4 dz^2)``.

        No value at z = 0+ is eliminated, so F stays in the flow-scaled
        advection term alone (the Danckwerts inlet flux is its ``d0 u_in``)
        and the inlet enters affinely; ``d20 = 0``.  With the advection, the
        boundary rows are consistent to O(dz) and the interior ones to O(dz^2)
        (O(dz) for upwind1's advection): global orders 1 (upwind1) and 2
        (upwind2), as the tests measure on a manufactured solution.

        Raises
        ------
        InputError
            For N < 4 (the inlet rows read three state nodes).
        """
        return self._dispersion

    @cached_property
    def _dispersion(self):
        N, h = self.N, self.dz
        if N < 4:
            raise InputError("N", N, ">= 4 for axial dispersion (the Danckwerts inlet rows read three nodes)")
        i = np.arange(1, N - 1)
        rows = [i, i, i, [0, 0, 0], [N - 1, N - 1]]
        cols = [i - 1, i, i + 1, [0, 1, 2], [N - 2, N - 1]]
        vals = [np.ones(N - 2), np.full(N - 2, -2.0), np.ones(N - 2), [1.0, -2.0, 1.0], [2.0, -2.0]]
        # row 1 reads u''(z_2): the central row would need u(0+); the outlet's ghost is u_{N+1} = u_{N-1}
        slope0 = np.array([-5.0, 8.0, -3.0]) / 2.0  # dz u'(0+) from u_1, u_2, u_3
        for r in np.flatnonzero(self.d0):
            rows.append([r, r, r])
            cols.append([0, 1, 2])
            vals.append(-self.d0[r] * h * slope0)
        D2 = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(N, N))
        return D2 / (h * h), np.zeros(N)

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
