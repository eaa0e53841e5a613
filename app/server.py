"""The server-wide set-up, once per server (``panel serve app --setup app/main.py``; idempotent)."""

from __future__ import annotations

import atexit
import functools

from tornado import httputil

from fbr_core.cancel import cancel_all

from .runtime.children import POOL

__all__ = ["MAX_URL_ARGUMENTS", "configure_server"]

#: query arguments tornado parses (its default, 1000, answers a longer link with a bare HTTP 400 before any of
#: this code runs); the request line itself stays bounded by tornado's header size (64 kB)
MAX_URL_ARGUMENTS = 20000


@functools.cache
def cancel_at_exit() -> None:
    """Cancel every session's work when the interpreter exits (registered once, however often it is called)."""
    atexit.register(cancel_all, "the server is stopping")


def configure_server(children: bool = True) -> None:
    """Tornado's query-argument limit (:data:`MAX_URL_ARGUMENTS`), the fork server of the child computations (when
    ``children``), and every session's work cancelled when the interpreter exits (the workers are daemon threads;
    the children are daemonic processes, which multiprocessing terminates at exit)."""
    if hasattr(httputil, "set_parse_body_config"):  # tornado >= 6.5.5
        httputil.set_parse_body_config(httputil.ParseBodyConfig(
            urlencoded=httputil.ParseUrlEncodedConfig(max_arguments=MAX_URL_ARGUMENTS)))
    if children:
        POOL.start()
    cancel_at_exit()
