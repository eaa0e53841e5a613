"""The dashboard view: widgets and figures built once per session, then only updated.

Every control change validates the settings (:class:`app.state.DashboardState`)
and hands the work to this session's own worker thread; the stages come
back to the page one by one through ``doc.add_next_tick_callback`` (the
Bokeh document lock), so the page never freezes and a newer change makes
older work stop at its next stage.  Sliders report ``value_throttled``
(the value when a drag ends, or each key press).
"""

from __future__ import annotations

import collections
import html
import io
import math
import threading
import traceback
from concurrent.futures import ThreadPoolExecutor
from functools import partial

import numpy as np
import panel as pn
import param
from panel.io.document import hold
from panel.io.state import set_curdoc

from fbr_core.experiment.build import preset_of, state_count, steady_profile_of
from fbr_core.experiment.scenarios import SCENARIOS
from fbr_core.studies.compare import FD_SCHEMES, REFERENCE_N

from . import verdicts
from .plots import Plots, time_index
from .state import (
    CONTROLS,
    GROUPS,
    SPECS,
    DashboardState,
    available,
    compute_companions,
    compute_comparison,
    compute_main,
    compute_performance,
    compute_verdicts,
    model_field_keys,
    query_to_values,
)

__all__ = ["Dashboard", "create_app"]

_CSS = """
.fbr-message .alert { margin: 0; }
.fbr-table table { border-collapse: collapse; font-size: 13px; }
.fbr-table th, .fbr-table td { border-bottom: 1px solid #ddd; padding: 3px 8px; text-align: right; }
.fbr-table th:first-child, .fbr-table td:first-child { text-align: left; }
"""


#: the busy indicator appears only when the main run takes longer than this
_BUSY_AFTER_MS = 150

#: a first run on at most this many ODE states (fbr_core.experiment.build.state_count) is computed with the page,
#: a larger one after it has loaded (the paper's collocation runs have 10; 200 is N = 100 cells of the digester)
_SYNC_STATES = 200


class _FloatSlider(pn.widgets.FloatSlider):
    # process a key press at once instead of after Panel's 50 ms debounce (the work is already off the loop)
    _priority_changes = ["value", "value_throttled"]


class _IntSlider(pn.widgets.IntSlider):
    _priority_changes = ["value", "value_throttled"]


def _decimals(step: float) -> int:
    return max(0, -int(math.floor(math.log10(step)))) if step > 0 else 3


def _label(key: str) -> str:
    unit = SPECS[key].unit
    return f"{key} ({unit})" if unit else key


class Dashboard(pn.viewable.Viewer):
    """One session's dashboard: controls on the left, three views in tabs."""

    state = param.ClassSelector(class_=DashboardState)

    def __init__(self, query: dict | None = None, **params):
        scenario, overrides, others = query_to_values(query or {})
        state = DashboardState(scenario=scenario if scenario in SCENARIOS else None, overrides=overrides)
        if others.get("fd_scheme") in FD_SCHEMES:
            state.fd_scheme = others["fd_scheme"]
        super().__init__(state=state, **params)
        self._doc = pn.state.curdoc
        self._location = pn.state.location if self._doc is not None else None
        self._gen = 0
        self._applied = 0  # generation whose main run is on the page
        self._lock = threading.Lock()
        # one worker for the run the user waits for, one for the slower stages behind it
        self._executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="fbr-main")
        self._background = ThreadPoolExecutor(max_workers=1, thread_name_prefix="fbr-background")
        self._syncing = False
        self._t_view = None  # time (h) shown by the profiles view
        self.plots = Plots()
        self._build_widgets()
        self._build_views()
        self._layout = self._build_layout()
        self._queue = collections.deque()
        if self._live():
            # the first run is part of the page (no empty plots); the slower stages follow once it has loaded
            pn.state.on_session_destroyed(self._shutdown)
            s, fd = self.state.settings, self.state.fd_scheme
            if state_count(s) <= _SYNC_STATES:
                self._gen = 1
                main = compute_main(s)
                self._apply_main(1, main)
                self._update_url()
                pn.state.onload(lambda: self._executor.submit(self._work, 1, s, fd, main))
            else:  # a heavy first run: the page comes up at once and shows the progress
                self._busy(True, f"simulating {s.controller} loop, {s.method} ...")
                pn.state.onload(self.schedule)
        else:
            self.schedule()

    def _shutdown(self, session_context):
        self._gen += 1  # whatever still runs is stale from now on
        for ex in (self._executor, self._background):
            ex.shutdown(wait=False, cancel_futures=True)

    # ------------------------------------------------------------ widgets
    def _display_value(self, key, value):
        """Value a slider shows for an 'auto' (None) setting, computed by fbr_core."""
        if SPECS[key].kind == "choice":
            return value if value in SPECS[key].choices else SPECS[key].default
        if value is not None and not isinstance(value, str):
            return value
        if isinstance(value, str):  # an unparsable value from the URL: the message names it
            value = SPECS[key].default
            if value is not None:
                return value
        return self._auto_value(key)

    def _auto_value(self, key):
        """What an 'auto' setting stands for, from the settings' model preset."""
        s = self.state.settings
        if key == "kd_ctrl":  # the observer's death rate: the preset's, of the biomass on the controlled substrate
            return preset_of(s).outlet_death_rate
        if key == "S_star1" and s.S_star0 is not None:
            return s.S_star0
        if key in ("S_star0", "S_star1"):  # the outlet of the steady state at F0 and Sin0
            _, xi2 = steady_profile_of(s, [s.H])
            return float(xi2[0, -1])
        return CONTROLS[key][0]

    def _make_widget(self, key):
        spec = SPECS[key]
        value = self.state.values.get(key, spec.default)
        css = [f"fbr-{key}"]
        common = dict(name=_label(key), css_classes=css, sizing_mode="stretch_width")
        if spec.kind == "choice":
            w = pn.widgets.Select(options=list(spec.choices), value=value, description=spec.doc, **common)
            w.param.watch(partial(self._on_control, key), "value")
            return w
        start, end, step = CONTROLS[key]
        shown = self._display_value(key, value)
        start, end = min(start, shown), max(end, shown)
        if spec.kind == "int":
            w = _IntSlider(start=int(start), end=int(end), step=int(step), value=int(shown), **common)
        else:
            w = _FloatSlider(start=float(start), end=float(end), step=float(step), value=float(shown),
                                       format="0." + "0" * _decimals(step) if _decimals(step) else "0", **common)
        w.param.watch(partial(self._on_control, key), "value_throttled")
        return w

    def _build_cards(self):
        """One card per control group (:data:`app.state.GROUPS`): a select per choice, a slider per ``ui``."""
        self.controls, self.cards = {}, []
        for title, keys in GROUPS:
            ws = []
            for key in keys:
                if not available(key) or (SPECS[key].kind != "choice" and key not in CONTROLS):
                    continue
                self.controls[key] = self._make_widget(key)
                ws.append(self.controls[key])
            if ws:
                self.cards.append(pn.Card(*ws, title=title, collapsed=title in ("Model", "Plant"),
                                          sizing_mode="stretch_width"))
        self._preset_keys = model_field_keys()
        self._sync_visibility()

    def _sync_visibility(self):
        """Show a model preset's fields only while that preset is selected (a card with none shown hides)."""
        model = self.state.values.get("model", self.state.settings.model)
        for key, w in self.controls.items():
            w.visible = key not in self._preset_keys or model in self._preset_keys[key]
        for card in self.cards:
            card.visible = any(w.visible for w in card.objects)

    def _build_widgets(self):
        self._build_cards()
        self.preset = pn.widgets.Select(name="Scenario preset (sets every control)",
                                        options={f"{n}: {sc.figure}": n for n, sc in SCENARIOS.items()},
                                        value=self.state.scenario, css_classes=["fbr-scenario"],
                                        sizing_mode="stretch_width")
        self.preset.param.watch(self._on_preset, "value")
        self.fd_select = pn.widgets.Select(name="finite-difference scheme (comparison view)",
                                           options=list(FD_SCHEMES), value=self.state.fd_scheme,
                                           css_classes=["fbr-fd_scheme"], sizing_mode="stretch_width")
        self.fd_select.param.watch(self._on_fd, "value")
        self.download_csv = pn.widgets.FileDownload(callback=self._csv_file, filename="fbr_run.csv",
                                                    label="Download run (CSV)", button_type="primary",
                                                    css_classes=["fbr-download-csv"], sizing_mode="stretch_width")
        self.download_json = pn.widgets.FileDownload(callback=self._json_file, filename="fbr_settings.json",
                                                     label="Download settings (JSON)",
                                                     css_classes=["fbr-download-json"], sizing_mode="stretch_width")

    def _csv_file(self):
        self.download_csv.filename = f"fbr_{self.state.scenario}.csv"
        return io.StringIO(self.state.run_csv())

    def _json_file(self):
        self.download_json.filename = f"fbr_{self.state.scenario}_settings.json"
        return io.StringIO(self.state.settings_json() + "\n")

    # ------------------------------------------------------------ views
    def _build_views(self):
        P = self.plots
        self.message = pn.pane.Alert("", alert_type="danger", visible=False, css_classes=["fbr-message"],
                                     sizing_mode="stretch_width")
        self.warning = pn.pane.Alert("", alert_type="warning", visible=False, css_classes=["fbr-warning"],
                                     sizing_mode="stretch_width")
        self.spinner = pn.indicators.LoadingSpinner(value=False, size=22, name="", css_classes=["fbr-busy"])
        self.status = pn.pane.Str("", css_classes=["fbr-status"], sizing_mode="stretch_width")
        self.cl_verdicts = pn.pane.HTML("", css_classes=["fbr-verdicts-closed-loop"], sizing_mode="stretch_width")
        self.cl_table = pn.pane.HTML("", css_classes=["fbr-table", "fbr-performance"], sizing_mode="stretch_width")
        self.player = pn.widgets.Player(name="time index", start=0, end=1, value=0, interval=120,
                                        loop_policy="once", show_loop_controls=False, css_classes=["fbr-time"],
                                        width=420)
        self.player.param.watch(self._on_time, "value")
        self.cmp_table = pn.pane.HTML("", css_classes=["fbr-table", "fbr-comparison"], sizing_mode="stretch_width")
        self.cmp_verdicts = pn.pane.HTML("", css_classes=["fbr-verdicts-comparison"], sizing_mode="stretch_width")
        cl = P.closed_loop
        self.tab_closed = pn.Column(
            self.cl_verdicts,
            pn.pane.Bokeh(cl["S"], sizing_mode="stretch_width"),
            pn.Row(pn.pane.Bokeh(cl["F"], sizing_mode="stretch_width"),
                   pn.pane.Bokeh(cl["Sin"], sizing_mode="stretch_width"), sizing_mode="stretch_width"),
            self.cl_table,
            pn.Row(pn.pane.Bokeh(cl["rho"], sizing_mode="stretch_width"),
                   pn.pane.Bokeh(cl["Z"], sizing_mode="stretch_width"), sizing_mode="stretch_width"),
            sizing_mode="stretch_width", name="Closed loop")
        pr = P.profiles
        self.tab_profiles = pn.Column(
            self.player,
            pn.Row(pn.pane.Bokeh(pr["S"], sizing_mode="stretch_width"),
                   pn.pane.Bokeh(pr["X"], sizing_mode="stretch_width"), sizing_mode="stretch_width"),
            pn.pane.Bokeh(pr["heatmap"], sizing_mode="stretch_width"),
            sizing_mode="stretch_width", name="Profiles")
        cm = P.comparison
        self.tab_compare = pn.Column(
            pn.pane.Markdown(f"The open-loop experiment of the current settings (flow held at F0), by collocation "
                             f"(p, alpha, beta) and by finite differences (scheme below the presets, N points), "
                             f"both against the method of characteristics on {REFERENCE_N} cells."),
            self.cmp_table, pn.pane.Bokeh(cm["outlet"], sizing_mode="stretch_width"),
            pn.pane.Bokeh(cm["error"], sizing_mode="stretch_width"),
            pn.Row(pn.pane.Bokeh(cm["spectrum"], sizing_mode="stretch_width"), self.cmp_verdicts,
                   sizing_mode="stretch_width"),
            sizing_mode="stretch_width", name="Collocation vs finite differences")
        self.tabs = pn.Tabs(("Closed loop", self.tab_closed), ("Profiles", self.tab_profiles),
                            ("Collocation vs finite differences", self.tab_compare),
                            sizing_mode="stretch_width", css_classes=["fbr-tabs"])

    def _build_layout(self):
        sidebar = pn.Column(
            pn.pane.Markdown("### fbr: fixed-bed bioreactor\nDochain, Babary & Tali-Maamar (1992)"),
            self.preset, self.fd_select, pn.Row(self.download_csv, self.download_json, sizing_mode="stretch_width"),
            *self.cards, width=360, scroll=True, height_policy="max", css_classes=["fbr-sidebar"])
        main = pn.Column(pn.Row(self.spinner, self.status, sizing_mode="stretch_width"), self.message, self.warning,
                         self.tabs, sizing_mode="stretch_width")
        return pn.Row(sidebar, main, sizing_mode="stretch_both", stylesheets=[_CSS])

    def __panel__(self):
        return self._layout

    # ------------------------------------------------------------ events
    def _on_control(self, key, event):
        if self._syncing:
            return
        value = event.new
        if isinstance(value, float) and key in CONTROLS:
            value = round(value, _decimals(CONTROLS[key][2]) + 6)  # 2.0 + 0.1 steps give 2.1, not 2.1000000000000005
        s = self.state.set_values(**{key: value})
        if key == "method" and event.new in self.fd_select.options:
            self._set_quietly(self.fd_select, event.new)
        if key == "model":
            self._sync_visibility()
        if s is None:
            self._show_message()
            return
        self.schedule()

    def _on_preset(self, event):
        if self._syncing:
            return
        self.state.apply_scenario(event.new)
        self._sync_controls()
        self.schedule()

    def _on_fd(self, event):
        if self._syncing:
            return
        self.state.fd_scheme = event.new
        self.schedule()

    def _on_time(self, event):
        r = self.state.result
        if r is None:
            return
        k = int(np.clip(event.new, 0, r.t.size - 1))
        self._t_view = float(r.t[k])
        self.plots.update_profile(r, k)

    def _set_quietly(self, widget, value):
        self._syncing = True
        try:
            widget.value = value
        finally:
            self._syncing = False

    def _sync_controls(self):
        """Set every control from the state's values (after a preset or a URL)."""
        self._syncing = True
        try:
            for key, w in self.controls.items():
                v = self._display_value(key, self.state.values.get(key))
                if isinstance(w, pn.widgets.Select):
                    w.value = v
                    continue
                w.param.update(start=min(w.start, v), end=max(w.end, v))
                w.value = v
            self.fd_select.value = self.state.fd_scheme
            self.preset.value = self.state.scenario
        finally:
            self._syncing = False
        self._sync_visibility()

    # ------------------------------------------------------------ work
    def schedule(self):
        """Start the computation of the current settings (a newer call makes older work stop)."""
        with self._lock:
            self._gen += 1
            gen = self._gen
        s, fd = self.state.settings, self.state.fd_scheme
        self._update_url()
        text = f"simulating {s.controller} loop, {s.method} ..."
        if self._live():
            # a text change re-lays the page out in the browser (100-300 ms): only say "busy" when it is
            self._doc.add_timeout_callback(partial(self._busy_if_running, gen, text), _BUSY_AFTER_MS)
        else:
            self._busy(True, text)
        if not self._live():
            self._work(gen, s, fd)
        else:
            self._executor.submit(self._work, gen, s, fd)

    def _update_url(self):
        """The valid settings in the address bar (even when their run fails: the link shows the message)."""
        if self._location is not None:
            self._location.search = self.state.query()

    def _stale(self, gen) -> bool:
        return gen != self._gen

    def _live(self) -> bool:
        return self._doc is not None and self._doc.session_context is not None

    def _to_ui(self, fn, *args):
        """Run ``fn(*args)`` on the session's event loop, in the order the calls were made."""
        if not self._live():
            fn(*args)
            return
        self._queue.append((fn, args))
        self._doc.add_next_tick_callback(self._drain)

    def _drain(self):
        # Bokeh may run next-tick callbacks out of order; the queue keeps the stages in order
        with set_curdoc(self._doc), hold(self._doc):  # one message for all the changes of a stage
            while self._queue:
                fn, args = self._queue.popleft()
                fn(*args)

    def _work(self, gen, s, fd, main=None):
        """Stage 1 (on the main worker), then hand stages 2 and 3 to the background worker."""
        try:
            if self._stale(gen):
                return
            if main is None:
                main = compute_main(s)
                self._to_ui(self._apply_main, gen, main)
            if self._stale(gen):
                return
            # started from the event loop, after the main run's patch has gone out, so that it does not
            # compete with that patch for the interpreter
            self._to_ui(self._start_background, gen, s, fd, main.result)
        except Exception as exc:  # the session must keep working whatever happens in a stage
            self._crashed(gen, exc)

    def _start_background(self, gen, s, fd, main_result):
        if self._stale(gen):
            return
        if self._live():
            self._doc.add_timeout_callback(
                lambda: self._background.submit(self._work_rest, gen, s, fd, main_result), 30)
        else:
            self._work_rest(gen, s, fd, main_result)

    def _work_rest(self, gen, s, fd, main_result):
        """Stages 2 (skipped when the main run failed) and 3; a newer change stops them at a stage boundary."""
        try:
            if self._stale(gen):
                return
            if main_result is not None:
                self._stage_two(gen, s, main_result)
            else:  # the run was refused: the comparison view still gets this model's zero dynamics
                self._to_ui(self._apply_zero_dynamics, gen, compute_verdicts(s))
            if self._stale(gen):
                return
            self._to_ui(self._busy_for, gen, f"collocation vs {fd} vs reference (characteristics N={REFERENCE_N}) ...")
            cmp_ = compute_comparison(s, fd)
            self._to_ui(self._apply_comparison, gen, cmp_)
            self._to_ui(self._finish, gen)
        except Exception as exc:
            self._crashed(gen, exc)

    def _stage_two(self, gen, s, main_result):
        self._to_ui(self._busy_for, gen, "simulating the other controllers and the verdicts ...")
        companions = compute_companions(s)
        if self._stale(gen):
            return
        checks = compute_verdicts(s)
        perf = compute_performance(s, {s.controller: main_result, **companions})
        self._to_ui(self._apply_companions, gen, companions, checks, perf)

    def _crashed(self, gen, exc):
        traceback.print_exc()
        self._to_ui(self._internal_error, gen, f"Internal error ({type(exc).__name__}): {exc}")

    def _busy_if_running(self, gen, text):
        if not self._stale(gen) and self._applied != gen:
            self._busy(True, text)

    def _busy_for(self, gen, text):
        if not self._stale(gen):
            self._busy(True, text)

    def _busy(self, on, text=""):
        self.spinner.value = bool(on)
        self.status.object = text

    def _finish(self, gen):
        if not self._stale(gen):
            r = self.state.result
            took = f"; last run {r.info.get('wall_time', float('nan')):.3g} s ({r.label})" if r is not None else ""
            self._busy(False, "ready" + took)

    def _internal_error(self, gen, text):
        self.state.message = text
        self._show_message()
        self._finish(gen)

    def _show_message(self):
        msg = self.state.message
        self.message.object = html.escape(msg)
        self.message.visible = bool(msg)
        warn = " ".join(self.state.warnings) if not msg else ""
        self.warning.object = html.escape(warn)
        self.warning.visible = bool(warn)

    def _apply_main(self, gen, out):
        if self._stale(gen):
            return
        self._applied = gen
        ok = self.state.accept_main(out)
        self._show_message()
        if not ok:
            return
        r, s = self.state.result, self.state.result_settings
        P = self.plots
        P.update_outlet(r, s.controller, {})
        P.update_heatmap(r)
        k = time_index(r, self._t_view if self._t_view is not None else r.t[-1])
        self._syncing = True
        try:
            self.player.param.update(end=r.t.size - 1, step=max(1, round((r.t.size - 1) / 250)), value=k)
        finally:
            self._syncing = False
        self._t_view = float(r.t[k])
        P.update_profile(r, k)

    def _apply_companions(self, gen, companions, checks, perf):
        if self._stale(gen):
            return
        self.state.accept_companions(companions, checks, perf)
        self.cl_table.object = verdicts.performance_html(self.state.result_settings, perf)
        r, s = self.state.result, self.state.result_settings
        self.plots.update_outlet(r, s.controller, companions)
        self.plots.update_zero_dynamics(checks.get("zero_dynamics_eigenvalues"))
        self.cl_verdicts.object = verdicts.closed_loop_html(s, self.state.spectrum, checks, companions)
        self.cmp_verdicts.object = verdicts.zero_dynamics_html(checks)

    def _apply_zero_dynamics(self, gen, checks):
        if self._stale(gen):
            return
        self.plots.update_zero_dynamics(checks.get("zero_dynamics_eigenvalues"))
        self.cmp_verdicts.object = verdicts.zero_dynamics_html(checks)

    def _apply_comparison(self, gen, cmp_):
        if self._stale(gen):
            return
        self.state.accept_comparison(cmp_)
        if self.state.comparison_message:
            self.cmp_table.object = f"<p><b>Comparison not available:</b> {html.escape(cmp_)}</p>"
            return
        self.plots.update_comparison(cmp_)
        self.cmp_table.object = verdicts.comparison_html(cmp_)


def create_app() -> pn.viewable.Viewable:
    """Build one session's dashboard from the URL's query arguments (called by ``app/main.py``)."""
    args = dict(pn.state.session_args) if pn.state.curdoc is not None else {}
    return Dashboard(query=args)
