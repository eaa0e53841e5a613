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

from .closed_loop import ClosedLoopSpectrum, closed_loop_spectrum, operating_point, simulate_closed_loop
from .controllers import AdaptiveLinearizingController, Digital, LeastSquaresEstimator, PIController, Sensor
from .discretise import DiscreteSystem
from .kinetics import contois
from .results import SimulationResult
from .settings import Settings
from .stability import spectrum
from .zero_dynamics import ZeroDynamics, zero_dynamics

__all__ = ["plant_of", "controller_of", "digital_of", "gradient_weights", "run_closed_loop", "operating_point_of",
           "cached_operating_point", "clear_caches", "after_disturbance",
           "zero_dynamics_of", "closed_loop_verdict_of", "linearizing_law_at", "performance_of"]


def plant_of(s: Settings) -> DiscreteSystem:
    """The plant's discretisation (``plant = same``: the controller's model)."""
    from .run import system_of

    if s.plant == "same":
        return system_of(s)
    return system_of(s, method=s.plant, p=s.plant_p, alpha=s.plant_alpha, beta=s.plant_beta, N=s.plant_N)


def gradient_weights(scheme) -> np.ndarray:
    """w with G = w @ [S_in, S_1..S_M]: the scheme's outlet row (b_{p+1,0}, b_{p+1,1..p+1} for collocation), 1/m."""
    D = scheme.D
    row = np.asarray(D[-1].toarray()).ravel() if hasattr(D, "toarray") else np.asarray(D)[-1]
    return np.concatenate([[float(scheme.d0[-1])], row])


def _kd_ctrl(s: Settings) -> float:
    return s.kd if s.kd_ctrl is None else s.kd_ctrl


def controller_of(s: Settings, model: DiscreteSystem):
    """The controller the settings describe, built on the controller's ``model``."""
    if s.controller == "pi":
        return PIController(s.F0, s.Kp, s.Ti)
    if s.controller == "adaptive":
        est = LeastSquaresEstimator(1, s.omega, s.gamma, s.Gamma0, [s.rho0])
        return AdaptiveLinearizingController(gradient_weights(model.scheme), s.A, s.lam, _kd_ctrl(s), s.Z0,
                                             estimator=est)
    raise ValueError(f"controller={s.controller!r} has no closed loop; choose adaptive or pi")


def digital_of(s: Settings) -> Digital:
    """Sampling, noise, delay and flow bounds of the settings."""
    return Digital(Ts=s.Ts, Fmin=s.Fmin, Fmax=s.Fmax, noise=s.noise, delay=s.delay, seed=s.seed)


def run_closed_loop(s: Settings, check: bool = True, on_failure: str = "raise") -> SimulationResult:
    """Simulate the settings' plant under the settings' controller.

    With ``check`` an unstable plant discretisation is refused before
    integrating.  For adaptive runs the signals hold ``rho_hat``, ``Z_hat``,
    ``Gamma``, ``G`` (the outlet gradient the controller computes), and the
    plant's truth ``Z_true = S_out + k1 X_out`` and ``rho_true = mu_out / S_out``.
    ``on_failure = "truncate"`` returns a failed loop up to the failure
    (message in ``info["failure"]``) instead of raising.
    """
    from .run import (UnstableDiscretisation, check_non_negative, check_stability, initial_state, inputs_of,
                      setpoint_of, system_of)

    model = system_of(s)
    plant = model if s.plant == "same" else plant_of(s)
    if check:
        if s.plant == "same":
            check_stability(s)
        else:
            sp_ = spectrum(plant, s.F0, [s.Sin0])
            if not sp_.stable:
                raise UnstableDiscretisation(f"the plant {plant.label} is unstable in open loop "
                                             f"(max Re lambda = {sp_.max_real:.3g} 1/h); choose another plant")
        if model is not plant:
            check_stability(s)
    x0 = initial_state(s, plant)
    sensor = Sensor(plant, model.scheme.z)
    ctrl = controller_of(s, model)
    inputs = inputs_of(s)
    S_out0 = float(x0[plant.outlet_index()])
    setpoint = setpoint_of(s, S_out0)
    res = simulate_closed_loop(plant, sensor, ctrl, inputs, setpoint, x0, s.t_end, s.dt_out, digital_of(s),
                               on_failure=on_failure)
    X_out, S_out = res.xi1[:, 0, -1], res.S_out
    if s.controller == "adaptive":
        res.signals["Z_true"] = S_out + s.k1 * X_out
        with np.errstate(invalid="ignore", divide="ignore"):
            res.signals["rho_true"] = np.where(S_out > 0, contois(S_out, X_out, s.mumax, s.Kc) / np.where(
                S_out > 0, S_out, 1.0), np.nan)
    res.info["plant"] = plant.label
    res.info["model"] = model.label
    res.info["controller"] = ctrl.label
    if not res.info.get("failure"):
        check_non_negative(res)
    return res


def operating_point_of(s: Settings, system: DiscreteSystem):
    """(S*, F*, x*): the final setpoint and the steady flow and state of ``system`` holding it at Sin0.

    The setpoint is ``S_star1``, else ``S_star0``, else the outlet of the
    steady state at F0 (then F* = F0).
    """
    from .run import digester_of
    from .steady import discrete_steady_state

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
    from .run import clear_spectrum_cache

    _operating_point_cached.cache_clear()
    clear_spectrum_cache()


def _system(s: Settings) -> DiscreteSystem:
    from .run import system_of

    return system_of(s)


def zero_dynamics_of(s: Settings) -> ZeroDynamics:
    """Zero dynamics of the settings' discretisation at its operating point (see :func:`operating_point_of`)."""
    from .run import system_of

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
    from .run import system_of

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
    from .performance import performance

    return performance(res, t_from=min(s.Sin_t0, float(res.t[-2])), band=band)
