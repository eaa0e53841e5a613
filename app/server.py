"""The server-wide set-up, once per server (``panel serve app --setup app/main.py``; idempotent)."""

from __future__ import annotations

import atexit
import functools

import panel as pn
from panel.io.resources import LOCAL_DIST
from tornado import httputil

from fbr_core.cancel import cancel_all

from .runtime.children import POOL
from .runtime.warm import warm_kernels

__all__ = ["MAX_URL_ARGUMENTS", "configure_server", "local_resources"]

#: query arguments tornado parses (its default, 1000, answers a longer link with a bare HTTP 400 before any of
#: this code runs); the request line itself stays bounded by tornado's header size (64 kB)
MAX_URL_ARGUMENTS = 20000


@functools.cache
def cancel_at_exit() -> None:
    """Cancel every session's work when the interpreter exits (registered once, however often it is called)."""
    atexit.register(cancel_all, "the server is stopping")


def local_resources(doc) -> None:
    """Point the stylesheets of the session document ``doc``'s models at this server, never at Panel's CDN.

    Panel patches a model's stylesheet links with the document's ``dist_url`` template variable, which it sets
    when it renders the page's HTML.  With ``panel serve --num-procs 2`` the page's web socket may reach the
    other process, which builds the session again from its id without rendering that HTML: without this, every
    model of such a session linked its stylesheets to cdn.holoviz.org.
    """
    prefix = pn.state.rel_path
    doc.template_variables.setdefault("dist_url", f"{prefix}/{LOCAL_DIST}" if prefix else LOCAL_DIST)


def configure_server(children: bool = True) -> None:
    """Tornado's query-argument limit (:data:`MAX_URL_ARGUMENTS`), the compiled kernels of the registered models
    (compiled now, or loaded from their cache, rather than on a user's first press), the fork server of the child
    computations (when ``children``), and every session's work cancelled when the interpreter exits (the workers
    are daemon threads; the children are daemonic processes, which multiprocessing terminates at exit)."""
    if hasattr(httputil, "set_parse_body_config"):  # tornado >= 6.5.5
        httputil.set_parse_body_config(httputil.ParseBodyConfig(
            urlencoded=httputil.ParseUrlEncodedConfig(max_arguments=MAX_URL_ARGUMENTS)))
    warm_kernels()
    if children:
        POOL.start()
    cancel_at_exit()
