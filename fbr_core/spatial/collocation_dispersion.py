"""The axial-dispersion operator of orthogonal collocation, global or on elements (the scheme contract's item).

The choice: an F-independent ``D2`` (the scheme contract's dispersion operator), the outlet a state
--------------------------------------------------------------------------------------------------
The textbook elimination (Villadsen & Michelsen 1978; Finlayson 1980) makes
the p interior values the states and eliminates the inlet value ``u(0+)``
and the outlet value ``u(H)`` from the two Danckwerts conditions.  The
inlet's Robin condition ``v (u(0+) - u_in) = Dax u'(0+)`` has the
coefficient ``v - Dax b_00`` on ``u(0+)``, so both eliminated values are
rational in v = F/A: the transport operator would depend on F non-linearly
(every consumer of the linear terms -- Jacobians, flow derivative, banded
storage, generated kernels, spectra -- would have to carry matrices of F),
and the measured outlet would be an algebraic function of F and the inlet,
a direct feed-through the paper's linearizing controller (relative degree
one in the outlet *state*) does not have.

This module does what the upwind schemes did (:meth:`~fbr_core.spatial.
finite_differences.FiniteDifferences.dispersion`): the states stay those
of plug-flow collocation -- each element's p interior nodes and its right
end, the last the outlet H -- and the advection stays the plug-flow
``D u + d0 u_in``.  Two things change the textbook's inlet:

* the advection rows read ``u_in`` where the polynomial has ``u(0+)``; the
  difference ``-v d0 (u(0+) - u_in) = -Dax d0 u'(0+)`` is F-independent by
  Danckwerts' condition and is added to the dispersion rows, with
  ``u'(0+)`` read off the dispersion polynomial below (not off ``u(0+)``);
* ``u''`` at the state nodes is the second derivative of a polynomial that
  never reads ``u(0+)``.  On the first element it has degree p + 1: its
  p + 1 state values and its slope at the element's right end.  On every
  later element it has degree p + 2: the upstream element's right end
  value (continuity), its p + 1 state values and the slope at its right
  end.  That slope is ``0`` at the outlet (Danckwerts' ``u'(H) = 0``) and,
  at an interface, the slope there of the downstream element's plug-flow
  interpolant (value and slope continuous across the interface, the second
  condition of a second-order equation).

So ``D2`` reads each element's states, the upstream end and the downstream
element; it is F-independent, ``d20 = 0`` (the inlet enters through the
advection's ``d0 u_in`` alone), constants give ``D2 1 = 0``, and with
``Dax -> 0`` the scheme is plug-flow collocation itself (no boundary layer
to resolve: the outlet equation keeps its advection).  E = 1 is the global
scheme, to the bit (one code path).

Accuracy, measured (``tests/test_collocation_dispersion.py``) on the
digester's steady outlet against the exact Danckwerts profile: global
collocation converges spectrally in p, as the textbook elimination does
(compared on the same nodes while choosing this design: smaller errors on the
paper's Jacobi(0, 4) nodes, e.g. 9.5e-4 against 2.6e-3 g/l at p = 8, Pe = 10,
and on (1, 1); larger on Gauss (0, 0) nodes, whose textbook elimination is
superconvergent, 7.7e-5 against 2.4e-6 at p = 8, Pe = 50); on E elements the
outlet error falls as ``E^-p`` (order 2, 3, 4 for p = 2, 3, 4).  Stability is that of the
nodes: outlet-clustered Jacobi(0, 4) nodes give unstable modes at high
Péclet numbers (so does the textbook elimination, by more), which the
spectrum reports as for plug flow; Radau (1, 0) and Gauss nodes are stable.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

__all__ = ["dispersion_blocks", "dispersion_matrices", "inlet_side_weights"]


def dispersion_blocks(A: np.ndarray, x: np.ndarray) -> dict:
    """The blocks of :func:`dispersion_matrices` on one element, from its differentiation matrix.

    Parameters
    ----------
    A : ndarray, shape (K + 1, K + 1)
        Differentiation matrix of the element on its nodes ``x`` (left end,
        p interior, right end; K = p + 1), 1/m.
    x : ndarray, shape (K + 1,)
        The element's nodes, m.

    Returns
    -------
    dict of ndarray
        ``first`` (K, K) and ``first_slope`` (K,): u'' at the first element's
        states and its u'(0+), from its own states with zero end slope;
        ``first_g`` (K,), ``first_slope_g`` (float): their weights on the end
        slope.  ``middle`` (K, K + 1): u'' at a later element's states from
        [upstream end, own states] with zero end slope; ``middle_g`` (K,): the
        weight on its end slope.  ``slope_left`` (K + 1,): the slope at the left
        end of an element's plug-flow interpolant from [left end, own states].
        Units 1/m^2 (values) and 1/m (slopes).
    """
    B2 = A @ A
    # first element: extrapolated left value u0 = (g - A[R, 1:] u) / A[R, 0], then the degree p + 1 Lagrange form
    r, rg = -A[-1, 1:] / A[-1, 0], 1.0 / A[-1, 0]
    first = np.outer(B2[1:, 0], r) + B2[1:, 1:]
    first_slope = A[0, 0] * r + A[0, 1:]
    # later elements: q = sum u_j l_j + c w, w = prod (z - x_j) vanishing at the nodes, c from q'(R) = g
    w = np.poly(x)
    w1, w2 = np.polyval(np.polyder(w, 1), x), np.polyval(np.polyder(w, 2), x)
    middle = B2[1:] - np.outer(w2[1:], A[-1]) / w1[-1]
    return {"first": first, "first_slope": first_slope, "first_g": B2[1:, 0] * rg, "first_slope_g": A[0, 0] * rg,
            "middle": middle, "middle_g": w2[1:] / w1[-1], "slope_left": A[0]}


def dispersion_matrices(A: np.ndarray, x: np.ndarray, d0: np.ndarray, elements: int, sparse: bool):
    """The dispersion operator ``(D2, d20)`` for collocation on ``elements`` equal elements (module docstring), 1/m^2.

    Parameters
    ----------
    A : ndarray, shape (p + 2, p + 2)
        One element's differentiation matrix on its nodes, 1/m.
    x : ndarray, shape (p + 2,)
        That element's nodes (left end first), m.
    d0 : ndarray, shape (M,)
        The scheme's inlet column of the advection, 1/m (M = E (p + 1)).
    elements : int
        E >= 1.
    sparse : bool
        Return ``D2`` as CSR (else a dense ndarray).

    Returns
    -------
    D2 : ndarray or scipy.sparse.csr_matrix, shape (M, M)
    d20 : ndarray, shape (M,)
        Zeros.
    """
    K, E = A.shape[0] - 1, int(elements)
    M = E * K
    blk = dispersion_blocks(A, x)
    rows, cols, vals = [], [], []

    def put(r0, c0, block):
        """``block`` at rows ``r0 + i``, columns ``c0 + j`` for every offset in ``r0``, ``c0`` (arrays alike)."""
        block = np.atleast_2d(block)
        r0, c0 = np.atleast_1d(r0)[:, None, None], np.atleast_1d(c0)[:, None, None]
        i, j = np.indices(block.shape)
        rr, cc = np.broadcast_arrays(r0 + i, c0 + j)
        rows.append(rr.ravel()), cols.append(cc.ravel()), vals.append(np.broadcast_to(block, rr.shape).ravel())

    later = np.arange(1, E)  # elements after the first
    put(0, 0, blk["first"])
    put(later * K, later * K - 1, blk["middle"])
    # the end slope g_e of elements e < E - 1: the slope of element e + 1's plug-flow interpolant at its left end
    inner = np.arange(1, E - 1)
    if E > 1:
        put(0, K - 1, np.outer(blk["first_g"], blk["slope_left"]))
        put(inner * K, (inner + 1) * K - 1, np.outer(blk["middle_g"], blk["slope_left"]))
    # the Danckwerts jump the advection rows leave: -d0 u'(0+), u'(0+) = first_slope u + first_slope_g g_0
    slope0 = np.zeros(min(2 * K, M))
    slope0[:K] = blk["first_slope"]
    if E > 1:
        slope0[K - 1:2 * K] += blk["first_slope_g"] * blk["slope_left"]
    put(0, 0, -np.outer(d0[:K], slope0))  # d0 lives on the first element's rows
    D2 = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(M, M))
    return (D2 if sparse else D2.toarray()), np.zeros(M)


def inlet_side_weights(A: np.ndarray, x: np.ndarray, elements: int) -> np.ndarray:
    """w (M,) with ``u(0+) = w @ u``: the first element's dispersion polynomial at z = 0+ (dimensionless).

    With dispersion the field inside the bed jumps at the inlet (Danckwerts):
    the interpolant's inlet value is this F-independent ``u(0+)``, not the
    feed ``u_in`` the advection reads (:meth:`~fbr_core.system.DiscreteSystem.inlet_side`).
    """
    K, E = A.shape[0] - 1, int(elements)
    w = np.zeros(E * K)
    w[:K] = -A[-1, 1:] / A[-1, 0]
    if E > 1:
        w[K - 1:2 * K] += A[0] / A[-1, 0]  # the end slope of the first element: the second's interpolant
    return w
