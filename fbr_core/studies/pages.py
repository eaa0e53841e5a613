"""Self-contained HTML pages of Bokeh documents (``fbr reproduce``, ``fbr bench --plot``): they open offline.

``bokeh.resources.INLINE`` inlines BokehJS but still links the
``__javascript__`` and ``__css__`` files every loaded model class declares:
once Panel is imported in the same process (the dashboard, a notebook, the
test suite) that adds ``<script src="static/extensions/panel/...">`` tags
that point nowhere offline.  The figures of the studies are plain Bokeh and
need none of them, so :data:`SELF_CONTAINED` leaves them out.
"""

from __future__ import annotations

from bokeh.embed import file_html
from bokeh.resources import Resources

__all__ = ["SELF_CONTAINED", "write_page"]


class _SelfContained(Resources):
    """Inline BokehJS only: no model's external scripts or style sheets."""

    def clone(self, *, components=None) -> Resources:
        twin = super().clone(components=components)
        twin.__class__ = _SelfContained
        return twin

    def _collect_external_resources(self, resource_attr) -> list[str]:
        return []


#: inline resources without any model's external files
SELF_CONTAINED = _SelfContained(mode="inline")


def write_page(obj, title: str, path: str) -> None:
    """Write the Bokeh object ``obj`` as a standalone page with its JavaScript inline (UTF-8)."""
    html = file_html(obj, SELF_CONTAINED, title)
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(html)
