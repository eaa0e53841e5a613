"""From :class:`Settings` to a result: the parts of :mod:`fbr_core.experiment.build`, checked, then simulated.

This is the path the CLI, the dashboard and the studies share.
"""

from __future__ import annotations

import functools

from dataclasses import replace

import numpy as np

from fbr_core.analysis.stability import STABILITY_MARGIN, Spectrum, spectrum
from fbr_core.analysis.steady import discrete_steady_state
from fbr_core.control.base import CONTROLLERS
from fbr_core.control.sensor import Sensor
from fbr_core.errors import InputError, SimulationError, UnstableDiscretisation
from fbr_core.experiment.budget import CLI_BUDGET, Budget, check_budget, check_spectrum_budget
from fbr_core.experiment.build import (
    controller_of,
    digital_of,
    grid_of,
    initial_state,
    inlet_at_rest,
    inputs_of,
    network_of,
    newton_start,
    plant_of,
    preset_of,
    setpoint_of,
    steady_profile_of,
    system_of,
)
from fbr_core.experiment.keys import clear_caches, keyed_cache, model_keys, scheme_keys
from fbr_core.experiment.settings import Settings, spec_of
from fbr_core.results import SimulationResult
from fbr_core.compiled import kernel_mode
from fbr_core.solvers.closed_loop import simulate_closed_loop
from fbr_core.solvers.open_loop import simulate
from fbr_core.spatial.base import SCHEMES
from fbr_core.system import DiscreteSystem

__all__ = ["run", "run_open_loop", "run_closed_loop", "NEGATIVE_TOLERANCE", "check_non_negative", "spectrum_of",
           "clear_spectrum_cache", "largest_stable_p", "largest_stable", "check_stability", "spectrum_keys"]


def run(s: Settings, check: bool = True, budget: Budget = CLI_BUDGET) -> SimulationResult:
    """Simulate the settings; see :func:`fbr_core.solvers.open_loop.simulate` for tolerances.

    With ``check`` (the default) an unstable discretisation is refused with
    :class:`UnstableDiscretisation` before anything is integrated.  With a
    closed-loop ``controller`` the loop is simulated (:func:`run_closed_loop`):
    ``F`` is then the applied flow and ``signals`` holds the controller's signals.
    A run beyond ``budget`` (:mod:`fbr_core.experiment.budget`) is refused
    with :class:`~fbr_core.errors.InputError` before it starts.
    """
    check_budget(s, budget)
    if CONTROLLERS[s.controller].closed_loop:
        return run_closed_loop(s, check=check)
    return run_open_loop(s, check=check)


def _on_its_kernel(fn):
    """``fn(s, ...)`` run in the kernel mode its settings name (``s.kernel``: compiled or python)."""
    @functools.wraps(fn)
    def on_kernel(s: Settings, *args, **kwargs):
        with kernel_mode(s.kernel):
            return fn(s, *args, **kwargs)

    return on_kernel


@_on_its_kernel
def run_open_loop(s: Settings, check: bool = True) -> SimulationResult:
    """The open loop (flow held at F0) by the settings' scheme or reference solver."""
    spec = SCHEMES[s.method]
    if not spec.ode:
        xi1, xi2 = steady_profile_of(s, grid_of(s))
        res = spec.solve(network_of(s), inputs_of(s), xi1, xi2, s.t_end, s.dt_out, spec.params(s))
    else:
        system = system_of(s)
        if check:
            check_stability(s)
        res = simulate(system, inputs_of(s), initial_state(s, system), s.t_end, s.dt_out)
    res.signals["S_star"] = np.asarray(setpoint_of(s, float(res.S_out[0]))(res.t), float) * np.ones_like(res.t)
    check_non_negative(res)
    return res


#: concentrations below -NEGATIVE_TOLERANCE x (largest inlet or state value) are reported as unphysical
NEGATIVE_TOLERANCE = 1e-6


def check_non_negative(res: SimulationResult) -> None:
    """Raise :class:`SimulationError` when a concentration of the run is clearly negative.

    Upwind2 and collocation are not positivity-preserving: on a coarse grid
    with fast reactions their discrete solution (even their steady state) can
    dip below zero.  That is reported, with the place, rather than shown.
    """
    scale = max(float(np.max(np.abs(res.inlet))), float(np.max(np.abs(res.xi2))), 1e-12)
    for name_set, arr in ((res.flowing_names, res.xi2), (res.fixed_names, res.xi1)):
        lo = float(np.min(arr))
        if lo < -NEGATIVE_TOLERANCE * max(scale, float(np.max(np.abs(arr)))):
            k = np.unravel_index(int(np.argmin(arr)), arr.shape)
            raise SimulationError(
                f"{res.label} gives a negative concentration: {name_set[k[1]]} = {lo:.3g} g/l at z = "
                f"{res.z[k[2]]:.3g} m, t = {res.t[k[0]]:.3g} h (the scheme is not positivity-preserving on "
                "this grid); refine the grid (larger N or p) or use upwind1"
            )


def spectrum_keys(s) -> tuple[str, ...]:
    """The settings the spectrum of the settings' discretisation reads: model, scheme, and the rest state."""
    return (*model_keys(s), *scheme_keys(s), "F0", "Sin0")


def spectrum_of(s: Settings) -> Spectrum:
    """Spectrum of the settings' discretisation at its discrete steady state (F0, Sin0).

    Cached by the settings it reads (:func:`spectrum_keys`): the dashboard
    and every run of the same discretisation share it.  Its arrays are
    read-only; :func:`clear_spectrum_cache` empties the cache.  A dense
    eigenproblem beyond :data:`~fbr_core.experiment.budget.CLI_BUDGET` is
    refused with :class:`InputError` before the matrix is built
    (:func:`~fbr_core.experiment.budget.check_spectrum_budget`).
    """
    if not SCHEMES[s.method].ode:
        raise InputError("method", s.method, "a method-of-lines scheme (a reference solver has no spectrum): "
                         + ", ".join(SCHEMES.names(lambda x: x.ode)))
    check_spectrum_budget(s)
    return _spectrum_cached(s)


@keyed_cache(spectrum_keys, maxsize=64)
def _spectrum_cached(s) -> Spectrum:
    sp_ = _spectrum_at_F0(s, system_of(s))
    sp_.eigenvalues.setflags(write=False)
    sp_.x_steady.setflags(write=False)
    return sp_


def clear_spectrum_cache() -> None:
    """Empty the caches of :func:`spectrum_of` and of the operating points (every keyed cache)."""
    clear_caches()


def _spectrum_at_F0(s: Settings, system: DiscreteSystem) -> Spectrum:
    # Newton from the model's steady profile (the generic guess would integrate it in z once more)
    xin = inlet_at_rest(s)
    x_ss = discrete_steady_state(system, s.F0, xin, x0=newton_start(s, system))
    return spectrum(system, s.F0, xin, x=x_ss)


def largest_stable(s: Settings, key: str, upto: int) -> int | None:
    """Largest value <= ``upto`` of the integer field ``key`` (counting up from its lower bound) that keeps the
    settings' scheme stable; None if the smallest is already unstable."""
    best = None
    xin = inlet_at_rest(s)
    for v in range(int(spec_of(key).lo), upto + 1):
        try:
            sp_ = spectrum(system_of(s, **{key: v}), s.F0, xin)
        except Exception:
            break
        if not sp_.stable:
            break
        best = v
    return best


def largest_stable_p(s: Settings, p_max: int = 30) -> int | None:
    """Largest p <= p_max (counting up from 1) before collocation with the settings' alpha, beta turns unstable."""
    return largest_stable(replace(s, method="collocation"), "p", p_max)


def check_stability(s: Settings, system: DiscreteSystem | None = None) -> Spectrum:
    """Spectrum of the settings' discretisation; raise :class:`UnstableDiscretisation` if unstable.

    Without ``system`` (the settings' discretisation, if already built) the
    cached :func:`spectrum_of` is used.  The message gives the scheme's hint
    (for collocation the largest stable p).
    """
    sp_ = spectrum_of(s) if system is None else _spectrum_at_F0(s, system)
    if not sp_.stable:
        spec = SCHEMES[s.method]
        label = (system or system_of(s)).label
        if sp_.max_real < 0:
            raise UnstableDiscretisation(
                f"{label} is only marginally stable (max Re lambda = {sp_.max_real:.3g} 1/h, within "
                f"{STABILITY_MARGIN:g} 1/h of zero: its slowest mode neither decays nor grows over the run); "
                "change the model (e.g. mumax further above kd) rather than the discretisation")
        best = None
        if spec.order_key is not None:
            best = largest_stable(s, spec.order_key, getattr(s, spec.order_key) - 1)
        raise UnstableDiscretisation(f"{label} is unstable (max Re lambda = {sp_.max_real:.3g} 1/h); "
                                     f"{spec.hint_for(spec.params(s), best)}")
    return sp_


def _check_plant(s: Settings, model: DiscreteSystem, plant: DiscreteSystem) -> None:
    if model is plant:
        check_stability(s)
        return
    sp_ = spectrum(plant, s.F0, inlet_at_rest(s))
    if not sp_.stable:
        raise UnstableDiscretisation(f"the plant {plant.label} is unstable in open loop "
                                     f"(max Re lambda = {sp_.max_real:.3g} 1/h); choose another plant")
    check_stability(s)


@_on_its_kernel
def run_closed_loop(s: Settings, check: bool = True, on_failure: str = "raise") -> SimulationResult:
    """Simulate the settings' plant under the settings' controller.

    With ``check`` an unstable plant discretisation is refused before
    integrating.  The signals hold the controller's own (for the adaptive
    law ``rho_hat``, ``Z_hat``, ``Gamma``, ``G``) and, where the controller
    spec gives them, the plant's truth beside its estimates (``Z_true``,
    ``rho_true``).  ``on_failure = "truncate"`` returns a failed loop up to
    the failure (message in ``info["failure"]``) instead of raising.
    """
    model = system_of(s)
    plant = model if s.plant == "same" else plant_of(s)
    if check:
        _check_plant(s, model, plant)
    x0 = initial_state(s, plant)
    ctrl = controller_of(s, model)
    setpoint = setpoint_of(s, float(x0[plant.outlet_index()]))
    res = simulate_closed_loop(plant, Sensor(plant, model.scheme.z), ctrl, inputs_of(s), setpoint, x0, s.t_end,
                               s.dt_out, digital_of(s), on_failure=on_failure)
    truth = CONTROLLERS[s.controller].truth
    if truth is not None:
        res.signals.update(truth(preset_of(s), res.xi1[:, 0, -1], res.S_out))
    res.info.update(plant=plant.label, model=model.label, controller=ctrl.label)
    if not res.info.get("failure"):
        check_non_negative(res)
    return res
