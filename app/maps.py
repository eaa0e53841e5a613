"""The computation of the map view: a two-key closed-loop stability map around the current settings.

The map judges the linearised closed loop of the settings' controller on
the faithful plant (:data:`FAITHFUL_PLANT` when the settings simulate the
controller's own model) at every point of a log-spaced grid of two of the
controller's keys (:func:`map_keys`), with the sweep engine
(:func:`fbr_core.studies.sweep.sweep`, measures ``closed_loop_stable`` and
``closed_loop_unstable``: the argument principle on the plant's frequency
response, computed once per plant and Ts, no time integration).

* :func:`map_settings`, :func:`map_axes`: what the map is computed on;
* :func:`compute_map` -> :class:`MapData`: the columns of the ``map``
  source (one quad per grid point) and what the view says about them;
* :func:`map_note`: one line of plain text about the map.

The plant's response is built once per plant and Ts, then a PI, GMV or
adaptive point costs milliseconds; an MPC point costs about half a second
(its own prediction model is large): its map is coarser (measured in
benchmarks/results/dashboard_notes.md).

:func:`compute_map` is a plain function of picklable arguments (it can
run in a child process: :class:`app.runtime.children.ChildPool`); in the
caller's thread it stops at the next point with
:class:`~fbr_core.errors.Cancelled` once the token of
:func:`fbr_core.cancel.cancellable` is cancelled.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from app.stages import FAITHFUL_PLANT, plant_settings
from fbr_core.cancel import checkpoint
from fbr_core.control.base import CONTROLLERS
from fbr_core.errors import Cancelled, InputError
from fbr_core.experiment.build import controller_of, preset_of, system_of
from fbr_core.experiment.settings import FIELDS, PLANT_PREFIX, Settings
from fbr_core.spatial.base import SCHEMES
from fbr_core.studies.evaluate import FAILURES, evaluate
from fbr_core.studies.sweep import sweep

__all__ = ["FAILED_COLOR", "FAITHFUL_PLANT", "MAP_COLUMNS", "MAP_KEYS", "MAP_MEASURES", "MOST_UNSTABLE",
           "STABLE_COLOR", "UNSTABLE_COLORS", "MapData", "axis_edges", "cell_color", "compute_map",
           "map_axes", "map_keys", "map_note", "map_settings", "picked_value", "plant_label", "snap",
           "unique_values"]


#: controller name -> the two settings keys its map spans (x, y).  The adaptive law's verdict freezes the
#: adaptation (the law linearised at the estimator's equilibrium), so it does not change with ``gamma``:
#: that map is constant along y, and :func:`map_note` says so.  A controller not listed here gets the first
#: two numeric slider fields of its spec (:func:`map_keys`).
MAP_KEYS: dict[str, tuple[str, str]] = {
    "pi": ("Kp", "Ti"),
    "gmv": ("q", "lam"),
    "adaptive": ("lam", "gamma"),
    "mpc": ("horizon", "move_penalty"),
}

#: what the sweep computes at each point
MAP_MEASURES = ("closed_loop_stable", "closed_loop_unstable")

#: the columns of the ``map`` source (equal length, one entry per grid point)
MAP_COLUMNS = ("x", "y", "left", "right", "bottom", "top", "stable", "unstable", "color", "verdict")

#: colour of a stable cell
STABLE_COLOR = "#4dac26"
#: colour of a cell whose verdict failed (or was refused)
FAILED_COLOR = "#bdbdbd"
#: colours of unstable cells, from 1 unstable eigenvalue (light) to :data:`MOST_UNSTABLE` or more (dark)
UNSTABLE_COLORS = ("#fcbba1", "#fc9272", "#fb6a4a", "#ef3b2c", "#cb181d", "#a50f15", "#67000d")
#: the count of unstable eigenvalues drawn in the darkest red
MOST_UNSTABLE = 20

#: the value an "auto" (None) setting stands for, by key: the map is centred on it
_AUTO: dict[str, Callable[[Settings], float]] = {
    "kd_ctrl": lambda s: float(preset_of(s).outlet_death_rate),
}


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
        Stable grid points, and grid points in all.
    seconds : float
        Wall time of :func:`compute_map`, s.
    controller : str
        The controller's name (a key of :data:`~fbr_core.control.base.CONTROLLERS`).
    point_unstable : float
        Unstable eigenvalues at the current point itself (NaN when its verdict failed).
    failed : int
        Grid points whose verdict failed or was refused.
    sampled : bool
        The loop is sampled (Ts > 0: the counts are of multipliers outside the unit circle).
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


# ---------------------------------------------------------------- what the map is computed on

def _numeric_slider_keys(controller: str) -> list[str]:
    return [f.key for f in CONTROLLERS[controller].fields if f.ui is not None and f.kind in ("float", "int")]


def map_keys(controller: str) -> tuple[str, str] | None:
    """The two settings keys of ``controller``'s map, or None when it has none.

    Parameters
    ----------
    controller : str
        A controller name.

    Returns
    -------
    tuple of str or None
        :data:`MAP_KEYS`'s pair when both are the controller's keys; else its
        first two numeric slider fields; None for an unknown controller, the
        open loop, a controller without a closed-loop verdict or with fewer
        than two such fields.
    """
    if controller not in CONTROLLERS:
        return None
    spec = CONTROLLERS[controller]
    if not spec.closed_loop or spec.linearised is None:
        return None
    pair = MAP_KEYS.get(controller)
    if pair is not None and all(k in spec.keys for k in pair):
        return tuple(pair)
    keys = _numeric_slider_keys(controller)
    return (keys[0], keys[1]) if len(keys) >= 2 else None


def map_settings(s: Settings) -> Settings:
    """The settings a map is computed on: those of the plant view (:func:`app.stages.plant_settings`).

    A continuous loop (Ts = 0) stays continuous (the verdict supports it for
    the continuous controllers; a discrete-time law refuses Ts = 0 and
    :func:`compute_map` raises its InputError).
    """
    return plant_settings(s)


def _centre(s: Settings, key: str) -> float:
    """The value a key's axis is centred on: its current value, or what 0 / "auto" stands for (> 0)."""
    value = getattr(s, key)
    if value is None and key in _AUTO:
        value = _AUTO[key](s)
    if value is not None and value > 0:
        return float(value)
    spec = FIELDS.spec(key)
    if spec.default is not None and spec.default > 0:
        return float(spec.default)
    if spec.ui is not None and spec.ui[1] > 0:
        start, end = float(spec.ui[0]), float(spec.ui[1])
        return math.sqrt(start * end) if start > 0 else end / 100.0
    return 1.0


def _bounds(key: str) -> tuple[float, float]:
    """The open interval of positive values the key accepts (strict bounds nudged inwards)."""
    spec = FIELDS.spec(key)
    lo = 0.0 if spec.lo is None else float(spec.lo)
    hi = math.inf if spec.hi is None else float(spec.hi)
    if spec.kind == "int":
        return max(lo, 1.0), hi
    lo = lo * (1 + 1e-12) if spec.lo_open and lo > 0 else lo
    hi = hi * (1 - 1e-12) if spec.hi_open else hi
    return lo, hi


def _axis(s: Settings, key: str, n: int, decades: float) -> np.ndarray:
    centre = _centre(s, key)
    lo_ok, hi_ok = _bounds(key)
    lo = max(centre / 10 ** decades, lo_ok) if lo_ok > 0 else centre / 10 ** decades
    hi = min(centre * 10 ** decades, hi_ok)
    values = np.geomspace(lo, hi, n) if n > 1 else np.array([centre])
    if FIELDS.spec(key).kind == "int":
        ints = np.unique(np.clip(np.round(values), lo_ok, hi_ok).astype(int))
        return ints[ints > 0]
    return values


def map_axes(s: Settings, keys, n: int = 20, decades: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """The grid values of the two keys: ``n`` log-spaced values each from value / 10**decades to value * 10**decades.

    Parameters
    ----------
    s : Settings
        The settings the map is centred on.
    keys : pair of str
        The settings keys of x and y.
    n : int
        Values per key (an integer key rounds them and keeps each integer once: possibly fewer).
    decades : float
        Half the span of each axis, in decades.

    Returns
    -------
    (ndarray, ndarray)
        Increasing values of x and y, in the keys' units, inside each field's
        allowed range (clipped to it: no point is refused for its value).  A
        key at 0 or "auto" is centred on what "auto" stands for (``kd_ctrl``:
        the preset's death rate), else on its default when that is positive,
        else on the geometric middle of its slider.
    """
    if n < 1 or decades <= 0:
        raise InputError("n", n, "a count n >= 1 and decades > 0")
    x, y = (_axis(s, k, int(n), float(decades)) for k in keys)
    return x, y


def axis_edges(values) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper cell edges of increasing positive ``values``: geometric midpoints, the outer edges mirrored.

    One value gets the edges value / sqrt(10) and value * sqrt(10) (one decade wide).
    """
    v = np.asarray(values, float)
    if v.size == 1:
        return v / math.sqrt(10.0), v * math.sqrt(10.0)
    mid = np.sqrt(v[:-1] * v[1:])
    lower = np.concatenate([[v[0] ** 2 / mid[0]], mid])
    upper = np.concatenate([mid, [v[-1] ** 2 / mid[-1]]])
    return lower, upper


def plant_label(s: Settings) -> str:
    """The plant of the settings in words: "upwind2 N=400", "collocation p=4 alpha=0 beta=4 elements=1"."""
    name, prefix = (s.method, "") if s.plant == "same" else (s.plant, PLANT_PREFIX)
    spec = SCHEMES[name]
    fields = " ".join(f"{k}={v:g}" for k, v in spec.params(s, prefix).items())
    return f"{name} {fields}".strip()


def cell_color(stable: float, unstable: float) -> str:
    """The colour of one cell: :data:`STABLE_COLOR`, a red of :data:`UNSTABLE_COLORS` by count, or
    :data:`FAILED_COLOR`."""
    if not (np.isfinite(stable) and np.isfinite(unstable)):
        return FAILED_COLOR
    if stable:
        return STABLE_COLOR
    level = math.log(max(unstable, 1.0)) / math.log(MOST_UNSTABLE)
    return UNSTABLE_COLORS[min(len(UNSTABLE_COLORS) - 1, int(level * (len(UNSTABLE_COLORS) - 1) + 0.5))]


# ---------------------------------------------------------------- the computation

def _verdict_words(status: str, unstable: float, message: str) -> str:
    if status != "ok" or not np.isfinite(unstable):
        message = message if len(message) <= 120 else message[:117] + "..."
        return f"{status}: {message}" if message else status
    return "stable" if unstable == 0 else f"unstable ({int(unstable)})"


def _columns(table, keys, xs, ys) -> dict:
    """The ``map`` columns of the sweep's rows (x outer, y inner)."""
    xl, xr = axis_edges(xs)
    yb, yt = axis_edges(ys)
    ix = np.repeat(np.arange(len(xs)), len(ys))
    iy = np.tile(np.arange(len(ys)), len(xs))
    ok = (table["status"] == "ok").to_numpy()
    raw = table["closed_loop_unstable"].to_numpy(dtype=object)
    unstable = np.array([float(u) if k and u is not None else math.nan for k, u in zip(ok, raw)])
    stable = np.where(np.isfinite(unstable), (unstable == 0).astype(float), math.nan)
    return {"x": np.asarray(xs, float)[ix], "y": np.asarray(ys, float)[iy], "left": xl[ix], "right": xr[ix],
            "bottom": yb[iy], "top": yt[iy], "stable": stable, "unstable": unstable,
            "color": [cell_color(a, b) for a, b in zip(stable, unstable)],
            "verdict": [_verdict_words(st, u, str(m or "")) for st, u, m in
                        zip(table["status"], unstable, table["message"])]}


def _refuse_early(s: Settings) -> None:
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
    keys = tuple(keys) if keys is not None else map_keys(s.controller)
    if keys is None:
        raise InputError("controller", s.controller, "a closed-loop controller with a stability map: one of "
                         + ", ".join(c for c in CONTROLLERS.names() if map_keys(c) is not None))
    sm = map_settings(s)
    xs, ys = map_axes(sm, keys, n, decades)
    point = tuple(_centre(sm, k) if getattr(sm, k) is None else float(getattr(sm, k)) for k in keys)
    _refuse_early(sm)
    here = _point_unstable(sm, keys, point)  # builds the plant's response once, and refuses a bad base
    checkpoint()
    points = [{keys[0]: _plain(x), keys[1]: _plain(y)} for x in xs for y in ys]
    done = [0]

    def step(rows):
        checkpoint()
        done[0] += len(rows)
        if progress is not None:
            progress(done[0], len(points))

    table = sweep(sm, measures=MAP_MEASURES, points=points, workers=1, chunk=1, progress=step)
    checkpoint()
    cols = _columns(table, keys, xs, ys)
    finite = np.isfinite(cols["stable"])
    return MapData(cols, keys, point, plant_label(sm), int(np.nansum(cols["stable"])), len(points),
                   time.perf_counter() - t0, s.controller, here, int((~finite).sum()), sm.Ts > 0)


def _plain(value):
    """A grid value as a plain Python number (int for an integer key)."""
    return int(value) if isinstance(value, (int, np.integer)) else float(value)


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
    text = f"{label} on {data.plant}: {data.stable} of {data.total} points stable"
    if data.failed:
        text += f" ({data.failed} could not be judged)"
    u = data.point_unstable
    if not np.isfinite(u):
        text += "; the current point could not be judged"
    else:
        verdict = "stable" if u == 0 else "unstable"
        text += f"; the current point is {verdict} ({int(u)} unstable {what})"
    for axis, key in zip(("x", "y"), data.keys):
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
