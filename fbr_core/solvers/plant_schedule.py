"""A plant whose parameters change during a run: discretised systems by time.

A :class:`PlantSchedule` says which :class:`~fbr_core.system.DiscreteSystem`
is the plant over each interval of a sampled closed loop
(:mod:`fbr_core.solvers.closed_loop`): e.g. the same bed with its death rate
doubled for six hours (a toxic shock), a disturbance of the plant's own
parameters that the controller does not see.  Every system shares the first
one's scheme and state layout, so the state carries over at a switch; only
the network (its kinetics' parameter values, its dispersion) differs.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass

import numpy as np

from fbr_core.system import DiscreteSystem

__all__ = ["PlantSchedule"]


@dataclass(frozen=True)
class PlantSchedule:
    """Plants by time: ``systems[i]`` is the plant from ``starts[i]`` h until the next start.

    Parameters
    ----------
    starts : tuple of float
        Start of each system's interval, h; increasing, the first 0.
    systems : tuple of DiscreteSystem
        The plant over each interval, all with the scheme and layout of the first.
    """

    starts: tuple
    systems: tuple

    def __post_init__(self):
        starts = tuple(float(t) for t in self.starts)
        systems = tuple(self.systems)
        if not systems or len(starts) != len(systems):
            raise ValueError("a plant schedule needs one start time (h) per system, and at least one system")
        if starts[0] != 0.0 or np.any(np.diff(starts) <= 0) or not np.all(np.isfinite(starts)):
            raise ValueError(f"the start times must be finite, increasing and begin at 0 h, got {starts}")
        first = systems[0]
        for sys_ in systems[1:]:
            if sys_.layout != first.layout or sys_.scheme.label != first.scheme.label:
                raise ValueError(f"every plant of a schedule must share the first one's scheme and layout: "
                                 f"{sys_.label} differs from {first.label}")
        object.__setattr__(self, "starts", starts)
        object.__setattr__(self, "systems", systems)

    @classmethod
    def constant(cls, system: DiscreteSystem) -> PlantSchedule:
        """The schedule of one plant for the whole run."""
        return cls((0.0,), (system,))

    @property
    def breakpoints(self) -> tuple:
        """The times the plant changes, h (the loop ends a held interval there)."""
        return self.starts[1:]

    def at(self, t: float) -> DiscreteSystem:
        """The plant at time ``t`` (h): the last system whose start is <= t."""
        return self.systems[max(bisect.bisect_right(self.starts, float(t) + 1e-12) - 1, 0)]
