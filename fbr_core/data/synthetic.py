"""A plant log made by a simulated bed: known parameters, chosen inputs, Gaussian measurement noise.

The tests and the benchmarks check a fit against a truth only they know;
a teacher or a new user gets a log to try the fit on.  The bed that writes
the log is a settings' model run on a fine grid (by default the faithful
plant, upwind2 on :data:`LOG_PLANT_N` cells), not the discretisation the fit
will use.
"""

from __future__ import annotations

import io

import numpy as np

from fbr_core.data.driven import run_on_log
from fbr_core.data.log import ColumnMap, PlantLog, read_log
from fbr_core.experiment.settings import Settings

__all__ = ["LOG_PLANT", "LOG_PLANT_N", "synthetic_log", "default_inputs", "log_csv"]

#: grid of the bed that writes a synthetic log (upwind2, second order: its outlet is within about 1e-4 relative)
LOG_PLANT_N = 400
#: the discretisation of the bed that writes a synthetic log
LOG_PLANT = {"method": "upwind2", "N": LOG_PLANT_N}


def default_inputs(hours: float = 240.0, dt: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Times (h), flow (m^3/h) and inlet (g COD/l) of an hourly log without sharp fronts.

    The flow swings about 0.002 m^3/h with a daily cycle (±25 %) and a slower one (±10 %, 7 h); the inlet
    drifts between about 3.7 and 6.3 g COD/l in cycles of 48 h and 17 h.  Both change by a few per cent an hour
    at most, as a digester's log does between upsets.
    """
    t = np.arange(0.0, hours + 0.5 * dt, dt)
    F = 0.002 * (1.0 + 0.25 * np.sin(2 * np.pi * t / 24.0) + 0.1 * np.sin(2 * np.pi * t / 7.0))
    Sin = 5.0 + 0.8 * np.sin(2 * np.pi * t / 48.0) + 0.5 * np.sin(2 * np.pi * t / 17.0 + 1.0)
    return t, F, Sin


def log_csv(t, F, Sin, measured: dict, digits: int = 6) -> str:
    """CSV text with headers t, F, Sin and one per measured name; NaN measurements are left empty."""
    names = list(measured)
    out = io.StringIO()
    out.write(",".join(["t", "F", "Sin", *names]) + "\n")
    for i in range(len(t)):
        cells = [f"{t[i]:g}", f"{F[i]:.{digits}g}", f"{Sin[i]:.{digits}g}"]
        for n in names:
            v = measured[n][i]
            cells.append("" if not np.isfinite(v) else f"{v:.{digits}g}")
        out.write(",".join(cells) + "\n")
    return out.getvalue()


def synthetic_log(truth: Settings, t, F, Sin, *, probes=(), noise: float = 0.0, seed: int = 0,
                  probe_every: int = 1, plant: dict | None = None) -> tuple[str, PlantLog]:
    """The log a bed with the settings ``truth`` would write under the given inputs.

    Parameters
    ----------
    truth : Settings
        The bed (its model and parameters); its discretisation is replaced by ``plant``.
    t, F, Sin : array_like
        Times (h, from 0), flow (m^3/h) and inlet substrate (g COD/l) of each row.
    probes : sequence of float
        Depths (m) of probes inside the bed, measured every ``probe_every``-th row (the others left empty).
    noise : float
        Standard deviation of the Gaussian noise added to every measurement, g COD/l.
    seed : int
        Seed of the noise.
    plant : dict, optional
        The discretisation that writes the log (default :data:`LOG_PLANT`).

    Returns
    -------
    (str, PlantLog)
        The CSV text (headers t, F, Sin, S_out, S@z) and the log read back from it.
    """
    t, F, Sin = (np.asarray(a, float) for a in (t, F, Sin))
    inputs_only = read_log(log_csv(t, F, Sin, {}), ColumnMap(t="t", F="F", Sin="Sin", measured=()), source="inputs")
    names = ["S_out", *(f"S@{z:g}" for z in probes)]
    every = {n: (np.ones(t.size, bool) if n == "S_out" else (np.arange(t.size) % probe_every == 0)) for n in names}
    full = PlantLog(t=inputs_only.t, t0=inputs_only.t0, F=inputs_only.F, Sin=inputs_only.Sin,
                    measured={n: (inputs_only.t, np.zeros(t.size)) for n in names},
                    columns=ColumnMap(t="t", F="F", Sin="Sin", measured=tuple((n, n) for n in names)),
                    source="synthetic")
    true = run_on_log(Settings.from_mapping(plant or LOG_PLANT, truth), full).predicted
    rng = np.random.default_rng(seed)
    measured = {}
    for n in names:
        y = true[n] + noise * rng.standard_normal(t.size)
        measured[n] = np.where(every[n], np.clip(y, 0.0, None), np.nan)
    text = log_csv(t, F, Sin, measured)
    cols = ColumnMap(t="t", F="F", Sin="Sin", measured=tuple((n, n) for n in names))
    return text, read_log(text, cols, source="synthetic")
