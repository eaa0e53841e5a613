"""The computation of the map view: a two-key closed-loop stability map around the current settings.

The map judges the linearised closed loop of the settings' controller on
the faithful plant (:data:`FAITHFUL_PLANT` when the settings simulate the
controller's own model) at every point of a log-spaced grid of two of the
controller's keys (:func:`map_keys`), with the sweep engine
(:func:`fbr_core.studies.sweep.sweep`, measures ``closed_loop_stable`` and
``closed_loop_unstable``: the argument principle on the plant's frequency
response, computed once per plant and Ts, no time integration).

* :mod:`app.map_grid`: the keys, the settings and the axes of a map (re-exported here);
* :func:`plan_map` -> :class:`MapPlan`: what a map is computed on; :func:`map_chunk`: its points from one on, within
  a CPU budget; :func:`map_data` -> :class:`MapData`: the columns of the ``map`` source (one quad per grid point)
  of the points computed so far; :func:`compute_map`: all three at once;
* :func:`map_note`: one line of plain text about the map.

The plant's response is built once per plant and Ts, then a PI, GMV or
adaptive point costs milliseconds; an MPC point costs about half a second
or more (its own prediction model is large): :mod:`app.map_work` sizes its
grid by that cost and computes it chunk by chunk.

:func:`map_chunk` is a plain function of picklable arguments (it runs in a
child process: :class:`app.runtime.children.ChildPool`); in the caller's
thread it stops at the next point with :class:`~fbr_core.errors.Cancelled`
once the token of :func:`fbr_core.cancel.cancellable` is cancelled.
"""

from __future__ import annotations

import math
import resource
import time
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from app.map_grid import (
    FAILED_COLOR,
    FAITHFUL_PLANT,
    MAP_KEYS,
    MOST_UNSTABLE,
    STABLE_COLOR,
    UNSTABLE_COLORS,
    axis_centre,
    axis_edges,
    cell_color,
    map_axes,
    map_keys,
    map_settings,
    plant_label,
)
from fbr_core.cancel import checkpoint
from fbr_core.control.base import CONTROLLERS
from fbr_core.errors import Cancelled, InputError
from fbr_core.experiment.build import controller_of, system_of
from fbr_core.experiment.settings import FIELDS, Settings
from fbr_core.studies.evaluate import FAILURES, evaluate
from fbr_core.studies.sweep import sweep

__all__ = ["CHUNK_SHARE", "FAILED_COLOR", "FAITHFUL_PLANT", "MAP_COLUMNS", "MAP_KEYS", "MAP_MEASURES",
           "MOST_UNSTABLE", "STABLE_COLOR", "UNSTABLE_COLORS", "MapChunk", "MapData", "MapPlan", "axis_edges",
           "cell_color", "compute_map", "map_axes", "map_chunk", "map_data", "map_keys", "map_note", "map_rows",
           "map_settings", "own_budget", "picked_value", "plan_map", "plant_label", "refuse_early", "snap",
           "unique_values"]


#: what the sweep computes at each point
MAP_MEASURES = ("closed_loop_stable", "closed_loop_unstable")

#: the columns of the ``map`` source (equal length, one entry per grid point)
MAP_COLUMNS = ("x", "y", "left", "right", "bottom", "top", "stable", "unstable", "color", "verdict")


@dataclass(frozen=True)
class MapData:
    """A computed stability map.

    Attributes
    ----------
    columns : dict
        The ``map`` source's columns (:data:`MAP_COLUMNS`), one entry per grid point: ``x``, ``y`` (the two
        keys' values, in their units), ``left``/``right``/``bottom``/``top`` (the cell's edges, geometric
        midpoints between neighbouring values), ``stable`` (1.0, 0.0, NaN when the point failed),
        ``unstable`` (count of unstable closed-loop eigenvalues or multipliers, NaN on failure), ``color``
        (hex) and ``verdict`` (words, for the hover).
    keys : tuple of str
        The settings keys of x and y.
    point : tuple of float
        The current settings' (x, y), in the keys' units (an "auto" key: the value it stands for).
    plant : str
        The plant the map was computed on ("upwind2 N=400").
    stable, total : int
        Stable grid points computed, and grid points in all.
    seconds : float
        Wall time of the map's computation so far, s.
    controller : str
        The controller's name (a key of :data:`~fbr_core.control.base.CONTROLLERS`).
    point_unstable : float
        Unstable eigenvalues at the current point itself (NaN when its verdict failed).
    failed : int
        Grid points whose verdict failed or was refused.
    sampled : bool
        The loop is sampled (Ts > 0: the counts are of multipliers outside the unit circle).
    pending : int
        Grid points not computed yet (the columns hold the others, in the grid's order).
    """

    columns: dict
    keys: tuple
    point: tuple
    plant: str
    stable: int
    total: int
    seconds: float
    controller: str = ""
    point_unstable: float = math.nan
    failed: int = 0
    sampled: bool = False
    pending: int = 0


# ---------------------------------------------------------------- the computation

#: share of a child's CPU limit one chunk of a map may use (:func:`map_chunk`): a point heavier than expected
#: still finishes within the limit
CHUNK_SHARE = 0.6
#: wall seconds between two parts of a chunk handed to the page (:func:`map_chunk`'s ``partial``)
PARTIAL_SECONDS = 1.0
#: a batch of points computed in one sweep takes about this many CPU seconds (cheap points go many at a time)
BATCH_SECONDS = 0.25


def _verdict_words(status: str, unstable: float, message: str) -> str:
    if status != "ok" or not np.isfinite(unstable):
        message = message if len(message) <= 120 else message[:117] + "..."
        return f"{status}: {message}" if message else status
    return "stable" if unstable == 0 else f"unstable ({int(unstable)})"


def _columns(rows, keys, xs, ys) -> dict:
    """The ``map`` columns of the first ``len(rows)`` grid points (x outer, y inner), from their sweep rows."""
    xl, xr = axis_edges(xs)
    yb, yt = axis_edges(ys)
    ix, iy = np.divmod(np.arange(len(rows)), len(ys))
    unstable = np.array([float(r["closed_loop_unstable"]) if r["status"] == "ok" and r["closed_loop_unstable"]
                         is not None else math.nan for r in rows], float)
    stable = np.where(np.isfinite(unstable), (unstable == 0).astype(float), math.nan)
    return {"x": np.asarray(xs, float)[ix], "y": np.asarray(ys, float)[iy], "left": xl[ix], "right": xr[ix],
            "bottom": yb[iy], "top": yt[iy], "stable": stable, "unstable": unstable,
            "color": [cell_color(a, b) for a, b in zip(stable, unstable)],
            "verdict": [_verdict_words(r["status"], u, str(r["message"] or "")) for r, u in zip(rows, unstable)]}


def refuse_early(s: Settings) -> None:
    """Raise the InputError of settings the controller refuses (Ts = 0 for a discrete-time law), in milliseconds.

    The controller is built on its own model, before the plant's response (seconds) is; any other
    failure is left to the verdicts.
    """
    try:
        controller_of(s, system_of(s))
    except InputError:
        raise
    except FAILURES:
        return


def _point_unstable(s: Settings, keys, point) -> float:
    """Unstable eigenvalues at the current point; InputError when its settings are refused (the whole map is)."""
    try:
        row = evaluate(replace(s, **dict(zip(keys, point))), ("closed_loop_unstable",), strict=True)
    except Cancelled:
        raise
    except InputError:
        raise
    except FAILURES:
        return math.nan
    return float(row["closed_loop_unstable"])


def _plain(value):
    """A grid value as a plain Python number (int for an integer key)."""
    return int(value) if isinstance(value, (int, np.integer)) else float(value)


@dataclass(frozen=True)
class MapPlan:
    """What a map is computed on, decided before any point is (:func:`plan_map`).

    Attributes
    ----------
    settings : Settings
        The settings of every point (:func:`map_settings`), the two keys apart.
    keys : tuple of str
        The keys of x and y.
    xs, ys : ndarray
        Their grid values, in the keys' units; the points run x outer, y inner.
    point : tuple of float
        The current settings' (x, y).
    controller : str
        The controller mapped.
    """

    settings: Settings
    keys: tuple
    xs: np.ndarray
    ys: np.ndarray
    point: tuple
    controller: str

    @property
    def points(self) -> list[dict]:
        """The grid points in order, each ``{x key: value, y key: value}``."""
        return [{self.keys[0]: _plain(x), self.keys[1]: _plain(y)} for x in self.xs for y in self.ys]


def plan_map(s: Settings, n: int = 20, keys=None, decades: float = 1.0) -> MapPlan:
    """The :class:`MapPlan` of :func:`compute_map`'s arguments, in milliseconds (nothing is judged yet)."""
    keys = tuple(keys) if keys is not None else map_keys(s.controller)
    if keys is None:
        raise InputError("controller", s.controller, "a closed-loop controller with a stability map: one of "
                         + ", ".join(c for c in CONTROLLERS.names() if map_keys(c) is not None))
    sm = map_settings(s)
    xs, ys = map_axes(sm, keys, n, decades)
    point = tuple(axis_centre(sm, k) if getattr(sm, k) is None else float(getattr(sm, k)) for k in keys)
    return MapPlan(sm, keys, xs, ys, point, s.controller)


@dataclass(frozen=True)
class MapChunk:
    """Grid points computed by :func:`map_chunk`: their sweep rows (``status``, ``message``,
    ``closed_loop_unstable``), the unstable count at the current point (None when not judged in this chunk) and
    the chunk's CPU seconds."""

    rows: list
    here: float | None
    seconds: float


def own_budget() -> float | None:
    """CPU seconds this process may still give a chunk: :data:`CHUNK_SHARE` of its CPU limit (a child's
    RLIMIT_CPU, counted from its start) less what it used; None without a limit."""
    soft, _ = resource.getrlimit(resource.RLIMIT_CPU)
    return None if soft == resource.RLIM_INFINITY else CHUNK_SHARE * soft - time.process_time()


def map_rows(table) -> list:
    """The rows a map keeps of its sweep's table: ``status``, ``message``, ``closed_loop_unstable``."""
    return [{"status": r["status"], "message": r["message"], "closed_loop_unstable": r["closed_loop_unstable"]}
            for r in table.to_dict("records")]


def _rows(sm: Settings, points: list, step) -> list:
    return map_rows(sweep(sm, measures=MAP_MEASURES, points=points, workers=1, chunk=1, progress=step))


def map_chunk(plan: MapPlan, start: int = 0, here: bool = True, budget: float | None = None,
              progress: Callable[[int, int], None] | None = None, partial: Callable | None = None) -> MapChunk:
    """The grid points of ``plan`` from ``start`` on, in order, while they fit ``budget`` (a plain function of
    picklable arguments: a child process runs it).

    Parameters
    ----------
    plan : MapPlan
        The map.
    start : int
        The first grid point computed (an index of ``plan.points``).
    here : bool
        Judge the current point first: raises the InputError of settings the controller refuses, and builds the
        plant's response every point then shares.
    budget : float or None
        CPU seconds the chunk may use: it starts no batch of points that could pass them (its CPU time so far plus
        twice its slowest batch) and computes at least one; None: :func:`own_budget`, no bound without one.
    progress : callable or None
        ``progress(done, total)`` after every point, ``done`` counting from the map's first point.
    partial : callable or None
        ``partial((here, rows))`` with the rows computed since its last call, at most every PARTIAL_SECONDS.

    Raises
    ------
    Cancelled
        Withdrawn (:func:`fbr_core.cancel.cancellable`): checked before the first point and after every point.
    """
    t0 = time.process_time()
    budget = own_budget() if budget is None else budget
    checkpoint()
    unstable = _point_unstable(*_refused_or(plan)) if here else None
    checkpoint()
    points, rows = plan.points, []
    batch, slowest, sent, last = 1, 0.0, 0, time.perf_counter()
    done = [start]  # points computed, this batch's included

    def step(new):
        checkpoint()
        done[0] += len(new)
        if progress is not None:
            progress(done[0], len(points))

    while start + len(rows) < len(points):
        if rows and budget is not None and time.process_time() - t0 + 2 * slowest > budget:
            break
        b0 = time.process_time()
        i = start + len(rows)
        rows.extend(_rows(plan.settings, points[i:i + batch], step))
        took = time.process_time() - b0
        slowest = max(slowest, took)
        batch = batch * 2 if took < 0.5 * BATCH_SECONDS else batch
        if partial is not None and time.perf_counter() - last >= PARTIAL_SECONDS:
            partial((unstable, rows[sent:]))
            sent, last = len(rows), time.perf_counter()
    return MapChunk(rows, unstable, time.process_time() - t0)


def _refused_or(plan: MapPlan) -> tuple:
    """The arguments of :func:`_point_unstable` at the current point, once :func:`refuse_early` let them pass."""
    refuse_early(plan.settings)
    return plan.settings, plan.keys, plan.point


def map_data(plan: MapPlan, rows: list, here: float | None, seconds: float) -> MapData:
    """The :class:`MapData` of the first ``len(rows)`` grid points of ``plan`` (the others pending)."""
    cols = _columns(rows, plan.keys, plan.xs, plan.ys)
    finite = np.isfinite(cols["stable"])
    total = len(plan.xs) * len(plan.ys)
    return MapData(cols, plan.keys, plan.point, plant_label(plan.settings), int(np.nansum(cols["stable"])), total,
                   seconds, plan.controller, math.nan if here is None else here, int((~finite).sum()),
                   plan.settings.Ts > 0, total - len(rows))


def compute_map(s: Settings, n: int = 20, keys=None, decades: float = 1.0,
                progress: Callable[[int, int], None] | None = None) -> MapData:
    """The closed-loop stability map of ``s``'s controller around its current tuning, on the faithful plant.

    Parameters
    ----------
    s : Settings
        The dashboard's settings (the map is computed on :func:`map_settings` of them).
    n : int
        Grid values per key (``n * n`` points; fewer for an integer key).
    keys : pair of str or None
        The keys mapped (default: :func:`map_keys` of the controller).
    decades : float
        Half the span of each axis around the current value, in decades.
    progress : callable or None
        ``progress(done, total)`` after every computed grid point.

    Returns
    -------
    MapData
        Every point, computed here in one chunk (:func:`map_chunk` without a budget).

    Raises
    ------
    InputError
        The controller has no map, or the settings are refused at the current point (e.g. Ts = 0 for a
        discrete-time law).
    Cancelled
        The work was withdrawn (:func:`fbr_core.cancel.cancellable`); checked before the first point and
        after every point (the sweep itself turns a cancellation inside a point into a failed row).
    """
    t0 = time.perf_counter()
    checkpoint()
    plan = plan_map(s, n, keys, decades)
    chunk = map_chunk(plan, 0, True, math.inf, progress)
    checkpoint()
    return map_data(plan, chunk.rows, chunk.here, time.perf_counter() - t0)


# ---------------------------------------------------------------- the note

def _constant_along(data: MapData, axis: str) -> bool:
    """True when every line of the map along ``axis`` ("x" or "y") has one verdict, and the axis has > 1 value."""
    cols = data.columns
    other = "y" if axis == "x" else "x"
    if len(set(np.asarray(cols[axis]).tolist())) < 2:
        return False
    lines: dict = {}
    for o, u in zip(np.asarray(cols[other]).tolist(), np.asarray(cols["unstable"]).tolist()):
        lines.setdefault(o, set()).add(u if np.isfinite(u) else "failed")
    return all(len(v) == 1 for v in lines.values())


def map_note(data: MapData) -> str:
    """One line of plain text about the map.

    E.g. "PI on upwind2 N=400: 312 of 400 points stable; the current point is stable (0 unstable eigenvalues)".
    """
    label = CONTROLLERS[data.controller].label if data.controller in CONTROLLERS else data.controller
    what = "multipliers" if data.sampled else "eigenvalues"
    if data.pending:
        done = data.total - data.pending
        text = f"{label} on {data.plant}: {done} of {data.total} points computed so far, {data.stable} stable"
    else:
        text = f"{label} on {data.plant}: {data.stable} of {data.total} points stable"
    if data.failed:
        text += f" ({data.failed} could not be judged)"
    u = data.point_unstable
    if not np.isfinite(u):
        text += "; the current point could not be judged"
    else:
        verdict = "stable" if u == 0 else "unstable"
        text += f"; the current point is {verdict} ({int(u)} unstable {what})"
    for axis, key in zip(("x", "y"), data.keys if not data.pending else ()):
        if _constant_along(data, axis):
            text += f"; the verdict does not change with {key}"
    return text


# ---------------------------------------------------------------- the figure

def snap(values, v: float):
    """The value of increasing positive ``values`` nearest to ``v`` > 0 in log space (None when ``v`` <= 0)."""
    if v is None or not v > 0 or len(values) == 0:
        return None
    vals = np.asarray(values, float)
    i = int(np.argmin(np.abs(np.log(vals) - math.log(v))))
    out = values[i]
    return int(out) if isinstance(out, (int, np.integer)) else float(out)


def picked_value(key: str, value):
    """A picked value as the key's kind (int for an integer key)."""
    if value is not None and FIELDS.has(key) and FIELDS.spec(key).kind == "int":
        return round(value)
    return value


def unique_values(values) -> list:
    """The distinct values of a column, increasing."""
    return sorted(set(np.asarray(values, float).tolist()))
