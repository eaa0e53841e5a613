"""From :class:`Settings` to a result: model -> discretised system -> simulation.

This is the path the CLI and the dashboard share.
"""

from __future__ import annotations

import numpy as np

from fbr_core.analysis.steady import discrete_steady_state
from fbr_core.control.adaptive import AdaptiveLinearizingController, LeastSquaresEstimator
from fbr_core.control.digital import Digital
from fbr_core.control.pi import PIController
from fbr_core.experiment.settings import Settings
from fbr_core.inputs import Constant, Inputs, Ramp, Step
from fbr_core.model.presets import Digester
from fbr_core.spatial.base import gradient_weights, make_scheme
from fbr_core.system import DiscreteSystem

__all__ = ["digester_of", "system_of", "inputs_of", "initial_state", "setpoint_of", "plant_of", "controller_of", "digital_of"]


def digester_of(s: Settings) -> Digester:
    """The digester preset with the settings' model parameters."""
    return Digester(A=s.A, H=s.H, k1=s.k1, kd=s.kd, mumax=s.mumax, Kc=s.Kc)


def system_of(s: Settings, method: str | None = None, p=None, alpha=None, beta=None, N=None) -> DiscreteSystem:
    """The discretised digester for the settings (a method-of-lines scheme).

    For ``method = characteristics`` this is the upwind1 grid of the same N,
    used for its nodes and interpolation.
    """
    method = method or s.method
    if method == "characteristics":
        method = "upwind1"
    scheme = make_scheme(method, s.H, p=s.p if p is None else p, alpha=s.alpha if alpha is None else alpha,
                         beta=s.beta if beta is None else beta, N=s.N if N is None else N)
    return DiscreteSystem(digester_of(s).network(), scheme)


def inputs_of(s: Settings) -> Inputs:
    """Open-loop inputs: constant F0 and the Sin ramp (a step when Sin_t0 == Sin_t1)."""
    if s.Sin_t0 == s.Sin_t1:
        sin = Step(s.Sin0, s.Sin1, s.Sin_t0)
    else:
        sin = Ramp(s.Sin0, s.Sin1, s.Sin_t0, s.Sin_t1)
    return Inputs(F=Constant(s.F0), inlet=(sin,))


def initial_state(s: Settings, system: DiscreteSystem) -> np.ndarray:
    """Steady state at F0 and Sin0: exact profile at the nodes, or the discrete one (``init``)."""
    X, S = digester_of(s).exact_steady_state(system.scheme.z, s.F0, s.Sin0)
    x = system.pack(X[None, :], S[None, :])
    if s.init == "discrete":
        x = discrete_steady_state(system, s.F0, [s.Sin0], x0=x)
    return x


def setpoint_of(s: Settings, S_out0: float):
    """The setpoint schedule S*(t): S_star0 (default the initial outlet) then S_star1 from S_star_t."""
    s0 = S_out0 if s.S_star0 is None else s.S_star0
    s1 = s0 if s.S_star1 is None else s.S_star1
    return Step(s0, s1, s.S_star_t) if s.S_star_t > 0 else Constant(s1)


def plant_of(s: Settings) -> DiscreteSystem:
    """The plant's discretisation (``plant = same``: the controller's model)."""
    from fbr_core.experiment.build import system_of

    if s.plant == "same":
        return system_of(s)
    return system_of(s, method=s.plant, p=s.plant_p, alpha=s.plant_alpha, beta=s.plant_beta, N=s.plant_N)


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
