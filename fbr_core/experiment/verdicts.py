"""The verdicts that say whether to trust a design: operating points, zero dynamics, linearised closed loops.

The settings-level entry points of :mod:`fbr_core.analysis` (what
``fbr spectrum`` prints and the dashboard shows), and :func:`assess`, the
one assembler both use.

* The controller's *model* is the settings' discretisation: its zero
  dynamics at the operating point say whether it is minimum phase.
* The closed loop is the settings' *plant* under each registered
  controller that gives a linearisation (``ControllerSpec.linearised``),
  at the operating point where the run starts and where it ends (after
  the Sin disturbance and the setpoint change).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from fbr_core.analysis.operating import operating_point
from fbr_core.analysis.performance import performance
from fbr_core.analysis.steady import discrete_steady_state
from fbr_core.analysis.zero_dynamics import ZeroDynamics, zero_dynamics
from fbr_core.control.base import CONTROLLERS
from fbr_core.control.sensor import Sensor
from fbr_core.errors import InputError, SimulationError, SteadyStateError
from fbr_core.experiment.build import (
    control_context,
    inlet_at_rest,
    newton_start,
    plant_of,
    state_count,
    system_of,
)
from fbr_core.experiment.keys import keyed_cache, model_keys, plant_keys, scheme_keys
from fbr_core.experiment.settings import Settings
from fbr_core.loops.loop_spectrum import ClosedLoopSpectrum, closed_loop_spectrum
from fbr_core.results import SimulationResult
from fbr_core.spatial.base import SCHEMES
from fbr_core.system import DiscreteSystem

__all__ = ["operating_point_of", "cached_operating_point", "operating_point_keys", "zero_dynamics_of",
           "closed_loop_verdict_of", "after_disturbance", "performance_of", "assess", "Verdicts", "DENSE_LIMIT",
           "VERDICT_FAILURES"]

#: largest state count for which the dense zero-dynamics and closed-loop eigenproblems are solved
DENSE_LIMIT = 1000

#: the failures a verdict reports as a message instead of raising
VERDICT_FAILURES = (InputError, SimulationError, SteadyStateError, np.linalg.LinAlgError, ValueError, RuntimeError)


def operating_point_of(s: Settings, system: DiscreteSystem):
    """(S*, F*, x*): the final setpoint and the steady flow and state of ``system`` holding it at Sin0.

    The setpoint is ``S_star1``, else ``S_star0``, else the outlet of the
    steady state at F0 (then F* = F0).
    """
    # Newton from the model's steady profile at F0 (the generic start integrates it in z once more)
    x0 = newton_start(s, system)
    xin = inlet_at_rest(s)
    target = s.S_star1 if s.S_star1 is not None else s.S_star0
    if target is None:
        x = discrete_steady_state(system, s.F0, xin, x0=x0)
        return float(x[system.outlet_index()]), float(s.F0), x
    F, x = operating_point(system, target, xin, s.F0, x0=x0)
    return float(target), F, x


def operating_point_keys(s) -> tuple[str, ...]:
    """The settings an operating point reads: model, both discretisations, setpoint, inlet, F0."""
    return (*model_keys(s), *scheme_keys(s), *plant_keys(s), "S_star0", "S_star1", "Sin0", "F0")


def cached_operating_point(s: Settings, which: str = "model"):
    """:func:`operating_point_of` for the controller's model (``which = "model"``) or the plant, cached.

    The zero dynamics and every closed-loop verdict of one set of settings
    share one operating point, and a change of a controller's tuning needs
    none: the cache is keyed by the settings an operating point reads
    (:func:`operating_point_keys`).  The state is returned read-only (it is
    shared); :func:`fbr_core.experiment.keys.clear_caches` empties the cache.
    """
    if which not in ("model", "plant"):
        raise ValueError(f"which must be 'model' or 'plant', got {which!r}")
    return _operating_point_cached(s, "plant" if which == "plant" and s.plant != "same" else "model")


@keyed_cache(operating_point_keys, maxsize=32)
def _operating_point_cached(s, which: str):
    system = plant_of(s) if which == "plant" else system_of(s)
    r, F, x = operating_point_of(s, system)
    x.setflags(write=False)
    return r, F, x


def zero_dynamics_of(s: Settings) -> ZeroDynamics:
    """Zero dynamics of the settings' discretisation at its operating point (see :func:`operating_point_of`)."""
    _, F, x = cached_operating_point(s, "model")
    return zero_dynamics(system_of(s), F, inlet_at_rest(s), x=x)


def closed_loop_verdict_of(s: Settings) -> ClosedLoopSpectrum:
    """Spectrum of the settings' plant + controller linearised at the operating point.

    The controller in equilibrium there, as its spec's ``linearised`` gives
    it (the PI with its integral in equilibrium; the adaptive law with
    adaptation frozen).  Sampled loops (Ts > 0) are judged by the
    multipliers of the one-period map.
    """
    spec = CONTROLLERS[s.controller]
    if spec.linearised is None:
        raise InputError("controller", s.controller, "a controller with a closed-loop verdict: one of "
                         + ", ".join(CONTROLLERS.names(lambda c: c.linearised is not None)))
    model = system_of(s)
    plant = model if s.plant == "same" else plant_of(s)
    r, F, x = cached_operating_point(s, "plant")
    sensor = Sensor(plant, model.scheme.z)
    xin = inlet_at_rest(s)
    m_op = sensor.measure(x, xin[sensor.component])
    ctrl, xc = spec.linearised(control_context(s, model), m_op, F)
    return closed_loop_spectrum(plant, sensor, ctrl, x, xc, F, r, xin, Ts=s.Ts)


def after_disturbance(s: Settings) -> Settings | None:
    """The settings at the operating point the run ends at: Sin = Sin1 and the final setpoint.

    A loop can be stable where it starts and unstable after the disturbance
    (the paper's Fig. 9: its sampled PI is stable at Sin = 5 and unstable at
    Sin = 6), so a verdict "at the operating point" must be given at both.
    Returns None when neither Sin nor the setpoint changes.
    """
    final = s.S_star1 if s.S_star1 is not None else s.S_star0
    if final is None:
        final = cached_operating_point(s, "model")[0]
    start = s.S_star0 if s.S_star0 is not None else cached_operating_point(s, "model")[0]
    if s.Sin1 == s.Sin0 and (s.S_star_t <= 0 or final == start):
        return None
    return replace(s, Sin0=s.Sin1, S_star0=float(final), S_star1=None, S_star_t=0.0)


def performance_of(s: Settings, res: SimulationResult, band: float = 0.01):
    """Performance indices of a run over the window after the disturbance (t >= Sin_t0).

    See :mod:`fbr_core.analysis.performance`; ``band`` is the settling band as a fraction of S*.
    """
    return performance(res, t_from=min(s.Sin_t0, float(res.t[-2])), band=band)


def _describe(exc: BaseException) -> str:
    return str(exc) or type(exc).__name__


@dataclass
class Verdicts:
    """Every verdict of one set of settings; each is the verdict object or a message saying why it is absent.

    Attributes
    ----------
    zero_dynamics : ZeroDynamics or str
        Of the controller's model at the operating point.
    closed_loop : dict
        controller name -> :class:`ClosedLoopSpectrum` or message, at the start.
    closed_loop_after : dict
        controller name -> (settings after the disturbance, verdict or message).
    """

    zero_dynamics: ZeroDynamics | str = ""
    closed_loop: dict = field(default_factory=dict)
    closed_loop_after: dict = field(default_factory=dict)


def assess(s: Settings, controllers=None, max_states: int = DENSE_LIMIT, describe=None) -> Verdicts:
    """Zero dynamics of the model and the linearised closed loop of ``controllers`` (default: every one with a
    verdict) on the settings' plant, before and after the disturbance.

    A verdict whose dense eigenproblem would exceed ``max_states`` states, or
    whose computation fails, is a message instead (``describe(exc)`` words a
    failure; default its text).
    """
    describe = describe or _describe
    out = Verdicts()
    if not SCHEMES[s.method].ode:
        out.zero_dynamics = (f"method={s.method} is a reference solver, not a model a controller can use: choose "
                             + ", ".join(SCHEMES.names(lambda x: x.ode)))
        return out
    n_model = state_count(replace(s, controller="open"))
    if n_model > max_states:
        out.zero_dynamics = (f"not computed: the model has {n_model} states (more than {max_states}); "
                             "lower N to get the minimum-phase verdict")
    else:
        try:
            out.zero_dynamics = zero_dynamics_of(s)
        except VERDICT_FAILURES as exc:
            out.zero_dynamics = describe(exc)
    names = CONTROLLERS.names(lambda c: c.linearised is not None) if controllers is None else controllers
    for c in names:
        _assess_loop(replace(s, controller=c), c, n_model, max_states, out, describe)
    return out


def _assess_loop(sc: Settings, name: str, n_model: int, max_states: int, out: Verdicts, describe) -> None:
    n = state_count(sc)  # the linearised loop: the plant's states (and the controller's few)
    if n > max_states:
        out.closed_loop[name] = (f"not computed: the plant has {n} states (more than {max_states}); "
                                 "lower N or plant_N")
        return
    try:
        out.closed_loop[name] = closed_loop_verdict_of(sc)
    except VERDICT_FAILURES as exc:
        out.closed_loop[name] = describe(exc)
    try:
        after = after_disturbance(sc)
        if after is not None:
            out.closed_loop_after[name] = (after, closed_loop_verdict_of(after))
    except VERDICT_FAILURES as exc:
        out.closed_loop_after[name] = (None, describe(exc))
