"""Entry point of ``panel serve app``: one independent dashboard per browser session.

Also the server's ``--setup`` script (``panel serve app --setup app/main.py``, as scripts/serve.sh runs it):
run once before the first request, outside any session, it only applies the server-wide settings
(:func:`app.layout.configure_server`), which every session applies again (idempotent) for a server started
without it.
"""

import pathlib
import sys

import panel as pn

_ROOT = str(pathlib.Path(__file__).resolve().parent.parent)
if _ROOT not in sys.path:  # `panel serve app` puts app/ itself on the path, not the repository root
    sys.path.insert(0, _ROOT)

from app.layout import configure_server, create_app  # noqa: E402

configure_server()

if pn.state.curdoc is not None and pn.state.curdoc.session_context is not None:
    pn.extension(notifications=False)
    dashboard = create_app()
    dashboard.servable(title="fbr dashboard", location=dashboard.location or True)
