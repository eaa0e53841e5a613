"""The fit of the data view: the keys to fit, Fit and Cancel, the progress, the result, "Use these values".

The fit (:func:`fbr_core.data.fit.fit` on :func:`~fbr_core.data.fit.fit_settings` of the session's settings)
runs on its own worker thread; its progress and outcome reach the page on the session's event loop, and a newer
fit, a new log, Cancel or the session's end withdraw it.
"""

from __future__ import annotations

import html
import time
from typing import Callable

import panel as pn

from app.fields import rounded
from app.messages import describe_failure
from app.stages import RUN_FAILURES
from app.views.data_plots import CorrelationFigure, fit_table_html
from fbr_core.cancel import CancelToken, cancellable
from fbr_core.data.fit import default_fit_keys, fit, fit_keys, fit_settings
from fbr_core.errors import Cancelled, InputError

__all__ = ["FitPanel", "PROGRESS_EVERY"]

#: at most one progress line per this many seconds goes to the page
PROGRESS_EVERY = 0.25


class FitPanel:
    """The fit's controls and result for one data view.

    Parameters
    ----------
    view : app.views.data.DataView
        The view it belongs to: its state, its log, its texts, its workers and its event loop.
    """

    def __init__(self, view):
        self.view = view
        self.result = None  # the last FitResult
        self.token: CancelToken | None = None
        s = view.state.settings
        self.keys = pn.widgets.CheckBoxGroup(options=list(fit_keys(s)), value=list(default_fit_keys(s)),
                                             inline=True, css_classes=["fbr-data-keys"])
        self.fit_button = pn.widgets.Button(label="Fit", color="primary", width=90, disabled=True,
                                            css_classes=["fbr-data-fit"])
        self.cancel_button = pn.widgets.Button(label="Cancel", width=90, disabled=True, css_classes=["fbr-data-cancel"])
        self.use_button = pn.widgets.Button(label="Use these values", width=150, disabled=True,
                                            css_classes=["fbr-data-use"])
        self.progress = view.text("fbr-data-progress")
        self.table = view.text("fbr-table", "fbr-data-table")
        self.line = view.text("fbr-data-fit-line")
        self.correlation = CorrelationFigure()
        self.fit_button.on_click(self.start)
        self.cancel_button.on_click(lambda event: self.cancel("cancelled by the user"))
        self.use_button.on_click(self.use)

    def panes(self) -> list:
        """The fit's part of the tab."""
        return [pn.pane.HTML("<b>Keys to fit</b>", margin=(5, 10, 0, 10)), self.keys,
                pn.Row(self.fit_button, self.cancel_button, self.use_button, self.progress,
                       sizing_mode="stretch_width"),
                pn.Row(pn.Column(self.table, self.line, sizing_mode="stretch_width"),
                       pn.Column(pn.pane.Bokeh(self.correlation.figure), css_classes=["fbr-data-correlation"]),
                       sizing_mode="stretch_width")]

    def settings_changed(self, s) -> None:
        """The model may have changed: the keys offered are its own (the ticked ones kept where it has them)."""
        keys = list(fit_keys(s))
        if keys != list(self.keys.options):
            self.keys.param.update(options=keys, value=[k for k in self.keys.value if k in keys]
                                   or list(default_fit_keys(s)))

    def new_log(self, log) -> None:
        """A new log: any fit withdrawn, the result emptied, Fit enabled."""
        self.cancel("a new log")
        self.result = None
        self.show(None)
        self.fit_button.disabled = log is None

    def start(self, event=None) -> None:
        """Fit the ticked keys to the view's log, on the fit's worker."""
        view = self.view
        if view.log is None:
            view.refuse("Upload a log first.")
            return
        keys = [k for k in self.keys.options if k in self.keys.value]
        if not keys:
            view.refuse("Tick at least one key to fit.")
            return
        try:
            start = fit_settings(view.state.settings)
        except InputError as exc:
            view.refuse(describe_failure(exc))
            return
        view.refuse("")
        self.cancel("a new fit")
        token = self.token = CancelToken()
        self.fit_button.disabled, self.cancel_button.disabled = True, False
        self.progress.object = html.escape("fit: starting ...")
        view.background("fit", self._run, token, start, view.log, keys)

    def _run(self, token: CancelToken, start, log, keys) -> None:
        """Off the event loop: the fit, its progress and its outcome (a result, or the message why there is none)."""
        began, last = time.perf_counter(), [0.0]

        def progress(runs: int) -> None:
            now = time.perf_counter()
            if now - last[0] >= PROGRESS_EVERY:
                last[0] = now
                self._on_loop(token, self._progress, f"fit: {runs} model runs, {now - began:.0f} s")

        try:
            with cancellable(token):
                outcome = fit(start, log, keys, progress=progress)
        except Cancelled:
            outcome = f"fit cancelled ({token.reason})"
        except RUN_FAILURES as exc:
            outcome = f"The fit failed: {describe_failure(exc)}"
        self._on_loop(token, self._done, outcome)

    def _on_loop(self, token: CancelToken, fn: Callable, *args) -> None:
        """``fn(*args)`` on the event loop, unless a newer fit started by then."""
        self.view.on_event_loop(lambda: fn(*args) if self.token is token else None)

    def _progress(self, text: str) -> None:
        self.progress.object = html.escape(text)

    def _done(self, outcome) -> None:
        self.token = None
        self.fit_button.disabled, self.cancel_button.disabled = self.view.log is None, True
        if isinstance(outcome, str):
            self.progress.object = html.escape(outcome)
            return
        self.result = outcome
        self.progress.object = html.escape(f"fit: {outcome.runs} model runs, {outcome.seconds:.0f} s")
        self.show(outcome)

    def show(self, result) -> None:
        """The fit's table, its line and its correlation map (None: all emptied)."""
        self.use_button.disabled = result is None
        if result is None:
            self.table.object = self.line.object = ""
            self.correlation.show((), ())
            return
        self.table.object = fit_table_html(result)
        line = f"Fitted on {result.label}: {result.runs} model runs, {result.seconds:.1f} s."
        if result.correlated:
            line += " Strongly correlated: " + ", ".join(f"{a} and {b}" for a, b in result.correlated) + "."
        if result.message:
            line += f" {result.message}"
        self.line.object = html.escape(line)
        self.correlation.show(result.keys, result.correlation)

    def cancel(self, reason: str) -> None:
        """Withdraw the running fit, if any."""
        if self.token is not None:
            self.token.cancel(reason)

    def use(self, event=None) -> None:
        """The estimates into the settings (the controls, the address bar and the downloads follow the state)."""
        if self.result is None:
            return
        values = {k: rounded(k, v) for k, v in self.result.estimates.items()}
        if self.view.state.set_values(**values) is None:
            self.view.refuse(self.view.state.message)
