"""Performance indices of a closed-loop run.

With the tracking error e(t) = S_out(t) - S*(t) (g/l) on the output grid,
over the window t >= t_from:

* IAE = int |e| dt (g h/l) and ISE = int e^2 dt (g^2 h/l^2), trapezoidal rule;
* max deviation = max |e| (g/l);
* settling time (h): from t_from to the first output time after which |e| stays within the band
  ``band * |S*|`` (0 when it never does; the remaining horizon, marked
  ``settled = False``, when it still does at the end);
* total variation of F = sum |F_{k+1} - F_k| (m^3/h) on the output grid.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from fbr_core.results import SimulationResult

__all__ = ["Performance", "indices", "performance"]


@dataclass(frozen=True)
class Performance:
    """The indices of one run (see the module docstring for units)."""

    IAE: float
    ISE: float
    max_deviation: float
    settling_time: float
    settled: bool
    total_variation_F: float
    t_from: float
    band: float

    def to_dict(self) -> dict:
        return asdict(self)


def _trapz(y, t):
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t))) if t.size > 1 else 0.0


def indices(t, y, r, F, t_from: float = 0.0, band: float = 0.01) -> Performance:
    """Indices for output ``y`` (g/l), setpoint ``r`` (g/l) and flow ``F`` (m^3/h) on times ``t`` (h).

    Parameters
    ----------
    t, y, r, F : array_like (nt,)
    t_from : float
        Start of the window, h (e.g. the start of a disturbance).
    band : float
        Settling band as a fraction of ``|S*|`` (default 1 %).
    """
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    r = np.asarray(r, float) * np.ones_like(t)
    F = np.asarray(F, float) * np.ones_like(t)
    if not band > 0:
        raise ValueError(f"band must be > 0, got {band!r}")
    sel = t >= t_from
    if sel.sum() < 2:
        raise ValueError(f"t_from = {t_from:g} h leaves fewer than two output times")
    tw, e, Fw = t[sel], (y - r)[sel], F[sel]
    ae = np.abs(e)
    outside = ae > band * np.abs(r[sel])
    if not outside.any():
        settle, settled = 0.0, True
    else:
        last = int(np.nonzero(outside)[0][-1])
        settled = last < tw.size - 1
        settle = float((tw[last + 1] if settled else tw[-1]) - tw[0])
    return Performance(IAE=_trapz(ae, tw), ISE=_trapz(e * e, tw), max_deviation=float(ae.max()),
                       settling_time=settle, settled=bool(settled),
                       total_variation_F=float(np.sum(np.abs(np.diff(Fw)))), t_from=float(t_from), band=float(band))


def performance(res: SimulationResult, t_from: float = 0.0, band: float = 0.01) -> Performance:
    """:func:`indices` of a run, with S* from ``res.signals['S_star']``."""
    if "S_star" not in res.signals:
        raise ValueError("the result has no setpoint signal S_star")
    return indices(res.t, res.S_out, res.signals["S_star"], res.F, t_from=t_from, band=band)
