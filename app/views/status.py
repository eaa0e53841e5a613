"""Above the tabs: the status line (what is being computed, or "ready") and the message boxes."""

from __future__ import annotations

import panel as pn
import param

from app.messages import alert_html, status_html
from app.session import DashboardState
from app.styles import ALERT_CSS, STATUS_CSS

__all__ = ["Messages", "StatusLine"]


class StatusLine(pn.viewable.Viewer):
    """The state's ``status`` and ``busy``, in one HTML pane of fixed height: a text change is only an innerHTML
    change in the browser, where a spinner widget's class change would lay the whole page out again."""

    state = param.ClassSelector(class_=DashboardState)

    def __init__(self, **params):
        super().__init__(**params)
        self.pane = pn.pane.HTML("", css_classes=["fbr-status"], sizing_mode="stretch_width", height=26,
                                 stylesheets=[STATUS_CSS])
        self.state.param.watch(self._show, ["status", "busy"])

    def _show(self, *events) -> None:
        self.pane.object = status_html(self.state.status, self.state.busy)

    def __panel__(self):
        return self.pane


class Messages(pn.viewable.Viewer):
    """The state's ``message`` (what went wrong and what to change) and, while there is none, its ``warnings``:
    escaped text in HTML panes, never Markdown (a message echoes user input)."""

    state = param.ClassSelector(class_=DashboardState)

    def __init__(self, **params):
        super().__init__(**params)
        self.message = pn.pane.HTML("", visible=False, css_classes=["fbr-message"], sizing_mode="stretch_width",
                                    stylesheets=[ALERT_CSS])
        self.warning = pn.pane.HTML("", visible=False, css_classes=["fbr-warning"], sizing_mode="stretch_width",
                                    stylesheets=[ALERT_CSS])
        self.state.param.watch(self._show, ["message", "warnings"], onlychanged=False)
        self._show()

    def _show(self, *events) -> None:
        msg = self.state.message
        self.message.object = alert_html(msg, "danger")
        self.message.visible = bool(msg)
        warn = " ".join(self.state.warnings) if not msg else ""
        self.warning.object = alert_html(warn, "warning")
        self.warning.visible = bool(warn)

    def __panel__(self):
        return pn.Column(self.message, self.warning, sizing_mode="stretch_width")
