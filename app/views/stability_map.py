"""The map view: the closed-loop stability of the current controller over two of its keys, on the faithful plant.

Source names the tests read: ``map`` (one quad per grid point: :data:`app.maps.MAP_COLUMNS`) and ``map_point``
(the current point).  A click on a cell takes its two values into the settings.
"""

from __future__ import annotations

import html
from collections.abc import Callable
from dataclasses import replace

import numpy as np
import panel as pn
from bokeh.events import Tap
from bokeh.models import ColumnDataSource, HoverTool, Range1d
from bokeh.plotting import figure

from app.fields import rounded
from app.map_work import (
    PROGRESSIVE_SECONDS,
    map_cost,
    map_in_chunks,
    map_on_cluster,
    map_resolution,
    over_limit,
    too_heavy,
)
from app.maps import MAP_COLUMNS, MapData, map_keys, map_note, picked_value, plan_map, snap, unique_values
from app.messages import describe_failure
from app.runtime.children import OverLimit
from app.runtime.job import Job
from fbr_core.control.base import CONTROLLERS
from fbr_core.errors import InputError, SimulationError
from fbr_core.experiment.settings import FIELDS

from . import VIEWS
from .base import Request, View, ViewSpec

__all__ = ["MAP_POINTS", "MapFigure", "MapView"]

#: grid values per key of the map at most, by controller (an MPC point costs 0.6 s or more: its map is coarser, and
#: coarser still when its points cost more: :func:`app.map_work.map_resolution`)
MAP_POINTS = {"mpc": 6}
#: grid values per key of any other controller's map
MAP_POINTS_DEFAULT = 20


def empty_map_columns() -> dict:
    """The ``map`` source's columns, empty."""
    cols = {k: np.zeros(0) for k in MAP_COLUMNS}
    cols["color"], cols["verdict"] = [], []
    return cols


def _tooltips(kx: str, ky: str) -> list:
    """The hover's lines: the two keys' values (4 significant digits) and the verdict."""
    return [(kx, "@x{%0.4g}"), (ky, "@y{%0.4g}"), ("verdict", "@verdict")]


def _axis_label(key: str) -> str:
    unit = FIELDS.spec(key).unit if FIELDS.has(key) else ""
    return f"{key} ({unit})" if unit else key


class MapFigure:
    """The Bokeh figure of a stability map: log axes, one quad per grid point, the current point marked.

    Attributes
    ----------
    figure : bokeh.plotting.figure
        640 x 480 pixels (fixed size).
    source : ColumnDataSource
        Named ``map``: the columns of :attr:`MapData.columns`.
    point : ColumnDataSource
        Named ``map_point``: ``x``, ``y`` of the current point (one entry, or none).
    data : MapData or None
        The map shown (None until :meth:`update`).
    """

    WIDTH, HEIGHT = 640, 480

    def __init__(self):
        self.data: MapData | None = None
        self._callbacks: list[Callable] = []
        self._axes: tuple = ((), ())
        self.source = ColumnDataSource(empty_map_columns(), name="map")
        self.point = ColumnDataSource({"x": np.zeros(0), "y": np.zeros(0)}, name="map_point")
        f = figure(title="Closed-loop stability map (no map computed yet)", x_axis_type="log", y_axis_type="log",
                   width=self.WIDTH, height=self.HEIGHT, sizing_mode="fixed", x_range=Range1d(0.1, 10.0),
                   y_range=Range1d(0.1, 10.0), tools="pan,wheel_zoom,box_zoom,reset,save")
        f.toolbar.logo = None
        self.quads = f.quad(left="left", right="right", bottom="bottom", top="top", source=self.source,
                            fill_color="color", line_color="white", line_width=0.5)
        f.scatter("x", "y", source=self.point, marker="circle_x", size=16, fill_color="white", fill_alpha=0.6,
                  line_color="black", line_width=2)
        self.hover = HoverTool(renderers=[self.quads], tooltips=_tooltips("x", "y"),
                               formatters={"@x": "printf", "@y": "printf"})
        f.add_tools(self.hover)
        f.on_event(Tap, self._on_tap)
        self.figure = f

    def update(self, data: MapData) -> None:
        """Show ``data``: the ``map`` source, the marker, the ranges, the axis labels, the title and the hover."""
        kx, ky = data.keys
        cols = data.columns
        self.data = data
        self._axes = (unique_values(cols["x"]), unique_values(cols["y"]))
        self.source.data = dict(cols)
        f = self.figure
        if len(cols["x"]):
            f.x_range.update(start=float(np.min(cols["left"])), end=float(np.max(cols["right"])))
            f.y_range.update(start=float(np.min(cols["bottom"])), end=float(np.max(cols["top"])))
        f.xaxis.axis_label, f.yaxis.axis_label = _axis_label(kx), _axis_label(ky)
        label = CONTROLLERS[data.controller].label if data.controller in CONTROLLERS else data.controller
        f.title.text = f"Closed-loop stability of {label} on {data.plant}: {kx} x {ky} (green: stable)"
        self.hover.tooltips = _tooltips(kx, ky)
        self.mark(*data.point)

    def clear(self) -> None:
        """No map: the ``map`` source and the marker empty, the title says so."""
        self.data, self._axes = None, ((), ())
        self.source.data = empty_map_columns()
        self.figure.title.text = "Closed-loop stability map (no map computed yet)"
        self.mark(None, None)

    def mark(self, x: float, y: float) -> None:
        """Mark the current point (x, y) in the keys' units; a value <= 0 (not drawable on log axes) hides it."""
        if x is None or y is None or not (x > 0 and y > 0):
            self.point.data = {"x": np.zeros(0), "y": np.zeros(0)}
        else:
            self.point.data = {"x": np.array([float(x)]), "y": np.array([float(y)])}

    def on_pick(self, callback: Callable) -> None:
        """Call ``callback(x, y)`` with the grid point nearest (in log space) to a click inside the map."""
        self._callbacks.append(callback)

    def contains(self, x: float, y: float) -> bool:
        """Whether the point (x, y), in the two keys' units, lies inside the map's cells (False without a map)."""
        if self.data is None or not len(self.data.columns["x"]) or x is None or y is None:
            return False
        cols = self.data.columns
        return bool(np.min(cols["left"]) <= x <= np.max(cols["right"])
                    and np.min(cols["bottom"]) <= y <= np.max(cols["top"]))

    def pick(self, x: float, y: float):
        """The grid point (x, y) a click at data coordinates (x, y) picks, or None (no map, or outside it)."""
        if not self.contains(x, y):
            return None
        return tuple(picked_value(k, snap(axis, v)) for k, axis, v in zip(self.data.keys, self._axes, (x, y)))

    def _on_tap(self, event) -> None:
        picked = self.pick(event.x, event.y)
        if picked is None:
            return
        for callback in list(self._callbacks):
            callback(*picked)


class MapView(View):
    """The stability map around the settings: computed (in a child) when the view is open and the settings left
    the map, else only its marker moves."""

    title = "Map: closed-loop stability"
    has_stage = True

    def __init__(self, **params):
        super().__init__(**params)
        self.note = self.text("fbr-map-note")
        self.map = None  # the MapFigure, made when the view first opens
        self.map_for = None  # (settings without the two mapped keys, keys) of the map on the page
        self.shown_kind = None  # the kind of the last outcome shown ("map", "part", "mark", "note")

    def build(self) -> list:
        self.map = MapFigure()
        self.map.on_pick(self._on_pick)
        about = self.text(text="<p>Each cell is the linearised closed loop of the current controller, its other "
                               "settings unchanged, on the faithful plant (argument principle on the plant's "
                               "response: fbr_core.loops.nyquist). Click a cell to take its two values.</p>")
        about.show(True)
        return [self.note, pn.pane.Bokeh(self.map.figure), about]

    # ---- the stage
    def _where(self, s):
        keys = map_keys(s.controller)
        if keys is None:
            return None, None, None
        return (replace(s, **{k: FIELDS.spec(k).default for k in keys}), keys), tuple(getattr(s, k) for k in keys), keys

    def _moves_only(self, s) -> bool:
        base, point, _ = self._where(s)
        return base is not None and base == self.map_for and self.map is not None and self.map.contains(*point)

    def stage_text(self, request: Request) -> str:
        s = request.settings
        if map_keys(s.controller) is None or self._moves_only(s):
            return ""
        n = map_resolution(s, MAP_POINTS.get(s.controller, MAP_POINTS_DEFAULT))
        if not n:
            return ""
        seconds = map_cost(s, n)
        about = f" (about {seconds:.0f} s)" if seconds >= 2 else ""
        return f"stability map of {n} x {n} points on the faithful plant{about} ..."

    def progress_text(self, done: int, total: int) -> str:
        return f"stability map: {done} of {total} points ..."

    def compute(self, request: Request, job: Job) -> tuple:
        """``("note", text)``, ``("mark", point)`` when only the marker moves, or ``("map", base, MapData)``; on
        the way, ``("part", MapData)`` with the points so far goes to ``job.deliver``."""
        s = request.settings
        base, point, keys = self._where(s)
        if base is None:
            return ("note", f"No map for controller={s.controller}: choose a closed-loop controller.")
        if self._moves_only(s):
            return ("mark", point)
        n = map_resolution(s, MAP_POINTS.get(s.controller, MAP_POINTS_DEFAULT))
        if not n:
            return ("note", too_heavy(s))
        draw = (lambda part: job.deliver(("part", part))) if map_cost(s, n) > PROGRESSIVE_SECONDS else None
        try:  # on the cluster, or in children chunk after chunk: a map takes seconds to a minute
            plan = plan_map(s, n)
            data = (map_in_chunks if job.cluster is None else map_on_cluster)(plan, job, draw)
        except OverLimit as exc:
            return ("note", over_limit(s, n, exc))
        except (InputError, SimulationError) as exc:
            return ("note", f"No map: {describe_failure(exc)}")
        return ("map", base, data)

    def show(self, outcome: tuple) -> None:
        kind = self.shown_kind = outcome[0]
        if kind == "note":  # no map of these settings: none is drawn
            self.map_for = None
            self.map.clear()
            self.note.object = html.escape(outcome[1])
        elif kind == "mark":
            self.map.mark(*outcome[1])
        elif kind == "part":  # the points so far: the map is not the settings' map yet
            self.map_for = None
            self.map.update(outcome[1])
            self.note.object = html.escape(map_note(outcome[1]))
        else:
            self.map_for, data = outcome[1], outcome[2]
            self.map.update(data)
            self.note.object = html.escape(map_note(data))

    def missing(self) -> str:
        if self.shown_kind in ("map", "mark"):
            return ""
        if self.shown_kind == "note":
            return "no map, see its note"
        return "no map yet"

    def _on_pick(self, x, y) -> None:
        """A click on the map: its two values go into the settings (and so into their controls, and the run)."""
        kx, ky = self.map.data.keys
        values = {kx: rounded(kx, x), ky: rounded(ky, y)}
        if self.state.set_values(**values) is not None:
            self.map.mark(*values.values())


VIEWS.register(ViewSpec("map", MapView, "the closed-loop stability map over two of the controller's keys"))
