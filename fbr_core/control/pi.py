"""PI regulator of the outlet concentration with the flow rate (paper §5, Figs 8-9).

    F = F0 + Kp (e + I / Ti),   dI/dt = e,   e = S* - S_out

Kp in m^3/h per g COD/l, Ti in h.  A higher outlet than wanted (e < 0)
lowers the flow, lengthening the residence time.  Anti-windup by
conditional integration: while the actuator is saturated (the applied F
differs from the F asked for) and the error would drive the law further
into saturation, the integral is frozen.
"""

from __future__ import annotations

import numpy as np

from fbr_core.control.base import CONTROLLERS, ControllerBase, ControllerSpec
from fbr_core.control.kernel import ScalarKernel
from fbr_core.control.switching import IntegralAntiWindup
from fbr_core.fields import number

__all__ = ["PIController"]


class PIController(ControllerBase):
    """PI regulator with anti-windup (see the module docstring).

    Parameters
    ----------
    F0 : float
        Flow at zero error and zero integral, m^3/h.
    Kp : float
        Gain, m^3/h per g/l (>= 0).
    Ti : float
        Integral time, h (> 0).
    anti_windup : bool
        Freeze the integral while saturated (default True).
    """

    n_states = 1
    state_names = ("I",)

    def __init__(self, F0: float, Kp: float, Ti: float, anti_windup: bool = True):
        if not Kp >= 0:
            raise ValueError(f"Kp must be >= 0, got {Kp!r}")
        if not Ti > 0:
            raise ValueError(f"Ti must be > 0 h, got {Ti!r}")
        self.F0, self.Kp, self.Ti = float(F0), float(Kp), float(Ti)
        self.anti_windup = bool(anti_windup)

    @property
    def label(self) -> str:
        return f"PI Kp={self.Kp:g}, Ti={self.Ti:g} h"

    def initial_state(self, m0, r0) -> np.ndarray:
        return np.zeros(1)

    def law(self, t, xc, m, r):
        e = r - m[-1]
        return self.F0 + self.Kp * (e + xc[0] / self.Ti)

    def derivative(self, t, xc, m, r, F, F_law):
        e = r - m[-1]
        if self.anti_windup and ((F_law > F and e > 0) or (F_law < F and e < 0)):
            return np.zeros(1)
        return np.array([e])

    def scalar_kernel(self, nm: int) -> ScalarKernel:
        """The law and the integral's dynamics on floats for ``nm`` measurements; reads v = [Y]."""
        last = np.zeros((1, int(nm)))
        last[0, -1] = 1.0
        F0, Kp, Ti, aw = self.F0, self.Kp, self.Ti, self.anti_windup

        def law(xc, v, r):
            return F0 + Kp * ((r - v[0]) + xc[0] / Ti)

        def derivative(xc, v, r, F, F_law):
            e = r - v[0]
            if aw and ((F_law > F and e > 0) or (F_law < F and e < 0)):
                return [0.0]
            return [e]

        return ScalarKernel(last, law, derivative)

    def signals(self, xc, m, r) -> dict:
        return {"I": xc[0], "e": r - m[-1]}

    def switching(self, Fmin: float, Fmax: float):
        """The anti-windup's modes (free, frozen, sliding on a bound) between the bounds Fmin, Fmax (m^3/h)."""
        if not self.anti_windup or self.Kp == 0:
            return None
        return IntegralAntiWindup(self.Kp, self.Ti, Fmin, Fmax)

    def equilibrium(self, F: float) -> np.ndarray:
        """Integral state holding flow F (m^3/h) at zero error."""
        if self.Kp == 0:
            return np.zeros(1)
        return np.array([self.Ti * (F - self.F0) / self.Kp])


def _build(ctx):
    return PIController(ctx.F0, ctx.params["Kp"], ctx.params["Ti"])


def _linearised(ctx, m_op, F_op):
    ctrl = _build(ctx)
    return ctrl, ctrl.equilibrium(F_op)


CONTROLLERS.register(ControllerSpec(
    name="pi", label="PI", color="#d62728",
    doc="PI regulator F = F0 + Kp (e + int e / Ti), e = S* - S_out, with anti-windup (paper §5, Figs 8-9)",
    fields=(
        number("Kp", 0.1, "m^3/h per g COD/l", "PI gain (F = F0 + Kp (e + int e / Ti), e = S* - S_out)", 0, 100,
               group="PI regulator", ui=(0.0, 0.5, 0.005)),
        number("Ti", 2.0, "h", "PI integral time", 0, 1e5, lo_open=True, group="PI regulator", ui=(0.1, 10.0, 0.1)),
    ),
    build=_build,
    linearised=_linearised,
    verdict_label=lambda v: f"PI (Kp = {v['Kp']:g}, Ti = {v['Ti']:g} h)",
    slower=lambda v, Ts: "a smaller Kp, a larger Ti" + (" or a shorter Ts" if Ts > 0 else ""),
))
