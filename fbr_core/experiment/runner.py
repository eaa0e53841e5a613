"""From :class:`Settings` to a result: model -> discretised system -> simulation.

This is the path the CLI and the dashboard share.
"""

from __future__ import annotations

import functools
from dataclasses import replace

import numpy as np

from fbr_core.analysis.stability import Spectrum, spectrum
from fbr_core.analysis.steady import discrete_steady_state
from fbr_core.control.sensor import Sensor
from fbr_core.errors import SimulationError, UnstableDiscretisation
from fbr_core.experiment.build import (
    controller_of,
    digester_of,
    digital_of,
    initial_state,
    inputs_of,
    plant_of,
    setpoint_of,
    system_of,
)
from fbr_core.experiment.settings import Settings
from fbr_core.model.kinetics import contois
from fbr_core.results import SimulationResult
from fbr_core.solvers.characteristics import characteristics_simulate
from fbr_core.solvers.closed_loop import simulate_closed_loop
from fbr_core.solvers.open_loop import simulate
from fbr_core.system import DiscreteSystem

__all__ = ["run", "NEGATIVE_TOLERANCE", "check_non_negative", "spectrum_of", "clear_spectrum_cache", "largest_stable_p", "check_stability", "run_closed_loop"]


def run(s: Settings, check: bool = True) -> SimulationResult:
    """Simulate the settings; see :func:`fbr_core.simulate.simulate` for tolerances.

    With ``check`` (the default) an unstable discretisation is refused with
    :class:`UnstableDiscretisation` before anything is integrated.  With
    ``controller`` = adaptive or pi the closed loop is simulated
    (:func:`fbr_core.control.run_closed_loop`): ``F`` is then the applied
    flow and ``signals`` holds the controller's signals.
    """
    if s.controller != "open":
        from fbr_core.experiment.runner import run_closed_loop

        return run_closed_loop(s, check=check)
    if s.method == "characteristics":
        d = digester_of(s)
        grid = np.linspace(0.0, s.H, s.N + 1)
        X, S = d.exact_steady_state(grid, s.F0, s.Sin0)
        res = characteristics_simulate(d.network(), inputs_of(s), X[None], S[None], s.t_end, s.dt_out, N=s.N)
    else:
        system = system_of(s)
        if check:
            check_stability(s)
        x0 = initial_state(s, system)
        res = simulate(system, inputs_of(s), x0, s.t_end, s.dt_out)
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


def spectrum_of(s: Settings) -> Spectrum:
    """Spectrum of the settings' discretisation at its discrete steady state (F0, Sin0).

    Cached by the settings it reads (discretisation, model, F0, Sin0): the
    dashboard and every run of the same discretisation share it.  Its arrays
    are read-only; :func:`clear_spectrum_cache` empties the cache.
    """
    if s.method == "characteristics":
        raise ValueError("method=characteristics is a reference solver, not an ODE system: it has no spectrum; "
                         "choose collocation, upwind1 or upwind2")
    return _spectrum_cached(tuple(getattr(s, k) for k in _SPECTRUM_KEYS))


#: the settings the spectrum of the settings' discretisation depends on
_SPECTRUM_KEYS = ("method", "p", "alpha", "beta", "N", "A", "H", "k1", "kd", "mumax", "Kc", "F0", "Sin0")


@functools.lru_cache(maxsize=64)
def _spectrum_cached(key: tuple) -> Spectrum:
    s = replace(Settings(), **dict(zip(_SPECTRUM_KEYS, key)))
    sp_ = _spectrum_at_F0(s, system_of(s))
    sp_.eigenvalues.setflags(write=False)
    sp_.x_steady.setflags(write=False)
    return sp_


def clear_spectrum_cache() -> None:
    """Empty the cache of :func:`spectrum_of`."""
    _spectrum_cached.cache_clear()


def _spectrum_at_F0(s: Settings, system: DiscreteSystem) -> Spectrum:
    # Newton from the closed-form profile (the generic guess would integrate the steady profile in z)
    X, S = digester_of(s).exact_steady_state(system.scheme.z, s.F0, s.Sin0)
    x_ss = discrete_steady_state(system, s.F0, [s.Sin0], x0=system.pack(X[None, :], S[None, :]))
    return spectrum(system, s.F0, [s.Sin0], x=x_ss)


def largest_stable_p(s: Settings, p_max: int = 30) -> int | None:
    """Largest p <= p_max (counting up from 1) before collocation with the settings' alpha, beta turns unstable."""
    best = None
    for p in range(1, p_max + 1):
        try:
            sp_ = spectrum(system_of(s, method="collocation", p=p), s.F0, [s.Sin0])
        except Exception:
            break
        if not sp_.stable:
            break
        best = p
    return best


def check_stability(s: Settings, system: DiscreteSystem | None = None) -> Spectrum:
    """Spectrum of the settings' discretisation; raise :class:`UnstableDiscretisation` if unstable.

    Without ``system`` (the settings' discretisation, if already built) the
    cached :func:`spectrum_of` is used.
    """
    sp_ = spectrum_of(s) if system is None else _spectrum_at_F0(s, system)
    if not sp_.stable:
        system = system or system_of(s)
        if s.method == "collocation":
            pmax = largest_stable_p(s, p_max=s.p - 1)
            hint = (f"use p <= {pmax} or other alpha, beta (e.g. alpha=1, beta=1)" if pmax
                    else "use other alpha, beta (e.g. alpha=1, beta=1)")
            what = f"collocation with alpha={s.alpha:g}, beta={s.beta:g}, p={s.p}"
        else:
            hint = "use another scheme or N"
            what = system.label
        raise UnstableDiscretisation(f"{what} is unstable (max Re lambda = {sp_.max_real:.3g} 1/h); {hint}")
    return sp_


def run_closed_loop(s: Settings, check: bool = True, on_failure: str = "raise") -> SimulationResult:
    """Simulate the settings' plant under the settings' controller.

    With ``check`` an unstable plant discretisation is refused before
    integrating.  For adaptive runs the signals hold ``rho_hat``, ``Z_hat``,
    ``Gamma``, ``G`` (the outlet gradient the controller computes), and the
    plant's truth ``Z_true = S_out + k1 X_out`` and ``rho_true = mu_out / S_out``.
    ``on_failure = "truncate"`` returns a failed loop up to the failure
    (message in ``info["failure"]``) instead of raising.
    """
    from fbr_core.errors import UnstableDiscretisation
    from fbr_core.experiment.build import initial_state, inputs_of, setpoint_of, system_of
    from fbr_core.experiment.runner import check_non_negative, check_stability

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
