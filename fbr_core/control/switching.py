"""Conditional integration as a switched system: the modes of a saturated integrator and their switches.

A controller whose integral is frozen while the actuator is saturated (the
PI's anti-windup) has a right-hand side that jumps where the law reaches a
bound.  Along such a bound the jump can chatter: free integration pushes the
law out of the bounds, freezing pulls it back in.  The well-defined motion
there is Filippov's sliding one, which keeps the law on the bound.  An
integrator that locates the switches (:mod:`fbr_core.solvers.switched`)
follows three modes:

* ``FREE``: dI/dt = e (inside the bounds, or beyond one with the error pulling back);
* ``FROZEN``: dI/dt = 0 (beyond a bound, the error pushing further);
* ``SLIDE``: dI/dt = -Ti de/dt, the law held on the bound (free integration
  would push it out, freezing would pull it in).

Units: concentrations g/l, flows m^3/h, times h.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["FREE", "FROZEN", "SLIDE", "Mode", "IntegralAntiWindup"]

FREE, FROZEN, SLIDE = "free", "frozen", "slide"


@dataclass(frozen=True)
class Mode:
    """One mode: its name and the bound it sits on or beyond (m^3/h; None inside the bounds)."""

    name: str
    bound: float | None = None


class IntegralAntiWindup:
    """The modes of ``dI/dt = e`` frozen while ``F_law`` is beyond a bound and ``e`` pushes it further.

    Parameters
    ----------
    Kp : float
        The law's gain on the error, m^3/h per g/l (F_law = F0 + Kp (e + I / Ti)).
    Ti : float
        Integral time, h.
    Fmin, Fmax : float
        The actuator's bounds, m^3/h.
    """

    def __init__(self, Kp: float, Ti: float, Fmin: float, Fmax: float):
        self.Kp, self.Ti, self.Fmin, self.Fmax = float(Kp), float(Ti), float(Fmin), float(Fmax)
        finite = [b for b in (Fmin, Fmax) if np.isfinite(b)]
        # "on the bound": closer than the integrator resolves (the sliding mode keeps F_law there exactly)
        self.tol = 1e-7 * max([abs(b) for b in finite] + [1e-3])

    def _sign(self, bound: float) -> float:
        """+1 at the upper bound, -1 at the lower: the direction out of the bounds."""
        return 1.0 if bound == self.Fmax else -1.0

    def mode(self, e: float, de: float, F_law: float) -> Mode:
        """The mode at a point: error ``e`` (g/l), its rate ``de`` (g/l/h), the law's flow ``F_law`` (m^3/h)."""
        for bound in (self.Fmax, self.Fmin):
            sgn = self._sign(bound)
            beyond = sgn * (F_law - bound)
            if beyond < -self.tol or not np.isfinite(bound):
                continue
            if sgn * e <= 0:  # the error pulls the law back: the integral runs
                return Mode(FREE, bound if beyond > self.tol else None)
            if beyond > self.tol:
                return Mode(FROZEN, bound)
            if sgn * (de + e / self.Ti) <= 0:  # on the bound, and free integration moves the law back in
                return Mode(FREE)
            if sgn * de >= 0:  # on the bound, and the law moves out even frozen
                return Mode(FROZEN, bound)
            return Mode(SLIDE, bound)
        return Mode(FREE)

    def rate(self, mode: Mode, e: float, de: float) -> float:
        """dI/dt in ``mode``, g/l (I in g h/l)."""
        if mode.name == FROZEN:
            return 0.0
        if mode.name == SLIDE:
            return -self.Ti * de
        return e

    def flow(self, mode: Mode, F_law: float) -> float:
        """The applied flow in ``mode``, m^3/h: the bound while sliding (F_law sits there), else F_law clipped."""
        if mode.name == SLIDE:
            return mode.bound
        return self.clip(F_law)

    def clip(self, F_law: float) -> float:
        """F_law within [Fmin, Fmax], m^3/h."""
        return min(max(F_law, self.Fmin), self.Fmax)

    def surfaces(self, mode: Mode, e: float, de: float, F_law: float) -> np.ndarray:
        """Functions whose sign change ends ``mode`` (the mode is then chosen again by :meth:`mode`)."""
        if mode.name == SLIDE:
            sgn = self._sign(mode.bound)
            return np.array([sgn * (de + e / self.Ti), sgn * de])
        if mode.bound is not None:  # beyond a bound: back inside, or the error turns
            return np.array([F_law - mode.bound, e])
        return np.array([F_law - b if np.isfinite(b) else 1.0 for b in (self.Fmin, self.Fmax)])
