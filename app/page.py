"""One session's page: the sidebar, the status line, the messages and one tab per registered view.

The page wires the parts together and runs the session's life: the first
run, the page loaded, a tab opened, the page closed.  Everything it shows
comes from the session's state (:class:`app.session.DashboardState`), which
the sidebar and the map write and the pipeline (:class:`app.pipeline.Pipeline`)
fills; each view reacts to it by itself.
"""

from __future__ import annotations

import panel as pn

from .config import AppConfig
from .pipeline import Pipeline
from .runtime.workers import WATCH, Generations, Workers
from .session import DashboardState
from .shims import QuietLocation
from .ui import Ui
from .url import query_to_values
from .views import VIEWS
from .views.sidebar import Sidebar
from .views.status import Messages, StatusLine

__all__ = ["GONE_AFTER_MS", "Dashboard", "create_app"]

#: a page without a connection for this long (after it had loaded) is gone: its work is withdrawn
GONE_AFTER_MS = 1000


class Dashboard(pn.viewable.Viewer):
    """One session's dashboard: controls on the left, the views in tabs.

    Parameters
    ----------
    query : dict, optional
        The link's query arguments (a refused link leaves the scenario's settings and says why).
    location : Location, optional
        The session's Location (a :class:`~app.shims.QuietLocation`); the address bar follows the settings.
    config : AppConfig
        The server's switches.
    """

    def __init__(self, query: dict | None = None, location=None, config: AppConfig = AppConfig(), **params):
        super().__init__(**params)
        self.state = state = DashboardState(model_dir=config.model_dir)
        state.apply_url(*query_to_values(query or {}))
        self.config = config
        self.doc = pn.state.curdoc
        self.ui = ui = Ui(self.doc, Generations())
        self.location = location if ui.live else None
        self.loaded = self.closed = False
        self.workers = Workers()
        self.sidebar = Sidebar(state=state, live=ui.live)
        self.views = [spec.view(state=state, live=ui.live) for spec in VIEWS.values()]
        self.status, self.messages = StatusLine(state=state), Messages(state=state)
        self.tabs = pn.Tabs(*((v.title, v.box) for v in self.views), sizing_mode="stretch_width",
                            css_classes=["fbr-tabs"], dynamic=True)
        # only the open tab is in the browser (dynamic): a hidden view costs the page nothing
        self.tabs.param.watch(self._on_tab, "active")
        # the address bar first: the pipeline's work then starts with the page's own changes made
        state.param.watch(self._show_url, ["settings", "fd_scheme"], onlychanged=False)
        self.pipeline = Pipeline(state, self.views, ui, self.workers, self.wanted, self.active_view,
                                 plant_view=config.plant_view and ui.live, children=config.children,
                                 cluster=config.scheduler)
        self.layout = pn.Row(self.sidebar, pn.Column(self.status, self.messages.message, self.messages.warning,
                                                     self.tabs, sizing_mode="stretch_width"),
                             sizing_mode="stretch_both")
        for i, view in enumerate(self.views):
            if i == 0 or not ui.live:  # outside a served page (the tests) every view is there at once
                view.open()
            view.shown(i == 0 or not ui.live)
        if ui.live:
            pn.state.on_session_destroyed(self.shutdown)
            WATCH.add(self, self.wanted, self.withdraw)
            pn.state.onload(self._on_load)
            self.pipeline.first(pn.state.onload)
        else:
            self.pipeline.schedule()

    def active_view(self):
        """The view whose tab is open."""
        return self.views[self.tabs.active]

    def _on_load(self) -> None:
        """The page is up: the views complete their first screen; from now on a lost connection means it was
        closed; the address bar shows the settings (the query of a refused link is replaced)."""
        self.loaded = True
        for view in self.views:
            view.page_loaded()
        self._show_url()

    def _on_tab(self, event) -> None:
        """A view opened: built on first opening, its stage computed for the settings on the page."""
        view = self.views[event.new]
        view.open()
        for v in self.views:
            v.shown(v is view)
        self.pipeline.opened(view)

    def _show_url(self, *events) -> None:
        """The valid settings in the address bar (even when their run fails: the link shows the message)."""
        if self.location is not None:
            self.location.search = self.state.query()

    def withdraw(self, reason: str) -> None:
        """Cancel the newest generation's work; whatever still runs is stale from now on."""
        self.ui.generations.withdraw(reason)

    def shutdown(self, session_context) -> None:
        """The session is destroyed: withdraw its work (a child computing it is killed) and stop its workers."""
        self.closed = True
        self.withdraw("the session closed")
        self.workers.stop()

    def wanted(self) -> bool:
        """False once the session is gone: destroyed, or its page closed (no connection for GONE_AFTER_MS)."""
        if self.closed:
            return False
        context = self.doc.session_context if self.doc is not None else None
        session = context.session if context is not None else None
        if not self.loaded or session is None or session.connection_count > 0:
            return True
        return session.milliseconds_since_last_unsubscribe < GONE_AFTER_MS

    def __panel__(self):
        return self.layout


def create_app(config: AppConfig = AppConfig()) -> Dashboard:
    """Build one session's dashboard from the URL's query arguments (called by ``app/main.py``).

    The query comes from the request (tornado's arguments), and the
    session's Location is a :class:`~app.shims.QuietLocation`: pass
    ``app.location`` to ``servable`` so that Panel uses it.
    """
    doc = pn.state.curdoc
    context = doc.session_context if doc is not None else None
    args = dict(pn.state.session_args) if doc is not None else {}
    location = QuietLocation.from_request(context.request) if context is not None else None
    return Dashboard(query=args, location=location, config=config)
