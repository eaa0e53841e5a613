"""The closed-loop verdict of a tuning from the plant's frequency response, computed once per plant.

:func:`closed_loop_unstable_of` answers what
:func:`~fbr_core.experiment.verdicts.closed_loop_verdict_of` answers (is the
linearised loop of the settings' controller on their plant stable?) by the
argument principle of :mod:`fbr_core.loops.nyquist`: the plant's part
(its linearisation at the operating point, its triangular form, its
response on the boundary of the unstable region) depends on the plant, the
controller's model (where it measures), the operating point and Ts, not on
the controller or its tuning, and is cached by those keys
(:func:`response_keys`).  A map of a PI's (Kp, Ti) on an 800-state plant
then costs milliseconds per point instead of seconds.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from fbr_core.analysis.operating import flow_derivative
from fbr_core.control.base import CONTROLLERS
from fbr_core.control.sensor import Sensor
from fbr_core.errors import InputError
from fbr_core.experiment.build import control_context, inlet_at_rest, plant_of, system_of
from fbr_core.experiment.keys import keyed_cache
from fbr_core.experiment.settings import Settings
from fbr_core.experiment.verdicts import cached_operating_point, closed_loop_verdict_of, operating_point_keys
from fbr_core.loops.nyquist import PlantResponse, Unresolved, controller_partials, plant_response, unstable_count

__all__ = ["response_keys", "plant_response_of", "closed_loop_unstable_of"]


def response_keys(s) -> tuple[str, ...]:
    """The settings the plant's response reads: those of the operating point, and Ts."""
    return (*operating_point_keys(s), "Ts")


@keyed_cache(response_keys, maxsize=4)
def plant_response_of(s: Settings) -> tuple[PlantResponse, np.ndarray, float, float]:
    """(response, measurements m_op (g/l), setpoint r (g/l), flow F_op (m^3/h)) of the settings' plant at the
    operating point, measured at the controller's model's nodes."""
    model = system_of(s)
    plant = model if s.plant == "same" else plant_of(s)
    r, F, x = cached_operating_point(s, "plant")
    sensor = Sensor(plant, model.scheme.z)
    xin = inlet_at_rest(s)
    A = plant.jacobian(x, F)
    A = A.toarray() if sp.issparse(A) else np.array(A, float)
    B = flow_derivative(plant, x, xin)
    net = plant.network
    resp = plant_response(A, B, sensor.state_matrix(), Ts=s.Ts, order=plant.node_order, block=net.n1 + net.n2)
    return resp, sensor.measure(x, xin[sensor.component]), r, F


def closed_loop_unstable_of(s: Settings) -> int:
    """How many eigenvalues of the settings' linearised closed loop are unstable (0: stable).

    Continuous loops count eigenvalues with a real part above -1e-9 1/h,
    sampled ones multipliers of modulus above 1 - 1e-9 (the dense verdict's
    thresholds, within 1e-9).  A tuning the boundary grid cannot resolve is
    decided by the dense eigenproblem instead.
    """
    spec = CONTROLLERS[s.controller]
    if spec.linearised is None:
        raise InputError("controller", s.controller, "a controller with a closed-loop verdict: one of "
                         + ", ".join(CONTROLLERS.names(lambda c: c.linearised is not None)))
    resp, m_op, r, F = plant_response_of(s)
    ctrl, xc = spec.linearised(control_context(s, system_of(s)), m_op, F)
    try:
        return unstable_count(resp, controller_partials(ctrl, xc, m_op, r, F))
    except Unresolved:
        v = closed_loop_verdict_of(s)
        if v.multipliers is not None:
            return int(np.count_nonzero(np.abs(v.multipliers) >= 1 - 1e-12))
        return int(np.count_nonzero(v.eigenvalues.real >= -1e-9))
