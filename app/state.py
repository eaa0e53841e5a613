"""The dashboard's state: the settings, the last good results, the message. No widgets.

Everything here runs without a server (the tests drive it directly).  The
flat keys of :class:`fbr_core.experiment.settings.Settings` (and their
ranges, units, groups and slider ranges in
:data:`fbr_core.experiment.settings.FIELDS`) are the only names used, and
every choice (controllers, schemes, model presets) is read from the
registries: :data:`SPECS`, :data:`CONTROLS` and :data:`GROUPS` follow the
field table, so a part registered later appears in them.

The work of one change is split into stages so that the view can show the
main run first and the slower companions later:

1. :func:`compute_main` — the run of the settings themselves (and its verdicts);
2. :func:`compute_companions` — the same settings under the other controllers;
3. :func:`compute_comparison` — collocation and finite differences against the reference.

Each stage is a pure function of the settings; :class:`DashboardState`
accepts their outcomes.

Every run is budgeted before it starts (:func:`check_dashboard_budget`:
fbr_core's counts against :data:`DASHBOARD_BUDGET`, and the seconds of
:func:`predicted_seconds` against :data:`DASHBOARD_SECONDS`), refused with
an :class:`~fbr_core.errors.InputError` naming the key that drives the
cost.  A computation predicted to take more than :data:`THREAD_SECONDS`
runs in a child process (:func:`in_child`: low priority, bounded in CPU
time and memory, killed when the work is withdrawn), so that it never holds
the server's interpreter; a cheaper one runs in the caller's thread.  The
caller withdraws work by cancelling the token it runs under
(:func:`working`, :mod:`fbr_core.cancel`): a cancelled computation raises
:class:`~fbr_core.errors.Cancelled` and its result is never cached.
"""

from __future__ import annotations

import collections
import functools
import multiprocessing
import os
import pickle
import resource
import signal
import threading
import time
import urllib.parse
from collections.abc import Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from functools import partial

import numpy as np
import param

from fbr_core.analysis.performance import performance
from fbr_core.analysis.stability import Spectrum
from fbr_core.cancel import CancelToken, cancellable, checkpoint
from fbr_core.control.base import CONTROLLERS
from fbr_core.errors import (
    Cancelled,
    ControlLawError,
    InputError,
    SimulationError,
    SteadyStateError,
    UnstableDiscretisation,
)
from fbr_core.experiment import build, keys
from fbr_core.experiment import verdicts as core_verdicts
from fbr_core.experiment.budget import Budget, check_budget, estimate
from fbr_core.experiment.runner import run, run_closed_loop, spectrum_of
from fbr_core.experiment.scenarios import SCENARIOS
from fbr_core.experiment.settings import FIELDS, GROUP_ORDER, PLANT_PREFIX, Settings, plant_dispersion
from fbr_core.model.base import MODELS
from fbr_core.model.dispersion import peclet
from fbr_core.results import SimulationResult, compacted
from fbr_core.spatial.base import SCHEMES as SCHEME_REGISTRY
from fbr_core.studies.compare import (
    FD_SCHEMES,
    REFERENCE_N,
    Comparison,
    SchemeError,
    open_loop_settings,
    reference_run,
    reference_settings,
    scheme_error,
)
from fbr_core.studies.dispersive_reference import N_START as DISPERSIVE_N_START

__all__ = [
    "CONTROLS",
    "DASHBOARD_BUDGET",
    "DASHBOARD_SECONDS",
    "FAITHFUL_PLANT",
    "GROUPS",
    "SPECS",
    "DashboardState",
    "MainOutcome",
    "OverBudget",
    "budgeted",
    "check_dashboard_budget",
    "compute_companions",
    "compute_comparison",
    "compute_main",
    "compute_performance",
    "compute_plant",
    "compute_verdicts",
    "computed",
    "controllers",
    "cost_key",
    "default_scenario",
    "describe_failure",
    "groups",
    "in_child",
    "model_field_keys",
    "plant_label",
    "plant_run",
    "plant_settings",
    "plant_verdicts",
    "predicted_seconds",
    "query_to_values",
    "run_key",
    "run_seconds",
    "settings_to_query",
    "start_children",
    "state_count",
    "withdrawn",
    "working",
]

#: the one state count (ODE states a run integrates): :func:`fbr_core.experiment.build.state_count`
state_count = build.state_count


class _Specs(Mapping):
    """key -> :class:`~fbr_core.fields.FieldSpec` of every setting, read live from :data:`FIELDS`."""

    def __getitem__(self, key):
        if not isinstance(key, str) or not FIELDS.has(key):
            raise KeyError(key)
        return FIELDS.spec(key)

    def __iter__(self):
        return iter(FIELDS.keys())

    def __len__(self):
        return len(FIELDS)


class _Controls(Mapping):
    """key -> slider range ``(start, end, step)`` of every setting whose field declares a ``ui``."""

    def __getitem__(self, key):
        ui = SPECS[key].ui
        if ui is None:
            raise KeyError(key)
        return tuple(ui)

    def __iter__(self):
        return (f.key for f in FIELDS if f.ui is not None)

    def __len__(self):
        return sum(1 for _ in self)


class _Groups(Sequence):
    """The control groups :func:`groups` gives, recomputed on each use (a part registered later joins)."""

    def __getitem__(self, i):
        return groups()[i]

    def __len__(self):
        return len(groups())


#: every setting's field, by key (follows the registries)
SPECS: Mapping = _Specs()

#: slider range (start, end, step) per key, from each field's ``ui`` (always inside the range the field allows)
CONTROLS: Mapping = _Controls()


def group_title(group: str) -> str:
    """The card title of a field's ``group``: the entry of GROUP_ORDER it names (any case), else itself."""
    for title in GROUP_ORDER:
        if title.lower() == group.lower():
            return title
    return group or "Other"


def groups() -> tuple:
    """Control groups in display order: ``((title, keys), ...)``.

    The titles of :data:`~fbr_core.experiment.settings.GROUP_ORDER` first,
    then any other group in the order its first field appears; the keys of
    a group (choices included) in :data:`FIELDS` order.
    """
    by_title: dict = {title: [] for title in GROUP_ORDER}
    for f in FIELDS:
        by_title.setdefault(group_title(f.group), []).append(f.key)
    return tuple((title, tuple(ks)) for title, ks in by_title.items() if ks)


#: control groups in display order: (title, keys), follows the registries (see :func:`groups`)
GROUPS: Sequence = _Groups()


def available(key: str) -> bool:
    """True when ``key`` is a setting of this fbr_core (a part's keys arrive with its registration)."""
    return isinstance(key, str) and FIELDS.has(key)


def default_scenario() -> str:
    """The preset the dashboard opens with: the paper's adaptive-control run when it exists."""
    for name in ("fig5", "fig3"):
        if name in SCENARIOS:
            return name
    return next(iter(SCENARIOS))


def controllers() -> tuple:
    """The registered controllers' names, in registration order."""
    return CONTROLLERS.names()


def model_field_keys() -> dict:
    """key -> names of the model presets that read it, for every preset field (shown with its preset only)."""
    out: dict = {}
    for name in MODELS.names():
        for k in MODELS[name].keys:
            out.setdefault(k, []).append(name)
    return {k: tuple(v) for k, v in out.items()}


def _coerced(key: str, value):
    """The value parsed as the setting ``key`` expects (a URL gives strings); unparsable values stay raw."""
    try:
        return SPECS[key].coerce(value) if key in SPECS else value
    except InputError:
        return value


# ---------------------------------------------------------------- URL

def settings_to_query(s: Settings, scenario: str, extra: dict | None = None) -> str:
    """``?scenario=NAME&key=value...`` with only the keys that differ from the scenario's settings."""
    base = SCENARIOS[scenario].settings() if scenario in SCENARIOS else Settings()
    pairs = [("scenario", scenario)]
    for key in SPECS:
        v, b = getattr(s, key), getattr(base, key)
        if v != b:
            pairs.append((key, "auto" if v is None else repr(v) if isinstance(v, float) else str(v)))
    for key, v in (extra or {}).items():
        pairs.append((key, str(v)))
    return "?" + urllib.parse.urlencode(pairs)


def query_to_values(query: dict) -> tuple[str | None, dict, dict]:
    """Split URL query arguments into (scenario, settings overrides, other arguments).

    ``query`` maps a name to a string, bytes, or a list of them (the last one wins).
    """
    def last(v):
        if isinstance(v, (list, tuple)):
            v = v[-1] if v else ""
        return v.decode() if isinstance(v, bytes) else str(v)

    flat = {k: last(v) for k, v in query.items()}
    scenario = flat.pop("scenario", None)
    overrides = {k: v for k, v in flat.items() if available(k)}
    others = {k: v for k, v in flat.items() if not available(k)}
    return scenario, overrides, others


# ---------------------------------------------------------------- stages

def _short(text: str, most: int = 80) -> str:
    return text if len(text) <= most else text[: most // 2] + "..."


def describe_failure(exc: BaseException) -> str:
    """One message for a failed run: what happened and what to change."""
    if isinstance(exc, OverBudget):
        return f"Too heavy for the dashboard, not simulated: {exc}. Change {_short(str(exc.key))}."
    if isinstance(exc, InputError):
        return f"Bad setting: {exc}. Change {_short(str(exc.key))}."
    if isinstance(exc, UnstableDiscretisation):
        return f"Unstable discretisation, not simulated: {exc}."
    if isinstance(exc, SteadyStateError):
        return f"No steady state to start from: {exc}. Change the model or the discretisation."
    if isinstance(exc, SimulationError):
        return f"The simulation failed: {exc}."
    return f"The computation failed ({type(exc).__name__}): {exc}."


@dataclass
class MainOutcome:
    """Stage 1: the run of the settings and the verdicts that go with it."""

    settings: Settings
    result: SimulationResult | None
    spectrum: Spectrum | None
    error: str = ""
    warnings: tuple = ()
    elapsed: float = 0.0
    failure: str = ""  # a closed loop that broke down part way (the result holds it up to there)
    extras: dict = field(default_factory=dict)


def _bound_warnings(s: Settings, res: SimulationResult) -> tuple:
    """Warn when F sits on a bound (the controller asks for more than the pump gives).

    The hint how to make the loop gentler is the controller's own (``ControllerSpec.slower``).
    """
    spec = CONTROLLERS[s.controller]
    if not spec.closed_loop:
        return ()
    dt = np.diff(res.t, prepend=res.t[0])
    slower = spec.slower(spec.params(s), s.Ts)
    lower_hint = (f"lower Fmin or try {slower}" if s.Fmin > 0 else f"the loop asks for a negative flow: try {slower}")
    out = []
    for key, word, hint in (("Fmax", "upper", f"raise Fmax or try {slower}"), ("Fmin", "lower", lower_hint)):
        bound = getattr(s, key)
        on = np.abs(res.F - bound) <= 1e-9 + 1e-6 * abs(bound)
        if np.any(on):
            hours = float(np.sum(dt[on]))
            out.append(f"F sat on its {word} bound {key} = {bound:g} m^3/h for {hours:.3g} h "
                       f"(first at t = {res.t[on][0]:.4g} h): {hint}.")
    return tuple(out)


def run_key(s: Settings) -> Settings:
    """``s`` with every key a run of it does not read reset to the default: equal keys, equal runs.

    The unread keys come from the registries
    (:func:`fbr_core.experiment.keys.unused_keys`): a change of lam re-runs
    the adaptive loop but finds the PI and the open-loop runs in the cache,
    a change of p leaves every finite-difference run and the reference
    where they are, and a two_step parameter does not touch a digester run.
    """
    key = replace(s, **{k: SPECS[k].default for k in keys.unused_keys(s)})
    return replace(key, dt_out=output_interval(key))


#: most stored values (output times x states) one dashboard run may hold: 1.5e6 floats = 12 MB
MAX_STORED_VALUES = 1_500_000


def output_interval(s: Settings) -> float:
    """``dt_out``, widened (to a whole multiple of it) when the run would store more than MAX_STORED_VALUES.

    A 250-h run on 5000 finite-difference points at the paper's 0.1 h would
    hold 250 MB; the dashboard shows it at a coarser output grid instead and
    says so (:func:`thinning_note`).
    """
    samples = s.t_end / s.dt_out + 1
    factor = int(np.ceil(samples * state_count(s) / MAX_STORED_VALUES))
    if factor <= 1:
        return s.dt_out
    return min(s.dt_out * factor, s.t_end)


def thinning_note(s: Settings) -> str:
    """A warning when :func:`output_interval` widened the output grid of ``s``; empty otherwise."""
    dt = output_interval(s)
    if dt == s.dt_out:
        return ""
    return (f"Output every {dt:.3g} h instead of {s.dt_out:g} h: {state_count(s)} states at every {s.dt_out:g} h "
            f"would hold more than {MAX_STORED_VALUES * 8 / 1e6:.0f} MB for this session; lower N or plant_N for "
            "a finer output grid.")


# ---------------------------------------------------------------- budget

#: fbr_core's counts (:mod:`fbr_core.experiment.budget`) a dashboard run may reach, tighter than its CLI_BUDGET:
#: 160 MB of values before a run is compacted (a main run's output grid is widened to MAX_STORED_VALUES, the
#: comparison's reference keeps the common grid); the sampled work and the reference's cell-steps of about
#: DASHBOARD_SECONDS of computing (:func:`predicted_seconds`)
DASHBOARD_BUDGET = Budget(stored=2e7, sample_work=2e6, reference_work=6e8, reference_steps=1.5e5)

#: seconds of computing a dashboard run may be predicted to take (:func:`predicted_seconds`); more is refused
DASHBOARD_SECONDS = 25.0

#: a computation predicted to take more seconds than this runs in a child process (:func:`in_child`)
THREAD_SECONDS = 0.5

#: CPU seconds and bytes of memory (beyond its start) a child may use; past them it is stopped and the run refused
CHILD_CPU_SECONDS = 30
CHILD_MEMORY_BYTES = 2 * 2**30

#: children computing at once, server-wide: one core fewer than the machine has (at least one, at most two), so
#: that one core stays with the event loop, the browsers and the cheap work of every session (with two children
#: on this 2-core machine a light session's key press took 2.3x its idle time beside a heavy session that runs
#: every controller's 20000-sample companion); more wait for a slot, so that many heavy links at once take at
#: most this many times CHILD_MEMORY_BYTES
MAX_CHILDREN = max(1, min(2, (os.cpu_count() or 1) - 1))


def _model_states(s: Settings) -> int:
    """ODE states of the controller's model (the plant's when the loop runs on its own model)."""
    return state_count(s) if s.plant == "same" else state_count(replace(s, plant="same"))


def predicted_seconds(s: Settings) -> float:
    """Seconds of computing a run of ``s`` is expected to take on one core of this machine.

    A cost model of the counts of :func:`fbr_core.experiment.budget.estimate`,
    fitted to measured runs (2-core machine, one core per run; the
    measurements are in tests/test_app_limits.py's docstring):

    * the characteristics reference: 0.6 s + 140 us per time step + 20 ns per cell-step;
    * a sampled loop, per sample: 1 ms, 5 ms more on a plant other than the
      model, 13 us per plant state and 0.12 us per squared model state;
    * a continuous loop, per hour: 7 us per plant state and 20 ns per squared model state;
    * an open loop by the method of lines, per hour: 1 us per state and 25 ps per squared state.
    """
    e = estimate(s)
    if not SCHEME_REGISTRY[s.method].ode:
        return 0.6 + 1.4e-4 * e.reference_steps + 2e-8 * e.reference_work
    n = e.states
    if not CONTROLLERS[s.controller].closed_loop:
        return s.t_end * (1e-6 * n + 2.5e-11 * n * n)
    m = _model_states(s)
    if e.samples:
        return e.samples * (1e-3 + (5e-3 if s.plant != "same" else 0.0) + 1.3e-5 * n + 1.2e-7 * m * m)
    return s.t_end * (7e-6 * n + 2e-8 * m * m)


def cost_key(s: Settings) -> str:
    """The setting that drives the cost of a run of ``s``.

    ``Ts`` for a sampled loop whose samples themselves cost most, ``A`` for
    a reference on a bed narrower than 1e-3 m^2 (its time step is dz A / F0),
    else the grid of the system the run integrates (``N``, ``plant_N``,
    ``p``: the scheme's integer field), else ``t_end``.
    """
    e = estimate(s)
    if e.reference_work and s.A < 1e-3:
        return "A"
    if e.samples and e.samples * 1e-3 >= 0.5 * predicted_seconds(s):
        return "Ts"
    spec, _ = build.simulated_system_spec(s)
    grid = next((f.key for f in spec.fields if f.kind == "int"), None)
    if grid is None:
        return "t_end"
    on_plant = CONTROLLERS[s.controller].closed_loop and s.plant != "same"
    return PLANT_PREFIX + grid if on_plant else grid


class OverBudget(InputError):
    """A run the dashboard does not start (or stopped): too heavy for it, not a bad value (fbr simulate runs it)."""


def _lighter(key: str) -> str:
    """What to change to make a run lighter."""
    return "raise Ts or shorten t_end" if key == "Ts" else f"lower {key} or shorten t_end"


class _Refusals:
    """Runs refused after they were started (a child stopped at its limits): refused at once next time."""

    def __init__(self, max_items: int = 256):
        self._data: collections.OrderedDict = collections.OrderedDict()
        self._lock = threading.Lock()
        self.max_items = max_items

    def add(self, key: Settings, error: InputError) -> None:
        with self._lock:
            self._data[key] = (error.key, error.value, error.allowed)
            while len(self._data) > self.max_items:
                self._data.popitem(last=False)

    def check(self, key: Settings) -> None:
        with self._lock:
            found = self._data.get(key)
        if found is not None:
            raise OverBudget(*found)


#: the runs a child could not finish within CHILD_CPU_SECONDS or CHILD_MEMORY_BYTES
REFUSED = _Refusals()


def check_dashboard_budget(s: Settings) -> float:
    """The predicted seconds of a run of ``s`` (a run key); :class:`OverBudget` naming the key when it is too heavy.

    :func:`predicted_seconds` against :data:`DASHBOARD_SECONDS` first (the
    message names the key that drives the cost, :func:`cost_key`), then
    fbr_core's counts against :data:`DASHBOARD_BUDGET` (its messages name
    dt_out, Ts, A or N), then the runs a child already failed to finish.
    """
    seconds = predicted_seconds(s)
    if seconds > DASHBOARD_SECONDS:
        key = cost_key(s)
        raise OverBudget(key, getattr(s, key), f"makes this run take about {seconds:.3g} s of computing, more than "
                         f"the dashboard's {DASHBOARD_SECONDS:g} s: {_lighter(key)} (fbr simulate runs it)")
    try:
        check_budget(s, DASHBOARD_BUDGET)
    except InputError as exc:
        raise OverBudget(exc.key, exc.value, exc.allowed) from None
    REFUSED.check(s)
    return seconds


def run_seconds(s: Settings) -> float | None:
    """Predicted seconds of the run of ``s`` in the dashboard (its run key); None when the budget refuses it."""
    try:
        return check_dashboard_budget(run_key(s))
    except InputError:
        return None


def _over_limit(key: Settings, what: str) -> OverBudget:
    k = cost_key(key)
    limit = f"{CHILD_CPU_SECONDS} s of computing" if what == "cpu" else f"{CHILD_MEMORY_BYTES / 2**30:g} GB of memory"
    return OverBudget(k, getattr(key, k), f"makes this run need more than {limit}, the dashboard's limit: "
                      f"{_lighter(k)} (fbr simulate runs it)")


class OverLimit(Exception):
    """A child computation stopped at its CPU-time (``what = "cpu"``) or memory (``"memory"``) limit."""

    def __init__(self, what: str):
        super().__init__(what)
        self.what = what


def budgeted(key: Settings, fn, *args):
    """``fn(*args)``, the computation of the run ``key``, within the dashboard's budget.

    Refused up front by :func:`check_dashboard_budget`; run here or in a
    child by :func:`computed`; a child stopped at its limits makes the
    run refused (and remembered in :data:`REFUSED`).
    """
    seconds = check_dashboard_budget(key)
    try:
        return computed(seconds, fn, *args)
    except OverLimit as exc:
        error = _over_limit(key, exc.what)
        REFUSED.add(key, error)
        raise error from None


# ---------------------------------------------------------------- work off the event loop

#: run predicted-heavy computations in child processes; FBR_DASHBOARD_CHILDREN=0 keeps them in the threads
CHILDREN = os.environ.get("FBR_DASHBOARD_CHILDREN", "1") != "0"

_job = threading.local()  # (token, wanted) of the work this thread does (:func:`working`)


def _parts() -> tuple:
    return tuple(FIELDS.keys()), SCHEME_REGISTRY.names(), CONTROLLERS.names(), MODELS.names()


def _part_modules() -> list[str]:
    """The modules outside fbr_core and app that registered parts: a child imports them too."""
    mods = set().union(*(r.origins() for r in (SCHEME_REGISTRY, CONTROLLERS, MODELS)))
    return sorted(m for m in mods if m and m != "__main__" and not m.startswith(("fbr_core", "app")))


_PARTS = _parts()  # the parts a child process knows (it imports what this process had imported)
_UNKNOWN: set = set()  # part sets a child did not know (registered by a function call, not by an import)
_context: list = []
_broken: list = []  # not empty once a child could not be started
_start_lock = threading.Lock()
_slots = threading.BoundedSemaphore(MAX_CHILDREN)
#: the children of the stages behind a view (the plant view, the map) have their own slot: a main run never
#: waits for them (they run at the lowest priority, so they take what the main work leaves of the cores)
_background_slots = threading.BoundedSemaphore(1)


@contextmanager
def working(token: CancelToken | None, wanted=None):
    """Run the block as withdrawable work.

    fbr_core's :func:`~fbr_core.cancel.checkpoint` calls in this thread
    raise :class:`Cancelled` once ``token`` is cancelled; a child started
    by :func:`in_child` is killed as soon as ``token`` is cancelled or
    ``wanted()`` (if given) returns False.
    """
    previous = getattr(_job, "current", None)
    _job.current = (token, wanted)
    try:
        with cancellable(token):
            yield token
    finally:
        _job.current = previous


_progress_conn: list = []  # in a child: the pipe its progress goes back through


@contextmanager
def _job_setting(name: str, value, default=None):
    """Within the block, this thread's ``_job.<name>`` is ``value`` (the previous value afterwards)."""
    previous = getattr(_job, name, default)
    setattr(_job, name, value)
    try:
        yield
    finally:
        setattr(_job, name, previous)


def progress_to(callback):
    """Within the block, :func:`report_progress` in this thread (or in a child it starts) calls ``callback``."""
    return _job_setting("progress", callback)


def report_progress(done: int, total: int) -> None:
    """How far a long computation is (``done`` of ``total``): to the callback of :func:`progress_to`, from a
    child process through its pipe."""
    if _progress_conn:
        _progress_conn[0].send(("progress", (done, total)))
        return
    callback = getattr(_job, "progress", None)
    if callback is not None:
        callback(done, total)


def withdrawn() -> bool:
    """True when the work of this thread was withdrawn (its token cancelled, or no longer wanted)."""
    token, wanted = getattr(_job, "current", None) or (None, None)
    if token is not None and token.cancelled:
        return True
    if wanted is not None and not wanted():
        if token is not None:
            token.cancel("the session is gone")
        return True
    return False


def computed(seconds: float, fn, *args):
    """``fn(*args)``: in this thread when predicted to take at most THREAD_SECONDS, else in a child process."""
    if seconds <= THREAD_SECONDS or not children_available():
        return fn(*args)
    try:
        return in_child(fn, *args)
    except ChildUnavailable:
        _broken.append(True)  # computed here from now on: slower for the other sessions, but computed
        return fn(*args)


def children_available() -> bool:
    """True when child processes may compute: switched on, they could be started so far, and no part was registered
    since this module was imported (a child knows only the parts its imports register)."""
    return CHILDREN and not _broken and _parts() == _PARTS and _parts() not in _UNKNOWN


class ChildUnavailable(RuntimeError):
    """No child process could be started (the fork server failed)."""


def _mp_context():
    if not _context:
        ctx = multiprocessing.get_context("forkserver")
        # each child forks from a server that imported fbr_core, this module and the main script once (else every
        # child would run the main script again: the `panel` command imports all of Panel, seconds per child)
        # and the modules that registered parts from outside fbr_core (a plug-in's scheme, a test's toy parts)
        ctx.set_forkserver_preload(["__main__", __name__, *_part_modules()])
        _context.append(ctx)
    return _context[0]


def start_children() -> None:
    """Start the fork server the children come from (else the first heavy run waits for its imports)."""
    if children_available():
        from multiprocessing import forkserver

        _mp_context()
        forkserver.ensure_running()


def in_child(fn, *args):
    """``fn(*args)`` in a child process, at low priority and within CHILD_CPU_SECONDS and CHILD_MEMORY_BYTES.

    Its exceptions are raised here (InputError, SimulationError, ...);
    :class:`OverLimit` when it was stopped at a limit; :class:`Cancelled`
    (after killing it) when this thread's work is withdrawn (:func:`working`).
    The child exits by itself when this process dies.  At most
    :data:`MAX_CHILDREN` compute at once; the others wait for a slot.
    """
    slots = _background_slots if getattr(_job, "background", False) else _slots
    while not slots.acquire(timeout=0.05):
        if withdrawn():
            raise Cancelled("withdrawn")
    try:
        return _in_child(fn, args)
    finally:
        slots.release()


def background():
    """Within the block, this thread's child computations take the background slot (see :func:`in_child`)."""
    return _job_setting("background", True, False)


def _in_child(fn, args):
    ctx = _mp_context()
    result_r, result_w = ctx.Pipe(duplex=False)
    alive_r, alive_w = ctx.Pipe(duplex=False)
    args = tuple(_picklable(a) for a in args)
    limits = (CHILD_CPU_SECONDS, CHILD_MEMORY_BYTES)
    job = pickle.dumps((fn, args))  # unpickled by the child once it has checked that it knows every part
    proc = ctx.Process(target=_child_main, args=(result_w, alive_r, job, limits, _parts()), daemon=True,
                       name="fbr-child")
    try:
        with _start_lock:
            proc.start()
    except (OSError, EOFError, RuntimeError) as exc:
        for conn in (result_r, result_w, alive_r, alive_w):
            conn.close()
        raise ChildUnavailable(str(exc)) from exc
    result_w.close()
    alive_r.close()
    done = False
    try:
        value = _wait_for(proc, result_r)
        done = True
        return value
    finally:
        proc.join(timeout=1.0 if done else 0.0)
        if proc.is_alive():
            proc.kill()
            proc.join()
        result_r.close()
        alive_w.close()


def _wait_for(proc, conn):
    while True:
        if withdrawn():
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
                report_progress(*payload)
                continue
            if status == "parts":
                _UNKNOWN.add(payload)
                raise ChildUnavailable("the child does not know every registered part")
            raise _rebuilt(status, payload)
        if not proc.is_alive() and not conn.poll():
            break
    proc.join()
    if proc.exitcode in (-signal.SIGXCPU, -signal.SIGKILL):  # RLIMIT_CPU: SIGXCPU at the soft limit, KILL at the hard
        raise OverLimit("cpu")
    raise SimulationError(f"the computation stopped unexpectedly (exit code {proc.exitcode})")


#: exceptions a child passes back by class (any other arrives as a SimulationError naming its type)
_PORTABLE = (SimulationError, UnstableDiscretisation, ControlLawError, SteadyStateError, np.linalg.LinAlgError,
             ValueError, ArithmeticError, Cancelled)


def _given(value):
    return value


def _picklable(obj):
    """``obj`` with every result's profile callable (a closure) replaced by its computed profiles."""
    if isinstance(obj, SimulationResult):
        return replace(obj, profiles=partial(_given, (obj.fixed_profile, obj.flowing_profile)))
    if isinstance(obj, SchemeError) and obj.result is not None:
        return replace(obj, result=_picklable(obj.result))
    return obj


def _portable(exc: BaseException) -> tuple:
    if isinstance(exc, InputError):
        return ("input", (exc.key, exc.value, exc.allowed))
    if isinstance(exc, MemoryError):
        return ("limit", "memory")
    if type(exc) in _PORTABLE:
        return ("error", (type(exc), str(exc)))
    return ("error", (SimulationError, f"{type(exc).__name__}: {exc}"))


def _rebuilt(status: str, payload) -> BaseException:
    if status == "input":
        return InputError(*payload)
    if status == "limit":
        return OverLimit(payload)
    cls, text = payload
    return cls(text)


def _child_main(conn, alive, job, limits, parts) -> None:
    """The body of a child: a watch on the parent, low priority, ``limits`` = (CPU seconds, bytes of memory beyond
    its start), ``fn(*args)`` of the pickled ``job``, the outcome sent back; ("parts", parts) when it does not know
    the parent's ``parts`` (a settings key of a part registered by a function call would not even unpickle)."""
    if _parts() != parts:
        conn.send(("parts", parts))
        return
    fn, args = pickle.loads(job)
    _progress_conn.append(conn)
    threading.Thread(target=_exit_with_parent, args=(alive,), daemon=True).start()
    _broken.append(True)  # a child computes everything itself
    os.nice(19)  # the lowest priority: the event loop, the browser and the cheap work of other sessions come first
    cpu, memory = limits
    resource.setrlimit(resource.RLIMIT_CPU, (cpu, cpu + 5))
    with open("/proc/self/statm") as fh:
        size = int(fh.read().split()[0]) * resource.getpagesize()
    resource.setrlimit(resource.RLIMIT_AS, (size + memory, size + memory))
    try:
        outcome = ("ok", _picklable(fn(*args)))
    except BaseException as exc:  # noqa: BLE001  (every failure goes back to the parent, which decides)
        outcome = _portable(exc)
    try:
        conn.send(outcome)
    except MemoryError:
        conn.send(("limit", "memory"))
    except Exception as exc:  # noqa: BLE001  (a result that cannot be sent)
        conn.send(_portable(exc))


def _exit_with_parent(alive) -> None:
    try:
        alive.recv()
    except (EOFError, OSError):
        pass
    os._exit(3)


def _nbytes(obj) -> int:
    """Bytes of the arrays a result (or a comparison of results) holds."""
    if isinstance(obj, SimulationResult):
        arrays = [obj.t, obj.xi1, obj.xi2, obj.inlet, obj.F, *obj.signals.values()]
        # the profiles on z_fine are computed on first access: count them as if they were
        profiles = obj.t.size * (obj.xi1.shape[1] + obj.xi2.shape[1]) * obj.z_fine.size * 8
        return int(sum(np.asarray(a).nbytes for a in arrays)) + profiles
    if isinstance(obj, SchemeError):
        return _nbytes(obj.result) if obj.result is not None else 0
    if isinstance(obj, Comparison):
        return sum(_nbytes(e) for e in (obj.collocation, obj.fd))
    return 0


class ResultCache:
    """Least-recently-used cache of pure results, bounded in entries and in bytes (thread-safe).

    Keys are frozen settings, so sessions share computed numbers and never
    state.  A value larger than half the budget is returned but not kept.
    """

    def __init__(self, max_bytes: float, max_items: int):
        self.max_bytes, self.max_items = int(max_bytes), int(max_items)
        self._data: collections.OrderedDict = collections.OrderedDict()
        self._sizes: dict = {}
        self._lock = threading.Lock()

    @property
    def nbytes(self) -> int:
        return sum(self._sizes.values())

    def __len__(self) -> int:
        return len(self._data)

    def get(self, key, compute):
        with self._lock:
            if key in self._data:
                self._data.move_to_end(key)
                return self._data[key]
        value = compute()  # outside the lock: other keys stay available meanwhile
        size = _nbytes(value)
        if size <= self.max_bytes // 2:
            with self._lock:
                self._data[key] = value
                self._sizes[key] = size
                self._data.move_to_end(key)
                while len(self._data) > self.max_items or self.nbytes > self.max_bytes:
                    old, _ = self._data.popitem(last=False)
                    self._sizes.pop(old, None)
        return value


#: the server-wide caches (72 MB at most together).  Cached results are compacted (node values at about 101
#: nodes: fbr_core.results.compacted), so the default view's reference (250 h on 400 cells) holds 8 MB.
RUNS = ResultCache(24e6, 32)
#: the plant view's runs, thinned (app.state.thinned: the outlet, and the profiles at 41 points of z)
PLANT_RUNS = ResultCache(24e6, 64)
REFERENCES = ResultCache(20e6, 8)
#: one scheme of the comparison view measured against the reference (a SchemeError), keyed by its run_key
SCHEMES = ResultCache(28e6, 32)


def _run_uncached(key: Settings) -> SimulationResult:
    if CONTROLLERS[key.controller].closed_loop:
        # a loop that breaks down is shown up to the failure (info["failure"] says why), not hidden
        return compacted(run_closed_loop(key, on_failure="truncate"))
    return compacted(run(key))


def cached_run(s: Settings) -> SimulationResult:
    """``run(s)`` through the cache keyed by :func:`run_key` (pure: sessions share results, never state).

    A run beyond the dashboard's budget raises :class:`InputError` (:func:`budgeted`); a heavy one is
    computed in a child process.
    """
    key = run_key(s)
    return RUNS.get(key, lambda: budgeted(key, _run_uncached, key))


def compute_main(s: Settings) -> MainOutcome:
    """Stage 1: ``run(s)`` and the spectrum of its discretisation; failures become a message."""
    start = time.perf_counter()
    spec = None
    try:
        if SCHEME_REGISTRY[s.method].ode:  # a reference solver has no discretised system to take a spectrum of
            spec = spectrum_of(s)
        res = cached_run(s)
        if not res.is_finite():
            raise SimulationError(f"{res.label}: the solution is not finite; choose a stable discretisation")
    except (InputError, SimulationError, SteadyStateError, np.linalg.LinAlgError, ValueError) as exc:
        return MainOutcome(s, None, spec, error=describe_failure(exc), elapsed=time.perf_counter() - start)
    failure = res.info.get("failure", "")
    if failure:
        failure = (f"The closed loop broke down at t = {res.t[-1]:.4g} h: {failure}. The plots show the run up to "
                   "the failure: this is not a working design.")
    notes = tuple(n for n in (thinning_note(s),) if n)
    return MainOutcome(s, res, spec, error="", warnings=notes + _bound_warnings(s, res),
                       elapsed=time.perf_counter() - start,
                       failure=failure)


#: largest ODE state count for which the other controllers' runs are simulated beside the main one
COMPANION_MAX_STATES = 1000


def compute_companions(s: Settings, max_states: int = COMPANION_MAX_STATES) -> dict:
    """Stage 2: the settings under every other controller, ``{controller: result or message}``.

    A closed loop that would integrate more than ``max_states`` states
    (:func:`state_count`) is not simulated beside the main run.
    """
    out = {}
    for c in controllers():
        if c == s.controller:
            continue
        try:
            sc = replace(s, controller=c)  # refused (InputError) where a closed loop cannot run, e.g. characteristics
            n = state_count(sc)
        except Cancelled:
            raise
        except _FAILURES as exc:
            out[c] = describe_failure(exc)
            continue
        if n > max_states and CONTROLLERS[c].closed_loop:
            out[c] = (f"not simulated beside the main run: {n} states (more than {max_states}) would take "
                      f"minutes; choose controller={c} to run it")
            continue
        out.update(_companion(sc, c))
    return out


def _companion(sc: Settings, c: str, get=None) -> dict:
    """``{c: result or message}`` (and ``{c}_failure`` when the loop broke down) for one companion run
    (``get``: how the run is computed, by default :func:`cached_run`)."""
    try:
        res = (get or cached_run)(sc)
    except (InputError, SimulationError, SteadyStateError, np.linalg.LinAlgError, ValueError) as exc:
        return {c: describe_failure(exc)}
    if res.info.get("failure"):
        return {c: res, f"{c}_failure": f"broke down at t = {res.t[-1]:.4g} h: {res.info['failure']}"}
    return {c: res if res.is_finite() else "the solution is not finite"}


#: run every design on the faithful plant too (the plant view); FBR_DASHBOARD_PLANT=0 switches it off on a server
#: whose cores are scarce (it is one more heavy stage per change, in a child process)
PLANT_VIEW = os.environ.get("FBR_DASHBOARD_PLANT", "1") != "0"

#: the faithful plant every design is also shown on when the settings run the loop on the controller's own model
#: (upwind2 on 400 cells puts the PI stability boundary within 0.02 % of 800 cells:
#: benchmarks/results/faithful_plant.txt)
FAITHFUL_PLANT = {"plant": "upwind2", "plant_N": 400}


def plant_settings(s: Settings) -> Settings:
    """The settings of the plant view: ``s`` on :data:`FAITHFUL_PLANT`, or ``s`` itself when it names a plant."""
    return s if s.plant != "same" else replace(s, **FAITHFUL_PLANT)


def peclet_note(s: Settings, key: str = "Dax") -> str:
    """The Péclet number ``Pe = (F0/A) H / Dax`` of the bed (``key="Dax"``) or of the plant (``"plant_Dax"``), at
    the nominal flow F0, as the text shown beside that slider."""
    plant = key == PLANT_PREFIX + "Dax"
    Dax = plant_dispersion(s) if plant else s.Dax
    whose = "plant: " if plant else ""
    auto = " (auto: the Dax of the bed)" if plant and s.plant_Dax is None else ""
    if Dax == 0:
        return f"{whose}Pe = inf: plug flow, as in the paper{auto}"
    return f"{whose}Pe = (F0/A) H / Dax = {peclet(s.F0, s.A, s.H, Dax):.4g} at F0{auto}"


def plant_label(s: Settings) -> str:
    """The plant of :func:`plant_settings`, e.g. "upwind2 N=400"."""
    sp = plant_settings(s)
    return build.scheme_of(sp, sp.plant, prefix=PLANT_PREFIX).label


def compute_plant(s: Settings, on_run=None) -> dict:
    """Stage 2b: every controller on the plant of :func:`plant_settings`, the settings' own first.

    Returns ``{controller: result or message}`` (and ``{c}_failure`` where
    a loop broke down), as :func:`compute_companions` does; ``on_run(runs)``
    is called with the runs so far after each one (the view shows them as
    they come).  Each run goes through the cache and, when heavy, a child
    process; a newer setting cancels it.
    """
    sp = plant_settings(s)
    order = [s.controller, *(c for c in controllers() if c != s.controller)]
    out = {}
    for c in order:
        try:
            sc = replace(sp, controller=c)
            if not CONTROLLERS[c].closed_loop:  # the open loop runs the model: here, the plant's
                sc = build.plant_as_model(sc)
        except Cancelled:
            raise
        except _FAILURES as exc:
            out[c] = describe_failure(exc)
            continue
        out.update(_companion(sc, c, plant_run))
        checkpoint()
        if on_run is not None:
            on_run(dict(out))
    return out


#: points of z at which the plant view keeps its runs' profiles (evenly spaced, both ends included)
PLANT_PROFILE_POINTS = 41


def thinned(res: SimulationResult, points: int = PLANT_PROFILE_POINTS) -> SimulationResult:
    """A copy of ``res`` that keeps the outlet node and the profiles at ``points`` evenly spaced points of its
    fine grid (both ends included): what the plant view draws, in under a MB where a 400-cell run compacted to 101
    nodes holds 8 MB."""
    keep = np.unique(np.round(np.linspace(0, res.z_fine.size - 1, min(points, res.z_fine.size))).astype(int))
    pair = (res.fixed_profile[:, :, keep].copy(), res.flowing_profile[:, :, keep].copy())
    return replace(res, xi1=res.xi1[:, :, -1:].copy(), xi2=res.xi2[:, :, -1:].copy(),
                   nodes=np.r_[res.nodes[0], res.nodes[-1]], z_fine=res.z_fine[keep].copy(),
                   profiles=lambda: pair, signals=dict(res.signals),
                   info={**res.info, "nodes_kept": f"the outlet of {res.xi2.shape[2]}",
                         "profile_points": f"{keep.size} of {res.z_fine.size}"})


def _plant_run_uncached(key: Settings) -> SimulationResult:
    return thinned(_run_uncached(key))


_PLANT_FAILED: collections.OrderedDict = collections.OrderedDict()  # run key -> the exception it raised (64 last)
_PLANT_LOCK = threading.Lock()


def plant_run(s: Settings) -> SimulationResult:
    """A run of the plant view: ``run(s)`` through its own cache (:data:`PLANT_RUNS`), thinned; a run that
    failed fails again at once (a design unstable on the plant can take seconds to drive S negative)."""
    key = run_key(s)
    with _PLANT_LOCK:
        failed = _PLANT_FAILED.get(key)
    if failed is not None:
        raise failed
    try:
        return PLANT_RUNS.get(key, lambda: budgeted(key, _plant_run_uncached, key))
    except (SimulationError, SteadyStateError, np.linalg.LinAlgError) as exc:
        with _PLANT_LOCK:
            _PLANT_FAILED[key] = exc
            while len(_PLANT_FAILED) > 64:
                _PLANT_FAILED.popitem(last=False)
        raise


@functools.lru_cache(maxsize=32)
def plant_verdicts(sp: Settings) -> dict:
    """:func:`compute_verdicts` of the plant view's settings, kept for the 32 most recent (a press back to a value
    seen before costs nothing; each is about a second of dense eigenproblems on 800 states)."""
    return compute_verdicts(sp)


#: largest state count for which the dense zero-dynamics and closed-loop eigenproblems are solved
VERDICT_MAX_STATES = 1000

_FAILURES = core_verdicts.VERDICT_FAILURES


def compute_verdicts(s: Settings, max_states: int = VERDICT_MAX_STATES) -> dict:
    """Stage 2 (with the companions): the verdicts that say whether to trust a design.

    :func:`fbr_core.experiment.verdicts.assess` (the one assembler the CLI
    uses too), as a dict: ``zero_dynamics``
    (:class:`~fbr_core.analysis.zero_dynamics.ZeroDynamics` of the
    controller's model at the operating point, or a message string),
    ``zero_dynamics_eigenvalues`` (or None), ``closed_loop`` (controller ->
    :class:`~fbr_core.analysis.loop_spectrum.ClosedLoopSpectrum` or a
    message) for every registered controller with a verdict on the
    settings' plant, and ``closed_loop_after`` (controller -> (settings,
    verdict)) at the operating point after the Sin disturbance and the
    setpoint change.
    """
    n = max(state_count(s), _model_states(s))
    seconds = 2.5e-9 * n**3 if n <= max_states else 0.0  # dense eigenproblems of the model's size
    try:
        v = computed(seconds, _assessed, s, max_states)
    except Cancelled:
        raise
    except _FAILURES as exc:
        v = core_verdicts.Verdicts(zero_dynamics=describe_failure(exc))
    checkpoint()  # assess turns the failures of a verdict into messages, a withdrawal included
    zd = v.zero_dynamics
    return {"zero_dynamics": zd, "zero_dynamics_eigenvalues": None if isinstance(zd, str) else zd.eigenvalues,
            "closed_loop": dict(v.closed_loop), "closed_loop_after": dict(v.closed_loop_after)}


def _assessed(s: Settings, max_states: int):
    return core_verdicts.assess(s, max_states=max_states, describe=describe_failure)


def compute_performance(s: Settings, runs: dict) -> dict:
    """Indices per controller: ``{controller: (whole run, after the Sin disturbance)}`` or a message.

    ``runs`` maps a controller to its result; both windows come from
    :mod:`fbr_core.performance` (the second through ``fbr_core.control.performance_of``,
    t >= Sin_t0).  A loop that broke down gets the reason instead.
    """
    out = {}
    for c, r in runs.items():
        if not isinstance(r, SimulationResult):
            continue
        if r.info.get("failure"):
            out[c] = f"broke down at t = {r.t[-1]:.4g} h"
            continue
        try:
            out[c] = (performance(r, t_from=0.0), core_verdicts.performance_of(replace(s, controller=c), r))
        except Cancelled:
            raise
        except _FAILURES as exc:
            out[c] = describe_failure(exc)
    return out


def comparison_keys(s: Settings, fd_scheme: str) -> tuple[Settings, Settings, Settings]:
    """The run keys of the comparison's collocation, finite-difference and reference runs.

    Each is reduced by :func:`run_key` (so a change of p touches only the
    collocation key).  Errors are taken on a common grid: the output
    interval of the settings' own open-loop run (the grid of the other
    views), widened if the finite-difference run needs it; the reference's
    fixed 400 cells are compacted once computed and do not widen it.
    """
    base = open_loop_settings(s)
    colloc, fd = run_key(replace(base, method="collocation")), run_key(replace(base, method=fd_scheme))
    dt = max(run_key(base).dt_out, fd.dt_out)
    ref = run_key(reference_settings(base, REFERENCE_N))
    return tuple(replace(k, dt_out=dt) for k in (colloc, fd, ref))


def _reference_uncached(ref_key: Settings) -> SimulationResult:
    return compacted(reference_run(ref_key))  # Dax > 0: upwind2 Richardson-extrapolated, its own grids


def _reference_cost_key(ref_key: Settings) -> Settings:
    """The run whose budget stands for the reference's: itself, or for Dax > 0 one upwind2 run on the grid where
    the dispersive reference stops at Pe = 10 (N = 1600: 2.8 s on the Fig. 3 experiment; Pe = 100 goes on to
    6400, 12 s), so that a long one runs in a child and is stopped there at the child's limits."""
    return replace(ref_key, N=4 * DISPERSIVE_N_START) if ref_key.Dax > 0 else ref_key


def _reference_of(ref_key: Settings) -> SimulationResult:
    return REFERENCES.get(ref_key, lambda: budgeted(_reference_cost_key(ref_key), _reference_uncached, ref_key))


def _measured(key: Settings, reference: SimulationResult) -> SchemeError:
    err = scheme_error(key, reference)
    return err if err.result is None else replace(err, result=compacted(err.result))


def _scheme_of(key: Settings, ref_key: Settings) -> SchemeError:
    """One row of the comparison (cached); a row beyond the budget is reported in it, not cached."""
    try:
        return SCHEMES.get(key, lambda: budgeted(key, _measured, key, _reference_of(ref_key)))
    except OverBudget as exc:
        label = f"{key.method} " + ", ".join(f"{k}={v}" for k, v in SCHEME_REGISTRY[key.method].params(key).items())
        return SchemeError(label, None, np.nan, np.nan, np.nan, np.nan, None, f"{exc}")


def compute_comparison(s: Settings, fd_scheme: str) -> Comparison | str:
    """Stage 3: collocation and ``fd_scheme`` against the reference; a message if the reference fails.

    The reference and each scheme are cached apart, so that a move of p,
    alpha or beta re-runs the collocation row only (for the default view
    the reference takes about 2 s and the finite-difference run 0.1 s).
    """
    if fd_scheme not in FD_SCHEMES:
        return describe_failure(InputError("fd_scheme", fd_scheme, "one of " + ", ".join(FD_SCHEMES)))
    try:
        colloc_key, fd_key, ref_key = comparison_keys(s, fd_scheme)
        return Comparison(reference=_reference_of(ref_key), collocation=_scheme_of(colloc_key, ref_key),
                          fd=_scheme_of(fd_key, ref_key))
    except (InputError, SimulationError, SteadyStateError, np.linalg.LinAlgError, ValueError) as exc:
        return describe_failure(exc)


# ---------------------------------------------------------------- state

#: the comparison's finite-difference scheme when the URL names none: the first registered one
DEFAULT_FD_SCHEME = next(iter(FD_SCHEMES))


class DashboardState(param.Parameterized):
    """Settings of one session and the last good outcome of each stage.

    ``values`` holds the raw control values (what the widgets show, possibly
    invalid together); ``settings`` is the last valid combination and
    ``result`` the last good run.  ``message`` says what went wrong, empty
    when all is well.
    """

    scenario = param.Selector(objects=list(SCENARIOS), default=default_scenario(), doc="the preset applied last")
    # not checked on assignment: a scheme registered after this import is a valid choice (compute_comparison checks)
    fd_scheme = param.Selector(objects=list(FD_SCHEMES), default=DEFAULT_FD_SCHEME, check_on_set=False,
                               doc="finite-difference scheme of the comparison view")
    values = param.Dict(default={}, doc="raw control values, key -> value")
    settings = param.ClassSelector(class_=Settings, doc="the last valid settings")
    result = param.ClassSelector(class_=SimulationResult, doc="the last good run of the settings")
    result_settings = param.ClassSelector(class_=Settings, doc="the settings that produced result")
    spectrum = param.ClassSelector(class_=Spectrum, doc="spectrum of the discretisation of result")
    companions = param.Dict(default={}, doc="controller -> result (or message) for the same settings")
    comparison = param.ClassSelector(class_=Comparison, doc="collocation vs FD vs reference")
    message = param.String(default="", doc="what went wrong and what to change; empty when all is well")
    refused = param.String(default="", doc="what of the link was refused (kept until the next change)")
    warnings = param.List(default=[], doc="warnings about the last good run (F on a bound, ...)")
    comparison_message = param.String(default="")
    input_message = param.String(default="", doc="what is wrong with values (empty when they are valid)")
    checks = param.Dict(default={}, doc="verdicts of compute_verdicts for result_settings")
    performance = param.Dict(default={}, doc="indices of compute_performance per controller")

    def __init__(self, scenario: str | None = None, overrides: dict | None = None, **params):
        super().__init__(**params)
        self.apply_scenario(scenario or self.scenario, overrides or {})

    # ---- changes
    def apply_url(self, scenario: str | None, overrides: dict, others: dict) -> Settings:
        """Take a link's settings (:func:`query_to_values`), all or none; returns the settings shown.

        Anything the command line would refuse (an unknown scenario or key,
        a bad value or choice, a bad ``fd_scheme``) is refused with the same
        InputError text, and so is a run too heavy for the dashboard
        (:func:`check_dashboard_budget`); the page then shows the link's
        scenario (the current one if it names none it knows) without its
        overrides, and the message stays until the next change.
        """
        name = scenario if scenario in SCENARIOS else self.scenario
        base = SCENARIOS[name].settings()
        fd = others.get("fd_scheme", self.fd_scheme)
        extra = {k: v for k, v in others.items() if k != "fd_scheme"}
        try:
            if scenario is not None and scenario not in SCENARIOS:
                raise InputError("scenario", scenario, "one of " + ", ".join(SCENARIOS))
            if fd not in FD_SCHEMES:
                raise InputError("fd_scheme", fd, "one of " + ", ".join(FD_SCHEMES))
            s = Settings.from_mapping({**extra, **overrides}, base)  # unknown keys first, as the CLI's --set
            check_dashboard_budget(run_key(s))
        except InputError as exc:
            s, fd = base, self.fd_scheme
            self.refused = f"{describe_failure(exc)} The link was not applied: this is scenario {name}."
        self.scenario, self.fd_scheme = name, fd
        self.values, self.settings, self.input_message = s.to_dict(), s, ""
        self.message = self.refused
        return s

    def apply_scenario(self, name: str, overrides: dict | None = None) -> Settings | None:
        """Set every value from scenario ``name`` (then ``overrides``); returns the settings or None if invalid."""
        self.refused = ""
        if name not in SCENARIOS:
            self.message = describe_failure(InputError("scenario", name, "one of " + ", ".join(SCENARIOS)))
            name = self.scenario
        base = SCENARIOS[name].settings()
        self.scenario = name
        self.values = {**base.to_dict(), **{k: _coerced(k, v) for k, v in (overrides or {}).items()}}
        if self.settings is None:
            self.settings = base
        return self.validate()

    def set_values(self, **changes) -> Settings | None:
        """Change raw values; returns the new valid settings, or None (and a message) if they are invalid."""
        self.refused = ""
        unknown = [k for k in changes if not available(k)]
        if unknown:
            self.message = describe_failure(InputError(unknown[0], changes[unknown[0]], "a settings key"))
            return None
        self.values = {**self.values, **{k: _coerced(k, v) for k, v in changes.items()}}
        if "method" in changes and changes["method"] in FD_SCHEMES:
            self.fd_scheme = changes["method"]
        return self.validate()

    def validate(self) -> Settings | None:
        """Settings from ``values``; on a bad value keep the old settings and say what to change."""
        try:
            s = Settings.from_mapping(self.values)
        except InputError as exc:
            self.input_message = describe_failure(exc)
            self.message = self.input_message
            return None
        self.input_message = ""
        self.settings = s
        return s

    # ---- outcomes
    def accept_main(self, out: MainOutcome) -> bool:
        """Take a stage-1 outcome; a failure keeps the last good run. Returns True if the run is new."""
        if out.error:
            kept = " The plots and both downloads (CSV and JSON settings) show the last good run."
            self.message = out.error + (kept if self.result is not None else "")
            return False
        self.message = self.input_message or self.refused or out.failure
        self.warnings = list(out.warnings)
        self.spectrum = out.spectrum
        self.result_settings = out.settings
        self.result = out.result
        return True

    def accept_companions(self, companions: dict, checks: dict | None = None, performance: dict | None = None):
        self.companions = companions
        self.checks = checks or {}
        self.performance = performance or {}

    def accept_comparison(self, cmp_: Comparison | str):
        if isinstance(cmp_, str):
            self.comparison_message = cmp_
            return
        self.comparison_message = ""
        self.comparison = cmp_

    def recompute(self) -> bool:
        """All stages, synchronously (headless use). Returns True if the main run succeeded."""
        s = self.validate()
        if s is None:
            return False
        ok = self.accept_main(compute_main(s))
        if ok:
            comp = compute_companions(s)
            self.accept_companions(comp, compute_verdicts(s),
                                   compute_performance(s, {s.controller: self.result, **comp}))
            self.accept_comparison(compute_comparison(s, self.fd_scheme))
        return ok

    # ---- exports
    def run_csv(self) -> str:
        """CSV of the last good run (``SimulationResult.to_csv``)."""
        return self.result.to_csv() if self.result is not None else ""

    def shown_settings(self) -> Settings:
        """The settings of the run on the page (``result_settings`` at the output interval the run used), or of the
        current settings while no run has come back."""
        if self.result_settings is None:
            return self.settings
        s = self.result_settings
        return replace(s, dt_out=output_interval(s))

    def settings_json(self) -> str:
        """JSON of the settings of the run the CSV holds (:meth:`shown_settings`), accepted back by ``fbr simulate``.

        After a refused change both downloads keep describing the last good run.
        """
        return self.shown_settings().to_json()

    def downloads_note(self) -> str:
        """Empty when the downloads hold the controls' settings; else which run they describe."""
        if self.result_settings is None or self.settings is None:
            return ""
        shown, now = self.result_settings, self.settings
        differ = [k for k in SPECS if getattr(shown, k) != getattr(now, k)]
        if not differ:
            return ""
        pairs = ", ".join(f"{k}={getattr(shown, k)}" for k in differ[:6]) + (", ..." if len(differ) > 6 else "")
        return f"Both downloads describe the run shown ({pairs}), not the controls' settings."

    def query(self) -> str:
        """URL query that reproduces the view (scenario + the keys that differ from it)."""
        extra = {} if self.fd_scheme == DEFAULT_FD_SCHEME else {"fd_scheme": self.fd_scheme}
        return settings_to_query(self.settings, self.scenario, extra)
