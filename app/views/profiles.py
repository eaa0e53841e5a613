"""The profiles view: S(z) and X(z) at a chosen time (the interpolant, the nodes, the faithful plant, overlaid
instants) and the map S(t, z).

Source names the tests read: ``profile`` (z, S, X), ``nodes``, ``profile_plant``, ``profile_overlay`` (one line
per overlaid instant) and ``heatmap``.
"""

from __future__ import annotations

import html
import math

import numpy as np
import panel as pn
from bokeh.models import ColorBar, ColumnDataSource, LinearColorMapper, Range1d, Span
from bokeh.palettes import Viridis256

from app.plotting import (
    empty_columns,
    heatmap_data,
    legend_outside,
    new_figure,
    nodes_data,
    overlay_data,
    profile_data,
    time_index,
)
from fbr_core.results import SimulationResult

from . import VIEWS
from .base import View, ViewSpec

__all__ = ["MAX_OVERLAYS", "ProfilesView", "overlay_times", "player_times"]

#: colour of the faithful plant's profile
PLANT_COLOR = "#d62728"

#: most instants overlaid on the profiles
MAX_OVERLAYS = 6


def player_times(r: SimulationResult) -> list:
    """The player's instants (h): about 250 of the run's output times, the first and the last among them."""
    step = max(1, round((r.t.size - 1) / 250))
    idx = sorted({*range(0, r.t.size, step), r.t.size - 1})
    return [round(float(r.t[i]), 9) for i in idx]


def overlay_times(text: str, first: float, last: float) -> tuple[list, str]:
    """The instants (h) of the overlay field and a note on what was left out (not a number, outside the run)."""
    times, bad = [], []
    for part in (p.strip() for p in text.replace(";", ",").split(",")):
        if not part:
            continue
        try:
            t = float(part)
        except ValueError:
            bad.append(part[:20])
            continue
        if math.isfinite(t) and first <= t <= last and len(times) < MAX_OVERLAYS:
            times.append(t)
        else:
            bad.append(part[:20])
    note = (f"left out: {', '.join(bad)} (give up to {MAX_OVERLAYS} times in hours between {first:g} and "
            f"{last:g}, separated by commas)") if bad else ""
    return times, note


class ProfilesView(View):
    """Profiles along the bed at the player's time; the player follows each new run to the time it showed."""

    title = "Profiles"

    def __init__(self, **params):
        super().__init__(**params)
        cols = ("z", "S", "X")
        self.profile = ColumnDataSource(empty_columns(cols), name="profile")
        self.nodes = ColumnDataSource(empty_columns(cols), name="nodes")
        self.profile_plant = ColumnDataSource(empty_columns(cols), name="profile_plant")
        self.overlay = ColumnDataSource(overlay_data(None, []), name="profile_overlay")
        self.heatmap = ColumnDataSource({"image": [np.zeros((1, 1))], "x": [0.0], "y": [0.0], "dw": [1.0],
                                         "dh": [1.0]}, name="heatmap")
        self.color_mapper = LinearColorMapper(palette=Viridis256, low=0.0, high=1.0)
        self.time_marker = Span(location=0.0, dimension="height", line_color="white", line_width=2,
                                line_dash="dashed")
        self.heatmap_ranges = (Range1d(0, 1), Range1d(0, 1))
        self.figures = None
        self.titles = ("Substrate S(z) at the chosen time", "Biomass X(z) at the chosen time")
        self.t_view = None  # the time (h) shown
        self.plant_result = None  # the plant's run of the settings' own controller (thinned), if any
        self.player = pn.widgets.DiscretePlayer(name="time (h)", options=[0.0], value=0.0, interval=120,
                                                loop_policy="once", show_loop_controls=False,
                                                css_classes=["fbr-time"], width=420)
        self.player.param.watch(self._on_time, "value")
        self.overlay_field = pn.widgets.TextInput(name="overlaid instants (h), as in Fig. 6", value="0, 40, 250",
                                                  css_classes=["fbr-overlay"], width=300)
        self.overlay_field.param.watch(self._on_overlay_field, "value")
        self.overlay_note = self.text("fbr-overlay-note")
        self.plant_note = self.text("fbr-plant-profile-note")
        self._following = False  # the player is being moved to a new run's time (not by the user)
        self.state.param.watch(self._on_run, ["result"], onlychanged=False)
        self.state.param.watch(self._on_plant, ["plant"], onlychanged=False)

    def build(self) -> list:
        self.figures = self._figures()
        return [pn.Row(self.player, self.overlay_field, self.overlay_note), self.plant_note,
                pn.Row(pn.pane.Bokeh(self.figures["S"], sizing_mode="stretch_width"),
                       pn.pane.Bokeh(self.figures["X"], sizing_mode="stretch_width"), sizing_mode="stretch_width"),
                pn.pane.Bokeh(self.figures["heatmap"], sizing_mode="stretch_width")]

    def missing(self) -> str:
        return "no run, see the message" if self.state.result is None else ""

    def _figures(self) -> dict:
        out = {}
        for key, title, unit, color, x_range in (("S", "Substrate S(z)", "S (g COD/l)", "#1f77b4", None),
                                                 ("X", "Biomass X(z)", "X (g VSS/l)", "#2ca02c", "S")):
            kw = {"x_range": out[x_range].x_range} if x_range else {}
            f = new_figure(f"{title} at the chosen time", "z (m)", unit, height=300, **kw)
            f.line("z", key, source=self.profile, color=color, line_width=2,
                   legend_label="Lagrange interpolant" if key == "S" else "interpolant")
            f.multi_line("zs", key, source=self.overlay, color="color", line_dash="dashed", line_width=1.5,
                         legend_field="label")
            f.scatter("z", key, source=self.nodes, size=9, color="#ff7f0e", legend_label="nodes")
            f.line("z", key, source=self.profile_plant, color=PLANT_COLOR, line_width=2, line_dash="dotdash",
                   legend_label="faithful plant")
            legend_outside(f)
            out[key] = f
        x_range, y_range = self.heatmap_ranges
        fH = new_figure("S(t, z) (g COD/l)", "t (h)", "z (m)", height=300, x_range=x_range, y_range=y_range)
        fH.image(image="image", x="x", y="y", dw="dw", dh="dh", source=self.heatmap, color_mapper=self.color_mapper)
        fH.add_layout(ColorBar(color_mapper=self.color_mapper, width=10), "right")
        fH.add_layout(self.time_marker)
        out["S"].title.text, out["X"].title.text = self.titles
        out["heatmap"] = fH
        return out

    def _on_run(self, event) -> None:
        """A new run: its map S(t, z), the player on its times (at the time shown before), its profiles."""
        r = event.new
        if r is None:
            return
        data = heatmap_data(r)
        img = data["image"][0]
        self.color_mapper.update(low=float(np.nanmin(img)), high=float(np.nanmax(img)))
        x_range, y_range = self.heatmap_ranges
        x_range.update(start=data["x"][0], end=data["x"][0] + data["dw"][0])
        y_range.update(start=0.0, end=data["dh"][0])
        self.heatmap.data = data
        times = player_times(r)
        wanted = self.t_view if self.t_view is not None else float(r.t[-1])
        self._following = True
        try:
            self.player.param.update(options=times, value=min(times, key=lambda t: abs(t - wanted)))
        finally:
            self._following = False
        self.plant_result = None  # the plant's profile comes back with the plant stage of these settings
        self._draw(r, time_index(r, self.player.value))
        self._update_overlay()

    def _on_plant(self, event) -> None:
        plant = event.new
        own = plant.runs.get(plant.settings.controller) if plant is not None else None
        self.plant_result = own if isinstance(own, SimulationResult) else None
        self._draw_plant()

    def _on_time(self, event) -> None:
        r = self.state.result
        if r is None or self._following:
            return
        self._draw(r, time_index(r, float(event.new)))

    def _draw(self, r: SimulationResult, k: int) -> None:
        """The profiles at output index ``k`` of ``r``; the time goes into the titles (a figure redraw, not a page
        re-layout)."""
        self.t_view = t = float(r.t[k])
        self.profile.data = profile_data(r, k)
        self.nodes.data = nodes_data(r, k)
        self.time_marker.location = t
        self.titles = (f"Substrate S(z) at t = {t:.4g} h", f"Biomass X(z) at t = {t:.4g} h")
        if self.figures is not None:
            self.figures["S"].title.text, self.figures["X"].title.text = self.titles
        self._draw_plant()

    def _draw_plant(self) -> None:
        """The faithful plant's profile at the time shown: none without a plant run, or after the end of a run
        that broke down (which the note says)."""
        r, t, note = self.plant_result, self.t_view, ""
        if r is not None and t is not None and t <= r.t[-1] + 1e-9 * (1.0 + abs(t)):
            self.profile_plant.data = profile_data(r, time_index(r, t))
        else:
            if r is not None and t is not None:
                note = f"The plant's run ends at t = {r.t[-1]:.4g} h: no plant profile at t = {t:.4g} h."
            if len(self.profile_plant.data["z"]):  # an empty source is left alone: a drag step must not resend it
                self.profile_plant.data = empty_columns(("z", "S", "X"))
        self.plant_note.object = html.escape(note)

    def _on_overlay_field(self, event) -> None:
        """A text field's change may arrive outside the document's lock: the update runs on the event loop."""
        self.on_event_loop(self._update_overlay)

    def _update_overlay(self) -> None:
        """The profiles at the overlaid instants of the text field (hours between the run's first and last)."""
        r = self.state.result
        if r is None:
            return
        times, bad = overlay_times(self.overlay_field.value, float(r.t[0]), float(r.t[-1]))
        self.overlay.data = overlay_data(r, times)
        self.overlay_note.object = html.escape(bad)


VIEWS.register(ViewSpec("profiles", ProfilesView, "profiles along the bed at a chosen time, and S(t, z)"))
