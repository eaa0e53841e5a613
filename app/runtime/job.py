"""One piece of withdrawable work: what a computation is told, as an argument, about the work it does."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

from fbr_core.cancel import CancelToken

__all__ = ["Job", "PARTIAL", "PROGRESS"]


class _Slot:
    """Marks an argument of a computation that receives a callback of its job (see :data:`PROGRESS`)."""

    def __init__(self, name: str):
        self.name = name

    def __repr__(self) -> str:
        return self.name

    def __reduce__(self):
        return self.name  # unpickled as this module's one instance of that name, in a child process too


#: put in the arguments of :meth:`Job.compute`: replaced by a callable ``progress(done, total)`` that reaches
#: :attr:`Job.progress`, in this thread or from a child process
PROGRESS = _Slot("PROGRESS")
#: put in the arguments of a computation: replaced by a callable ``partial(value)`` that reaches :attr:`Job.partial`
#: (a part of the outcome, shown before the whole is done), in this thread or from a child process
PARTIAL = _Slot("PARTIAL")


@dataclass(frozen=True)
class Job:
    """What a dashboard computation may need to know about the work it is part of.

    Attributes
    ----------
    token : CancelToken or None
        Cancelled when a newer setting, a closed page or a stopping server withdraws the work.
    wanted : callable or None
        ``wanted()`` is False once the page that asked for the work is gone.
    progress : callable or None
        ``progress(done, total)``: how far a long computation is.
    background : bool
        The work stands behind a view (the plant view, the map): a child process of it takes the
        background slot, so that a main run never waits for it.
    children : bool
        Heavy computations may run in a child process (False keeps them in the caller's thread).
    partial : callable or None
        ``partial(value)``: a part of the outcome, as the computation gives it (the points of a map so far).
    first : bool
        The work of the open view's stage: its child takes the background slot before the other background work
        waiting for it (the plant view's runs).
    cluster : str or None
        The address (``tcp://HOST:PORT``) of a Dask scheduler whose workers compute the work that can be spread
        over many points (the map); None: this machine's children.
    """

    token: CancelToken | None = None
    wanted: Callable[[], bool] | None = None
    progress: Callable[[int, int], None] | None = None
    background: bool = False
    children: bool = True
    partial: Callable[[object], None] | None = None
    first: bool = False
    cluster: str | None = None

    def withdrawn(self) -> bool:
        """True when the work was withdrawn: its token cancelled, or no longer wanted (which cancels the token)."""
        if self.token is not None and self.token.cancelled:
            return True
        if self.wanted is not None and not self.wanted():
            if self.token is not None:
                self.token.cancel("the session is gone")
            return True
        return False

    def report(self, done: int, total: int) -> None:
        """Pass ``done`` of ``total`` to :attr:`progress` (nothing without one)."""
        if self.progress is not None:
            self.progress(done, total)

    def deliver(self, value) -> None:
        """Pass a part of the outcome to :attr:`partial` (nothing without one)."""
        if self.partial is not None:
            self.partial(value)

    def slot(self, arg):
        """``arg`` itself, or the callback of this job it marks (:data:`PROGRESS`, :data:`PARTIAL`)."""
        if arg is PROGRESS:
            return self.report
        if arg is PARTIAL:
            return self.deliver
        return arg

    def behind_a_view(self, progress: Callable[[int, int], None] | None = None) -> Job:
        """The same work in the background slot, its progress to ``progress`` (when given)."""
        return replace(self, background=True, progress=progress if progress is not None else self.progress)
