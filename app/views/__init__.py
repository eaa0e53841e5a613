"""The dashboard's views: one module per view, one registration each.

:data:`VIEWS` lists them in tab order.  A new view is one module with a
:class:`~app.views.base.View` subclass and one line::

    VIEWS.register(ViewSpec("name", MyView, "what it shows"))

in that module (imported here for the views of this package; a plug-in's
module is imported through the ``fbr.parts`` entry point, see
:func:`fbr_core.load_plugins`).  The page builds one tab per view
registered when the session opens.
"""

from fbr_core.registry import Registry

from .base import Request, View, ViewSpec

#: every view of the dashboard, in tab order
VIEWS: Registry = Registry("view")

from . import closed_loop, profiles, comparison, lesson, stability_map, benchmark, data  # noqa: E402,F401  (each registers its view)

__all__ = ["VIEWS", "Request", "View", "ViewSpec"]
