"""Cooperative cancellation of long computations.

A caller that may withdraw its work (the dashboard, when a newer setting
arrives, a session closes or the server stops) runs it inside
``with cancellable(token):``; the integrators call :func:`checkpoint` between
segments, samples and steps (and in the right-hand side of large systems),
which raises :class:`~fbr_core.errors.Cancelled` once ``token.cancel()`` was
called from any thread.  Outside such a block :func:`checkpoint` costs one
attribute look-up and never raises.
"""

from __future__ import annotations

import os
import threading
import time
import weakref
from contextlib import contextmanager

from fbr_core.errors import Cancelled

__all__ = ["CancelToken", "cancellable", "checkpoint", "cancel_all", "exit_with_parent", "PARENT_POLL"]

#: seconds between a worker process's looks at its parent (:func:`exit_with_parent`)
PARENT_POLL = 1.0

_local = threading.local()
_live: "weakref.WeakSet[CancelToken]" = weakref.WeakSet()
_live_lock = threading.Lock()


class CancelToken:
    """A flag one thread sets and the computing thread polls."""

    def __init__(self, reason: str = "cancelled"):
        self._event = threading.Event()
        self.reason = reason
        with _live_lock:
            _live.add(self)

    def cancel(self, reason: str | None = None) -> None:
        if reason:
            self.reason = reason
        self._event.set()

    @property
    def cancelled(self) -> bool:
        return self._event.is_set()


@contextmanager
def cancellable(token: CancelToken | None):
    """Run the block with ``token`` polled by every :func:`checkpoint` of this thread."""
    previous = getattr(_local, "token", None)
    _local.token = token
    try:
        yield token
    finally:
        _local.token = previous


def checkpoint() -> None:
    """Raise :class:`Cancelled` if this thread's current token was cancelled."""
    token: CancelToken | None = getattr(_local, "token", None)
    if token is not None and token._event.is_set():
        raise Cancelled(token.reason)


def cancel_all(reason: str = "the server is stopping") -> int:
    """Cancel every live token (at server shutdown); returns how many."""
    with _live_lock:
        tokens = list(_live)
    for t in tokens:
        t.cancel(reason)
    return len(tokens)


def exit_with_parent(parent: int) -> None:
    """In a pool's worker process: exit within :data:`PARENT_POLL` s once ``parent`` (the process that started
    the pool) is gone, killed or timed out, instead of computing on for nobody.

    The worker's own parent is ``parent`` when the pool forks, and the fork server when it uses the
    "forkserver" context: then ``parent`` is watched by its pid, beside the worker's own parent.
    """
    own = os.getppid()

    def gone(pid: int) -> bool:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return True
        except PermissionError:
            return False
        return False

    def watch():
        while True:
            time.sleep(PARENT_POLL)
            if os.getppid() != own or (own != parent and gone(parent)):
                os._exit(1)

    threading.Thread(target=watch, name="fbr-parent-watch", daemon=True).start()
