"""The threads a session computes in, the generations of its work, and the watch on pages that were closed."""

from __future__ import annotations

import queue
import threading
import time
import weakref
from collections.abc import Callable

from fbr_core.cancel import CancelToken

__all__ = ["Generations", "PageWatch", "WATCH", "Worker", "Workers"]


class Worker:
    """One daemon thread running the calls submitted to it, in order (a stopping server does not wait for it)."""

    def __init__(self, name: str):
        self._calls: queue.SimpleQueue = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._loop, name=name, daemon=True)
        self._thread.start()

    def submit(self, fn, *args) -> None:
        """Run ``fn(*args)`` after the calls submitted before it (``fn`` catches its own failures)."""
        self._calls.put((fn, args))

    def stop(self) -> None:
        """End the thread once the calls before this one are done."""
        self._calls.put(None)

    def join(self, timeout: float) -> bool:
        """Wait up to ``timeout`` s for the thread to end; True if it did."""
        self._thread.join(timeout)
        return not self._thread.is_alive()

    def _loop(self) -> None:
        while True:
            call = self._calls.get()
            if call is None:
                return
            fn, args = call
            fn(*args)


class Workers:
    """A session's named workers ("main": the run the user waits for; "background": the stages behind it; "view":
    the open view's stage), each started on first use; none once :meth:`stop` was called."""

    def __init__(self):
        self._workers: dict | None = {}
        self._stopped: list[Worker] = []
        self._lock = threading.Lock()

    def submit(self, which: str, fn, *args) -> None:
        """Hand ``fn(*args)`` to the worker ``which`` (dropped once the workers are stopped)."""
        with self._lock:
            if self._workers is None:
                return
            worker = self._workers.get(which)
            if worker is None:
                worker = self._workers[which] = Worker(f"fbr-{which}")
        worker.submit(fn, *args)

    def stop(self) -> None:
        """Stop every worker after its current call; later submissions are dropped."""
        with self._lock:
            workers, self._workers = list((self._workers or {}).values()), None
            self._stopped.extend(workers)
        for worker in workers:
            worker.stop()

    def join(self, timeout: float) -> bool:
        """Wait up to ``timeout`` s for the threads of the stopped workers to end; True if every one did."""
        deadline = time.monotonic() + timeout
        with self._lock:
            stopped = list(self._stopped)
        return all([w.join(max(0.0, deadline - time.monotonic())) for w in stopped])


class Generations:
    """The numbered generations of a session's work: each change starts one and cancels the one before.

    Work of generation ``g`` checks :meth:`stale` before it shows anything: a newer change, a closed page or a
    destroyed session makes it stale.
    """

    def __init__(self):
        self.number = 0
        self.token: CancelToken | None = None
        self._lock = threading.Lock()

    def start(self, reason: str = "a newer setting") -> tuple[int, CancelToken]:
        """A new generation and its token (the older one's token is cancelled with ``reason``)."""
        with self._lock:
            self.number += 1
            if self.token is not None:
                self.token.cancel(reason)
            self.token = CancelToken()
            return self.number, self.token

    def current(self) -> tuple[int, CancelToken | None]:
        """The newest generation and its token."""
        with self._lock:
            return self.number, self.token

    def withdraw(self, reason: str) -> None:
        """Cancel the newest generation's work; whatever still runs is stale from now on."""
        with self._lock:
            self.number += 1
            if self.token is not None:
                self.token.cancel(reason)

    def stale(self, gen: int) -> bool:
        """Whether generation ``gen`` is no longer the newest."""
        return gen != self.number


class PageWatch:
    """One daemon thread that withdraws the work of every page gone (closed without its session being destroyed yet:
    Bokeh destroys an unused session 15-30 s later), so that fbr_core's checkpoints stop it within a step.

    Parameters
    ----------
    interval : float
        Seconds between two looks.
    """

    def __init__(self, interval: float = 0.25):
        self.interval = interval
        self._pages: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
        self._lock = threading.Lock()
        self._thread = None

    def add(self, page, wanted: Callable[[], bool], withdraw: Callable[[str], None]) -> None:
        """Watch ``page`` (held weakly): once ``wanted()`` is False, ``withdraw("the page was closed")``."""
        with self._lock:
            self._pages[page] = (weakref.WeakMethod(wanted), weakref.WeakMethod(withdraw))
            if self._thread is None:
                self._thread = threading.Thread(target=self._loop, name="fbr-watch", daemon=True)
                self._thread.start()

    def _loop(self) -> None:
        while True:
            time.sleep(self.interval)
            with self._lock:
                pages = list(self._pages.items())
            for page, (wanted, withdraw) in pages:
                wanted_fn, withdraw_fn = wanted(), withdraw()
                if wanted_fn is None or withdraw_fn is None or not wanted_fn():
                    if withdraw_fn is not None:
                        withdraw_fn("the page was closed")
                    with self._lock:
                        self._pages.pop(page, None)


#: the server's one watch
WATCH = PageWatch()
