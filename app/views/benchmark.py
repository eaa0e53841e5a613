"""The Benchmark view: the page's controller on the control benchmark fbr-bench-1, beside the open loop and the
reference PI, and its HTML report to download.

Source names the tests read: ``benchmark`` (the table: :func:`app.benchmark.table_columns`) and
``benchmark_ratios`` (one point per entry and ``scenario/plant`` that completed: ``x``, ``ratio``, ``entry``,
``color``).
"""

from __future__ import annotations

import html
import io
import math
import os
import tempfile

import numpy as np
import panel as pn
from bokeh.models import ColumnDataSource, DataTable, FactorRange, HoverTool, TableColumn
from bokeh.plotting import figure

from app.benchmark import RUN_SECONDS, BenchmarkRow, benchmark_todo, compute_row, kept, page_entry, table_columns
from app.messages import describe_failure, limit_text
from app.runtime.children import OverLimit
from app.runtime.job import Job
from fbr_core.benchmark import protocol as P
from fbr_core.benchmark.report import colors, write_html
from fbr_core.benchmark.run import cases, entries
from fbr_core.benchmark.scenarios import SCENARIOS
from fbr_core.control.base import CONTROLLERS
from fbr_core.errors import InputError, SimulationError

from . import VIEWS
from .base import Request, View, ViewSpec

__all__ = ["BenchmarkView", "empty_table", "ratio_columns", "COLUMNS"]

#: the table's ``scenario/plant`` columns, in the protocol's order
COLUMNS = list(dict.fromkeys(f"{c.scenario}/{c.plant}" for c in cases(entries([]))))


def empty_table() -> dict:
    """The ``benchmark`` table's columns, with no rows."""
    return {k: [] for k in ("entry", *COLUMNS, "overall", "vs_pi")}


def ratio_columns(row: BenchmarkRow) -> dict:
    """The ``benchmark_ratios`` source's columns: each completed run's IAE divided by the open loop's."""
    opened = {f"{r['scenario']}/{r['plant']}": r for r in row.results if r["entry"] == "open"}
    palette = colors(row.results)
    out: dict = {"x": [], "ratio": [], "entry": [], "color": []}
    for r in row.results:
        col = f"{r['scenario']}/{r['plant']}"
        o = opened.get(col)
        if r["entry"] == "open" or r["status"] != "ok" or o is None:
            continue
        out["x"].append(col)
        out["ratio"].append(float(r["iae"]) / float(o["iae"]))
        out["entry"].append(r["entry"])
        out["color"].append(palette[r["entry"]])
    out["ratio"] = np.asarray(out["ratio"], float)
    return out


def _value(v) -> str:
    """A key's value as the note gives it: a number to 4 significant digits, anything else as it is."""
    return f"{v:.4g}" if isinstance(v, (int, float)) and not isinstance(v, bool) else str(v)


def _about() -> str:
    scen = "".join(f"<li><b>{s.name}</b>: {html.escape(s.title)}</li>" for s in SCENARIOS)
    return (f"<p>The page's controller, with the values of its own keys, on the control benchmark {P.VERSION}: the "
            f"faithful plant (upwind2, N = 400) in plug flow and at Pe = {P.PECLET:g}, Ts = {P.TS:g} h, an outlet "
            f"analyser with {100 * P.NOISE_FRACTION:g} % noise and a {P.DELAY:g}-h delay, the pump within "
            f"[{P.FMIN:g}, {P.FMAX:g}] m3/h and {P.RATE:g} m3/h per h, a {P.WARMUP:g}-h warm-up, then each "
            f"scenario:</p><ul>{scen}</ul><p>The page's plant, sampling and disturbance do not enter: the protocol "
            "fixes them. Each number is the run's IAE of S_out - S* over its scoring window divided by the open "
            "loop's (1: no better than F = F0; below 1: better); overall: their geometric mean; vs best PI: overall "
            "divided by the best PI's. The same runs as <code>fbr benchmark</code>.</p>")


class BenchmarkView(View):
    """The benchmark row of the page's controller, computed (in a child) while the view is open and the controller
    or one of its keys changed."""

    title = "Benchmark"
    has_stage = True

    def __init__(self, **params):
        super().__init__(**params)
        self.note = self.text("fbr-benchmark-note")
        self.table_source = ColumnDataSource(empty_table(), name="benchmark")
        self.ratios = ColumnDataSource({"x": [], "ratio": np.zeros(0), "entry": [], "color": []},
                                       name="benchmark_ratios")
        self.row: BenchmarkRow | None = None  # the complete row on the page
        self.shown_kind = None  # "row", "part" or "note"
        self.download = pn.widgets.FileDownload(callback=self.report, filename="benchmark.html",
                                                label="Download this benchmark's HTML report", button_type="primary",
                                                css_classes=["fbr-benchmark-report"], width=320, disabled=True)

    def build(self) -> list:
        cols = [TableColumn(field="entry", title="entry", width=110)]
        cols += [TableColumn(field=c, title=c.replace("/", " / "), width=95) for c in COLUMNS]
        cols += [TableColumn(field="overall", title="overall", width=70),
                 TableColumn(field="vs_pi", title="vs best PI", width=80)]
        table = DataTable(source=self.table_source, columns=cols, height=130, width=1400, index_position=None,
                          sortable=False)
        f = figure(title=f"IAE / open loop's IAE per scenario and plant ({P.VERSION})", x_range=FactorRange(*COLUMNS),
                   y_axis_type="log", height=360, sizing_mode="stretch_width", tools="pan,wheel_zoom,reset,save")
        f.toolbar.logo = None
        dots = f.scatter("x", "ratio", source=self.ratios, color="color", size=11, legend_field="entry")
        f.add_tools(HoverTool(renderers=[dots], tooltips=[("entry", "@entry"), ("run", "@x"),
                                                          ("IAE ratio", "@ratio{0.000}")]))
        f.xaxis.major_label_orientation = math.pi / 4
        f.yaxis.axis_label = "IAE ratio to the open loop"
        f.legend.location = "top_left"
        about = self.text(text=_about())
        about.show(True)
        return [self.note, pn.pane.Bokeh(table), self.download, pn.pane.Bokeh(f), about]

    # ---- the stage
    def _same(self, s) -> bool:
        return self.row is not None and page_entry(s) == self.row.entry

    def stage_text(self, request: Request) -> str:
        s = request.settings
        entry = page_entry(s)
        if entry is None or self._same(s):
            return ""
        todo = [c for c in benchmark_todo(entry) if kept(c) is None]
        if not todo:
            return ""
        return f"benchmark {P.VERSION}: {len(todo)} runs of {entry.name} (about {RUN_SECONDS * len(todo):.0f} s) ..."

    def progress_text(self, done: int, total: int) -> str:
        return f"benchmark: {done} of {total} runs ..."

    def compute(self, request: Request, job: Job):
        """``("same",)`` when the controller and its keys are those of the row on the page, a
        :class:`~app.benchmark.BenchmarkRow`, or ``("note", text)``; the parts go to ``job.deliver``."""
        s = request.settings
        if self._same(s):
            return ("same",)
        try:
            outcome = compute_row(s, job, deliver=job.deliver)
        except OverLimit as exc:  # the controller's keys drive the cost: they are what to change
            return ("note", "No benchmark row: " + limit_text(exc.what, exc.limit, CONTROLLERS[s.controller].keys))
        except (InputError, SimulationError) as exc:
            return ("note", f"No benchmark row: {describe_failure(exc)}")
        return ("note", outcome) if isinstance(outcome, str) else outcome

    def show(self, outcome) -> None:
        if isinstance(outcome, BenchmarkRow):
            self.table_source.data = table_columns(outcome)
            self.ratios.data = ratio_columns(outcome)
            if outcome.complete:
                self.shown_kind, self.row = "row", outcome
                self.download.disabled = False
                self.note.object = self._row_note(outcome)
            else:
                self.shown_kind = "part"
                self.note.object = f"<p>{P.VERSION}: the runs so far; the rest are computing ...</p>"
        elif outcome[0] == "note":
            self.shown_kind, self.row = "note", None
            self.download.disabled = True
            self.table_source.data = empty_table()
            self.ratios.data = {"x": [], "ratio": np.zeros(0), "entry": [], "color": []}
            self.note.object = f"<p>{html.escape(outcome[1])}</p>"

    @staticmethod
    def _row_note(row: BenchmarkRow) -> str:
        params = ", ".join(f"{k} = {_value(v)}" for k, v in row.entry.params) or "no keys"
        mine = row.row(row.entry.name)
        failed = [r for r in row.results if r["entry"] == row.entry.name and r["status"] != "ok"]
        lines = [f"<p><b>{html.escape(row.entry.name)}</b> ({html.escape(params)}) on {P.VERSION}: overall "
                 + ("failed" if not math.isfinite(mine["overall"]) else f"{mine['overall']:.3g}")
                 + ("" if mine["vs_pi"] is None else f", {mine['vs_pi']:.3g} x the best PI's")
                 + (f"; {len(row.results)} runs, those not kept before in {row.seconds:.1f} s" if row.seconds else
                    f"; {len(row.results)} runs, kept from before")
                 + ".</p>"]
        if failed:
            items = "".join(f"<li>{html.escape(r['scenario'])} / {html.escape(r['plant'])}: "
                            f"{html.escape(r['message'][:300])}</li>" for r in failed)
            lines.append(f"<p>{len(failed)} of its runs failed (a failed run scores as infinitely bad):</p>"
                         f"<ul>{items}</ul>")
        return "".join(lines)

    def missing(self) -> str:
        if self.shown_kind == "row":
            return ""
        if self.shown_kind == "note":
            return "no benchmark row, see its note"
        return "no benchmark row yet"

    def report(self):
        """The self-contained HTML report of the row on the page (the download's callback)."""
        if self.row is None:
            return io.StringIO("")
        fd, path = tempfile.mkstemp(suffix=".html")
        os.close(fd)
        try:
            write_html(self.row.results, path, colors(self.row.results))
            with open(path, encoding="utf-8") as fh:
                return io.StringIO(fh.read())
        finally:
            os.unlink(path)


VIEWS.register(ViewSpec("benchmark", BenchmarkView, "the page's controller on the control benchmark fbr-bench-1"))
