"""Time-dependent inputs: the flow rate F(t) and the inlet concentrations.

Every input is a callable of time t (h), vectorised over arrays, with a
``breakpoints`` tuple of the times where it is not smooth; the integrator
stops at each so that a step or a ramp corner is never stepped over.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass

import numpy as np

__all__ = ["Constant", "Step", "Ramp", "PiecewiseLinear", "as_input", "Inputs"]


@dataclass(frozen=True)
class Constant:
    """A constant value."""

    value: float

    breakpoints = ()

    def __call__(self, t):
        return np.full(np.shape(t), float(self.value)) if np.ndim(t) else float(self.value)


@dataclass(frozen=True)
class PiecewiseLinear:
    """Linear interpolation in a table ``(times (h), values)``, constant outside it.

    Two equal consecutive times make a jump: before the jump the first value
    holds, from the jump time on the second.
    """

    times: tuple
    values: tuple

    def __post_init__(self):
        t = np.asarray(self.times, float)
        v = np.asarray(self.values, float)
        if t.ndim != 1 or t.size == 0 or t.shape != v.shape:
            raise ValueError("a piecewise-linear input needs equally long, non-empty lists of times and values")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(v))):
            raise ValueError("piecewise-linear times and values must be finite numbers")
        if np.any(np.diff(t) < 0):
            raise ValueError("piecewise-linear times must be non-decreasing")
        object.__setattr__(self, "times", tuple(float(x) for x in t))
        object.__setattr__(self, "values", tuple(float(x) for x in v))

    @property
    def breakpoints(self):
        return tuple(sorted(set(self.times)))

    def _scalar(self, t: float) -> float:
        # the same rule as the array path, without numpy overhead (integrators call this per step)
        tt, vv = self.times, self.values
        if len(tt) == 1 or t < tt[0]:
            return vv[0]
        if t >= tt[-1]:
            return vv[-1]
        k = min(max(bisect.bisect_right(tt, t), 1), len(tt) - 1)
        t0, t1, v0, v1 = tt[k - 1], tt[k], vv[k - 1], vv[k]
        frac = min(max((t - t0) / (t1 - t0), 0.0), 1.0) if t1 > t0 else 1.0
        return v0 + frac * (v1 - v0)

    def __call__(self, t):
        if np.ndim(t) == 0:
            return self._scalar(float(t))
        tt = np.asarray(self.times)
        vv = np.asarray(self.values)
        ta = np.asarray(t, float)
        # side="right" so that at a jump time the value after the jump is used
        k = np.searchsorted(tt, ta, side="right")
        k = np.clip(k, 1, len(tt) - 1) if len(tt) > 1 else np.zeros_like(k)
        if len(tt) == 1:
            out = np.full(ta.shape, vv[0])
        else:
            t0, t1 = tt[k - 1], tt[k]
            v0, v1 = vv[k - 1], vv[k]
            span = t1 - t0
            with np.errstate(invalid="ignore", divide="ignore"):
                frac = np.where(span > 0, (ta - t0) / np.where(span > 0, span, 1.0), 1.0)
            out = v0 + np.clip(frac, 0.0, 1.0) * (v1 - v0)
            out = np.where(ta < tt[0], vv[0], out)
            out = np.where(ta >= tt[-1], vv[-1], out)
        return out if out.ndim else float(out)


def Step(before: float, after: float, at: float) -> PiecewiseLinear:
    """A step from ``before`` to ``after`` at time ``at`` (h)."""
    return PiecewiseLinear((at, at), (before, after))


def Ramp(start_value: float, end_value: float, t0: float, t1: float) -> PiecewiseLinear:
    """A ramp from ``start_value`` at ``t0`` to ``end_value`` at ``t1`` (h); a step if t0 == t1."""
    if t1 < t0:
        raise ValueError(f"a ramp must end after it starts, got t0={t0!r} h > t1={t1!r} h")
    return PiecewiseLinear((t0, t1), (start_value, end_value))


def as_input(u):
    """Accept a number, a (times, values) pair or an input object."""
    if isinstance(u, (Constant, PiecewiseLinear)):
        return u
    if np.isscalar(u):
        return Constant(float(u))
    if isinstance(u, tuple) and len(u) == 2:
        return PiecewiseLinear(tuple(u[0]), tuple(u[1]))
    if callable(u):
        return u
    raise TypeError(f"cannot use {u!r} as an input: give a number, (times, values) or a callable of t")



@dataclass(frozen=True)
class Inputs:
    """The process inputs as functions of time (h).

    Parameters
    ----------
    F : callable or float
        Flow rate, m^3/h.
    inlet : sequence of callables or floats
        Inlet concentration of each flowing component, g/l.
    """

    F: object
    inlet: tuple

    def __post_init__(self):
        object.__setattr__(self, "F", as_input(self.F))
        object.__setattr__(self, "inlet", tuple(as_input(u) for u in self.inlet))

    def inlet_at(self, t):
        """Inlet concentrations at t: (n2,) for scalar t, (nt, n2) for an array."""
        vals = [np.asarray(u(t), float) for u in self.inlet]
        return np.stack(vals, axis=-1)

    def breakpoints(self, t_end: float):
        pts = set()
        for u in (self.F, *self.inlet):
            pts.update(getattr(u, "breakpoints", ()))
        return sorted(b for b in pts if 0.0 < b < t_end)
