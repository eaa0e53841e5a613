"""Controllers of the outlet concentration with the flow rate (paper §4-5).

Every controller follows one contract, so that the closed loop
(:mod:`fbr_core.closed_loop`) treats them alike:

1. ``n_states`` (int) and ``state_names`` (tuple of str): its continuous states.
2. ``initial_state(m0, r0)`` -> ndarray (n_states,): the states at t = 0 given
   the first measurement vector ``m0`` and setpoint ``r0``.
3. ``law(t, xc, m, r)`` -> F (m^3/h), the flow asked for, before the actuator
   bounds.  ``m = [S_in, S_1, ..., S_M]`` is the measurement vector (g/l): the
   inlet and the substrate at the controller's own nodes, the last being the
   outlet.  ``xc`` has shape (n_states,) or (n_states, nt) and ``m`` (nm,) or
   (nm, nt): the law is vectorised along the last axis.
4. ``derivative(t, xc, m, r, F, F_law)`` -> d xc/dt, where ``F`` is the flow
   actually applied (after the bounds) and ``F_law`` the one asked for.
5. ``signals(xc, m, r)`` -> dict of name -> values for plotting, vectorised
   like ``law``.

A digital implementation (:class:`~fbr_core.controllers.digital.Digital`)
samples the measurements every Ts, holds F, adds seeded noise and an
analyser delay, and clips F to [Fmin, Fmax].
"""

from .adaptive import (AdaptiveLinearizingController, ControlLawError, LeastSquaresEstimator, ZObserver,
                       paper_regressor)
from .digital import Digital, Sensor
from .pi import PIController

__all__ = ["AdaptiveLinearizingController", "ControlLawError", "Digital", "LeastSquaresEstimator",
           "PIController", "Sensor", "ZObserver", "paper_regressor"]
