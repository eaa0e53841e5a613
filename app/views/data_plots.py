"""The figures and the table of the data view: a plant log against the model and the plant, and a fit's result.

Source names the tests read: ``data_points`` (t, S, name, color: every measured value of the log), ``data_model``
and ``data_plant`` (t, S_out: the outlet of the model and of the plant driven by the log's inputs),
``data_model_probes`` and ``data_plant_probes`` (xs, ys, model_name or plant_name, color: the same runs at each probe's depth) and
``data_correlation`` (x, y, value, text: the fit's correlation matrix, one cell per pair of keys).
"""

from __future__ import annotations

import html

import numpy as np
from bokeh.models import ColumnDataSource, FactorRange
from bokeh.palettes import RdBu11
from bokeh.plotting import figure
from bokeh.transform import linear_cmap

from app.plotting import legend_outside, new_figure

__all__ = ["CorrelationFigure", "LogFigure", "correlation_data", "fit_table_html", "points_data", "probe_data", "run_data"]

#: colours of the measured columns, in the log's order (the outlet first)
POINT_COLORS = ("#d62728", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#bcbd22")
MODEL_COLOR, PLANT_COLOR = "#1f77b4", "#ff7f0e"


def points_data(log) -> dict:
    """Columns of ``data_points``: every measured value of ``log`` (t in h, S in g COD/l), its column's name and
    colour; empty without a log."""
    cols = {"t": [], "S": [], "name": [], "color": []}
    if log is None:
        return {k: np.zeros(0) if k in ("t", "S") else [] for k in cols}
    for i, (name, (times, values)) in enumerate(log.measured.items()):
        label = f"measured {name}"
        cols["t"].extend(np.asarray(times, float))
        cols["S"].extend(np.asarray(values, float))
        cols["name"].extend([label] * len(times))
        cols["color"].extend([POINT_COLORS[i % len(POINT_COLORS)]] * len(times))
    return {"t": np.asarray(cols["t"], float), "S": np.asarray(cols["S"], float), "name": cols["name"],
            "color": cols["color"]}


def run_data(run) -> dict:
    """Columns of ``data_model`` or ``data_plant``: the outlet of a :class:`~fbr_core.data.driven.LogRun` (t in h,
    S_out in g COD/l); empty for None."""
    if run is None:
        return {"t": np.zeros(0), "S_out": np.zeros(0)}
    return {"t": np.asarray(run.result.t, float), "S_out": np.asarray(run.result.S_out, float)}


def probe_data(run, who: str) -> dict:
    """Columns of ``data_model_probes`` or ``data_plant_probes``: the run at each probe of the log (one line per
    ``S@z``, in its points' colour), ``who`` ("model", "plant") naming it; empty for None."""
    label = f"{who}_name"  # a legend field of its own: one shared by two sources would merge their legend items
    cols = {"xs": [], "ys": [], label: [], "color": []}
    if run is None:
        return cols
    for i, (name, values) in enumerate(run.series.items()):
        if name == "S_out":
            continue
        cols["xs"].append(np.asarray(run.result.t, float))
        cols["ys"].append(np.asarray(values, float))
        cols[label].append(f"{who} {name}")
        cols["color"].append(POINT_COLORS[i % len(POINT_COLORS)])
    return cols


def correlation_data(keys, matrix) -> dict:
    """Columns of ``data_correlation``: one cell per pair of ``keys``, its correlation, the value as text (two
    decimals; "n/a" where it is not finite) and the text's colour (white on the dark cells)."""
    cols = {"x": [], "y": [], "value": [], "text": [], "ink": []}
    m = np.asarray(matrix, float).reshape(len(keys), len(keys)) if len(keys) else np.zeros((0, 0))
    for i, ky in enumerate(keys):
        for j, kx in enumerate(keys):
            v = float(m[i, j])
            cols["x"].append(kx)
            cols["y"].append(ky)
            cols["value"].append(v if np.isfinite(v) else 0.0)
            cols["text"].append(f"{v:.2f}" if np.isfinite(v) else "n/a")
            cols["ink"].append("white" if np.isfinite(v) and abs(v) > 0.6 else "black")
    cols["value"] = np.asarray(cols["value"], float)
    return cols


def _number(v: float) -> str:
    return html.escape(f"{v:.4g}")


def fit_table_html(result) -> str:
    """The fit's result as an HTML table: key, estimate, 95 % interval, identifiable (yes/no), in the keys' units."""
    rows = []
    for k in result.keys:
        lo, hi = result.ci95[k]
        ident = "yes" if result.identifiable[k] else "no"
        rows.append(f"<tr><td>{html.escape(k)}</td><td>{_number(result.estimates[k])}</td>"
                    f"<td>[{_number(lo)}, {_number(hi)}]</td><td>{ident}</td></tr>")
    head = "<tr><th>key</th><th>estimate</th><th>95 % interval</th><th>identifiable</th></tr>"
    return f"<table>{head}{''.join(rows)}</table>"


class LogFigure:
    """The log's measured points, and the outlet of the model and of the plant driven by its inputs.

    Attributes
    ----------
    figure : bokeh.plotting.figure
        t (h) against substrate (g COD/l), with a legend.
    points, model, plant : ColumnDataSource
        ``data_points``, ``data_model`` and ``data_plant``.
    """

    def __init__(self):
        self.points = ColumnDataSource(points_data(None), name="data_points")
        self.model = ColumnDataSource(run_data(None), name="data_model")
        self.plant = ColumnDataSource(run_data(None), name="data_plant")
        self.model_probes = ColumnDataSource(probe_data(None, "model"), name="data_model_probes")
        self.plant_probes = ColumnDataSource(probe_data(None, "plant"), name="data_plant_probes")
        f = new_figure("The plant log against the model and the plant (driven by the log's F and Sin)", "t (h)",
                       "S (g COD/l)", height=340)
        f.line("t", "S_out", source=self.model, color=MODEL_COLOR, line_width=2, legend_label="model outlet")
        f.line("t", "S_out", source=self.plant, color=PLANT_COLOR, line_width=2, line_dash="dashed",
               legend_label="plant outlet")
        f.multi_line("xs", "ys", source=self.model_probes, color="color", line_width=2, legend_field="model_name")
        f.multi_line("xs", "ys", source=self.plant_probes, color="color", line_width=2, line_dash="dashed",
                     legend_field="plant_name")
        f.scatter("t", "S", source=self.points, color="color", size=5, alpha=0.8, legend_field="name")
        legend_outside(f)
        self.figure = f

    def show_log(self, log) -> None:
        """The measured points of ``log`` (None: none)."""
        self.points.data = points_data(log)

    def show_runs(self, model=None, plant=None) -> None:
        """The outlets of the model's and the plant's runs (None: that curve is emptied)."""
        self.model.data = run_data(model)
        self.plant.data = run_data(plant)
        self.model_probes.data = probe_data(model, "model")
        self.plant_probes.data = probe_data(plant, "plant")


class CorrelationFigure:
    """The fit's correlation matrix as a heat map, each cell's value written in it.

    Attributes
    ----------
    figure : bokeh.plotting.figure
        Square cells on the fitted keys, blue for +1, red for -1.
    source : ColumnDataSource
        ``data_correlation``.
    """

    SIZE = 280

    def __init__(self):
        self.source = ColumnDataSource(correlation_data((), ()), name="data_correlation")
        f = figure(title="Correlation of the estimates", x_range=FactorRange(), y_range=FactorRange(),
                   width=self.SIZE, height=self.SIZE, tools="save", toolbar_location=None)
        f.rect("x", "y", width=1, height=1, source=self.source, line_color="white",
               fill_color=linear_cmap("value", RdBu11[::-1], -1.0, 1.0))
        f.text("x", "y", text="text", source=self.source, text_align="center", text_baseline="middle",
               text_font_size="13px", text_color="ink")
        f.grid.visible = False
        self.figure = f

    def show(self, keys, matrix) -> None:
        """The correlation ``matrix`` (p x p) of ``keys``."""
        keys = list(keys)
        self.figure.x_range.factors = keys
        self.figure.y_range.factors = keys[::-1]
        self.source.data = correlation_data(keys, matrix)
