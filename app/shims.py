"""Every override of a Panel or Bokeh internal the dashboard still needs, with the defect it works around.

Checked with Panel 1.9.6 and Bokeh 3.9.2.  Everything else in ``app/`` uses public APIs only.
"""

from __future__ import annotations

import panel as pn
from panel.io.location import Location

from .styles import TABLE_CSS

__all__ = ["DeferredHTML", "PromptFloatSlider", "PromptIntSlider", "QuietLocation"]


class QuietLocation(Location):
    """Panel's Location, without parsing the query on every change of ``search``.

    Defect: ``Location._update_synced`` parses the query to sync parameters
    with the URL (which this dashboard does not do); its parser turns digit
    strings into ints and raises on a 5000-digit value, which blanked the
    page.  The dashboard reads the query from the request
    (:func:`app.page.create_app`) and writes ``search`` itself.
    """

    def _update_synced(self, event=None) -> None:
        return


class PromptFloatSlider(pn.widgets.FloatSlider):
    """A float slider whose key press is processed at once.

    Defect: Panel debounces a widget's changes by 50 ms unless they are
    listed in the private ``_priority_changes``; the dashboard's work is off
    the event loop already, so the delay is only latency.
    """

    _priority_changes = ["value", "value_throttled"]


class PromptIntSlider(pn.widgets.IntSlider):
    """An integer slider whose key press is processed at once (see :class:`PromptFloatSlider`)."""

    _priority_changes = ["value", "value_throttled"]


class DeferredHTML(pn.viewable.Viewer):
    """An HTML pane of a view's tab whose text waits while the tab is hidden (its text is set as given: the callers
    escape user input).

    Defect: Panel re-applies its design to a pane whose text changes while
    its tab is off the document (``Tabs(dynamic=True)``), and then points the
    pane's stylesheets at Panel's CDN, which the page must never load.  A text
    change on a shown pane is one innerHTML change in the browser (a Bokeh
    ``Div`` would lay the whole page out again).
    """

    def __init__(self, css_classes, text: str = ""):
        super().__init__()
        self.pane = pn.pane.HTML(text, css_classes=list(css_classes), sizing_mode="stretch_width",
                                 stylesheets=[TABLE_CSS])
        self._pending = None
        self._shown = True

    @property
    def object(self) -> str:
        """The text shown, or the text waiting for the tab to show."""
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
