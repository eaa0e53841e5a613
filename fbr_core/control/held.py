"""The open loop as a controller: a constant flow at every sample, for a sampled loop with its faults and schedule.

The registered ``open`` controller is no controller at all (the run is the
open-loop simulation); :class:`HeldFlow` is the open loop inside the sampled
closed loop (:mod:`fbr_core.solvers.closed_loop`), so that it meets the same
plant schedule, pump and analyser as any controller (the benchmark's
yardstick).
"""

from __future__ import annotations

import numpy as np

from fbr_core.control.base import ControllerBase

__all__ = ["HeldFlow"]


class HeldFlow(ControllerBase):
    """The flow ``F0`` (m^3/h) at every sample, whatever the readings; no states.

    Parameters
    ----------
    F0 : float
        The flow held, m^3/h.
    """

    n_states = 0
    state_names = ()

    def __init__(self, F0: float):
        self.F0 = float(F0)
        self.label = f"open loop F = {self.F0:g} m^3/h"

    def initial_state(self, m0, r0) -> np.ndarray:
        return np.zeros(0)

    def law(self, t, xc, m, r):
        return self.F0 * np.ones(np.shape(m)[1:]) if np.ndim(m) > 1 else self.F0

    def derivative(self, t, xc, m, r, F, F_law):
        return np.zeros(0)
