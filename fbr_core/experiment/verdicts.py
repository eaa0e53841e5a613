"""From :class:`Settings` to a closed-loop run: plant, controller model, sensor, controller, digital loop.

This is the closed-loop half of :func:`fbr_core.run.run` (which dispatches
here when ``controller`` is ``adaptive`` or ``pi``), and the settings-level
entry points of the zero-dynamics and closed-loop verdicts used by
``fbr spectrum``.

* The controller's *model* is the settings' discretisation (``method``,
  ``p``, ``alpha``, ``beta``, ``N``): its nodes are where S is measured and
  its last derivative row gives the outlet gradient G.
* The *plant* is ``plant`` (``same``: the model itself, as in the paper; or
  ``collocation`` / ``upwind1`` / ``upwind2`` with ``plant_p``,
  ``plant_alpha``, ``plant_beta``, ``plant_N``).
"""

from __future__ import annotations

import functools
from dataclasses import replace

import numpy as np

from fbr_core.analysis.loop_spectrum import ClosedLoopSpectrum, closed_loop_spectrum
from fbr_core.analysis.operating import operating_point
from fbr_core.analysis.zero_dynamics import ZeroDynamics, zero_dynamics
from fbr_core.control.adaptive import AdaptiveLinearizingController
from fbr_core.control.pi import PIController
from fbr_core.control.sensor import Sensor
from fbr_core.experiment.build import _kd_ctrl, plant_of
from fbr_core.experiment.settings import Settings
from fbr_core.results import SimulationResult
from fbr_core.spatial.base import gradient_weights
from fbr_core.system import DiscreteSystem

__all__ = ["operating_point_of", "cached_operating_point", "clear_caches", "zero_dynamics_of", "linearizing_law_at", "closed_loop_verdict_of", "after_disturbance", "performance_of"]


def operating_point_of(s: Settings, system: DiscreteSystem):
    """(S*, F*, x*): the final setpoint and the steady flow and state of ``system`` holding it at Sin0.

    The setpoint is ``S_star1``, else ``S_star0``, else the outlet of the
    steady state at F0 (then F* = F0).
    """
    from fbr_core.analysis.steady import discrete_steady_state
    from fbr_core.experiment.build import digester_of

    # Newton from the closed-form profile at F0 (the generic start integrates the steady profile in z)
    X, S = digester_of(s).exact_steady_state(system.scheme.z, s.F0, s.Sin0)
    x0 = system.pack(X[None, :], S[None, :])
    target = s.S_star1 if s.S_star1 is not None else s.S_star0
    if target is None:
        x = discrete_steady_state(system, s.F0, [s.Sin0], x0=x0)
        return float(x[system.outlet_index()]), float(s.F0), x
    F, x = operating_point(system, target, [s.Sin0], s.F0, x0=x0)
    return float(target), F, x


#: the settings an operating point depends on (discretisation of model and plant, model, setpoint, inlet, F0)
_OPERATING_POINT_KEYS = ("method", "p", "alpha", "beta", "N", "plant", "plant_p", "plant_alpha", "plant_beta",
                         "plant_N", "A", "H", "k1", "kd", "mumax", "Kc", "S_star0", "S_star1", "Sin0", "F0")


def _operating_point_key(s: Settings) -> tuple:
    """The values of the keys an operating point reads: equal keys, equal operating points."""
    return tuple(getattr(s, k) for k in _OPERATING_POINT_KEYS)


def cached_operating_point(s: Settings, which: str = "model"):
    """:func:`operating_point_of` for the controller's model (``which = "model"``) or the plant, cached.

    The zero dynamics and both closed-loop verdicts of one set of settings
    share one operating point, and a change of a controller's tuning (lam,
    Kp, ...) needs none: the cache is keyed by the settings an operating
    point reads.  The state is returned read-only (it is shared);
    :func:`clear_caches` empties the cache.
    """
    if which not in ("model", "plant"):
        raise ValueError(f"which must be 'model' or 'plant', got {which!r}")
    return _operating_point_cached(_operating_point_key(s), "plant" if which == "plant" and s.plant != "same" else "model")


@functools.lru_cache(maxsize=32)
def _operating_point_cached(key: tuple, which: str):
    s = replace(Settings(), **dict(zip(_OPERATING_POINT_KEYS, key)))
    system = plant_of(s) if which == "plant" else _system(s)
    r, F, x = operating_point_of(s, system)
    x.setflags(write=False)
    return r, F, x


def clear_caches() -> None:
    """Empty the caches of :func:`cached_operating_point` and :func:`fbr_core.run.spectrum_of`."""
    from fbr_core.experiment.runner import clear_spectrum_cache

    _operating_point_cached.cache_clear()
    clear_spectrum_cache()


def _system(s: Settings) -> DiscreteSystem:
    from fbr_core.experiment.build import system_of

    return system_of(s)


def zero_dynamics_of(s: Settings) -> ZeroDynamics:
    """Zero dynamics of the settings' discretisation at its operating point (see :func:`operating_point_of`)."""
    from fbr_core.experiment.build import system_of

    system = system_of(s)
    _, F, x = cached_operating_point(s, "model")
    return zero_dynamics(system, F, [s.Sin0], x=x)


def linearizing_law_at(s: Settings, model: DiscreteSystem, m_op: np.ndarray, F_op: float):
    """The non-adaptive linearizing law in equilibrium at (m_op, F_op): rho = kd_ctrl / Y, Z^ = Y + F (-G) / (A kd_ctrl).

    These are the values the adaptive law's observer and estimator settle
    at, so the law's linearisation is the adaptive loop's with adaptation frozen.
    """
    kd = _kd_ctrl(s)
    w = gradient_weights(model.scheme)
    Y, G = float(m_op[-1]), float(w @ m_op)
    Zh = Y + F_op * (-G) / (s.A * kd)
    law = AdaptiveLinearizingController(w, s.A, s.lam, kd, Zh, theta=[kd / Y])
    return law, np.array([Zh])


def closed_loop_verdict_of(s: Settings) -> ClosedLoopSpectrum:
    """Spectrum of the settings' plant + controller linearised at the operating point.

    For ``controller = pi`` the PI with its integral in equilibrium; for
    ``adaptive`` the non-adaptive linearizing law (see :func:`linearizing_law_at`).
    Sampled loops (Ts > 0) are judged by the multipliers of the one-period map.
    """
    from fbr_core.experiment.build import system_of

    if s.controller == "open":
        raise ValueError("controller=open has no closed loop; set controller=adaptive or controller=pi")
    model = system_of(s)
    plant = model if s.plant == "same" else plant_of(s)
    r, F, x = cached_operating_point(s, "plant")
    sensor = Sensor(plant, model.scheme.z)
    m_op = sensor.measure(x, s.Sin0)
    if s.controller == "pi":
        ctrl = PIController(s.F0, s.Kp, s.Ti)
        xc = ctrl.equilibrium(F)
    else:
        ctrl, xc = linearizing_law_at(s, model, m_op, F)
    return closed_loop_spectrum(plant, sensor, ctrl, x, xc, F, r, [s.Sin0], Ts=s.Ts)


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

    See :mod:`fbr_core.performance`; ``band`` is the settling band as a fraction of S*.
    """
    from fbr_core.analysis.performance import performance

    return performance(res, t_from=min(s.Sin_t0, float(res.t[-2])), band=band)
