"""The dashboard view: widgets and figures built once per session, then only updated.

Every control change validates the settings (:class:`app.state.DashboardState`)
and hands the work to this session's own worker threads (daemons: a
stopping server never waits for them); the stages come back to the page
one by one through ``doc.add_next_tick_callback`` (the Bokeh document
lock), so the page never freezes.  Each change runs under its own
:class:`~fbr_core.cancel.CancelToken`: a newer change, a closed page or a
destroyed session cancels the older work (a child process computing it is
killed at once, fbr_core's checkpoints stop the work in a thread), and a
cancelled stage is never shown.  A slider runs each value it passes while
dragged when the settings' run is quick (``value``), else the value where
the drag ends (``value_throttled``).

User text (values from the URL or the widgets, echoed in messages) is
shown as text: every message goes through ``html.escape`` into an HTML
pane, never into Markdown.
"""

from __future__ import annotations

import atexit
import collections
import html
import io
import math
import queue
import threading
import time
import traceback
import weakref
from dataclasses import replace
from functools import partial

import panel as pn
import param
from panel.io.document import hold
from panel.io.location import Location
from panel.io.state import set_curdoc
from tornado import httputil

from fbr_core.cancel import CancelToken, cancel_all, checkpoint
from fbr_core.errors import Cancelled, InputError, SimulationError
from fbr_core.experiment.build import preset_of, state_count, steady_profile_of
from fbr_core.experiment.scenarios import SCENARIOS
from fbr_core.experiment.settings import FIELDS
from fbr_core.results import SimulationResult
from fbr_core.studies.compare import FD_SCHEMES, REFERENCE_N

from . import state as app_state
from . import verdicts
from .plots import Plots, time_index
from .state import (
    CONTROLS,
    GROUPS,
    PLANT_VIEW,
    SPECS,
    THREAD_SECONDS,
    DashboardState,
    available,
    background,
    compute_companions,
    compute_comparison,
    compute_main,
    compute_performance,
    compute_plant,
    compute_verdicts,
    computed,
    controllers,
    describe_failure,
    model_field_keys,
    peclet_note,
    plant_label,
    plant_settings,
    plant_verdicts,
    progress_to,
    query_to_values,
    report_progress,
    run_seconds,
    working,
)

__all__ = ["Dashboard", "configure_server", "create_app"]

_CSS = """
table { border-collapse: collapse; font-size: 13px; }
:host(.fbr-table) th, :host(.fbr-table) td { border-bottom: 1px solid #ddd; padding: 3px 8px; text-align: right; }
:host(.fbr-table) th:first-child, :host(.fbr-table) td:first-child { text-align: left; }
"""

#: the message boxes (an HTML pane of escaped text, styled as Panel's Alert)
_ALERT_CSS = """
.fbr-alert { padding: 10px 14px; border-radius: 4px; border: 1px solid; font-size: 14px; overflow-wrap: anywhere; }
.fbr-alert-danger { color: #58151c; background: #f8d7da; border-color: #f1aeb5; }
.fbr-alert-warning { color: #664d03; background: #fff3cd; border-color: #ffe69c; }
.fbr-alert-info { color: #055160; background: #cff4fc; border-color: #9eeaf9; }
"""


#: the Péclet number under the dispersion sliders
_PE_CSS = ":host { font-size: 12px; color: #555; margin-top: -6px; }"


#: the status line and its busy mark (a CSS animation: no model changes while it spins)
_STATUS_CSS = """
.fbr-status-line { font-size: 14px; line-height: 22px; white-space: nowrap; overflow: hidden; text-overflow: ellipsis; }
.fbr-spin { display: inline-block; width: 14px; height: 14px; margin: 0 8px -2px 2px; border-radius: 50%;
            border: 2px solid #c8d3df; border-top-color: #1f77b4; animation: fbr-spin 1s steps(8) infinite; }
@keyframes fbr-spin { to { transform: rotate(360deg); } }
"""

#: the busy indicator appears only when the main run takes longer than this
_BUSY_AFTER_MS = 150

#: a first run on at most this many ODE states (fbr_core.experiment.build.state_count) and predicted to take at most
#: _SYNC_SECONDS (app.state.predicted_seconds) is computed with the page, any other after it has loaded (the paper's
#: collocation runs have 10 states and take 0.02-0.5 s; 200 states is N = 100 cells of the digester)
_SYNC_STATES = 200

#: a main run on at most _SYNC_STATES states that took at most this long (s) brings the companions and verdicts in
#: the same patch (each patch repaints every figure of the view: 60-170 ms of the browser's main thread)
_QUICK_SECONDS = 0.1

_MISSING = object()

#: stage two already went out with the main run
_DONE = object()


def _quick(s, seconds: float) -> bool:
    """Whether stage two goes out with the main run: the main run took at most ``seconds`` and every companion is
    predicted as quick (:func:`app.state.run_seconds`)."""
    if state_count(s) > _SYNC_STATES or seconds > _QUICK_SECONDS:
        return False
    for c in controllers():
        if c == s.controller:
            continue
        try:
            predicted = run_seconds(replace(s, controller=c))
        except InputError:  # a companion refused on these settings is a message, computed at once
            continue
        if predicted is None or predicted > _QUICK_SECONDS:
            return False
    return True


#: the control groups shown collapsed when the page opens
COLLAPSED_GROUPS = ("Model", "Plant", "Run", "GMV (discrete)", "MPC", "Digital implementation and flow bounds")

#: the dispersion coefficients whose Péclet number shows beside their slider
_PECLET_KEYS = ("Dax", "plant_Dax")

#: index of the comparison view among the tabs
_COMPARISON_TAB = 2
#: index of the map view
_MAP_TAB = 3
#: grid values per key of the map (an MPC point costs about 0.5 s: its map is coarser)
_MAP_N = {"mpc": 6}
_MAP_N_DEFAULT = 20
_SYNC_SECONDS = 0.5

#: a page without a connection for this long (after it had loaded) is gone: its work is withdrawn
_GONE_AFTER_MS = 1000

#: query arguments tornado parses (its default, 1000, answers a longer link with a bare HTTP 400 before any of
#: this code runs); the request line itself stays bounded by tornado's header size (64 kB)
MAX_URL_ARGUMENTS = 20000


_configured: list = []


def configure_server() -> None:
    """Server-wide settings, once (``panel serve --setup app/main.py``; idempotent): tornado's query-argument limit
    (:data:`MAX_URL_ARGUMENTS`), the fork server of the child computations (:func:`app.state.start_children`), and
    every session's work cancelled when the interpreter exits (the workers are daemon threads; the children are
    daemonic processes, which multiprocessing terminates at exit)."""
    if hasattr(httputil, "set_parse_body_config"):  # tornado >= 6.5.5
        httputil.set_parse_body_config(httputil.ParseBodyConfig(
            urlencoded=httputil.ParseUrlEncodedConfig(max_arguments=MAX_URL_ARGUMENTS)))
    app_state.start_children()
    if not _configured:
        _configured.append(True)
        atexit.register(cancel_all, "the server is stopping")


class QuietLocation(Location):
    """Panel's Location, without parsing the query on every change of ``search``.

    Panel parses it to sync parameters with the URL (which this dashboard
    does not do); its parser turns digit strings into ints and raises on a
    5000-digit value, which blanked the page.  The dashboard reads the query
    from the request (:func:`create_app`) and writes ``search`` itself.
    """

    def _update_synced(self, event=None) -> None:
        return


class _Watch:
    """One daemon thread that withdraws the work of every page gone (closed without its session being destroyed yet:
    Bokeh destroys an unused session 15-30 s later), so that fbr_core's checkpoints stop it within a step."""

    def __init__(self, interval: float = 0.25):
        self.interval = interval
        self._dashboards: weakref.WeakSet = weakref.WeakSet()
        self._lock = threading.Lock()
        self._thread = None

    def add(self, dashboard) -> None:
        with self._lock:
            self._dashboards.add(dashboard)
            if self._thread is None:
                self._thread = threading.Thread(target=self._loop, name="fbr-watch", daemon=True)
                self._thread.start()

    def _loop(self) -> None:
        while True:
            time.sleep(self.interval)
            with self._lock:
                dashboards = list(self._dashboards)
            for d in dashboards:
                if not d._wanted():
                    d._withdraw("the page was closed")
                    with self._lock:
                        self._dashboards.discard(d)


_WATCH = _Watch()


class _TextBox(pn.viewable.Viewer):
    """An HTML pane of a view's tab whose text waits while the tab is hidden (its text is set as given: the callers
    escape user input).

    Panel re-applies its design to a pane whose text changes while its tab is off the document (dynamic tabs), and
    then points the pane's stylesheets at Panel's CDN, which the page must never load; a text change on a shown
    pane is one innerHTML change in the browser (a Bokeh ``Div`` would lay the whole page out again).
    """

    def __init__(self, css_classes, text: str = ""):
        super().__init__()
        self.pane = pn.pane.HTML(text, css_classes=list(css_classes), sizing_mode="stretch_width",
                                 stylesheets=[_CSS])
        self._pending = None
        self._shown = True

    @property
    def object(self) -> str:
        return self._pending if self._pending is not None else self.pane.object

    @object.setter
    def object(self, text: str) -> None:
        if self._shown:
            self.pane.object = text
        else:
            self._pending = text

    def show(self, shown: bool) -> None:
        """The tab of this pane is shown (the waiting text goes out) or hidden."""
        self._shown = shown
        if shown and self._pending is not None:
            self.pane.object, self._pending = self._pending, None

    def __panel__(self):
        return self.pane


class _Worker:
    """One daemon thread running the calls submitted to it, in order (a stopping server does not wait for it)."""

    def __init__(self, name: str):
        self._calls: queue.SimpleQueue = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._loop, name=name, daemon=True)
        self._thread.start()

    def submit(self, fn, *args) -> None:
        self._calls.put((fn, args))

    def stop(self) -> None:
        self._calls.put(None)

    def _loop(self) -> None:
        while True:
            call = self._calls.get()
            if call is None:
                return
            fn, args = call
            fn(*args)  # every submitted function catches its own failures


class _FloatSlider(pn.widgets.FloatSlider):
    # process a key press at once instead of after Panel's 50 ms debounce (the work is already off the loop)
    _priority_changes = ["value", "value_throttled"]


class _IntSlider(pn.widgets.IntSlider):
    _priority_changes = ["value", "value_throttled"]


def _decimals(step: float) -> int:
    return max(0, -int(math.floor(math.log10(step)))) if step > 0 else 3


def _rounded(key: str, value):
    """A slider's float value to its step's decimals (2.0 + 0.1 steps give 2.1, not 2.1000000000000005)."""
    if isinstance(value, float) and key in CONTROLS:
        return round(value, _decimals(CONTROLS[key][2]) + 6)
    return value


def _label(key: str) -> str:
    unit = SPECS[key].unit
    return f"{key} ({unit})" if unit else key


class Dashboard(pn.viewable.Viewer):
    """One session's dashboard: controls on the left, three views in tabs."""

    state = param.ClassSelector(class_=DashboardState)

    def __init__(self, query: dict | None = None, location: Location | None = None, plant_view: bool | None = None,
                 **params):
        state = DashboardState()
        state.apply_url(*query_to_values(query or {}))  # a refused link leaves the scenario's settings and says why
        super().__init__(state=state, **params)
        self._doc = pn.state.curdoc
        self.location = location if self._live() else None
        self._gen = 0
        self._applied = 0  # generation whose main run is on the page
        self._lock = threading.Lock()
        self._token = None  # the CancelToken of the newest generation
        self._loaded = self._closed = False
        self._workers = {}  # "main": the run the user waits for; "background": the stages behind it (made on use)
        self._syncing = False
        self._t_view = None  # time (h) shown by the profiles view
        self._plant_result = None  # the plant view's run of the settings' own controller (thinned), if any
        self._compared = 0  # generation whose comparison is on the page
        #: every design is also run on the faithful plant (app.state.plant_settings); off outside a served page,
        #: where tests build dashboards by the dozen
        self._plant_view = plant_view if plant_view is not None else (PLANT_VIEW and self._live())
        self.plots = Plots()
        self._build_widgets()
        self._build_views()
        self._layout = self._build_layout()
        self._queue = collections.deque()
        if not self._live():  # a dashboard outside a served page (the tests) has every view at once
            self._complete_closed_view()
            for index in list(self._builders):
                self._open_view(index)
        if self._live():
            self._start_session()
        else:
            self.schedule()

    def _start_session(self):
        """The first run is part of the page when cheap (no empty plots); else the page comes up at once."""
        pn.state.on_session_destroyed(self._shutdown)
        _WATCH.add(self)
        pn.state.onload(self._on_load)
        s, fd = self.state.settings, self.state.fd_scheme
        seconds = run_seconds(s)  # None: refused by the budget, which compute_main says at once
        if state_count(s) <= _SYNC_STATES and (seconds is None or seconds <= _SYNC_SECONDS):
            self._gen = 1
            self._token = token = CancelToken()
            main = compute_main(s)
            self._apply_main(1, main)
            pn.state.onload(lambda: self._submit("main", self._work, 1, token, s, fd, main))
        else:  # a heavy first run: the worker computes it once the page has loaded, the page shows the progress
            self._busy(True, self._busy_text(s))
            pn.state.onload(self.schedule)

    def _on_load(self):
        """The page is up: the rest of the closed-loop view goes in; from now on a lost connection means it was
        closed; the address bar shows the settings (a change the browser sees: the query of a refused link is
        replaced)."""
        self._loaded = True
        self._complete_closed_view()
        self._update_url()

    def _shutdown(self, session_context):
        """The session is destroyed: withdraw its work (a child computing it is killed) and stop its workers."""
        self._closed = True
        self._withdraw("the session closed")
        with self._lock:
            workers, self._workers = list(self._workers.values()), None
        for worker in workers:
            worker.stop()

    def _submit(self, which: str, fn, *args) -> None:
        """Hand ``fn(*args)`` to this session's ``which`` worker (started on first use; none once destroyed)."""
        with self._lock:
            if self._workers is None:
                return
            worker = self._workers.get(which)
            if worker is None:
                worker = self._workers[which] = _Worker(f"fbr-{which}")
        worker.submit(fn, *args)

    def _withdraw(self, reason: str) -> None:
        """Cancel the newest generation's work; whatever still runs is stale from now on."""
        with self._lock:
            self._gen += 1
            if self._token is not None:
                self._token.cancel(reason)

    def _wanted(self) -> bool:
        """False once the session is gone: destroyed, or its page closed (no connection for _GONE_AFTER_MS)."""
        if self._closed:
            return False
        context = self._doc.session_context if self._doc is not None else None
        session = context.session if context is not None else None
        if not self._loaded or session is None or session.connection_count > 0:
            return True
        return session.milliseconds_since_last_unsubscribe < _GONE_AFTER_MS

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
        w.param.watch(partial(self._on_slide, key), ["value", "value_throttled"])
        return w

    def _build_cards(self):
        """One card per control group (:data:`app.state.GROUPS`): a select per choice, a slider per ``ui``."""
        self.controls, self.cards, self._card_keys, self._peclet = {}, [], [], {}
        self._preset_keys = model_field_keys()
        for title, group in GROUPS:
            keys = [k for k in group if available(k) and (SPECS[k].kind == "choice" or k in CONTROLS)]
            if not keys:
                continue
            collapsed = title in COLLAPSED_GROUPS
            card = pn.Card(title=title, collapsed=collapsed, sizing_mode="stretch_width")
            # a collapsed card of a served page gets its widgets when first opened: until then they cost neither
            # the server nor the page anything
            if collapsed and self._live():
                card.param.watch(partial(self._on_card, card, keys), "collapsed")
            else:
                self._fill_card(card, keys)
            self.cards.append(card)
            self._card_keys.append(keys)
        self._sync_visibility()

    def _fill_card(self, card, keys):
        objects = []
        for key in keys:
            self.controls[key] = w = self._make_widget(key)
            w.visible = self._shown(key)
            objects.append(w)
            if key in _PECLET_KEYS:  # the Péclet number the dispersion coefficient makes, beside its slider
                self._peclet[key] = pn.pane.HTML(html.escape(peclet_note(self.state.settings, key)),
                                                 css_classes=[f"fbr-pe-{key}"], sizing_mode="stretch_width",
                                                 stylesheets=[_PE_CSS])
                objects.append(self._peclet[key])
        card.objects = objects

    def _update_peclet(self):
        s = self.state.settings
        for key, pane in self._peclet.items():
            pane.object = html.escape(peclet_note(s, key))

    def _on_card(self, card, keys, event):
        if not event.new and not card.objects:
            self._fill_card(card, keys)

    def _shown(self, key) -> bool:
        """Whether ``key``'s control shows: a model preset's field only while that preset is selected."""
        model = self.state.values.get("model", self.state.settings.model)
        return key not in self._preset_keys or model in self._preset_keys[key]

    def _sync_visibility(self):
        """Show a model preset's fields only while that preset is selected (a card with none shown hides)."""
        for key, w in self.controls.items():
            w.visible = self._shown(key)
        for card, keys in zip(self.cards, self._card_keys):
            card.visible = any(self._shown(k) for k in keys)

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
        """The settings of the run the CSV holds (the last good run after a refused change)."""
        self.download_json.filename = f"fbr_{self.state.scenario}_settings.json"
        return io.StringIO(self.state.settings_json() + "\n")

    # ------------------------------------------------------------ views
    def _build_views(self):
        P = self.plots
        # HTML panes of escaped text: a message echoes user input, which must never be read as Markdown or HTML
        self.message = pn.pane.HTML("", visible=False, css_classes=["fbr-message"], sizing_mode="stretch_width",
                                    stylesheets=[_ALERT_CSS])
        self.warning = pn.pane.HTML("", visible=False, css_classes=["fbr-warning"], sizing_mode="stretch_width",
                                    stylesheets=[_ALERT_CSS])
        self.downloads_note = pn.pane.HTML("", visible=False, css_classes=["fbr-downloads-note"],
                                           sizing_mode="stretch_width", stylesheets=[_ALERT_CSS])
        # one HTML pane of fixed height for the status and its busy mark: a text change is only an innerHTML change
        # in the browser, where a spinner's class change would lay the whole page out again (200-400 ms)
        self.status = pn.pane.HTML("", css_classes=["fbr-status"], sizing_mode="stretch_width", height=26,
                                   stylesheets=[_STATUS_CSS])
        self.cl_verdicts = _TextBox(["fbr-verdicts-closed-loop"])
        self.cl_table = _TextBox(["fbr-table", "fbr-performance"])
        self.player = pn.widgets.DiscretePlayer(name="time (h)", options=[0.0], value=0.0, interval=120,
                                                loop_policy="once", show_loop_controls=False,
                                                css_classes=["fbr-time"], width=420)
        self.player.param.watch(self._on_time, "value")
        self.overlay_times = pn.widgets.TextInput(name="overlaid instants (h), as in Fig. 6", value="0, 40, 250",
                                                  css_classes=["fbr-overlay"], width=300)
        # a text field's change may arrive outside the document's lock: the update goes through the event loop
        self.overlay_times.param.watch(lambda event: self._to_ui(self._update_overlay), "value")
        self.overlay_note = _TextBox(["fbr-overlay-note"])
        self.plant_profile_note = _TextBox(["fbr-plant-profile-note"])
        self.cmp_table = _TextBox(["fbr-table", "fbr-comparison"])
        self.cmp_verdicts = _TextBox(["fbr-verdicts-comparison"])
        cl = P.closed_loop
        self.plant_verdicts = _TextBox(["fbr-verdicts-plant"])
        # the first screen is the outlet on the model and on the plant; the rest of the view follows once the page
        # is up (_complete_closed_view), so that the first plot does not wait for it
        self._outlets = pn.Row(pn.pane.Bokeh(cl["S"], sizing_mode="stretch_width"),
                               pn.Spacer(sizing_mode="stretch_width", height=cl["S"].height),
                               sizing_mode="stretch_width")
        self.tab_closed = pn.Column(self.cl_verdicts, self._outlets, sizing_mode="stretch_width", name="Closed loop")
        self._closed_complete = False
        # the other views are built when first opened (their sources are kept up to date meanwhile)
        self.tab_profiles = pn.Column(sizing_mode="stretch_width", name="Profiles")
        self.tab_compare = pn.Column(sizing_mode="stretch_width", name="Collocation vs finite differences")
        self._builders = {1: self._build_profiles_view, 2: self._build_comparison_view}
        self.tab_map = pn.Column(sizing_mode="stretch_width", name="Map")
        self.map_note = _TextBox(["fbr-map-note"])
        self.map_view = None  # app.mapview.MapFigure, made when the view first opens
        self._map_for = None  # (settings without the two mapped keys, keys) of the map on the page
        self._builders[_MAP_TAB] = self._build_map_view
        self._tab_boxes = {0: [self.cl_verdicts, self.cl_table, self.plant_verdicts],
                           1: [self.overlay_note, self.plant_profile_note],
                           _COMPARISON_TAB: [self.cmp_table, self.cmp_verdicts], _MAP_TAB: [self.map_note]}
        if self._live():
            for box in (*self._tab_boxes[1], *self._tab_boxes[_COMPARISON_TAB], *self._tab_boxes[_MAP_TAB]):
                box.show(False)
        self.tabs = pn.Tabs(("Closed loop", self.tab_closed), ("Profiles", self.tab_profiles),
                            ("Collocation vs finite differences", self.tab_compare),
                            ("Map: closed-loop stability", self.tab_map),
                            sizing_mode="stretch_width", css_classes=["fbr-tabs"], dynamic=True)
        # only the open tab is in the browser (dynamic): a hidden view costs the page nothing, and the comparison,
        # which only that view shows, is computed when it is open
        self.tabs.param.watch(self._on_tab, "active")

    def _complete_closed_view(self):
        """The closed-loop view beyond the model's outlet: the plant's outlet (in the place kept for it), the plant's
        verdicts, F(t) and Sin(t), the performance table and the adaptive law's estimates (a card whose figures are
        made when first opened, on a served page)."""
        if self._closed_complete:
            return
        self._closed_complete = True
        self._outlets[1] = pn.pane.Bokeh(self.plots.plant_figure(), sizing_mode="stretch_width")
        sig = self.plots.signals()
        live = self._live()
        estimates = pn.Card(title="The adaptive law's estimates: rho_hat(t), and Z_hat(t) against the true Z",
                            collapsed=live, sizing_mode="stretch_width", css_classes=["fbr-estimates"])
        if live:
            estimates.param.watch(partial(self._on_estimates, estimates), "collapsed")
        else:
            self._on_estimates(estimates)
        self.tab_closed.extend([
            self.plant_verdicts,
            pn.Row(pn.pane.Bokeh(sig["F"], sizing_mode="stretch_width"),
                   pn.pane.Bokeh(sig["Sin"], sizing_mode="stretch_width"), sizing_mode="stretch_width"),
            self.cl_table, estimates])

    def _on_estimates(self, card, event=None):
        if (event is None or not event.new) and not card.objects:
            est = self.plots.estimates()
            card.objects = [pn.Row(pn.pane.Bokeh(est["rho"], sizing_mode="stretch_width"),
                                   pn.pane.Bokeh(est["Z"], sizing_mode="stretch_width"), sizing_mode="stretch_width")]

    def _build_profiles_view(self):
        pr = self.plots.profiles
        self.tab_profiles.objects = [
            pn.Row(self.player, self.overlay_times, self.overlay_note),
            self.plant_profile_note,
            pn.Row(pn.pane.Bokeh(pr["S"], sizing_mode="stretch_width"),
                   pn.pane.Bokeh(pr["X"], sizing_mode="stretch_width"), sizing_mode="stretch_width"),
            pn.pane.Bokeh(pr["heatmap"], sizing_mode="stretch_width")]

    def _build_comparison_view(self):
        cm = self.plots.comparison
        self.tab_compare.objects = [
            _TextBox([], f"<p>The open-loop experiment of the current settings (flow held at F0), by collocation "
                         f"(p, alpha, beta) and by finite differences (scheme below the presets, N points), both "
                         f"against the method of characteristics on {REFERENCE_N} cells.</p>"),
            self.cmp_table, pn.pane.Bokeh(cm["outlet"], sizing_mode="stretch_width"),
            pn.pane.Bokeh(cm["error"], sizing_mode="stretch_width"),
            pn.Row(pn.pane.Bokeh(cm["spectrum"], sizing_mode="stretch_width"), self.cmp_verdicts,
                   sizing_mode="stretch_width")]

    def _build_map_view(self):
        from .mapview import MapFigure

        self.map_view = MapFigure()
        self.map_view.on_pick(self._on_map_pick)
        self.tab_map.objects = [
            self.map_note,
            pn.pane.Bokeh(self.map_view.figure),
            _TextBox([], "<p>Each cell is the linearised closed loop of the current controller, its other settings "
                         "unchanged, on the faithful plant (argument principle on the plant's response: "
                         "fbr_core.analysis.nyquist). Click a cell to take its two values.</p>")]

    def _open_view(self, index: int) -> None:
        """Build view ``index`` if it is not built yet."""
        build = self._builders.pop(index, None)
        if build is not None:
            build()

    def _build_layout(self):
        sidebar = pn.Column(
            pn.pane.Markdown("### fbr: fixed-bed bioreactor\nDochain, Babary & Tali-Maamar (1992)"),
            self.preset, self.fd_select, pn.Row(self.download_csv, self.download_json, sizing_mode="stretch_width"),
            self.downloads_note, *self.cards, width=360, scroll=True, height_policy="max", css_classes=["fbr-sidebar"])
        main = pn.Column(self.status, self.message, self.warning, self.tabs, sizing_mode="stretch_width")
        return pn.Row(sidebar, main, sizing_mode="stretch_both")

    def __panel__(self):
        return self._layout

    # ------------------------------------------------------------ events
    def _on_slide(self, key, event):
        """A slider moved: while dragging (``value``) the run follows the hand when it is quick, else it waits
        for the release (``value_throttled``); a value already applied is not run again."""
        if self._syncing:
            return
        if event.name == "value" and not self._follows_hand():
            return
        if _rounded(key, event.new) == self.state.values.get(key, _MISSING) and not self.state.message:
            return
        self._on_control(key, event)

    def _follows_hand(self) -> bool:
        """Whether a drag runs each value it passes: the settings' run is predicted quick and small."""
        s = self.state.settings
        seconds = run_seconds(s)
        return seconds is not None and seconds <= _QUICK_SECONDS and state_count(s) <= _SYNC_STATES

    def _on_control(self, key, event):
        if self._syncing:
            return
        s = self.state.set_values(**{key: _rounded(key, event.new)})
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
        k = time_index(r, float(event.new))
        self._t_view = float(r.t[k])
        self.plots.update_profile(r, k)
        self._update_profile_plant()

    def _update_profile_plant(self):
        """The faithful plant's profile at the profiles view's time, under the settings' own controller."""
        self.plant_profile_note.object = html.escape(self.plots.update_profile_plant(self._plant_result,
                                                                                     self._t_view))

    def _update_overlay(self):
        """The profiles at the overlaid instants of the text field (hours between the run's first and last)."""
        r = self.state.result
        if r is None:
            return
        times, bad = _overlay_times(self.overlay_times.value, float(r.t[0]), float(r.t[-1]))
        self.plots.update_overlay(r, times)
        self.overlay_note.object = html.escape(bad)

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
        """Start the computation of the current settings; the older generation's work is cancelled."""
        with self._lock:
            self._gen += 1
            gen = self._gen
            if self._token is not None:
                self._token.cancel("a newer setting")
            self._token = token = CancelToken()
        s, fd = self.state.settings, self.state.fd_scheme
        self._update_url()
        self._update_peclet()
        text = self._busy_text(s)
        if self._live():
            # a text change re-lays the page out in the browser (100-300 ms): only say "busy" when it is
            self._doc.add_timeout_callback(partial(self._busy_if_running, gen, text), _BUSY_AFTER_MS)
            self._submit("main", self._work, gen, token, s, fd)
        else:
            self._busy(True, text)
            self._work(gen, token, s, fd)

    @staticmethod
    def _busy_text(s) -> str:
        seconds = run_seconds(s)
        about = f" (about {seconds:.0f} s)" if seconds is not None and seconds >= 2 else ""
        return f"simulating {s.controller} loop, {s.method}{about} ..."

    def _update_url(self):
        """The valid settings in the address bar (even when their run fails: the link shows the message)."""
        if self.location is not None:
            self.location.search = self.state.query()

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

    def _work(self, gen, token, s, fd, main=None):
        """Stage 1 (on the main worker), then hand stages 2 and 3 to the background worker."""
        try:
            with working(token, self._wanted):
                if self._stale(gen):
                    return
                two = None
                if main is None:
                    started = time.perf_counter()
                    main = compute_main(s)
                    checkpoint()  # a withdrawn run is never shown
                    if main.result is not None and _quick(s, time.perf_counter() - started):
                        two = self._compute_stage_two(s, main.result)  # one patch, one repaint of the figures
                    self._to_ui(self._apply_main, gen, main, two)
            if self._stale(gen):
                return
            # started from the event loop, after the main run's patch has gone out, so that it does not
            # compete with that patch for the interpreter
            self._to_ui(self._start_background, gen, token, s, fd, main.result if two is None else _DONE)
        except Cancelled:
            return
        except Exception as exc:  # the session must keep working whatever happens in a stage
            self._crashed(gen, exc)

    def _start_background(self, gen, token, s, fd, main_result):
        if self._stale(gen):
            return
        if self._live():
            self._doc.add_timeout_callback(
                lambda: self._submit("background", self._work_rest, gen, token, s, fd, main_result), 30)
        else:
            self._work_rest(gen, token, s, fd, main_result)

    def _work_rest(self, gen, token, s, fd, main_result):
        """Stages 2 (skipped when the main run failed) and 3; a newer change cancels them."""
        try:
            with working(token, self._wanted):
                if self._stale(gen):
                    return
                if main_result is _DONE:  # stage two came with the main run
                    pass
                elif main_result is not None:
                    self._stage_two(gen, s, main_result)
                else:  # the run was refused: the comparison view still gets this model's zero dynamics
                    checks = compute_verdicts(s)
                    self._to_ui(self._apply_zero_dynamics, gen, checks)
                if self._stale(gen):
                    return
                if self._live() and self.tabs.active == _MAP_TAB:  # the open view's stage first
                    self._map_stage(gen, s)
                if self._comparison_open():
                    self._comparison(gen, s, fd)
                self._to_ui(self._finish, gen)  # the model's view is done: the plant view says its own progress
                if main_result is not None and self._plant_view:
                    self._plant_stage(gen, s)
        except Cancelled:
            return
        except Exception as exc:
            self._crashed(gen, exc)

    def _plant_stage(self, gen, s):
        """Stage 2b: every controller on the faithful plant, shown as each run comes, then their verdicts."""
        label = plant_label(s)
        self._to_ui(self._apply_plant_note, gen, s, label)
        with background():
            runs = compute_plant(s, on_run=lambda so_far: self._to_ui(self._apply_plant, gen, s, label, so_far,
                                                                      None))
            checks = plant_verdicts(plant_settings(s))
        checkpoint()
        self._to_ui(self._apply_plant, gen, s, label, runs, checks)

    def _apply_plant_note(self, gen, s, label):
        if not self._stale(gen):
            self.plant_verdicts.object = verdicts.plant_html(plant_settings(s), label, None, {})

    def _apply_plant(self, gen, s, label, runs, checks):
        if self._stale(gen):
            return
        self.plots.update_outlet_plant(runs, s.controller, label)
        own = runs.get(s.controller)
        self._plant_result = own if isinstance(own, SimulationResult) else None
        self._update_profile_plant()
        self.plant_verdicts.object = verdicts.plant_html(plant_settings(s), label, checks, runs)

    def _comparison(self, gen, s, fd):
        """Stage 3 (only while the comparison view is open): collocation and ``fd`` against the reference."""
        ref = "upwind2 Richardson-extrapolated, Dax > 0" if s.Dax > 0 else f"characteristics N={REFERENCE_N}"
        self._to_ui(self._busy_for, gen, f"collocation vs {fd} vs reference ({ref}) ...")
        cmp_ = compute_comparison(s, fd)
        checkpoint()
        self._to_ui(self._apply_comparison, gen, cmp_)

    def _comparison_open(self) -> bool:
        return self.tabs.active == _COMPARISON_TAB or not self._live()

    def _on_tab(self, event):
        """A view opened: build it on first opening; the comparison's stage is computed for the settings on the
        page, unless it is there."""
        self._open_view(event.new)
        for index, boxes in self._tab_boxes.items():
            for box in boxes:
                box.show(index == event.new)
        if event.new == _MAP_TAB:
            with self._lock:
                gen, token = self._gen, self._token
            if token is not None:
                self._submit("background", self._work_map, gen, token, self.state.settings)
            return
        if event.new != _COMPARISON_TAB:
            return
        with self._lock:
            gen, token = self._gen, self._token
        if self._compared == gen or token is None:
            return
        s, fd = self.state.settings, self.state.fd_scheme
        self._submit("background", self._work_comparison, gen, token, s, fd)

    def _work_map(self, gen, token, s):
        try:
            with working(token, self._wanted):
                if not self._stale(gen):
                    self._map_stage(gen, s)
                    self._to_ui(self._finish, gen)
        except Cancelled:
            return
        except Exception as exc:
            self._crashed(gen, exc)

    def _map_stage(self, gen, s):
        """The map view: the stability map around ``s`` (in a child, its progress on the status line), or only the
        marker moved when ``s`` differs from the map's settings in the two mapped keys alone and lies on the map."""
        from . import mapview

        keys = mapview.map_keys(s.controller)
        if keys is None:
            self._to_ui(self._apply_map_note, gen, f"No map for controller={s.controller}: choose a closed-loop "
                                                   "controller.")
            return
        base = (replace(s, **{k: FIELDS.spec(k).default for k in keys}), keys)
        point = tuple(getattr(s, k) for k in keys)
        if base == self._map_for and self.map_view is not None and self.map_view.contains(*point):
            self._to_ui(self._mark_map, gen, point)
            return
        n = _MAP_N.get(s.controller, _MAP_N_DEFAULT)
        self._to_ui(self._busy_for, gen, f"stability map of {n} x {n} points on the faithful plant ...")
        shown = [0]

        def progress(done, total):
            if done * 10 // total > shown[0]:
                shown[0] = done * 10 // total
                self._to_ui(self._busy_for, gen, f"stability map: {done} of {total} points ...")

        try:
            with progress_to(progress), background():
                result = computed(THREAD_SECONDS + 1, mapview.compute_map, s, n, None, 1.0, report_progress)
        except (InputError, SimulationError) as exc:
            self._to_ui(self._apply_map_note, gen, f"No map: {describe_failure(exc)}")
            return
        checkpoint()
        self._to_ui(self._apply_map, gen, base, result)

    def _apply_map(self, gen, base, data):
        if self._stale(gen):
            return
        self._map_for = base
        self.map_view.update(data)
        from .mapview import map_note

        self.map_note.object = html.escape(map_note(data))

    def _apply_map_note(self, gen, text):
        if not self._stale(gen):
            self.map_note.object = html.escape(text)

    def _mark_map(self, gen, point):
        if not self._stale(gen):
            self.map_view.mark(*point)

    def _on_map_pick(self, x, y):
        """A click on the map: its two values go into their controls (and the settings run)."""
        data = self.map_view.data
        if data is None:
            return
        kx, ky = data.keys
        values = {kx: _rounded(kx, x), ky: _rounded(ky, y)}
        s = self.state.set_values(**values)
        self._syncing = True
        try:
            for key, value in values.items():
                w = self.controls.get(key)
                if w is not None and not isinstance(w, pn.widgets.Select):
                    w.param.update(start=min(w.start, value), end=max(w.end, value))
                    w.value = value
        finally:
            self._syncing = False
        if s is None:
            self._show_message()
            return
        self.map_view.mark(*values.values())
        self.schedule()

    def _work_comparison(self, gen, token, s, fd):
        try:
            with working(token, self._wanted):
                if self._stale(gen) or self._compared == gen:
                    return
                self._comparison(gen, s, fd)
                self._to_ui(self._finish, gen)
        except Cancelled:
            return
        except Exception as exc:
            self._crashed(gen, exc)

    def _stage_two(self, gen, s, main_result):
        self._to_ui(self._busy_for, gen, "simulating the other controllers and the verdicts ...")
        two = self._compute_stage_two(s, main_result)
        if not self._stale(gen):
            self._to_ui(self._apply_companions, gen, *two)

    @staticmethod
    def _compute_stage_two(s, main_result):
        """The companions, the verdicts and the performance indices of the settings ``s``."""
        companions = compute_companions(s)
        checkpoint()
        checks = compute_verdicts(s)
        perf = compute_performance(s, {s.controller: main_result, **companions})
        checkpoint()
        return companions, checks, perf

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
        self.status.object = _status_html(text, bool(on))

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
        self.message.object = _alert(msg, "danger")
        self.message.visible = bool(msg)
        warn = " ".join(self.state.warnings) if not msg else ""
        self.warning.object = _alert(warn, "warning")
        self.warning.visible = bool(warn)
        note = self.state.downloads_note() if msg else ""  # only beside a refusal (a note on every change flickers)
        self.downloads_note.object = _alert(note, "info")
        self.downloads_note.visible = bool(note)

    def _apply_main(self, gen, out, two=None):
        """The main run on the page (and stage two with it, when it came in the same patch)."""
        if self._stale(gen):
            return
        self._applied = gen
        ok = self.state.accept_main(out)
        self._show_message()
        if not ok:
            return
        r, s = self.state.result, self.state.result_settings
        P = self.plots
        if two is not None:  # the outlet gets the companions at once (one data change, one repaint)
            self._apply_companions(gen, *two)
        else:
            P.update_outlet(r, s.controller, {})
        P.update_heatmap(r)
        times = _player_times(r)
        wanted = self._t_view if self._t_view is not None else float(r.t[-1])
        self._syncing = True
        try:
            self.player.param.update(options=times, value=min(times, key=lambda t: abs(t - wanted)))
        finally:
            self._syncing = False
        k = time_index(r, self.player.value)
        self._t_view = float(r.t[k])
        P.update_profile(r, k)
        self._plant_result = None  # the plant's profile comes back with the plant view's run of these settings
        self._update_profile_plant()
        self._update_overlay()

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
        self._compared = gen
        self.state.accept_comparison(cmp_)
        if self.state.comparison_message:
            self.cmp_table.object = f"<p><b>Comparison not available:</b> {html.escape(cmp_)}</p>"
            return
        self.plots.update_comparison(cmp_)
        self.cmp_table.object = verdicts.comparison_html(cmp_)


#: most instants overlaid on the profiles
_MAX_OVERLAYS = 6


def _player_times(r) -> list:
    """The player's instants (h): about 250 of the run's output times, the first and the last among them."""
    step = max(1, round((r.t.size - 1) / 250))
    idx = sorted({*range(0, r.t.size, step), r.t.size - 1})
    return [round(float(r.t[i]), 9) for i in idx]


def _overlay_times(text: str, first: float, last: float) -> tuple[list, str]:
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
        if math.isfinite(t) and first <= t <= last and len(times) < _MAX_OVERLAYS:
            times.append(t)
        else:
            bad.append(part[:20])
    note = (f"left out: {', '.join(bad)} (give up to {_MAX_OVERLAYS} times in hours between {first:g} and "
            f"{last:g}, separated by commas)") if bad else ""
    return times, note


def _status_html(text: str, busy: bool) -> str:
    """The status line: escaped ``text`` after a spinning mark while ``busy``."""
    mark = '<span class="fbr-spin" aria-label="busy"></span>' if busy else ""
    return f'<div class="fbr-status-line">{mark}{html.escape(text)}</div>' if text or busy else ""


def _alert(text: str, kind: str) -> str:
    """``text`` as the escaped content of a message box (empty text: nothing)."""
    if not text:
        return ""
    return f'<div class="fbr-alert fbr-alert-{kind}" role="alert">{html.escape(text)}</div>'


def create_app() -> Dashboard:
    """Build one session's dashboard from the URL's query arguments (called by ``app/main.py``).

    The query comes from the request (tornado's arguments), and the
    session's Location is a :class:`QuietLocation`: pass ``app.location``
    to ``servable`` so that Panel uses it.
    """
    doc = pn.state.curdoc
    context = doc.session_context if doc is not None else None
    args = dict(pn.state.session_args) if doc is not None else {}
    location = QuietLocation.from_request(context.request) if context is not None else None
    return Dashboard(query=args, location=location)
