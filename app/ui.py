"""A session's event loop, as the workers reach it: their calls run there in order, one document patch each."""

from __future__ import annotations

import collections
from functools import partial

from panel.io.document import hold
from panel.io.state import set_curdoc

from .runtime.workers import Generations

__all__ = ["Ui"]


class Ui:
    """The calls of a session's workers on its event loop.

    Parameters
    ----------
    doc : bokeh.document.Document or None
        The session's document; without a served one (tests, scripts) every call runs at once, in the caller.
    generations : Generations
        A call made for a generation that is no longer the newest is dropped.
    """

    def __init__(self, doc, generations: Generations):
        self.doc = doc
        self.generations = generations
        self.live = doc is not None and doc.session_context is not None
        self._queue: collections.deque = collections.deque()
        #: the newest generation a call was made on the page for (its first is always its main run)
        self.delivered = 0

    def call(self, gen: int, fn, *args) -> None:
        """Run ``fn(*args)`` on the event loop, after the calls made before it, unless ``gen`` is stale by then."""
        if not self.live:
            if not self.generations.stale(gen):
                self.delivered = gen
                fn(*args)
            return
        self._queue.append((gen, fn, args))
        self.doc.add_next_tick_callback(self._drain)

    def later(self, milliseconds: float, fn, *args) -> None:
        """Run ``fn(*args)`` on the event loop in ``milliseconds`` (at once without a served document)."""
        if self.live:
            self.doc.add_timeout_callback(partial(fn, *args), milliseconds)
        else:
            fn(*args)

    def _drain(self) -> None:
        # Bokeh may run next-tick callbacks out of order: the queue keeps the calls in order; one message for all
        # the changes of the calls that are due
        with set_curdoc(self.doc), hold(self.doc):
            while self._queue:
                gen, fn, args = self._queue.popleft()
                if not self.generations.stale(gen):
                    self.delivered = gen
                    fn(*args)
