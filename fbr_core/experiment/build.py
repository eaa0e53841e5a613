"""From :class:`Settings` to the parts of a run: model preset, discretised system, plant, controller, inputs.

Every builder reads the registries (:data:`~fbr_core.model.base.MODELS`,
:data:`~fbr_core.spatial.base.SCHEMES`,
:data:`~fbr_core.control.base.CONTROLLERS`), so a registered part is built
here without a change; the keys each builder reads are listed by
:mod:`fbr_core.experiment.keys`.

* The controller's *model* is the settings' discretisation (``method`` and its fields).
* The *plant* is ``plant`` (``same``: the model itself, as in the paper;
  or any method-of-lines scheme with its ``plant_`` fields).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from fbr_core.analysis.steady import discrete_steady_state
from fbr_core.control.base import CONTROLLERS, ControlContext
from fbr_core.control.digital import Digital
from fbr_core.errors import InputError, SteadyStateError
from fbr_core.experiment.settings import PLANT_PREFIX, Settings, plant_dispersion
from fbr_core.inputs import Constant, Inputs, Ramp, Step
from fbr_core.model.base import MODELS
from fbr_core.model.profile import dispersive_steady_state
from fbr_core.spatial.base import SCHEMES
from fbr_core.system import DiscreteSystem

__all__ = ["preset_of", "digester_of", "network_of", "scheme_of", "system_of", "plant_of", "grid_of", "inlet_of",
           "inputs_of", "inlet_at_rest", "steady_profile_of", "initial_state", "newton_start", "setpoint_of",
           "controller_of", "digital_of", "state_count", "simulated_system_spec", "plant_as_model"]


def preset_of(s: Settings):
    """The model preset of the settings (``model`` with its parameters, the bed A and H)."""
    spec = MODELS[s.model]
    return spec.build(spec.params(s), s.A, s.H)


#: the name the digester-only code used; it is the preset of any ``model``
digester_of = preset_of


def network_of(s: Settings):
    """The :class:`~fbr_core.model.network.ReactionNetwork` of the settings' model preset, with the bed's ``Dax``."""
    return _dispersive(preset_of(s).network(), s.Dax)


def _dispersive(network, Dax: float):
    """``network`` with axial dispersion Dax (m^2/h); the network itself for Dax = 0."""
    return network if Dax == 0 else dataclasses.replace(network, Dax=Dax)


def scheme_of(s: Settings, method: str | None = None, prefix: str = "", **params):
    """The spatial scheme ``method`` (default ``s.method``) with its fields from ``s`` (``prefix`` "plant_").

    ``params`` override single fields (e.g. ``p=5``).  A reference solver
    gives the grid its output lives on.
    """
    spec = SCHEMES[method or s.method]
    values = {**spec.params(s, prefix), **{k: v for k, v in params.items() if v is not None and k in spec.keys}}
    return spec.build(values, s.H)


def system_of(s: Settings, method: str | None = None, **params) -> DiscreteSystem:
    """The settings' model discretised by ``method`` (default ``s.method``); ``params`` override its fields.

    For a reference solver (``characteristics``) this is the grid its
    output lives on, used for its nodes and interpolation.
    """
    return DiscreteSystem(network_of(s), scheme_of(s, method, **params))


def plant_as_model(s: Settings) -> Settings:
    """The settings whose model is ``s``'s plant: its scheme, its fields and its dispersion (``plant = same``:
    ``s`` itself).  A run without a controller (the open loop) simulates the model; this is that run on the plant.
    """
    if s.plant == "same":
        return s
    return dataclasses.replace(s, method=s.plant, plant="same", Dax=plant_dispersion(s),
                               **SCHEMES[s.plant].params(s, PLANT_PREFIX))


def plant_of(s: Settings) -> DiscreteSystem:
    """The plant's discretisation (``plant = same``: the controller's model)."""
    if s.plant == "same":
        return system_of(s)
    network = _dispersive(preset_of(s).network(), plant_dispersion(s))
    return DiscreteSystem(network, scheme_of(s, s.plant, prefix=PLANT_PREFIX))


def grid_of(s: Settings):
    """The nodes (inlet included) on which a reference solver starts, m."""
    return np.asarray(scheme_of(s).nodes, float)


def inlet_of(s: Settings) -> tuple:
    """The inlet of every flowing component: the Sin ramp (a step when Sin_t0 == Sin_t1) for the first."""
    if s.Sin_t0 == s.Sin_t1:
        sin = Step(s.Sin0, s.Sin1, s.Sin_t0)
    else:
        sin = Ramp(s.Sin0, s.Sin1, s.Sin_t0, s.Sin_t1)
    return preset_of(s).inlet(sin)


def inputs_of(s: Settings) -> Inputs:
    """Open-loop inputs: constant F0 and the inlet of :func:`inlet_of`."""
    return Inputs(F=Constant(s.F0), inlet=inlet_of(s))


def inlet_at_rest(s: Settings, Sin: float | None = None) -> np.ndarray:
    """Inlet concentrations (n2,) before the disturbance (``Sin`` instead of Sin0 when given), g/l."""
    inlet = preset_of(s).inlet(Constant(s.Sin0 if Sin is None else Sin))
    return np.array([float(u(0.0)) for u in Inputs(F=s.F0, inlet=inlet).inlet])


def steady_profile_of(s: Settings, z, F: float | None = None, Sin: float | None = None, Dax: float | None = None):
    """The model's steady profile ``(xi1, xi2)`` at positions z (m), at F (default F0) and the rest inlet.

    With dispersion (``Dax``, m^2/h, default the settings' own) the two-point boundary-value problem of
    the dispersive bed (:func:`~fbr_core.model.profile.dispersive_steady_state`), else the preset's own profile.
    """
    F, Dax = s.F0 if F is None else F, s.Dax if Dax is None else Dax
    if Dax > 0:
        network = _dispersive(preset_of(s).network(), Dax)
        return dispersive_steady_state(network, F, inlet_at_rest(s, Sin), np.asarray(z, float))
    return preset_of(s).steady_profile(np.asarray(z, float), F, inlet_at_rest(s, Sin))


def initial_state(s: Settings, system: DiscreteSystem) -> np.ndarray:
    """Steady state at F0 and Sin0: exact profile at the nodes, or the discrete one (``init``)."""
    if s.init == "discrete":
        return discrete_steady_state(system, s.F0, inlet_at_rest(s), x0=newton_start(s, system))
    return system.pack(*steady_profile_of(s, system.scheme.z, Dax=system.network.Dax))


def newton_start(s: Settings, system: DiscreteSystem) -> np.ndarray:
    """A start for Newton on the steady state of ``system`` at F0 and Sin0: its exact profile at the nodes.

    The plug-flow profile when the dispersive one cannot be found (Pe above
    about 1e5, where the two differ by about 1/Pe).
    """
    try:
        return system.pack(*steady_profile_of(s, system.scheme.z, Dax=system.network.Dax))
    except SteadyStateError:
        return system.pack(*steady_profile_of(s, system.scheme.z, Dax=0.0))


def setpoint_of(s: Settings, S_out0: float):
    """The setpoint schedule S*(t): S_star0 (default the initial outlet) then S_star1 from S_star_t."""
    s0 = S_out0 if s.S_star0 is None else s.S_star0
    s1 = s0 if s.S_star1 is None else s.S_star1
    return Step(s0, s1, s.S_star_t) if s.S_star_t > 0 else Constant(s1)


def control_context(s: Settings, model: DiscreteSystem) -> ControlContext:
    """What the settings' controller is built from (its fields, the model, the preset)."""
    spec = CONTROLLERS[s.controller]
    return ControlContext(model=model, preset=preset_of(s), params=spec.params(s), F0=s.F0, A=s.A, Ts=s.Ts,
                          digital=digital_of(s))


def controller_of(s: Settings, model: DiscreteSystem):
    """The controller the settings describe, built on the controller's ``model``."""
    spec = CONTROLLERS[s.controller]
    if not spec.closed_loop:
        raise InputError("controller", s.controller, "a closed-loop controller: one of "
                         + ", ".join(CONTROLLERS.names(lambda c: c.closed_loop)))
    return spec.build(control_context(s, model))


def digital_of(s: Settings) -> Digital:
    """Sampling, noise, delay and flow bounds of the settings."""
    return Digital(Ts=s.Ts, Fmin=s.Fmin, Fmax=s.Fmax, noise=s.noise, delay=s.delay, seed=s.seed)


def simulated_system_spec(s: Settings) -> tuple:
    """(scheme spec, its field values) of the system a run of ``s`` integrates: the plant of a closed loop, else
    the model."""
    if CONTROLLERS[s.controller].closed_loop and s.plant != "same":
        spec = SCHEMES[s.plant]
        return spec, spec.params(s, PLANT_PREFIX)
    spec = SCHEMES[s.method]
    return spec, spec.params(s)


def state_count(s: Settings) -> int:
    """ODE states a run of ``s`` integrates (and stores per output time), from the settings alone.

    The plant's for a closed loop on its own plant, else the model's:
    ``(n1 + n2)`` components times the scheme's nodes (a reference solver
    counts its grid the same way).
    """
    spec, params = simulated_system_spec(s)
    net = network_of(s)
    return (net.n1 + net.n2) * int(spec.nodes(params))
