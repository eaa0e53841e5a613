"""What a view of the dashboard is: a tab that owns its widgets, figures, text and (optionally) a stage.

A view is a :class:`View` subclass registered as a :class:`ViewSpec` in
:data:`app.views.VIEWS`; the page shows one tab per registered view, in
registration order.  A view reacts to the session's state
(:class:`app.session.DashboardState`) through ``param`` watchers that it
sets up itself, and knows no other view.  A view with a computation of its
own (the comparison, the map) gives :meth:`View.stage_text`,
:meth:`View.compute` and :meth:`View.show`: the pipeline computes it off the
event loop while the view is open, and shows it on the page (parts of it too,
as the computation hands them to ``job.deliver``).  :meth:`View.missing` says
what the view lacks, for the status line.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import panel as pn
import param
from panel.io.state import set_curdoc

from app.runtime.job import Job
from app.session import DashboardState
from app.shims import DeferredHTML
from fbr_core.experiment.settings import Settings

__all__ = ["Request", "View", "ViewSpec"]


@dataclass(frozen=True)
class Request:
    """What a view's stage is computed for: the settings and the comparison's finite-difference scheme."""

    settings: Settings
    fd_scheme: str


class View(pn.viewable.Viewer):
    """A tab of the dashboard.

    Parameters
    ----------
    state : DashboardState
        The session's state, the only thing a view reads and watches.
    live : bool
        True on a served page: the view builds its contents when first opened (a hidden view costs the page
        nothing); False (tests, scripts) builds everything at once.
    """

    #: the tab's title
    title: ClassVar[str] = "View"
    #: whether the view has a computation of its own (:meth:`compute`, :meth:`show`)
    has_stage: ClassVar[bool] = False
    #: whether its stage is computed outside a served page too (headless dashboards of the tests)
    runs_headless: ClassVar[bool] = False

    state = param.ClassSelector(class_=DashboardState)
    live = param.Boolean(default=False)

    def __init__(self, **params):
        super().__init__(**params)
        self.doc = pn.state.curdoc  # the session's document (None outside a served page)
        self.box = pn.Column(sizing_mode="stretch_width", name=self.title)
        self.texts: list[DeferredHTML] = []
        self.built = False

    def text(self, *css_classes: str, text: str = "") -> DeferredHTML:
        """A text pane of this view (its text waits while the tab is hidden: :class:`~app.shims.DeferredHTML`)."""
        box = DeferredHTML(css_classes, text)
        self.texts.append(box)
        return box

    def open(self) -> None:
        """Put the view's contents in its tab, once (when the tab first opens)."""
        if not self.built:
            self.built = True
            self.box.objects = self.build()

    def shown(self, on: bool) -> None:
        """The tab was shown (``on``) or hidden: the texts that waited go out."""
        for box in self.texts:
            box.show(on)

    def on_event_loop(self, fn) -> None:
        """Run ``fn()`` on the session's event loop, with the document's lock (a widget's change may arrive outside
        it, e.g. a text field's); at once outside a served page."""
        if self.doc is None or self.doc.session_context is None:
            fn()
            return
        with set_curdoc(self.doc):
            pn.state.execute(fn, schedule=True)

    def page_loaded(self) -> None:
        """The page is up in the browser (the first screen is drawn); by default nothing to do."""

    def build(self) -> list:
        """The tab's contents (panes, figures, widgets)."""
        raise NotImplementedError

    # ---- a view's own stage (optional)
    def stage_text(self, request: Request) -> str:
        """The status line while the stage of ``request`` computes (empty: the status line stays as it is)."""
        return ""

    def progress_text(self, done: int, total: int) -> str:
        """The status line when the stage is ``done`` of ``total`` steps in."""
        return f"{self.title}: {done} of {total} ..."

    def compute(self, request: Request, job: Job):
        """The stage's outcome for ``request`` (off the event loop, withdrawable through ``job``)."""
        raise NotImplementedError

    def show(self, outcome) -> None:
        """Put the stage's outcome on the page (on the event loop)."""
        raise NotImplementedError

    def missing(self) -> str:
        """What the view lacks, in a few words ("no map yet"); empty when it shows what it is for.  The status line
        never says "ready" while the open view lacks something: it names the view and this instead."""
        return ""

    def __panel__(self):
        return self.box


@dataclass(frozen=True)
class ViewSpec:
    """A registered view.

    Attributes
    ----------
    name : str
        Identifier of the view (``VIEWS[name]``).
    view : type
        The :class:`View` subclass, built as ``view(state=..., live=...)``.
    doc : str
        One line on what the view shows.
    """

    name: str
    view: type
    doc: str = ""
