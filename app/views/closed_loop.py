"""The closed-loop view: the outlet S(t) of every design on its model and on the faithful plant, F(t), Sin(t),
the verdicts, the performance table and the adaptive law's estimates.

Source names the tests read: ``outlet`` (t, S_out, S_star, F, Sin, S_out_<c>, F_<c>, rho_hat, Z_hat, Z_true) and
``outlet_plant`` (the same columns, on the faithful plant).
"""

from __future__ import annotations

from functools import partial

import numpy as np
import panel as pn
from bokeh.models import ColumnDataSource, HoverTool

from app import verdicts
from app.plotting import display_order, empty_columns, legend_outside, new_figure, outlet_columns, outlet_data
from app.stages import plant_settings
from fbr_core.control.base import CONTROLLERS
from fbr_core.results import SimulationResult

from . import VIEWS
from .base import View, ViewSpec

__all__ = ["ClosedLoopView"]

#: colour of the adaptive law's estimates
ESTIMATE_COLOR = "#1f77b4"


def outlet_figure(title: str, source: ColumnDataSource, controllers, **kw):
    """S_out of every controller's column of ``source`` against the dashed setpoint S*."""
    f = new_figure(title, "t (h)", "S_out (g COD/l)", height=300, **kw)
    for c in controllers:
        spec = CONTROLLERS[c]
        f.line("t", f"S_out_{c}", source=source, color=spec.color, line_width=2, legend_label=spec.label)
    f.line("t", "S_star", source=source, color="black", line_dash="dashed", line_width=1.5, legend_label="S*")
    return f


class ClosedLoopView(View):
    """The first screen: the model's outlet at once, the rest of the view once the page has loaded."""

    title = "Closed loop"

    def __init__(self, **params):
        super().__init__(**params)
        #: the controllers registered when the figures were built: one line each, one pair of columns each
        self.controllers = display_order()
        self.outlet = ColumnDataSource(empty_columns(outlet_columns(self.controllers)), name="outlet")
        self.outlet_plant = ColumnDataSource(empty_columns(outlet_columns(self.controllers)), name="outlet_plant")
        self.verdicts = self.text("fbr-verdicts-closed-loop")
        self.plant_verdicts = self.text("fbr-verdicts-plant")
        self.table = self.text("fbr-table", "fbr-performance")
        self.figure = outlet_figure("Outlet substrate S(t) against the setpoint S*", self.outlet, self.controllers)
        self.figure.add_tools(HoverTool(tooltips=[("t", "@t{0.00} h"), ("S_out", "@S_out{0.0000}"),
                                                  ("S*", "@S_star{0.0000}")], mode="vline",
                                        renderers=[self.figure.renderers[0]]))
        legend_outside(self.figure)
        self.plant_figure = None
        self.plant_title = "The same designs on the faithful plant"
        # the first screen is the outlet on the model; the place of the plant's outlet is kept for it
        self.outlets = pn.Row(pn.pane.Bokeh(self.figure, sizing_mode="stretch_width"),
                              pn.Spacer(sizing_mode="stretch_width", height=self.figure.height),
                              sizing_mode="stretch_width")
        self.complete = False
        self.state.param.watch(self._on_run, ["result", "companions"], onlychanged=False)
        self.state.param.watch(self._on_plant, ["plant"], onlychanged=False)

    def build(self) -> list:
        objects = [self.verdicts, self.outlets]
        return objects + (self._rest() if not self.live else [])

    def missing(self) -> str:
        return "no run, see the message" if self.state.result is None else ""

    def page_loaded(self) -> None:
        """The rest of the view goes in once the first screen is drawn."""
        if not self.complete:
            self.box.extend(self._rest())

    def _rest(self) -> list:
        """The plant's outlet (in the place kept for it), the plant's verdicts, F(t) and Sin(t), the performance
        table and the adaptive law's estimates (a card whose figures are made when first opened, on a page)."""
        self.complete = True
        self.plant_figure = outlet_figure(self.plant_title, self.outlet_plant, self.controllers)
        legend_outside(self.plant_figure)  # its own ranges: a plant run arriving must not redraw the model's figures
        self.outlets[1] = pn.pane.Bokeh(self.plant_figure, sizing_mode="stretch_width")
        x_range = self.figure.x_range
        ff = new_figure("Flow rate F(t)", "t (h)", "F (m^3/h)", x_range=x_range, height=220)
        for c in self.controllers:
            spec = CONTROLLERS[c]
            ff.line("t", f"F_{c}", source=self.outlet, color=spec.color, line_width=2, legend_label=spec.label)
        legend_outside(ff)
        fin = new_figure("Inlet substrate Sin(t) (the disturbance)", "t (h)", "Sin (g COD/l)", x_range=x_range,
                         height=180)
        fin.line("t", "Sin", source=self.outlet, color="#2ca02c", line_width=2)
        estimates = pn.Card(title="The adaptive law's estimates: rho_hat(t), and Z_hat(t) against the true Z",
                            collapsed=self.live, sizing_mode="stretch_width", css_classes=["fbr-estimates"])
        if self.live:
            estimates.param.watch(partial(self._on_estimates, estimates), "collapsed")
        else:
            self._on_estimates(estimates)
        return [self.plant_verdicts,
                pn.Row(pn.pane.Bokeh(ff, sizing_mode="stretch_width"), pn.pane.Bokeh(fin, sizing_mode="stretch_width"),
                       sizing_mode="stretch_width"),
                self.table, estimates]

    def _on_estimates(self, card, event=None):
        if (event is not None and event.new) or card.objects:
            return
        x_range = self.figure.x_range
        frho = new_figure("Estimated rho(t) (adaptive)", "t (h)", "rho_hat (l/g/h)", x_range=x_range, height=220)
        frho.line("t", "rho_hat", source=self.outlet, color=ESTIMATE_COLOR, line_width=2)
        fz = new_figure("Observer: Z_hat(t) against the true Z = S_out + k1 X_out", "t (h)", "Z (g/l)",
                        x_range=x_range, height=220)
        fz.line("t", "Z_true", source=self.outlet, color="black", line_width=2, legend_label="Z (true)")
        fz.line("t", "Z_hat", source=self.outlet, color=ESTIMATE_COLOR, line_width=2, line_dash="dashed",
                legend_label="Z_hat")
        legend_outside(fz)
        card.objects = [pn.Row(pn.pane.Bokeh(frho, sizing_mode="stretch_width"),
                               pn.pane.Bokeh(fz, sizing_mode="stretch_width"), sizing_mode="stretch_width")]

    def _on_run(self, *events) -> None:
        """A new main run draws its outlet alone; the companions (with it or after it) redraw it with theirs, and
        bring the table and the verdicts."""
        st = self.state
        r, s = st.result, st.result_settings
        if r is None:
            return
        if "companions" not in {e.name for e in events}:
            self.outlet.data = outlet_data(r, s.controller, {}, self.controllers)
            return
        self.outlet.data = outlet_data(r, s.controller, st.companions, self.controllers)
        self.table.object = verdicts.performance_html(s, st.performance)
        self.verdicts.object = verdicts.closed_loop_html(s, st.spectrum, st.checks, st.companions)

    def _on_plant(self, event) -> None:
        """The plant's runs so far (and, once they are all in, their verdicts)."""
        plant = event.new
        if plant is None:
            return
        s = plant.settings
        self.plant_verdicts.object = verdicts.plant_html(plant_settings(s), plant.label, plant.checks, plant.runs)
        if plant.runs or plant.checks is not None:
            self.outlet_plant.data = self._plant_columns(plant.runs, s.controller)
        self.plant_title = f"The same designs on the faithful plant ({plant.label})"
        if self.plant_figure is not None:
            self.plant_figure.title.text = self.plant_title

    def _plant_columns(self, runs: dict, controller: str) -> dict:
        """The ``outlet_plant`` columns of the runs so far; ``S_out`` and ``F`` are those of ``controller`` (NaN while
        it has no run)."""
        results = {c: r for c, r in runs.items() if isinstance(r, SimulationResult)}
        if not results:
            return empty_columns(outlet_columns(self.controllers))
        if controller in results:
            return outlet_data(results[controller], controller, results, self.controllers)
        first = next(iter(results))
        data = outlet_data(results[first], first, results, self.controllers)
        data["S_out"], data["F"] = np.full(data["t"].size, np.nan), np.full(data["t"].size, np.nan)
        return data


VIEWS.register(ViewSpec("closed_loop", ClosedLoopView, "the outlet of every design on its model and on the plant"))
