"""The scenarios of protocol ``fbr-bench-1``: generated here, shipped as CSV files, read back for the runs.

Each scenario is an hourly table (``scenario_data/NAME.csv``) with the columns

========== ====== ===================================================================================
column     unit   meaning
========== ====== ===================================================================================
t          h      time from the start of the run (the warm-up included)
Sin        g/l    inlet COD, linear between the rows
S_star     g/l    setpoint of the outlet COD, linear between the rows
kd_factor  1      the plant's death rate kd / KD0, held from its row to the next (the controller keeps KD0)
gain       1      the analyser's gain (1: calibrated), linear between the rows
dropout    0/1    1: no new reading in [t, t + 1 h)
========== ====== ===================================================================================

:func:`generate` computes a table, :func:`csv_text` formats it (the shipped
file is exactly that text: a test compares them), :func:`load` reads the
shipped file.
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from fbr_core.benchmark.protocol import KD0, S_STAR0, SIN0, WARMUP
from fbr_core.errors import InputError

__all__ = ["Scenario", "SCENARIOS", "COLUMNS", "Table", "generate", "csv_text", "load", "scenario", "shipped_text",
           "write_all"]

#: the columns of a scenario file, in order
COLUMNS = ("t", "Sin", "S_star", "kd_factor", "gain", "dropout")

_DAY, _WEEK = 24.0, 168.0


@dataclass(frozen=True)
class Scenario:
    """One scenario of the protocol.

    Attributes
    ----------
    name : str
        Its name (the file ``scenario_data/NAME.csv``).
    title : str
        What happens, in a few words.
    rationale : str
        Why the benchmark has it (one line).
    hours : float
        Length of the run, h, warm-up included; it is scored over [WARMUP, hours].
    """

    name: str
    title: str
    rationale: str
    hours: float


SCENARIOS = (
    Scenario("dry_weather", "14 days with a daily (+-15 %) and a weekly (+-8 %) inlet-COD cycle",
             "the everyday load: the controller must follow a smooth, periodic disturbance without wearing the pump",
             WARMUP + 14 * _DAY),
    Scenario("dilution", "inlet COD -40 % for 2 days (rain)",
             "a long, large drop in load: the flow must rise towards its bound and come back", WARMUP + 5 * _DAY),
    Scenario("overload", "inlet COD +60 % for 12 h",
             "a short organic overload: the flow must fall fast, within the pump's rate limit", WARMUP + 3 * _DAY),
    Scenario("toxic_shock", "the biomass death rate kd doubled for 6 h; the controller is not told",
             "a change of the plant itself, unseen by every model-based controller", WARMUP + 3 * _DAY),
    Scenario("sensor_faults", "dry-weather inlet; the analyser drifts +5 % over 3 days, then a 4-h dropout",
             "a controller is only as good as its analyser: drift biases it, a dropout leaves it without data",
             WARMUP + 5 * _DAY),
    Scenario("setpoint", "setpoint steps 0.25 -> 0.27 -> 0.23 -> 0.25 g/l, two days apart",
             "tracking: the operator changes the discharge target", WARMUP + 6 * _DAY),
)

_BY_NAME = {s.name: s for s in SCENARIOS}


@dataclass(frozen=True)
class Table:
    """A scenario's hourly table: one array per column of :data:`COLUMNS` (units as there)."""

    t: np.ndarray
    Sin: np.ndarray
    S_star: np.ndarray
    kd_factor: np.ndarray
    gain: np.ndarray
    dropout: np.ndarray


def scenario(name: str) -> Scenario:
    """The scenario ``name``; InputError for an unknown one."""
    if name not in _BY_NAME:
        raise InputError("scenario", name, "one of " + ", ".join(_BY_NAME))
    return _BY_NAME[name]


def _dry_weather(t: np.ndarray) -> np.ndarray:
    """The dry-weather inlet COD (g/l): SIN0 during the warm-up, then the daily and weekly sine cycles."""
    tau = np.maximum(t - WARMUP, 0.0)
    return SIN0 * (1.0 + 0.15 * np.sin(2 * np.pi * tau / _DAY) + 0.08 * np.sin(2 * np.pi * tau / _WEEK))


def _pulse(t: np.ndarray, start: float, end: float) -> np.ndarray:
    """1 from ``start`` to ``end`` h, 0 outside, with 1-h ramps after each edge (the hourly table's steps)."""
    return np.clip(t - start, 0.0, 1.0) - np.clip(t - end, 0.0, 1.0)


def _columns(name: str, t: np.ndarray) -> dict:
    w = WARMUP
    Sin, S_star = np.full(t.shape, SIN0), np.full(t.shape, S_STAR0)
    kd, gain, drop = np.ones(t.shape), np.ones(t.shape), np.zeros(t.shape)
    if name == "dry_weather":
        Sin = _dry_weather(t)
    elif name == "dilution":
        Sin = SIN0 * (1.0 - 0.4 * _pulse(t, w, w + 2 * _DAY))
    elif name == "overload":
        Sin = SIN0 * (1.0 + 0.6 * _pulse(t, w, w + 12.0))
    elif name == "toxic_shock":
        kd = np.where((t >= w) & (t < w + 6.0), 2.0, 1.0)
    elif name == "sensor_faults":
        Sin = _dry_weather(t)
        drift_end = w + 3 * _DAY
        gain = 1.0 + 0.05 * np.clip((t - w) / (drift_end - w), 0.0, 1.0)
        gain = np.where(t >= drift_end + 4.0, 1.0, gain)  # serviced during the dropout: calibrated again after it
        drop = np.where((t >= drift_end) & (t < drift_end + 4.0), 1.0, 0.0)
    elif name == "setpoint":
        S_star = S_STAR0 + 0.02 * _pulse(t, w, w + 2 * _DAY) - 0.02 * _pulse(t, w + 2 * _DAY, w + 4 * _DAY)
    return dict(Sin=Sin, S_star=S_star, kd_factor=kd, gain=gain, dropout=drop)


def generate(name: str) -> Table:
    """The table of scenario ``name`` computed from the protocol (hourly rows from 0 to its length)."""
    sc = scenario(name)
    t = np.arange(0.0, sc.hours + 0.5, 1.0)
    return Table(t=t, **_columns(name, t))


def csv_text(table: Table) -> str:
    """The CSV text of ``table``: a header of :data:`COLUMNS`, values with 6 decimals (the dropout 0 or 1)."""
    lines = [",".join(COLUMNS)]
    for row in zip(table.t, table.Sin, table.S_star, table.kd_factor, table.gain, table.dropout):
        *vals, drop = row
        lines.append(",".join(f"{v:.6f}" for v in vals) + f",{int(drop)}")
    return "\n".join(lines) + "\n"


def _shipped(name: str) -> str:
    return resources.files("fbr_core.benchmark").joinpath("scenario_data", f"{name}.csv").read_text(encoding="utf-8")


def shipped_text(name: str) -> str:
    """The text of the shipped file ``scenario_data/NAME.csv``."""
    scenario(name)
    return _shipped(name)


def load(name: str) -> Table:
    """The shipped table of scenario ``name`` (what the benchmark runs)."""
    data = np.loadtxt(io.StringIO(shipped_text(name)), delimiter=",", skiprows=1, ndmin=2)
    return Table(*(data[:, j] for j in range(len(COLUMNS))))


def write_all(folder) -> list:
    """Write every scenario's generated CSV into ``folder`` (the package's ``scenario_data``); the paths written."""
    paths = []
    for sc in SCENARIOS:
        path = Path(folder) / f"{sc.name}.csv"
        path.write_text(csv_text(generate(sc.name)), encoding="utf-8")
        paths.append(path)
    return paths
