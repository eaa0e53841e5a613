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

import numpy as np

from fbr_core.spatial.collocation import Collocation
from fbr_core.spatial.finite_differences import FiniteDifferences

__all__ = ["METHODS", "make_scheme", "gradient_weights"]

METHODS = ("collocation", "upwind1", "upwind2", "characteristics")


def make_scheme(method: str, H: float, p: int = 4, alpha: float = 0.0, beta: float = 4.0, N: int = 100):
    """Build the spatial scheme named ``method`` ("collocation", "upwind1" or "upwind2")."""
    if method == "collocation":
        return Collocation(p=p, alpha=alpha, beta=beta, H=H)
    if method in ("upwind1", "upwind2"):
        return FiniteDifferences(scheme=method, N=N, H=H)
    raise ValueError(f"method must be one of collocation, upwind1, upwind2 for a method-of-lines scheme, got {method!r}")


def gradient_weights(scheme) -> np.ndarray:
    """w with G = w @ [S_in, S_1..S_M]: the scheme's outlet row (b_{p+1,0}, b_{p+1,1..p+1} for collocation), 1/m."""
    D = scheme.D
    row = np.asarray(D[-1].toarray()).ravel() if hasattr(D, "toarray") else np.asarray(D)[-1]
    return np.concatenate([[float(scheme.d0[-1])], row])
