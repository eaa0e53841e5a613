"""Heavy computations in child processes: low priority, bounded in CPU time and memory, killed when withdrawn.

A computation predicted to take more than
:data:`~app.runtime.budget.THREAD_SECONDS` runs in a child process
(:meth:`ChildPool.compute`), so that it never holds the server's
interpreter; a cheaper one runs in the caller's thread.  Each child forks
from one fork server that imported fbr_core, this module and the modules
that registered parts from outside fbr_core; at most
:data:`~app.runtime.budget.MAX_CHILDREN` compute at once, plus one for the
work behind a view (:attr:`~app.runtime.job.Job.background`).  The child
exits by itself when the server dies.
"""

from __future__ import annotations

import multiprocessing
import os
import pickle
import resource
import signal
import threading
import time
from dataclasses import replace
from functools import partial

import numpy as np

from fbr_core.control.base import CONTROLLERS
from fbr_core.errors import (
    Cancelled,
    ControlLawError,
    InputError,
    SimulationError,
    SteadyStateError,
    UnstableDiscretisation,
)
from fbr_core.experiment.settings import FIELDS
from fbr_core.model.base import MODELS
from fbr_core.model.files import load_model
from fbr_core.results import SimulationResult
from fbr_core.spatial.base import SCHEMES
from fbr_core.studies.compare import SchemeError

from ..model_files import registered_files
from .budget import CHILD_CPU_SECONDS, CHILD_MEMORY_BYTES, MAX_CHILDREN, THREAD_SECONDS
from .job import PARTIAL, PROGRESS, Job

__all__ = ["CHILD_ENVIRONMENT", "POOL", "ChildPool", "ChildUnavailable", "OverLimit", "PartsUnknown",
           "load_file_models", "parts", "static_parts"]

#: the environment the fork server is started in (set by app/main.py, the one module that touches the
#: environment), and so every child's: one BLAS thread.  A child's CPU limit counts every thread of it, and
#: OpenBLAS's second thread on this 2-core machine only spins: the MPC's stability map took 68 s of CPU (82 s
#: wall) with two threads, 34 s (34 s wall) with one
CHILD_ENVIRONMENT = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


class ChildUnavailable(RuntimeError):
    """No child process could be started (the fork server failed)."""


class PartsUnknown(ChildUnavailable):
    """A child does not know this process's parts (a part registered by a call, a model file it cannot load): the
    pool computes here while the parts stay these."""


class OverLimit(Exception):
    """A child computation stopped at its CPU-time (``what = "cpu"``, ``limit`` in s) or memory (``"memory"``,
    ``limit`` in bytes) limit."""

    def __init__(self, what: str, limit: float):
        super().__init__(what)
        self.what, self.limit = what, limit


def parts() -> tuple:
    """The parts this process knows: settings keys, schemes, controllers, model presets."""
    return tuple(FIELDS.keys()), SCHEMES.names(), CONTROLLERS.names(), MODELS.names()


def static_parts() -> tuple:
    """:func:`parts` without the model files and the keys only they read: the parts a child knows by its imports."""
    files = set(registered_files())
    own = {k for n in files for k in MODELS[n].keys} - {k for n in MODELS.names() if n not in files
                                                         for k in MODELS[n].keys}
    keys, schemes, controllers, models = parts()
    return (tuple(k for k in keys if k not in own), schemes, controllers,
            tuple(m for m in models if m not in files))


def load_file_models(references) -> None:
    """Load the model files ``references`` in this order (one that cannot be read leaves the parts incomplete,
    which :func:`child_main` then reports)."""
    for ref in references:
        try:
            load_model(ref)
        except InputError:
            continue


def part_modules() -> list[str]:
    """The modules outside fbr_core and app that registered parts: a child imports them too."""
    mods = set().union(*(r.origins() for r in (SCHEMES, CONTROLLERS, MODELS)))
    ours = ("fbr_core", "app")
    return sorted(m for m in mods if m and m != "__main__" and m not in ours and not m.startswith(("fbr_core.", "app.")))


class ChildPool:
    """The server's child processes: one fork server, a bounded number of children at once.

    Parameters
    ----------
    max_children : int
        Children of the main work computing at once; the work behind a view has one more slot of its own.
    cpu_seconds, memory_bytes : float
        What one child may use (memory beyond its size at the start); past it, :class:`OverLimit`.
    """

    def __init__(self, max_children: int = MAX_CHILDREN, cpu_seconds: float = CHILD_CPU_SECONDS,
                 memory_bytes: int = CHILD_MEMORY_BYTES):
        self.limits = (cpu_seconds, memory_bytes)
        self.slots = threading.BoundedSemaphore(max_children)
        self.background_slots = threading.BoundedSemaphore(1)
        #: the parts a child knows: those of the modules imported when the fork server was set up (None before)
        self.known_parts = None
        #: True once a child could not be started, or inside a child (which computes everything itself)
        self.broken = False
        self._unknown: set = set()  # part sets a child did not know (registered by a call, not an import)
        self._context = None
        self._start_lock = threading.Lock()
        self._firsts = 0  # background work of an open view waiting for its slot (Job.first)
        self._firsts_lock = threading.Lock()

    def available(self) -> bool:
        """Whether children may compute: they could be started so far, and no part was registered since the fork
        server was set up (a child knows only the parts its imports register, and loads the model files again)."""
        if self.broken:
            return False
        now = static_parts()
        return (self.known_parts is None or now == self.known_parts) and parts() not in self._unknown

    def compute(self, seconds: float, job: Job, fn, *args):
        """``fn(*args)``: in this thread when predicted to take at most THREAD_SECONDS (or ``job`` keeps its work in
        its thread), else in a child; an argument :data:`~app.runtime.job.PROGRESS` receives ``job``'s progress,
        one :data:`~app.runtime.job.PARTIAL` its parts of the outcome."""
        if self.in_thread(seconds, job):
            return fn(*(job.slot(a) for a in args))
        try:
            return self.run(job, fn, *args)
        except ChildUnavailable as exc:
            # computed here from now on (for unknown parts: while they stay these): slower, but computed
            self.broken = self.broken or not isinstance(exc, PartsUnknown)
            return fn(*(job.slot(a) for a in args))

    def in_thread(self, seconds: float, job: Job) -> bool:
        """Whether a computation predicted to take ``seconds`` runs in the caller's thread (quick, or ``job`` keeps
        its work there, or no child can compute)."""
        return seconds <= THREAD_SECONDS or not job.children or not self.available()

    def start(self) -> None:
        """Start the fork server the children come from (else the first heavy run waits for its imports)."""
        if self.available():
            from multiprocessing import forkserver

            self._mp_context()
            forkserver.ensure_running()

    def _mp_context(self):
        if self._context is None:
            ctx = multiprocessing.get_context("forkserver")
            # each child forks from a server that imported fbr_core, this module, the main script, the modules
            # that registered parts from outside fbr_core (else every child would import them again) and the
            # unit registry a model file's check builds
            ctx.set_forkserver_preload(["__main__", __name__, f"{__package__}.warm", *part_modules()])
            self.known_parts = static_parts()
            self._context = ctx
        return self._context

    def run(self, job: Job, fn, *args):
        """``fn(*args)`` in a child process, at low priority and within the pool's limits.

        Its exceptions are raised here (InputError, SimulationError, ...);
        :class:`OverLimit` when it was stopped at a limit; :class:`Cancelled`
        (after killing it) when ``job`` is withdrawn.  The others wait for a slot.
        """
        slots = self.background_slots if job.background else self.slots
        self._take(slots, job)
        try:
            return self._run(job, fn, args)
        finally:
            slots.release()

    def _take(self, slots, job: Job) -> None:
        """Take one of ``slots`` (:class:`Cancelled` when ``job`` is withdrawn meanwhile); other background work
        lets the open view's (:attr:`~app.runtime.job.Job.first`) take the background slot first."""
        first = job.background and job.first
        with self._firsts_lock:
            self._firsts += first
        try:
            while True:
                if job.withdrawn():
                    raise Cancelled("withdrawn")
                if first or not job.background or not self._firsts:
                    if slots.acquire(timeout=0.05):
                        return
                else:
                    time.sleep(0.05)
        finally:
            with self._firsts_lock:
                self._firsts -= first

    def _run(self, job: Job, fn, args):
        ctx = self._mp_context()
        result_r, result_w = ctx.Pipe(duplex=False)
        alive_r, alive_w = ctx.Pipe(duplex=False)
        payload = pickle.dumps((fn, tuple(picklable(a) for a in args)))  # unpickled once the child knows every part
        proc = ctx.Process(target=child_main, daemon=True, name="fbr-child",
                           args=(result_w, alive_r, payload, self.limits, parts(), registered_files()))
        try:
            with self._start_lock:
                proc.start()
        except (OSError, EOFError, RuntimeError) as exc:
            for conn in (result_r, result_w, alive_r, alive_w):
                conn.close()
            raise ChildUnavailable(str(exc)) from exc
        result_w.close()
        alive_r.close()
        done = False
        try:
            value = self._wait_for(proc, result_r, job)
            done = True
            return value
        finally:
            proc.join(timeout=1.0 if done else 0.0)
            if proc.is_alive():
                proc.kill()
                proc.join()
            result_r.close()
            alive_w.close()

    def _wait_for(self, proc, conn, job: Job):
        while True:
            if job.withdrawn():
                proc.kill()
                raise Cancelled("withdrawn")
            if conn.poll(0.05):
                try:
                    status, payload = conn.recv()
                except EOFError:
                    break
                if status == "ok":
                    return payload
                if status == "progress":
                    job.report(*payload)
                    continue
                if status == "partial":
                    job.deliver(payload)
                    continue
                if status == "limit":
                    raise OverLimit(payload, self.limits[0 if payload == "cpu" else 1])
                if status == "parts":
                    self._unknown.add(payload)
                    raise PartsUnknown("the child does not know every registered part")
                raise rebuilt(status, payload)
            if not proc.is_alive() and not conn.poll():
                break
        proc.join()
        if proc.exitcode in (-signal.SIGXCPU, -signal.SIGKILL):  # RLIMIT_CPU: SIGXCPU at the soft limit, KILL at hard
            raise OverLimit("cpu", self.limits[0])
        raise SimulationError(f"the computation stopped unexpectedly (exit code {proc.exitcode})")


#: the server's one pool of children
POOL = ChildPool()

#: exceptions a child passes back by class (any other arrives as a SimulationError naming its type)
PORTABLE = (SimulationError, UnstableDiscretisation, ControlLawError, SteadyStateError, np.linalg.LinAlgError,
            ValueError, ArithmeticError, Cancelled)


def given(value):
    """``value`` itself (a picklable stand-in for a closure that returns it)."""
    return value


def picklable(obj):
    """``obj`` with every result's profile callable (a closure) replaced by its computed profiles."""
    if isinstance(obj, SimulationResult):
        return replace(obj, profiles=partial(given, (obj.fixed_profile, obj.flowing_profile)))
    if isinstance(obj, SchemeError) and obj.result is not None:
        return replace(obj, result=picklable(obj.result))
    return obj


def portable(exc: BaseException) -> tuple:
    """A child's failure as a picklable ``(status, payload)`` that :func:`rebuilt` turns back into the exception."""
    if isinstance(exc, InputError):
        return ("input", (exc.key, exc.value, exc.allowed))
    if isinstance(exc, MemoryError):
        return ("limit", "memory")
    if type(exc) in PORTABLE:
        return ("error", (type(exc), str(exc)))
    return ("error", (SimulationError, f"{type(exc).__name__}: {exc}"))


def rebuilt(status: str, payload) -> BaseException:
    """The exception a child's ``(status, payload)`` of :func:`portable` stands for (a limit: see
    :meth:`ChildPool._wait_for`)."""
    if status == "input":
        return InputError(*payload)
    cls, text = payload
    return cls(text)


def child_main(conn, alive, payload, limits, expected_parts, files=()) -> None:
    """The body of a child: a watch on the parent, low priority, ``limits`` = (CPU seconds, bytes of memory beyond
    its start), ``fn(*args)`` of the pickled ``payload``, the outcome sent back; ("parts", parts) when it does not
    know the parent's parts (a settings key of a part registered by a function call would not even unpickle).

    The parent's model files ``files`` are loaded first: the settings carry the keys of every one of them."""
    threading.Thread(target=exit_with_parent, args=(alive,), daemon=True).start()
    os.nice(19)  # the lowest priority: the event loop, the browser and the cheap work of other sessions come first
    load_file_models(files)
    if parts() != expected_parts:
        conn.send(("parts", expected_parts))
        return
    fn, args = pickle.loads(payload)
    args = tuple(child_slot(conn, a) for a in args)
    POOL.broken = True  # a child computes everything itself
    cpu, memory = limits
    resource.setrlimit(resource.RLIMIT_CPU, (cpu, cpu + 5))
    with open("/proc/self/statm") as fh:
        size = int(fh.read().split()[0]) * resource.getpagesize()
    resource.setrlimit(resource.RLIMIT_AS, (size + memory, size + memory))
    try:
        outcome = ("ok", picklable(fn(*args)))
    except BaseException as exc:  # noqa: BLE001  (every failure goes back to the parent, which decides)
        outcome = portable(exc)
    try:
        conn.send(outcome)
    except MemoryError:
        conn.send(("limit", "memory"))
    except Exception as exc:  # noqa: BLE001  (a result that cannot be sent)
        conn.send(portable(exc))


def child_slot(conn, arg):
    """``arg``, or for :data:`~app.runtime.job.PROGRESS` and :data:`~app.runtime.job.PARTIAL` a callable that sends
    what it is given to the parent (which passes it to the job's callback)."""
    if arg is PROGRESS:
        return lambda done, total: conn.send(("progress", (done, total)))
    if arg is PARTIAL:
        return lambda value: conn.send(("partial", picklable(value)))
    return arg


def exit_with_parent(alive) -> None:
    """Block until the parent's end of ``alive`` closes (the parent died or is done), then exit at once."""
    try:
        alive.recv()
    except (EOFError, OSError):
        pass
    os._exit(3)
