"""A controller's law and dynamics in plain floats, for the fused closed-loop right-hand side.

A controller of the continuous loop is evaluated once per right-hand-side
call of the integrator (about a thousand times per run), on a handful of
numbers.  A controller that reads its measurement vector m only through a
few linear functionals ``v = weights @ m`` (the outlet Y, the outlet
gradient G, ...) can hand those functionals and two plain-float functions
to :mod:`fbr_core.fused`, which composes the functionals with the sensor and
evaluates plant and controller together without small NumPy operations.
"""

from __future__ import annotations

from typing import Callable, NamedTuple

import numpy as np

__all__ = ["ScalarKernel"]


class ScalarKernel(NamedTuple):
    """A controller's ``law`` and ``derivative`` on floats.

    Attributes
    ----------
    weights : ndarray, shape (k, nm)
        The functionals the controller reads: ``v = weights @ m`` with
        ``m = [S_in, S_1, ..., S_M]`` (g/l), the controller's measurement vector.
    law : callable
        ``law(xc, v, r) -> F_law`` (m^3/h) for controller states ``xc`` (list
        of floats), functionals ``v`` (list of k floats) and setpoint r (g/l):
        the same number as the controller's vectorised ``law``.
    derivative : callable
        ``derivative(xc, v, r, F, F_law) -> list`` of the ``n_states``
        derivatives: the same numbers as the controller's ``derivative``.
    """

    weights: np.ndarray
    law: Callable
    derivative: Callable
