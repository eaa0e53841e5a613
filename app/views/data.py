"""The data view: a plant log uploaded, drawn against the model and the plant, and the model's parameters fitted to it.

The log is read through a column map (guessed from its headers, editable) and a time unit; a bad file or map is
one line of red text and changes nothing else.  The model (the settings' own discretisation) and the faithful plant
are run on the log's inputs whenever the log or the settings change, and the fit
(:func:`fbr_core.data.fit.fit`, on :func:`~fbr_core.data.fit.fit_settings`) runs when asked; both in the view's
own threads, their outcomes put on the page from the session's event loop.  "Use these values" takes the estimates
into the settings (and so into the controls, the address bar and the downloads).

Source names: see :mod:`app.views.data_plots`.
"""

from __future__ import annotations

import html

import panel as pn

from app.messages import describe_failure
from app.runtime.workers import Generations, Workers
from app.stages import RUN_FAILURES, plant_settings
from fbr_core.cancel import CancelToken, cancellable
from fbr_core.data.driven import run_on_log
from fbr_core.data.log import MAX_LOG_BYTES, TIME_UNITS, guess_columns, log_headers, parse_columns, read_log_bytes
from fbr_core.errors import Cancelled, InputError
from fbr_core.experiment.build import plant_as_model

from . import VIEWS
from .base import View, ViewSpec
from .data_fit import FitPanel
from .data_plots import LogFigure

__all__ = ["DataView"]


def _red(text: str) -> str:
    """``text``, escaped, as the view's red line (empty text: nothing)."""
    return f'<div style="color:#a61b29">{html.escape(text)}</div>' if text else ""


def _decode(raw: bytes) -> str:
    """The file's text for its headers (a file that is not UTF-8 is refused later, by the reader, with its line)."""
    return raw.decode("utf-8", errors="replace")


class DataView(View):
    """A plant log against the model and the plant, and a fit of the model's keys to it."""

    title = "Data"

    def __init__(self, **params):
        super().__init__(**params)
        self.log = None  # the PlantLog shown
        self.raw: bytes | None = None  # the file it was read from
        self.filename = "log"
        self.curves = Generations()
        self.workers = Workers()
        self.visible_now = not self.live
        self.stale = False  # the curves wait for the tab to show
        self._filling = False
        self._curve_step = (0, 0)  # the newest (generation, step) of the curves shown
        self._widgets()
        self.figure = LogFigure()
        self.fitting = FitPanel(self)
        self.state.param.watch(self._on_settings, ["settings"])
        if self.live:
            pn.state.on_session_destroyed(self._close)

    def _widgets(self) -> None:
        """The upload, the map, the fit's controls and the view's texts."""
        self.file = pn.widgets.FileInput(accept=".csv,.txt", multiple=False, css_classes=["fbr-data-file"])
        self.time_unit = pn.widgets.Select(label="time unit", options=list(TIME_UNITS), value="h", width=110,
                                           css_classes=["fbr-data-time-unit"])
        self.columns = pn.widgets.TextInput(label="columns (name=header, ...: t, F, Sin, S_out, S@z)",
                                            placeholder="t=time,F=flow,Sin=inlet,S_out=outlet",
                                            sizing_mode="stretch_width", css_classes=["fbr-data-columns"])
        self.reread = pn.widgets.Button(label="Read again", width=110, css_classes=["fbr-data-reread"])
        self.message = self.text("fbr-data-message")
        self.note = self.text("fbr-data-note")
        self.file.param.watch(self._on_file, "value")
        self.time_unit.param.watch(self._on_map, "value")
        self.columns.param.watch(self._on_map, "value")
        self.reread.on_click(self._on_map)

    def build(self) -> list:
        limit = f"CSV, at most {MAX_LOG_BYTES // 1_000_000} MB"
        about = self.text(text=f"<p>Upload a plant log ({limit}, one header row): its time, flow F (m^3/h), inlet "
                               "Sin (g COD/l) and measured substrate at the outlet (S_out) or at probe depths "
                               "(S@z, z in m), in g COD/l. The model and the faithful plant are run on the log's F "
                               "and Sin from their steady state at its first row.</p>")
        about.show(self.visible_now)
        size = self.text("fbr-data-limit", text=html.escape(limit))
        size.show(self.visible_now)
        return [about, pn.Row(self.file, size, self.time_unit, sizing_mode="stretch_width"),
                pn.Row(self.columns, self.reread, sizing_mode="stretch_width"), self.message, self.note,
                pn.pane.Bokeh(self.figure.figure, sizing_mode="stretch_width"), *self.fitting.panes()]

    def shown(self, on: bool) -> None:
        """The tab was shown or hidden: curves that waited for it are computed."""
        super().shown(on)
        self.visible_now = on
        if on and self.stale:
            self._start_curves()

    # ---- the log
    def _on_file(self, event) -> None:
        if event.new is None:
            return
        self.load(event.new, self.file.filename or "log")

    def load(self, raw: bytes, filename: str = "log") -> bool:
        """Take a file's bytes: the column map guessed from its headers, then the log read (see :meth:`read`).

        A file whose headers give a map is kept with that map even when it cannot be read through it, so that the
        map can be corrected and the file read again; the log on the page changes only once one is read.
        """
        try:
            if len(raw) > MAX_LOG_BYTES:
                raise InputError("file", filename, f"a file of at most {MAX_LOG_BYTES / 1e6:g} MB (this one has "
                                                   f"{len(raw) / 1e6:.3g} MB)")
            guessed = guess_columns(log_headers(_decode(raw))).to_text()
        except InputError as exc:
            return self.refuse(f"The log was not read: {exc}.")
        self.raw, self.filename = raw, filename
        self._filling = True
        try:
            self.columns.value = guessed
        finally:
            self._filling = False
        return self.read()

    def _on_map(self, *events) -> None:
        if not self._filling and self.raw is not None:
            self.read()

    def read(self) -> bool:
        """Read the file through the column map and the time unit shown; returns whether the log was taken (a bad
        file or map leaves the log, the figure and the settings as they were, and says why)."""
        try:
            log = read_log_bytes(self.raw, parse_columns(self.columns.value), self.time_unit.value,
                                 source=self.filename)
        except InputError as exc:
            return self.refuse(f"The log was not read: {exc}.")
        self.message.object = ""
        self.log = log
        self.fitting.new_log(log)
        self.figure.show_log(log)
        self._start_curves()
        return True

    def refuse(self, text: str) -> bool:
        """Say in the view's red line why an input was not taken (empty text: clear it); returns False."""
        self.message.object = _red(text)
        return False

    # ---- the model and the plant on the log
    def _on_settings(self, event) -> None:
        self.fitting.settings_changed(event.new)
        if self.log is not None:
            self._start_curves()

    def _start_curves(self) -> None:
        """Run the model and the plant on the log for the state's settings (a newer call withdraws an older one)."""
        if not self.visible_now:
            self.stale = True
            return
        self.stale = False
        gen, token = self.curves.start()
        self.note.object = html.escape("running the model and the plant on the log ...")
        self.background("curves", self._curves, gen, token, self.state.settings, self.log)

    def _curves(self, gen: int, token: CancelToken, s, log) -> None:
        """Off the event loop: the model's run, shown, then the plant's."""
        try:
            with cancellable(token):
                model = self._run(s, log)
                self._on_loop((gen, 1), self._show_curves, model, None, True)
                plant = self._run(plant_as_model(plant_settings(s)), log)
                self._on_loop((gen, 2), self._show_curves, model, plant, False)
        except Cancelled:
            return

    @staticmethod
    def _run(s, log):
        """``run_on_log(s, log)``, or the message saying why it cannot run."""
        try:
            return run_on_log(s, log)
        except RUN_FAILURES as exc:
            return describe_failure(exc)

    def _show_curves(self, model, plant, coming: bool) -> None:
        self.figure.show_runs(*(r if not isinstance(r, str) else None for r in (model, plant)))
        parts = []
        for who, r in (("model", model), ("plant", plant)):
            if isinstance(r, str):
                parts.append(f"{who}: not run on this log. {r}")
            elif r is not None:
                parts.append(f"{who}: {r.result.label}")
        parts.append("the plant is running ..." if coming else "")
        self.note.object = html.escape("; ".join(p for p in parts if p))

    # ---- threads and the event loop
    def background(self, which: str, fn, *args) -> None:
        """``fn(*args)`` on the view's worker ``which`` on a served page; at once in the caller elsewhere."""
        if self.live:
            self.workers.submit(which, fn, *args)
        else:
            fn(*args)

    def _on_loop(self, step: tuple, fn, *args) -> None:
        """``fn(*args)`` on the event loop, unless ``step`` (generation of the curves, step in it) was overtaken by
        then: a newer generation, or a later step of it shown already."""
        def call():
            if not self.curves.stale(step[0]) and step > self._curve_step:
                self._curve_step = step
                fn(*args)
        self.on_event_loop(call)

    def _close(self, session_context) -> None:
        """The session is gone: its curves and its fit are withdrawn, its threads stopped."""
        self.curves.withdraw("the session closed")
        self.fitting.cancel("the session closed")
        self.workers.stop()


VIEWS.register(ViewSpec("data", DataView, "a plant log against the model and the plant, and a fit to it"))
