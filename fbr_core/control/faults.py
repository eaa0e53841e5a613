"""Faults of the analyser in a sampled loop: a gain drift and dropouts.

:class:`AnalyserFaults` is what goes wrong with the sampling analyser of
:class:`~fbr_core.control.digital.Digital` (besides its noise and delay):

* a **drift**: every reading is multiplied by ``gain(t)`` (1: a calibrated
  analyser; 1.05: it reads 5 % high), before the noise is added;
* **dropouts**: intervals ``[start, end)`` h during which a sample brings no
  new reading.  The controller then does what its ``dropout`` item of the
  contract (:mod:`fbr_core.control.base`) says: ``"hold"`` (the flow and the
  controller's states stay as they were) or ``"predict"`` (it runs its sample
  on the reading its own model predicts, ``predicted_measurement``).

The sampled loop (:mod:`fbr_core.solvers.closed_loop`) applies them in its
``take_sample``; the scores of a run are computed on the plant's true outlet.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fbr_core.inputs import Constant, as_input

__all__ = ["AnalyserFaults", "DROPOUT_BEHAVIOURS"]

#: what a controller may do at a sample without a new reading
DROPOUT_BEHAVIOURS = ("hold", "predict")


@dataclass(frozen=True)
class AnalyserFaults:
    """A drift of the analyser's gain and the intervals without a reading.

    Parameters
    ----------
    gain : callable or float
        Multiplier of every reading at time t (h), dimensionless (a number, a
        ``(times, values)`` pair or an input of :mod:`fbr_core.inputs`).
    dropouts : tuple of (float, float)
        Intervals ``[start, end)``, h, in which a sample brings no new reading.
    """

    gain: object = 1.0
    dropouts: tuple = ()

    def __post_init__(self):
        object.__setattr__(self, "gain", as_input(self.gain))
        spans = tuple((float(a), float(b)) for a, b in self.dropouts)
        for a, b in spans:
            if not (np.isfinite(a) and np.isfinite(b) and b > a):
                raise ValueError(f"a dropout must be an interval [start, end) h with end > start, got ({a}, {b})")
        object.__setattr__(self, "dropouts", spans)

    @property
    def none(self) -> bool:
        """True when nothing goes wrong (unit gain, no dropout)."""
        return isinstance(self.gain, Constant) and self.gain.value == 1.0 and not self.dropouts

    def dropped(self, t: float) -> bool:
        """Whether the sample at time ``t`` (h) brings no new reading."""
        return any(a <= t < b for a, b in self.dropouts)

    def apply(self, t: float, m: np.ndarray) -> np.ndarray:
        """The readings ``m`` (g/l) as the drifted analyser gives them at time ``t`` (h)."""
        return np.asarray(m, float) * float(self.gain(t))
