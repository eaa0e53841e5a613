"""The controller contract and the registry of controllers.

A controller of the outlet concentration with the flow rate is any object
with the attributes of :class:`Controller`; the closed loop
(:mod:`fbr_core.solvers.closed_loop`) and the linearised verdict
(:mod:`fbr_core.loops.loop_spectrum`) treat every controller alike.
Registering a :class:`ControllerSpec` in :data:`CONTROLLERS` makes it a
choice of ``controller`` in the settings, the CLI and the dashboard (its
fields, its colour, its verdict).

The contract, item by item (``m = [S_in, S_1, ..., S_M]`` is the
measurement vector, g/l: the inlet and the substrate at the controller's own
nodes, the last being the outlet; ``xc`` the controller's states; the code
refers to the items by their names):

- **label**: ``label`` (str), what the controller is, with its tuning
  ("PI Kp=0.1, Ti=2 h").
- **states**: ``n_states`` (int) and ``state_names`` (tuple of str), its
  continuous states.
- **initial state**: ``initial_state(m0, r0)`` -> ndarray (n_states,), the
  states at t = 0 given the first measurement ``m0`` and setpoint ``r0``
  (g/l).
- **law**: ``law(t, xc, m, r)`` -> F (m^3/h), the flow asked for before the
  actuator bounds.  ``xc`` has shape (n_states,) or (n_states, nt) and ``m``
  (nm,) or (nm, nt): the law is vectorised along the last axis.
- **dynamics**: ``derivative(t, xc, m, r, F, F_law)`` -> d xc/dt, with
  ``F`` the flow applied (after the bounds) and ``F_law`` the one asked for.
- **signals**: ``signals(xc, m, r)`` -> dict name -> values, vectorised
  like ``law``.
- **guard**: ``guard`` -> None, or a callable ``guard(t, xc, m)`` that
  stays positive while the law is defined (the loop stops with a terminal
  event at its zero), and ``check(t, xc, m)`` which raises
  :class:`~fbr_core.errors.ControlLawError` where the law is undefined.
- **scalar kernel**: ``scalar_kernel(nm)`` ->
  :class:`~fbr_core.control.kernel.ScalarKernel` or None, the law and the
  dynamics on plain floats for the fused right-hand side (None: the loop is
  assembled from the methods above).
- **sample update** (optional): ``update(t, xc, m, r, F)`` -> xc, a
  discrete-time controller's jump at each sample t_k of a sampled loop
  (Ts > 0), called once the flow F (m^3/h, after the bounds) of sample k is
  known; the loop then holds F and integrates the continuous states from
  the returned xc.  It is how a controller keeps F_{k-1} or any state
  updated at samples (those states have derivative 0 in its dynamics).  The
  default keeps xc: the controller is continuous, and a sampled loop
  discretises its ODEs exactly for held inputs.  A controller that
  overrides it (:func:`updates_at_samples`) runs sampled only; its
  linearised verdict is the sampled-data one
  (:mod:`fbr_core.loops.loop_spectrum`).
- **dropout**: ``dropout`` (str), what the controller does at a sample
  that brings no new reading (an analyser dropout,
  :class:`~fbr_core.control.faults.AnalyserFaults`): ``"hold"``, the flow
  of the last sample is held and the controller's states stay still until
  the next reading; or ``"predict"``, the sample runs as usual on the
  reading its own model predicts,
  ``predicted_measurement(t, xc, m_last)`` -> m (g/l), from its states and
  the last reading ``m_last`` (itself a prediction in a longer dropout).
- **switching**: ``switching(Fmin, Fmax)`` -> None, or the modes of a
  saturated integrator
  (:class:`~fbr_core.control.switching.IntegralAntiWindup`): a continuous
  loop whose integration fails where the law chatters along a bound is
  integrated again mode by mode, with the switches located
  (:mod:`fbr_core.solvers.switched`).

:class:`ControllerBase` supplies the signals, guard, scalar kernel, sample
update, dropout (``"hold"``) and switching items for a controller that needs
none of them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Mapping, Protocol, runtime_checkable

import numpy as np

from fbr_core.fields import FieldSpec
from fbr_core.registry import Registry

__all__ = ["Controller", "ControllerBase", "ControllerSpec", "ControlContext", "CONTROLLERS", "updates_at_samples"]


@runtime_checkable
class Controller(Protocol):
    """What the closed loop reads of a controller (see the module's contract; the sample update is optional)."""

    label: str
    n_states: int
    state_names: tuple
    guard: Any

    def initial_state(self, m0, r0) -> np.ndarray: ...

    def law(self, t, xc, m, r): ...

    def derivative(self, t, xc, m, r, F, F_law): ...

    def signals(self, xc, m, r) -> dict: ...

    def check(self, t, xc, m) -> None: ...

    def scalar_kernel(self, nm: int): ...


class ControllerBase:
    """Defaults for six items of the contract: no signals, guard, scalar kernel, sample update or switching;
    without a new reading the controller holds."""

    label = "controller"
    guard = None
    dropout = "hold"

    def signals(self, xc, m, r) -> dict:
        return {}

    def check(self, t, xc, m) -> None:
        return None

    def scalar_kernel(self, nm: int):
        return None

    def update(self, t, xc, m, r, F):
        """The sample update: the states after sample t (h) with applied flow F (m^3/h); the default keeps ``xc``."""
        return xc

    def predicted_measurement(self, t, xc, m_last):
        """The reading the controller's model predicts at sample t (h), g/l; only for ``dropout = "predict"``."""
        raise NotImplementedError(f"{self.label} holds at a dropout: it has no prediction of the reading")

    def switching(self, Fmin: float, Fmax: float):
        """The switching: the modes of a saturated integrator between the bounds (m^3/h); the default has none."""
        return None


def updates_at_samples(controller) -> bool:
    """True when ``controller`` overrides the sample update ``update`` (a discrete-time controller: it needs Ts > 0)."""
    own = getattr(type(controller), "update", None)
    return own is not None and own is not ControllerBase.update


@dataclass(frozen=True)
class ControlContext:
    """What a controller is built from.

    Attributes
    ----------
    model : DiscreteSystem
        The controller's own discretised model: its nodes are where S is
        measured, its outlet row gives the outlet gradient.
    preset : object
        The model preset (:mod:`fbr_core.model.presets`): its
        ``outlet_death_rate`` (1/h) and ``outlet_truth``.
    params : Mapping
        The controller's own field values, by key.
    F0 : float
        Nominal flow, m^3/h.
    A : float
        Cross-section of the bed, m^2.
    Ts : float
        Sampling period of the loop, h (0: continuous); a discrete-time
        controller predicts over it.
    digital : Digital or None
        How the loop runs (:class:`~fbr_core.control.digital.Digital`: flow
        bounds, noise, delay), for a controller that plans with them (the
        MPC's bounds and filter); None: unknown (no bounds, no noise).
    """

    model: Any
    preset: Any
    params: Mapping
    F0: float
    A: float
    Ts: float = 0.0
    digital: Any = None


@dataclass(frozen=True)
class ControllerSpec:
    """A registered controller.

    Attributes
    ----------
    name : str
        The word of ``controller=``.
    label : str
        Its name in legends and verdicts ("adaptive linearizing", "PI").
    color : str
        Its colour in every plot (CSS hex).
    doc : str
        One line for the CLI help and the dashboard.
    fields : tuple of FieldSpec
        The settings it reads (its tuning); its card in the dashboard is titled ``group``.
    build : callable or None
        ``build(ctx: ControlContext) -> Controller``; None for the open loop.
    linearised : callable or None
        ``linearised(ctx, m_op, F_op) -> (controller, xc_op)``: the
        controller in equilibrium at the operating point (measurements
        ``m_op``, flow ``F_op``), for the closed-loop verdict; None: no verdict.
    verdict_label : callable
        ``verdict_label(params) -> str``: the line of the verdict ("PI (Kp = 0.1, Ti = 2 h)").
    slower : callable
        ``slower(params, Ts) -> str``: how to make the loop gentler, for the
        warning when F sits on a bound ("a smaller Kp, a larger Ti").
    truth : callable or None
        ``truth(preset, X_out, S_out) -> dict``: signals of the plant's truth
        beside the controller's estimates (``Z_true``, ``rho_true``).
    needs_minimum_phase : bool
        True for a law that inverts the outlet dynamics (the linearizing
        law): on a model that is not minimum phase it drives the remaining
        states unstable, and the verdicts say so beside it.
    tuned : tuple of str
        The keys ``fbr tune`` varies by default (its grid: :func:`fbr_core.studies.tune.default_axes`); empty:
        every numeric field with a slider, when there are at most three.
    """

    name: str
    label: str
    color: str
    doc: str
    fields: tuple[FieldSpec, ...] = ()
    build: Callable | None = None
    linearised: Callable | None = None
    verdict_label: Callable[[Mapping], str] = lambda params: ""
    slower: Callable[[Mapping, float], str] = lambda params, Ts: "a gentler tuning"
    truth: Callable | None = None
    needs_minimum_phase: bool = False
    tuned: tuple[str, ...] = ()

    @property
    def closed_loop(self) -> bool:
        """True when the controller closes the loop (everything but the open loop)."""
        return self.build is not None

    @property
    def keys(self) -> tuple[str, ...]:
        return tuple(f.key for f in self.fields)

    def params(self, s) -> dict:
        """This controller's field values from settings ``s``."""
        return {k: getattr(s, k) for k in self.keys}


#: every registered controller, by name
CONTROLLERS: Registry[ControllerSpec] = Registry("controller")

CONTROLLERS.register(ControllerSpec(name="open", label="open loop", color="#7f7f7f",
                                    doc="open loop: the flow is held at F0"))
