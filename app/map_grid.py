"""The grid of a stability map: its two keys, the settings it is computed on, its axes, its cells and their colours.

* :func:`map_keys`: the two keys of a controller's map;
* :func:`map_settings`: the settings the map is computed on (the faithful plant);
* :func:`map_axes`, :func:`axis_edges`: the grid values of the two keys and the edges of their cells;
* :func:`cell_color`: the colour of a cell's verdict.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from app.stages import FAITHFUL_PLANT, plant_settings
from fbr_core.control.base import CONTROLLERS
from fbr_core.errors import InputError
from fbr_core.experiment.build import preset_of
from fbr_core.experiment.settings import FIELDS, PLANT_PREFIX, Settings
from fbr_core.spatial.base import SCHEMES

__all__ = ["FAILED_COLOR", "FAITHFUL_PLANT", "MAP_KEYS", "MOST_UNSTABLE", "STABLE_COLOR", "UNSTABLE_COLORS",
           "axis_centre", "axis_edges", "cell_color", "map_axes", "map_keys", "map_settings", "plant_label"]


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


def axis_centre(s: Settings, key: str) -> float:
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
    centre = axis_centre(s, key)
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
