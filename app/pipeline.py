"""The work of one change, stage by stage, off the event loop: the main run first, the slower stages after it.

The pipeline watches the session's ``settings`` and ``fd_scheme``: each
change starts a generation (:class:`~app.runtime.workers.Generations`)
whose token cancels the one before, and runs

1. the main run (:func:`app.stages.compute_main`) on the session's "main" worker, shown at once; when it was quick
   and every companion is predicted quick, stage two comes in the same patch;
2. on the "background" worker: stage two (the other controllers, the verdicts, the performance indices), "ready",
   and then every design on the faithful plant; the stage of the open view (the comparison, the map) on the "view"
   worker meanwhile (its children take the background slot first: :attr:`~app.runtime.job.Job.first`).

Each stage's outcome goes into the state on the event loop (:class:`~app.ui.Ui`), where the views react to it
(a view's stage may hand parts of its outcome on the way).  A withdrawn stage (a newer change, a closed page) is
never shown.  The status line says "ready" only when the open view shows what it is for; else it names the view
and what it lacks (computing, failed, nothing to show).
"""

from __future__ import annotations

import time
import traceback
from dataclasses import replace
from functools import partial

from fbr_core.cancel import cancellable, checkpoint
from fbr_core.errors import Cancelled, InputError

from .fields import controllers
from .messages import limit_text
from .runtime.budget import cost_keys, run_seconds, state_count
from .runtime.children import OverLimit
from .runtime.job import Job
from .session import DashboardState, PlantOutcome
from .stages import (
    compute_companions,
    compute_main,
    compute_performance,
    compute_plant,
    compute_verdicts,
    plant_label,
    plant_settings,
    plant_verdicts,
)
from .ui import Ui
from .views.base import Request

__all__ = ["BUSY_AFTER_MS", "QUICK_SECONDS", "SYNC_SECONDS", "SYNC_STATES", "Pipeline", "busy_text", "quick"]

#: the busy mark appears only when the main run takes longer than this (ms)
BUSY_AFTER_MS = 150

#: a first run on at most this many ODE states and predicted to take at most SYNC_SECONDS is computed with the page,
#: any other after it has loaded (the paper's collocation runs have 10 states; 200 states is N = 100 cells)
SYNC_STATES = 200
SYNC_SECONDS = 0.5

#: a main run on at most SYNC_STATES states that took at most this long (s) brings stage two in the same patch
#: (each patch repaints every figure of the view)
QUICK_SECONDS = 0.1

#: stage two already went out with the main run
_DONE = object()


def quick(s, seconds: float) -> bool:
    """Whether stage two goes out with the main run: the main run took at most ``seconds`` and every companion is
    predicted as quick (:func:`app.runtime.budget.run_seconds`)."""
    if state_count(s) > SYNC_STATES or seconds > QUICK_SECONDS:
        return False
    for c in controllers():
        if c == s.controller:
            continue
        try:
            predicted = run_seconds(replace(s, controller=c))
        except InputError:  # a companion refused on these settings is a message, computed at once
            continue
        if predicted is None or predicted > QUICK_SECONDS:
            return False
    return True


def busy_text(s) -> str:
    """The status line while the main run of ``s`` computes."""
    seconds = run_seconds(s)
    about = f" (about {seconds:.0f} s)" if seconds is not None and seconds >= 2 else ""
    return f"simulating {s.controller} loop, {s.method}{about} ..."


def stage_two(s, main_result, job: Job) -> tuple:
    """The companions, the verdicts and the performance indices of the settings ``s``."""
    companions = compute_companions(s, job)
    checkpoint()
    checks = compute_verdicts(s, job)
    perf = compute_performance(s, {s.controller: main_result, **companions})
    checkpoint()
    return companions, checks, perf


class Pipeline:
    """The stages of one session's changes.

    Parameters
    ----------
    state : DashboardState
        The session's state: its ``settings`` and ``fd_scheme`` start the work, the outcomes go into it.
    views : list of View
        The page's views; the open one's stage is computed after stage two.
    ui : Ui
        The session's event loop.
    workers : Workers
        The session's threads.
    wanted : callable
        ``wanted()`` is False once the page is gone.
    active : callable
        ``active()`` is the view whose tab is open.
    plant_view : bool
        Run every design on the faithful plant too.
    children : bool
        Heavy computations may run in child processes.
    cluster : str or None
        The address of the Dask scheduler whose workers compute a view's heavy work (None: this machine).
    """

    def __init__(self, state: DashboardState, views, ui: Ui, workers, wanted, active, plant_view: bool,
                 children: bool, cluster: str | None = None):
        self.state, self.views, self.ui, self.workers = state, views, ui, workers
        self.generations = ui.generations
        self.wanted, self.active = wanted, active
        self.plant_view, self.children, self.cluster = plant_view, children, cluster
        self.stage_shown: dict = {}  # view -> the generation whose stage it shows
        self.failed: dict = {}  # view -> the generation whose stage failed
        self.finished = -1  # the generation whose work is done (its status said)
        state.param.watch(self.schedule, ["settings", "fd_scheme"], onlychanged=False)

    def job(self, token) -> Job:
        """The job of a generation's work: its token, this page's wish for it, the server's children and cluster."""
        return Job(token=token, wanted=self.wanted, children=self.children, cluster=self.cluster)

    def schedule(self, *events) -> None:
        """Start the computation of the state's settings; the older generation's work is cancelled."""
        gen, token = self.generations.start()
        request = Request(self.state.settings, self.state.fd_scheme)
        text = busy_text(request.settings)
        if self.ui.live:  # a text change re-lays the page out in the browser: only say "busy" when it is
            self.ui.later(BUSY_AFTER_MS, self._busy_if_running, gen, text)
            self.workers.submit("main", self.main, gen, self.job(token), request)
        else:
            self.state.say(text, busy=True)
            self.main(gen, self.job(token), request)

    def first(self, onload) -> None:
        """The page's first run: computed with the page when cheap (no empty plots), else once it has loaded
        (``onload(callback)`` runs a callback then), the page showing its progress meanwhile."""
        s = self.state.settings
        request = Request(s, self.state.fd_scheme)
        seconds = run_seconds(s)  # None: refused by the budget, which compute_main says at once
        if state_count(s) <= SYNC_STATES and (seconds is None or seconds <= SYNC_SECONDS):
            gen, token = self.generations.start()
            job = self.job(token)
            main = compute_main(s, job)
            self.ui.delivered = gen
            self.state.accept_main(main)  # part of the page as it is first sent: no empty plots
            onload(lambda: self.workers.submit("main", self.main, gen, job, request, main))
        else:
            self.state.say(busy_text(s), busy=True)
            onload(self.schedule)

    def main(self, gen: int, job: Job, request: Request, main=None) -> None:
        """Stage 1 (unless ``main`` is its outcome already), then the rest on the background worker."""
        try:
            with cancellable(job.token):
                if self.generations.stale(gen):
                    return
                two = None
                if main is None:
                    started = time.perf_counter()
                    main = compute_main(request.settings, job)
                    checkpoint()  # a withdrawn run is never shown
                    if main.result is not None and quick(request.settings, time.perf_counter() - started):
                        two = stage_two(request.settings, main.result, job)  # one patch, one repaint
                    self.ui.call(gen, self.state.accept_main, main, two)
            # from the event loop, after the main run's patch has gone out, so that it does not compete with it
            self.ui.call(gen, self._start_rest, gen, job, request, main.result if two is None else _DONE)
        except Cancelled:
            return
        except Exception as exc:  # the session must keep working whatever happens in a stage
            self._crashed(gen, exc, request.settings)

    def _start_rest(self, gen, job, request, main_result) -> None:
        if self.ui.live:
            self.ui.later(30, self.workers.submit, "background", self.rest, gen, job, request, main_result)
        else:
            self.rest(gen, job, request, main_result)

    def rest(self, gen: int, job: Job, request: Request, main_result) -> None:
        """Stage two (skipped when the main run failed), the open view's stage, "ready", the plant stage."""
        s = request.settings
        try:
            with cancellable(job.token):
                if self.generations.stale(gen):
                    return
                if main_result is not None and main_result is not _DONE:
                    self.ui.call(gen, self.state.say, "simulating the other controllers and the verdicts ...", True)
                    self.ui.call(gen, self.state.accept_companions, *stage_two(s, main_result, job))
                elif main_result is None:  # the run was refused: the comparison view still gets the zero dynamics
                    self.ui.call(gen, self.state.accept_zero_dynamics, compute_verdicts(s, job))
                for view in self._views_with_stages():
                    if self.ui.live:  # beside the plant stage, which lets it go first
                        self.workers.submit("view", self._stage_alone, gen, job, view, request)
                    else:
                        self._stage(gen, job, view, request)
                self.ui.call(gen, self._finish)  # the model's view is done: the plant view says its own progress
                if main_result is not None and self.plant_view:
                    self._plant_stage(gen, job, s)
        except Cancelled:
            return
        except Exception as exc:
            self._crashed(gen, exc, s)

    def _views_with_stages(self) -> list:
        if self.ui.live:
            return [v for v in (self.active(),) if v.has_stage]
        return [v for v in self.views if v.has_stage and v.runs_headless]

    def _stage(self, gen: int, job: Job, view, request: Request) -> None:
        """A view's stage: its status line, its progress in tenths, its outcome shown."""
        text = view.stage_text(request)
        if text:
            self.ui.call(gen, self.state.say, text, True)
        tenths = [0]

        def progress(done, total):
            if total and done * 10 // total > tenths[0]:
                tenths[0] = done * 10 // total
                self.ui.call(gen, self.state.say, view.progress_text(done, total), True)

        shown = partial(self.ui.call, gen, view.show)  # the parts of the outcome, as they come
        try:
            outcome = view.compute(request, replace(job, progress=progress, partial=shown, first=True))
        except Cancelled:
            raise
        except Exception as exc:  # the view's failure: the other stages go on
            self._crashed(gen, exc, request.settings, view)
            return
        checkpoint()
        self.ui.call(gen, self._show_stage, gen, view, outcome)

    def _show_stage(self, gen, view, outcome) -> None:
        self.stage_shown[view] = gen
        view.show(outcome)

    def opened(self, view) -> None:
        """A view's tab opened: its stage is computed for the settings on the page, unless it is there."""
        gen, token = self.generations.current()
        if view.has_stage and token is not None and self.stage_shown.get(view) != gen:
            request = Request(self.state.settings, self.state.fd_scheme)
            self.state.say(view.stage_text(request) or f"{view.title}: computing ...", busy=True)
            self.workers.submit("view", self._stage_alone, gen, self.job(token), view, request)
        elif self.finished == gen:  # the work is done: the status follows the open view
            self._finish()

    def _stage_alone(self, gen, job, view, request) -> None:
        try:
            with cancellable(job.token):
                if not self.generations.stale(gen) and self.stage_shown.get(view) != gen:
                    self._stage(gen, job, view, request)
                    self.ui.call(gen, self._finish)
        except Cancelled:
            return
        except Exception as exc:
            self._crashed(gen, exc, request.settings, view)

    def _plant_stage(self, gen: int, job: Job, s) -> None:
        """Every controller on the faithful plant, shown as each run comes, then their verdicts."""
        label, behind = plant_label(s), job.behind_a_view()
        accept = self.state.accept_plant
        self.ui.call(gen, accept, PlantOutcome(s, label, {}))
        runs = compute_plant(s, behind, on_run=lambda so_far: self.ui.call(gen, accept, PlantOutcome(s, label, so_far)))
        checks = plant_verdicts(plant_settings(s), behind)
        checkpoint()
        self.ui.call(gen, accept, PlantOutcome(s, label, runs, checks))

    def _busy_if_running(self, gen, text) -> None:
        if not self.generations.stale(gen) and self.ui.delivered != gen:
            self.state.say(text, busy=True)

    def _finish(self) -> None:
        """The status line once the work of the settings is done: "ready" and the last run's time when the open
        view shows what it is for, else the view and what it lacks (its stage computing or failed, no data)."""
        view, gen = self.active(), self.generations.number
        self.finished = gen
        if self.failed.get(view) == gen:
            self.state.say(f"{view.title}: failed, see the message")
        elif view.has_stage and self.stage_shown.get(view) != gen:  # its stage waits for the view worker
            self.state.say(f"{view.title}: computing ...", busy=True)
        elif view.missing():
            self.state.say(f"{view.title}: {view.missing()}")
        else:
            r = self.state.result
            took = f"; last run {r.info.get('wall_time', float('nan')):.3g} s ({r.label})" if r is not None else ""
            self.state.say("ready" + took)

    def _crashed(self, gen, exc, s=None, view=None) -> None:
        """A stage (of ``view``) failed with ``exc``: one line in the message box; a child's limit names the keys
        that drive the cost of the settings ``s``."""
        if isinstance(exc, OverLimit):
            text = limit_text(exc.what, exc.limit, cost_keys(s) if s is not None else ())
        else:
            traceback.print_exc()
            text = f"Internal error ({type(exc).__name__}): {exc}"
        self.ui.call(gen, self._internal_error, text, view)

    def _internal_error(self, text, view=None) -> None:
        self.state.message = text
        if view is not None:
            self.failed[view] = self.generations.number
        self._finish()
