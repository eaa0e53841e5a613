"""The scores of protocol ``fbr-bench-1``: one run's indices over the scoring window, and the overall score.

The indices of :func:`scores` are computed on the plant's true outlet
S_out(t) (not on the analyser's reading) against the setpoint S*(t), on a
run's output grid restricted to the window [t0, t1]:

* ``iae`` = ``int abs(e) dt`` (g h/l), ``ise`` = ``int e^2 dt`` ((g/l)^2 h), ``max_abs`` = ``max abs(e)`` (g/l),
  with ``e = S_out - S*``, by the trapezoidal rule;
* ``outside`` = the fraction of the window with ``abs(e) > BAND S*`` (dimensionless);
* ``tv_F`` = the sum of ``abs(F(t_i) - F(t_i-1))`` over the window's output times (m^3/h; with F held between
  samples and the samples among the output times, the total variation of the samples' flows), ``on_bound`` =
  the hours with F at Fmin or Fmax (h);
* ``volume`` = ``int F dt`` (m^3) and ``cod_removed`` = ``int F (S_in - S_out) dt`` (kg: m^3/h times g/l is kg/h),
  F being held between the output times (left value).

:func:`overall` turns the IAE of every scenario into one number per
controller: the geometric mean over the scenarios of IAE / IAE of the open
loop (1: no better than doing nothing, 0: perfect), and that divided by the
best PI's (below 1: better than the best PI).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from fbr_core.benchmark.protocol import BAND

__all__ = ["scores", "SCORE_NAMES", "SCORE_UNITS", "overall", "normalised"]

#: the indices of :func:`scores`, in the tables' order, and their units
SCORE_UNITS = {"iae": "g h/l", "ise": "(g/l)^2 h", "max_abs": "g/l", "outside": "fraction", "tv_F": "m^3/h",
               "on_bound": "h", "volume": "m^3", "cod_removed": "kg"}
SCORE_NAMES = tuple(SCORE_UNITS)


def _trapezoid(y: np.ndarray, t: np.ndarray) -> float:
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t)))


def scores(t, S_out, S_star, F, S_in, t0: float, t1: float, Fmin: float, Fmax: float) -> dict:
    """The indices of one run over the window [t0, t1] h (see the module docstring).

    Parameters
    ----------
    t : ndarray (nt,)
        Output times, h, increasing.
    S_out, S_star, S_in : ndarray (nt,)
        The plant's true outlet COD, the setpoint and the inlet COD at ``t``, g/l.
    F : ndarray (nt,)
        The applied flow at ``t``, m^3/h, held from each time to the next.
    t0, t1 : float
        The scoring window, h.
    Fmin, Fmax : float
        The pump's bounds, m^3/h.

    Returns
    -------
    dict
        name -> value for every name of :data:`SCORE_NAMES`.
    """
    t = np.asarray(t, float)
    keep = (t >= t0 - 1e-9) & (t <= t1 + 1e-9)
    t, S_out, S_star = t[keep], np.asarray(S_out, float)[keep], np.asarray(S_star, float)[keep]
    F, S_in = np.asarray(F, float)[keep], np.asarray(S_in, float)[keep]
    if t.size < 2:
        raise ValueError(f"the window [{t0:g}, {t1:g}] h holds fewer than two output times")
    e = S_out - S_star
    dt = np.diff(t)
    outside = (np.abs(e) > BAND * S_star).astype(float)
    bound = ((F <= Fmin) | (F >= Fmax)).astype(float)
    removed = F[:-1] * 0.5 * ((S_in - S_out)[1:] + (S_in - S_out)[:-1])
    return {"iae": _trapezoid(np.abs(e), t), "ise": _trapezoid(e * e, t), "max_abs": float(np.max(np.abs(e))),
            "outside": float(np.sum(outside[:-1] * dt) / (t[-1] - t[0])), "tv_F": float(np.sum(np.abs(np.diff(F)))),
            "on_bound": float(np.sum(bound[:-1] * dt)), "volume": float(np.sum(F[:-1] * dt)),
            "cod_removed": float(np.sum(removed * dt))}


def normalised(iae: Mapping[str, float], iae_open: Mapping[str, float]) -> dict:
    """IAE / IAE of the open loop for each scenario (inf for a failed run, whose IAE is inf or NaN)."""
    out = {}
    for name, value in iae.items():
        ok = value is not None and math.isfinite(value)
        out[name] = value / iae_open[name] if ok else math.inf
    return out


def overall(ratios: Mapping[str, float]) -> float:
    """The geometric mean of the scenarios' IAE ratios (inf when a scenario failed or any ratio is 0 or less)."""
    vals = np.array(list(ratios.values()), float)
    if vals.size == 0 or not np.all(np.isfinite(vals)) or np.any(vals <= 0):
        return math.inf
    return float(np.exp(np.mean(np.log(vals))))
