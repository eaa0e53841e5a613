"""How a controller runs: continuously or sampled, with noise, delay and actuator bounds.

:class:`Digital` describes the digital implementation of a controller:
continuous (Ts = 0) or sampled every Ts hours with a zero-order hold on F,
measurement noise (Gaussian, standard deviation ``noise`` g/l, seeded and
reproducible), an analyser delay (each sample shows the plant ``delay``
hours earlier), the actuator bounds Fmin <= F <= Fmax and the pump's rate
limit ``abs(F_k - F_{k-1}) <= rate Ts``, which are never violated.  What
the controller measures is :class:`~fbr_core.control.sensor.Sensor`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Digital"]


@dataclass(frozen=True)
class Digital:
    """How a controller is run: sampling, hold, noise, delay and actuator bounds.

    Parameters
    ----------
    Ts : float
        Sampling period, h; 0 for a continuous controller.
    Fmin, Fmax : float
        Bounds of the flow rate, m^3/h, 0 <= Fmin < Fmax.
    noise : float
        Standard deviation of the Gaussian noise added to every measured
        concentration, g/l (needs Ts > 0).
    delay : float
        Analyser delay, h (needs Ts > 0): the sample taken at t_k shows the
        plant at t_k - delay (at its initial state before t = 0).
    seed : int
        Seed of the noise generator: the same seed gives the same run.
    rate : float
        Rate limit of the pump, m^3/h per h (needs Ts > 0): two consecutive
        samples' flows differ by at most ``rate * Ts`` m^3/h; inf: no limit.
    F_before : float or None
        The flow applied before t = 0, m^3/h, from which the first sample's
        move is limited; None: the first sample is limited by the bounds only.
    """

    Ts: float = 0.0
    Fmin: float = 0.0
    Fmax: float = np.inf
    noise: float = 0.0
    delay: float = 0.0
    seed: int = 0
    rate: float = np.inf
    F_before: float | None = None

    def __post_init__(self):
        if not (np.isfinite(self.Ts) and self.Ts >= 0):
            raise ValueError(f"Ts must be a finite number >= 0 h, got {self.Ts!r}")
        if not (self.Fmin >= 0 and self.Fmax > self.Fmin):
            raise ValueError(f"the flow bounds must satisfy 0 <= Fmin < Fmax, got Fmin={self.Fmin!r}, Fmax={self.Fmax!r}")
        if not self.noise >= 0 or not self.delay >= 0:
            raise ValueError("noise and delay must be >= 0")
        if self.Ts == 0 and (self.noise > 0 or self.delay > 0):
            raise ValueError("noise and delay model a sampling analyser: set Ts > 0")
        if not self.rate > 0:
            raise ValueError(f"the rate limit must be > 0 m^3/h per h (inf: none), got {self.rate!r}")
        if np.isfinite(self.rate) and self.Ts == 0:
            raise ValueError("the rate limit acts between samples: set Ts > 0")
        if self.F_before is not None and not self.Fmin <= self.F_before <= self.Fmax:
            raise ValueError(f"F_before = {self.F_before!r} m^3/h must lie in [Fmin, Fmax]")

    @property
    def sampled(self) -> bool:
        """True for a sampled controller (Ts > 0)."""
        return self.Ts > 0

    def clip(self, F):
        """F restricted to [Fmin, Fmax], m^3/h."""
        return np.minimum(np.maximum(F, self.Fmin), self.Fmax)

    @property
    def max_move(self) -> float:
        """The largest change of F from one sample to the next, m^3/h (inf without a rate limit)."""
        return self.rate * self.Ts if np.isfinite(self.rate) else np.inf

    def limit(self, F: float, F_prev: float | None) -> float:
        """The flow applied at a sample, m^3/h: ``F`` within the bounds and within ``max_move`` of ``F_prev``.

        ``F_prev`` is the previous sample's applied flow (None: no previous flow, the bounds only).
        """
        F = float(self.clip(F))
        if F_prev is None or not np.isfinite(self.rate):
            return F
        step = self.max_move
        return float(min(max(F, F_prev - step), F_prev + step))

    def rng(self) -> np.random.Generator:
        """A new noise generator seeded with ``seed`` (each run draws the same noise)."""
        return np.random.default_rng(self.seed)
