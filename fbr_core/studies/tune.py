"""Tuning a controller on the plant: the best IAE after the disturbance among the tunings stable on plant and model.

:func:`tune` searches the controller's keys in three steps, each on the
settings' own plant (``plant=...``; the controller's model when
``plant=same``):

1. a log-spaced grid of every tuned key; each point's linearised closed loop
   is judged on the plant and on the controller's model, at the operating
   points before and after the disturbance
   (``closed_loop_stable``: the argument principle on each one's frequency
   response, computed once, :mod:`fbr_core.experiment.response`), with no
   time integration;
2. the points stable on both are simulated (the sweep engine, on local
   processes) and ranked by ``iae_after``, the integral of ``|S_out - S*|`` after
   the disturbance (g h/l);
3. a Nelder-Mead search in the logarithms of the keys from the best point
   (at most ``refine`` more simulations); a tuning unstable on the plant or
   on the model, or whose loop breaks down, counts as infinitely bad.

The result says what was found and what it cost; nothing is tuned on the
model alone.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import minimize

from fbr_core.control.base import CONTROLLERS
from fbr_core.errors import InputError
from fbr_core.experiment.response import closed_loop_unstable_of
from fbr_core.experiment.settings import FIELDS, Settings, model_spec
from fbr_core.experiment.verdicts import after_disturbance
from fbr_core.studies.evaluate import FAILURES
from fbr_core.studies.sweep import Axis, check_grid, parse_spec, points_of, sweep

__all__ = ["check_tuned_keys", "TuneResult", "tune", "default_axes", "MAX_TUNED_KEYS", "MAX_TUNE_POINTS"]

#: a controller with more tunable fields than this needs the keys named (``vary``)
MAX_TUNED_KEYS = 3
#: grid points a tuning may judge (each is a closed-loop stability verdict on plant and model, milliseconds)
MAX_TUNE_POINTS = 4096

_MEASURES = ("iae_after", "max_dev_after", "F_tv")


@dataclass(frozen=True)
class TuneResult:
    """What :func:`tune` found.

    Attributes
    ----------
    controller : str
    best : dict
        The tuned keys' values (None when no point of the grid was stable on plant and model).
    iae_after : float or None
        Its IAE after the disturbance on the plant, g h/l.
    max_dev_after : float or None
        Its largest ``|S_out - S*|`` after the disturbance, g/l.
    grid_points, stable_points, simulations : int
        Points of the grid, those stable on plant and model, closed-loop runs in all.
    seconds : float
        Wall time of the whole search, s.
    table : pandas.DataFrame
        The simulated candidates (the grid's stable points, then the refinement's), with their measures.
    """

    controller: str
    best: dict | None
    iae_after: float | None
    max_dev_after: float | None
    grid_points: int
    stable_points: int
    simulations: int
    seconds: float
    table: object = field(repr=False)

    def to_dict(self) -> dict:
        return {"controller": self.controller, "best": self.best, "iae_after": self.iae_after,
                "max_dev_after": self.max_dev_after, "grid_points": self.grid_points,
                "stable_points": self.stable_points, "simulations": self.simulations,
                "seconds": round(self.seconds, 2)}


def _tunable(name: str) -> list[str]:
    """The keys tuned by default: the controller's ``tuned``, else its numeric fields with a slider."""
    spec = CONTROLLERS[name]
    return list(spec.tuned) or [f.key for f in spec.fields if f.ui is not None and f.kind in ("float", "int")]


def default_axes(controller: str, n: int = 8) -> list[Axis]:
    """The grid of a controller's tuned keys: ``n`` log-spaced values over a wide span of each slider.

    From the slider's start (or its end / 10^4 when it starts at 0) to the
    slider's end for the keys the controller names in its ``tuned``, to ten
    times the end for its numeric fields with a slider otherwise, within the
    field's range.  InputError when the controller has no such field or more
    than :data:`MAX_TUNED_KEYS` (name them then).
    """
    keys = _tunable(controller)
    if not keys:
        raise InputError("--controller", controller, "a closed-loop controller with tunable fields: one of "
                         + ", ".join(c for c in CONTROLLERS.names(lambda c: c.closed_loop) if _tunable(c)))
    if len(keys) > MAX_TUNED_KEYS:
        raise InputError("--vary", "(none)", f"the keys to tune, e.g. --vary {keys[0]}=a:b:{n}:log (the "
                         f"controller's: {', '.join(keys)})")
    axes = []
    beyond = 1.0 if CONTROLLERS[controller].tuned else 10.0
    for key in keys:
        spec = FIELDS.spec(key)
        start, end = float(spec.ui[0]), float(spec.ui[1])
        lo = start if start > 0 else end * 1e-4
        hi = end * beyond if spec.hi is None else min(end * beyond, float(spec.hi))
        axes.append(parse_spec(key, f"{lo:g}:{hi:g}:{n}:log"))
    return axes


def _stable_on_both(s: Settings) -> bool:
    """Stable linearised loop on the plant and on the controller's model, before and after the disturbance."""
    after = after_disturbance(s)
    try:
        for at in (s,) if after is None else (s, after):
            if closed_loop_unstable_of(at) != 0:
                return False
            if at.plant != "same" and closed_loop_unstable_of(Settings.from_mapping({"plant": "same"}, base=at)):
                return False
    except FAILURES:
        return False
    return True


def check_tuned_keys(controller: str, keys, any_key: bool = False) -> None:
    """Refuse tuning a key that is not ``controller``'s own (a model's kd, the plant's N) unless ``any_key``."""
    own = tuple(f.key for f in CONTROLLERS[controller].fields)
    for key in keys:
        if key not in own and not any_key:
            raise InputError("--vary", key, f"a key of the {controller} controller: one of {', '.join(own)} (a "
                             "tuning adapts the controller to the bed, not the bed to the controller; --any-key "
                             "tunes another setting, e.g. Ts)")


def tune(base: Settings, controller: str | None = None, vary=None, n: int = 8, refine: int = 30,
         workers: int | None = None, progress=None, any_key: bool = False) -> TuneResult:
    """Search ``controller``'s keys for the best IAE after the disturbance on ``base``'s plant.

    Parameters
    ----------
    base : Settings
        The experiment (scenario, plant, Ts, noise, ...); it must have a disturbance (Sin_t0).
    controller : str or None
        Default: ``base.controller``.
    vary : mapping key -> SPEC, sequence of Axis, or None
        The keys and their grids (as ``fbr sweep --vary``); default :func:`default_axes`.
    n : int
        Values per key of the default grid.
    refine : int
        Simulations of the Nelder-Mead refinement at most (0: the grid only).
    workers : int or None
        Local processes for the grid's simulations (default: every core).
    progress : callable or None
        ``progress(rows)`` as simulations finish (the grid's, see :func:`fbr_core.studies.sweep.sweep`, then
        each of the refinement's).
    any_key : bool
        Allow ``vary`` to name keys that are not the controller's own (:func:`check_tuned_keys`).
    """
    t0 = time.perf_counter()
    name = controller or base.controller
    if name not in CONTROLLERS.names(lambda c: c.closed_loop):
        raise InputError("--controller", name, "a closed-loop controller: one of "
                         + ", ".join(CONTROLLERS.names(lambda c: c.closed_loop)))
    s = Settings.from_mapping({"controller": name}, base=base)
    if after_disturbance(s) is None:
        raise InputError("Sin1", s.Sin1, "a disturbance to tune against: Sin1 != Sin0 (or a setpoint change)")
    if vary:
        items = vary.items() if isinstance(vary, Mapping) else vary
        axes = [x if isinstance(x, Axis) else parse_spec(*x) for x in items]
    else:
        axes = default_axes(name, n)
    check_tuned_keys(name, [a.key for a in axes], any_key)
    check_grid(axes, MAX_TUNE_POINTS, "--vary" if vary else "--grid")
    grid = points_of(axes, limit=MAX_TUNE_POINTS)
    stable = [p for p in grid if _stable_on_both(Settings.from_mapping(p, base=s))]
    table = sweep(s, measures=_MEASURES, points=stable, workers=workers, progress=progress) if stable else None
    best, simulations = _best_row(table), len(stable)
    if best is not None and refine > 0:
        best, extra, table = _refine(s, [a.key for a in axes], best, table, refine, progress)
        simulations += extra
    return TuneResult(name, None if best is None else {k: best[k] for k in (a.key for a in axes)},
                      None if best is None else float(best["iae_after"]),
                      None if best is None else float(best["max_dev_after"]),
                      len(grid), len(stable), simulations, time.perf_counter() - t0, table)


def _best_row(table):
    if table is None:
        return None
    ok = table[(table.status == "ok") & np.isfinite(table.iae_after.astype(float))]
    return None if ok.empty else ok.loc[ok.iae_after.astype(float).idxmin()].to_dict()


def _log_bounds(spec) -> tuple:
    """The logarithms of a field's range, just inside it (open ends), for a search in the logs."""
    lo = math.log(spec.lo * (1 + 1e-9)) if spec.lo is not None and spec.lo > 0 else -math.inf
    hi = math.log(spec.hi * (1 - 1e-9)) if spec.hi is not None and spec.hi > 0 else math.inf
    return lo, hi


def _refine(s: Settings, keys: list[str], best: dict, table, budget: int, progress=None):
    """Nelder-Mead in the logs of ``keys`` from ``best``; (best row, simulations, table with the new rows)."""
    import pandas as pd

    rows = []

    def cost(logs):
        point = {k: float(math.exp(v)) for k, v in zip(keys, logs)}
        try:
            trial = Settings.from_mapping(point, base=s)
        except InputError:  # outside a field's range (an integer key between integers, a rule across keys)
            return math.inf
        if not _stable_on_both(trial):
            return math.inf
        row = sweep(s, measures=_MEASURES, points=[point], workers=1).iloc[0].to_dict()
        rows.append(row)
        if progress is not None:
            progress([row])
        value = row["iae_after"]
        return float(value) if row["status"] == "ok" and value is not None and np.isfinite(value) else math.inf

    x0 = np.log([float(best[k]) for k in keys])
    simplex = np.vstack([x0] + [x0 + 0.3 * np.eye(len(keys))[i] for i in range(len(keys))])
    bounds = [_log_bounds(model_spec(s.model, k)) for k in keys]
    simplex = np.clip(simplex, [b[0] for b in bounds], [b[1] for b in bounds])
    minimize(cost, x0, method="Nelder-Mead", bounds=bounds,
             options={"maxfev": budget, "initial_simplex": simplex, "xatol": 0.01, "fatol": 1e-6})
    table = pd.concat([table, pd.DataFrame(rows)], ignore_index=True) if rows else table
    return _best_row(table), len(rows), table
