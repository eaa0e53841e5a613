"""The map view's work: a grid the map can afford, its points computed chunk by chunk, each part drawn as it comes.

* :func:`map_cost` predicts the CPU seconds of a map from its settings: the plant's frequency response once, then
  every point (:func:`point_seconds`: milliseconds for a PI, GMV or adaptive law, the design of its own
  prediction model for an MPC);
* :func:`map_resolution` picks the finest grid, up to the view's, whose map takes at most :data:`MAP_SECONDS`;
  :func:`too_heavy` is the one line of a map too heavy even at its coarsest (the setting that makes it so and a
  value that fits), :func:`over_limit` the one line of a chunk a child's limit stopped;
* :func:`map_in_chunks` computes the points in child processes, one chunk after another, each within a child's
  CPU limit (:func:`app.maps.map_chunk`), and hands the points so far to the page while it goes (a map predicted
  to take more than :data:`PROGRESSIVE_SECONDS`);
* :func:`map_on_cluster` computes them on the workers of a Dask cluster instead (a server started with
  ``--args --scheduler tcp://HOST:PORT``), as ``fbr sweep --scheduler`` does, the points so far drawn as they come.

The measurements behind the cost model (fig5 sampled every 0.5 h, one core, one BLAS thread): the plant's response
took 0.29, 0.95, 6.3 and 19.7 s on upwind2 N = 200, 400 (the faithful plant), 800 and 1200; on the faithful plant
an MPC point took 0.16 s at mpc_N = 20 (a filter of 41 states), 0.6 s at 40 (81; the default: a 6 x 6 map in 32 s
of CPU, two chunks), 1.8 s at 60 and 3.5-16 s at 80 (161), whatever its horizon from 3 to 300 h, and held 0.2,
0.64, 1.4 and 2.4 GB.  With two BLAS threads each took twice the CPU time: the default MPC map needed 68 s, more
than a child's CHILD_CPU_SECONDS.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import replace
from functools import partial

from app.map_grid import map_keys, map_settings
from app.maps import CHUNK_SHARE, MAP_MEASURES, MapData, MapPlan, map_chunk, map_data, map_rows, refuse_early
from app.runtime.budget import CHILD_CPU_SECONDS, CHILD_MEMORY_BYTES, THREAD_SECONDS, grid_key, mpc_size, state_count
from app.runtime.children import POOL, OverLimit
from app.runtime.fits import fitting_value, fitting_words
from app.runtime.job import PARTIAL, PROGRESS, Job
from fbr_core.errors import Cancelled
from fbr_core.control.base import CONTROLLERS
from fbr_core.experiment.settings import FIELDS, Settings
from fbr_core.studies.sweep import sweep

__all__ = ["MAP_SECONDS", "MEMORY_SHARE", "MIN_MAP_POINTS", "PROGRESSIVE_SECONDS", "map_cost", "map_cost_key",
           "map_in_chunks", "map_on_cluster", "map_resolution", "over_limit", "point_bytes", "point_seconds", "response_seconds",
           "too_heavy"]

#: CPU seconds a whole map may be predicted to take: its grid is made coarser to fit, down to MIN_MAP_POINTS
MAP_SECONDS = 60.0
#: the coarsest grid, in values per key
MIN_MAP_POINTS = 3
#: CPU seconds of a point of a controller whose law is given (PI, GMV, adaptive): a few milliseconds
CHEAP_POINT_SECONDS = 0.005
#: share of a child's memory limit (CHILD_MEMORY_BYTES) one point may be predicted to hold (:func:`point_bytes`)
MEMORY_SHARE = 0.75
#: CPU seconds beyond which a map is drawn part by part as its points come (a quicker one comes whole)
PROGRESSIVE_SECONDS = 10.0


def response_seconds(sm: Settings) -> float:
    """CPU seconds of the plant's frequency response on the map's settings ``sm``: 2 ns per cubed plant state
    (every chunk of a map computes it again)."""
    return 2e-9 * float(state_count(sm)) ** 3


def point_seconds(sm: Settings) -> float:
    """CPU seconds of one point of a map on ``sm``: an MPC's design and the argument principle on its states, 0.1 s
    plus 2.2 us per filter state to the power 2.8 (:func:`~app.runtime.budget.mpc_size`); else a few ms."""
    size = mpc_size(sm)
    return CHEAP_POINT_SECONDS if size is None else 0.1 + 2.2e-6 * float(size[2]) ** 2.8


def point_bytes(sm: Settings) -> float:
    """Bytes one point of a map on ``sm`` holds at its peak: 60 MB (the plant's response), and for an MPC 92 kB per
    squared filter state (the argument principle solves the controller's states at every point of the boundary's
    grid at once)."""
    size = mpc_size(sm)
    return 6e7 + (0.0 if size is None else 9.2e4 * float(size[2]) ** 2)


def _fits_memory(s: Settings) -> bool:
    return point_bytes(map_settings(s)) <= MEMORY_SHARE * CHILD_MEMORY_BYTES


def map_cost(s: Settings, n: int) -> float:
    """Predicted CPU seconds of an ``n`` x ``n`` map of the dashboard's settings ``s`` (the current point too): its
    points, and the plant's response in each of the chunks they need (a chunk may use CHUNK_SHARE of a child's
    CHILD_CPU_SECONDS)."""
    sm = map_settings(s)
    response, point = response_seconds(sm), point_seconds(sm)
    points = (n * n + 1) * point
    room = max(CHUNK_SHARE * CHILD_CPU_SECONDS - response, point)
    return math.ceil(points / room) * response + points


def map_resolution(s: Settings, most: int) -> int:
    """The finest grid, at most ``most`` and at least :data:`MIN_MAP_POINTS` values a key, whose map is predicted
    to take at most :data:`MAP_SECONDS` (:func:`map_cost`); 0 when even the coarsest takes more, or a point more
    memory than a child may use (:func:`point_bytes`)."""
    if not _fits_memory(s):
        return 0
    return next((n for n in range(most, MIN_MAP_POINTS - 1, -1) if map_cost(s, n) <= MAP_SECONDS), 0)


def map_cost_key(s: Settings) -> str | None:
    """The setting that drives the cost of a map of ``s``: the plant's grid (``plant_N`` ...) when its response
    costs more than the coarsest grid's points and the settings name the plant, else ``mpc_N`` for an MPC; None
    when neither is it (the map's resolution then is)."""
    sm = map_settings(s)
    points = (MIN_MAP_POINTS**2 + 1) * point_seconds(sm)
    if s.plant != "same" and response_seconds(sm) > points:
        return grid_key(sm)
    return "mpc_N" if mpc_size(sm) is not None else None


def _shown(s: Settings, key: str) -> str:
    """``key=value`` with a short unit: "horizon=30 h", "mpc_N=40"."""
    unit = FIELDS.spec(key).unit if FIELDS.has(key) else ""
    return f"{key}={getattr(s, key):g}" + (f" {unit}" if unit and len(unit) <= 3 else "")


def _where(s: Settings, key: str | None) -> str:
    """The map and the settings that set its cost: "the MPC map at horizon=30 h, move_penalty=3e+04, mpc_N=40"."""
    label = CONTROLLERS[s.controller].label if s.controller in CONTROLLERS else s.controller
    keys = dict.fromkeys([*(map_keys(s.controller) or ()), *((key,) if key else ())])
    return f"the {label} map at " + ", ".join(_shown(s, k) for k in keys)


def _fit(s: Settings, key: str | None, ok: Callable[[Settings], bool]) -> str:
    fit = fitting_value(s, key, ok) if key else None
    if fit is not None:
        return f"{fitting_words(key, fit)} fits"
    return f"lower {key}" if key else "no setting makes it lighter (fbr sweep computes it)"


def too_heavy(s: Settings) -> str:
    """One line: the map of ``s`` is too heavy even at its coarsest grid; the setting that makes it so, and the
    value of it that fits :data:`MAP_SECONDS`."""
    n, sm = MIN_MAP_POINTS, map_settings(s)
    key = map_cost_key(s)
    if not _fits_memory(s):
        return (f"No map: {_where(s, key)} needs about {point_bytes(sm) / 1e9:.2g} GB of memory a point, more than "
                f"{MEMORY_SHARE * CHILD_MEMORY_BYTES / 2**30:.3g} GB (the share of the limit for one computation on "
                f"this server): {_fit(s, key, _fits_memory)}.")
    response, point = response_seconds(sm), point_seconds(sm)
    what = (f"the plant's frequency response alone about {response:.3g} s, in each part of the map"
            if response > (n * n + 1) * point else f"{n} x {n} points, its coarsest grid, of about {point:.2g} s each")
    return (f"No map: {_where(s, key)} needs about {map_cost(s, n):.3g} s of CPU ({what}; a map may take "
            f"{MAP_SECONDS:g} s): {_fit(s, key, lambda x: map_cost(x, n) <= MAP_SECONDS)}.")


def over_limit(s: Settings, n: int, exc: OverLimit) -> str:
    """One line: a chunk of the ``n`` x ``n`` map of ``s`` was stopped at a child's limit (``exc``); the setting
    that drives the cost and its value at half the cost of a point."""
    key, sm = map_cost_key(s), map_settings(s)
    measure = point_seconds if exc.what == "cpu" else point_bytes
    half = 0.5 * measure(sm)
    limit = f"{exc.limit:g} s of CPU" if exc.what == "cpu" else f"{exc.limit / 2**30:g} GB of memory"
    return (f"No map: {_where(s, key)} ({n} x {n} points) needed more than {limit} for one part of it (the limit "
            f"for one computation on this server): {_fit(s, key, lambda x: measure(map_settings(x)) <= half)}.")


def _part_drawn(plan: MapPlan, rows: list, here: list, t0: float, draw, part) -> None:
    """A part of a chunk arrived (``part`` = (here, new rows)): draw the points so far (``rows``, ``here[0]``)."""
    value, new = part
    if value is not None:
        here[0] = value
    rows.extend(new)
    draw(map_data(plan, rows, here[0], time.perf_counter() - t0))


def map_in_chunks(plan: MapPlan, job: Job, draw: Callable[[MapData], None] | None = None) -> MapData:
    """Every point of ``plan``, chunk after chunk (:func:`~app.maps.map_chunk`, each in a child within its CPU
    limit, in the background slot), ``draw(data)`` with the points so far as they come (when given).

    Raises :class:`~app.runtime.children.OverLimit` when one point alone outlasts a child's limit,
    :class:`~fbr_core.errors.Cancelled` when ``job`` is withdrawn (its child killed).
    """
    t0 = time.perf_counter()
    rows: list = []
    here = None
    total = len(plan.xs) * len(plan.ys)
    while True:
        part = partial(_part_drawn, plan, list(rows), [here], t0, draw) if draw is not None else None
        chunk = POOL.compute(THREAD_SECONDS + 1, replace(job.behind_a_view(), partial=part), map_chunk, plan,
                             len(rows), here is None, None, PROGRESS, PARTIAL if draw is not None else None)
        rows.extend(chunk.rows)
        here = chunk.here if chunk.here is not None else here
        if len(rows) >= total or not chunk.rows:
            return map_data(plan, rows, here, time.perf_counter() - t0)
        if draw is not None:
            draw(map_data(plan, rows, here, time.perf_counter() - t0))


def _grid_rows(plan: MapPlan, table) -> tuple[list, float | None]:
    """The rows of a cluster's sweep of ``plan``'s points and then its current point: the grid's rows, and the
    unstable count at the current point (NaN when it failed)."""
    rows = map_rows(table)
    last = rows.pop()
    ok = last["status"] == "ok" and last["closed_loop_unstable"] is not None
    return rows, float(last["closed_loop_unstable"]) if ok else math.nan


def map_on_cluster(plan: MapPlan, job: Job, draw: Callable[[MapData], None] | None = None) -> MapData:
    """Every point of ``plan`` computed on the workers of the Dask scheduler at ``job.cluster``
    (:func:`fbr_core.studies.sweep.sweep`), ``draw(data)`` with the grid's first points as their rows arrive.

    The current point goes with the grid's.  Settings the controller refuses raise their InputError at once,
    here; an unreachable scheduler raises the InputError of ``--scheduler``.  Once ``job`` is withdrawn no
    more points are sent and :class:`~fbr_core.errors.Cancelled` is raised at the next finished chunk (a point
    being computed on a worker runs to its end there).
    """
    t0 = time.perf_counter()
    refuse_early(plan.settings)
    points = [*plan.points, dict(zip(plan.keys, plan.point))]
    index = {tuple(p.values()): i for i, p in enumerate(points)}
    arrived: list = [None] * len(points)

    def progress(rows):
        if job.withdrawn():
            raise Cancelled("withdrawn")
        for r in rows:
            arrived[index[tuple(r[k] for k in plan.keys)]] = r
        done = next((i for i, r in enumerate(arrived) if r is None), len(points))
        job.report(done, len(points))
        if draw is not None and 0 < done < len(plan.points):
            draw(map_data(plan, arrived[:done], None, time.perf_counter() - t0))

    table = sweep(plan.settings, measures=MAP_MEASURES, points=points, scheduler=job.cluster,
                  progress=progress)
    rows, here = _grid_rows(plan, table)
    return map_data(plan, rows, here, time.perf_counter() - t0)
