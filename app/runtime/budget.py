"""What a dashboard run may cost, and the key that names it.

Every run is budgeted before it starts (:func:`check_dashboard_budget`:
fbr_core's counts against :data:`DASHBOARD_BUDGET`, and the seconds of
:func:`predicted_seconds` against :data:`DASHBOARD_SECONDS`), refused with
an :class:`OverBudget` (an :class:`~fbr_core.errors.InputError`) naming the
key that drives the cost.  A run is named by :func:`run_key`: the settings
with every key it does not read reset, so equal keys mean equal runs.
"""

from __future__ import annotations

import collections
import math
import os
import threading
from dataclasses import replace

import numpy as np

from fbr_core.control.base import CONTROLLERS
from fbr_core.errors import InputError
from fbr_core.experiment import build, keys
from fbr_core.experiment.budget import Budget, check_budget, estimate
from fbr_core.experiment.settings import FIELDS, PLANT_PREFIX, Settings
from fbr_core.spatial.base import SCHEMES

from .fits import LIGHTER_WHEN_LARGER, fitting_value, fitting_words

__all__ = ["CHILD_CPU_SECONDS", "CHILD_MEMORY_BYTES", "DASHBOARD_BUDGET", "DASHBOARD_SECONDS", "MAX_CHILDREN",
           "MAX_STORED_VALUES", "REFUSED", "THREAD_SECONDS", "OverBudget", "check_dashboard_budget", "cost_key",
           "cost_keys", "grid_key", "lighter", "limit_refusal", "model_states", "mpc_key", "mpc_seconds", "mpc_size",
           "output_interval", "predicted_seconds", "run_key", "run_seconds", "spectrum_seconds", "state_count",
           "thinning_note", "within_counts"]

#: the one state count (ODE states a run integrates): :func:`fbr_core.experiment.build.state_count`
state_count = build.state_count


def run_key(s: Settings) -> Settings:
    """``s`` with every key a run of it does not read reset to the default: equal keys, equal runs.

    The unread keys come from the registries
    (:func:`fbr_core.experiment.keys.unused_keys`): a change of lam re-runs
    the adaptive loop but finds the PI and the open-loop runs in the cache,
    a change of p leaves every finite-difference run and the reference
    where they are, and a two_step parameter does not touch a digester run.
    """
    key = replace(s, **{k: FIELDS.spec(k).default for k in keys.unused_keys(s)})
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


#: fbr_core's counts (:mod:`fbr_core.experiment.budget`) a dashboard run may reach, tighter than its CLI_BUDGET:
#: 160 MB of values before a run is compacted (a main run's output grid is widened to MAX_STORED_VALUES, the
#: comparison's reference keeps the common grid); the sampled work and the reference's cell-steps of about
#: DASHBOARD_SECONDS of computing (:func:`predicted_seconds`)
DASHBOARD_BUDGET = Budget(stored=2e7, sample_work=2e6, reference_work=6e8, reference_steps=1.5e5)

#: seconds of computing a dashboard run may be predicted to take (:func:`predicted_seconds`); more is refused
DASHBOARD_SECONDS = 25.0

#: a computation predicted to take more seconds than this runs in a child process (:mod:`app.runtime.children`)
THREAD_SECONDS = 0.5

#: CPU seconds a child may use: twice what a run may be predicted to take, so that the heaviest run the budget
#: admits finishes on a loaded machine (fig9 at Ts = 0.01 h, predicted 23 s, took 24-27 s of CPU beside other
#: sessions; the limit stops a run the prediction got wrong, past it the run is refused from then on)
CHILD_CPU_SECONDS = int(2 * DASHBOARD_SECONDS)
#: bytes of memory (beyond its start) a child may use; past them it is stopped and the run refused
CHILD_MEMORY_BYTES = 2 * 2**30

#: children computing at once, server-wide: one core fewer than the machine has (at least one, at most two), so
#: that one core stays with the event loop and the cheap work of every session (measured in
#: benchmarks/results/dashboard_notes.md); more wait for a slot
MAX_CHILDREN = max(1, min(2, (os.cpu_count() or 1) - 1))


def model_states(s: Settings) -> int:
    """ODE states of the controller's model (the plant's when the loop runs on its own model)."""
    return state_count(s) if s.plant == "same" else state_count(replace(s, plant="same"))


def predicted_seconds(s: Settings) -> float:
    """Seconds of computing a run of ``s`` is expected to take on one core of this machine.

    A cost model of the counts of :func:`fbr_core.experiment.budget.estimate`,
    fitted to measured runs (2-core machine, one core per run; the
    measurements are in tests/app/test_app_limits.py's docstring):

    * the characteristics reference: 0.6 s + 140 us per time step + 20 ns per cell-step;
    * a sampled loop, per sample: 1 ms, 5 ms more on a plant other than the
      model, 13 us per plant state and 0.12 us per squared model state;
    * a continuous loop, per hour: 7 us per plant state and 20 ns per squared model state;
    * an open loop by the method of lines, per hour: 1 us per state and 25 ps per squared state;
    * a method-of-lines run checks its dense spectrum first (:func:`spectrum_seconds`), an MPC designs its
      filter and horizon (:func:`mpc_seconds`).
    """
    e = estimate(s)
    if not SCHEMES[s.method].ode:
        return 0.6 + 1.4e-4 * e.reference_steps + 2e-8 * e.reference_work
    n, spectrum = e.states, spectrum_seconds(e.dense_states)
    if not CONTROLLERS[s.controller].closed_loop:
        return spectrum + s.t_end * (1e-6 * n + 2.5e-11 * n * n)
    m = model_states(s)
    if e.samples:
        loop = e.samples * (1e-3 + (5e-3 if s.plant != "same" else 0.0) + 1.3e-5 * n + 1.2e-7 * m * m)
        return spectrum + loop + sum(mpc_seconds(s))
    return spectrum + s.t_end * (7e-6 * n + 2e-8 * m * m)


def spectrum_seconds(n: int) -> float:
    """Seconds of the dense spectrum a run checks first, on ``n`` states
    (:func:`fbr_core.experiment.budget.spectrum_states`; 0 for a triangular transport): 0.3 ns per cubed state and
    0.5 ms per state (measured on collocation p = 4: 1000 states 0.9 s, 2000 3.3 s, 3000 10 s, 4000 20 s)."""
    return 3e-10 * float(n) ** 3 + 5e-4 * n


def mpc_size(s: Settings) -> tuple[int, int, int] | None:
    """``(Np, n, n_f)`` of the settings' model-predictive controller, from the settings alone: the samples of its
    horizon (horizon / Ts), the states of its prediction model (``mpc_method`` on ``mpc_N`` cells) and of its
    filter (the model's, the disturbance and the analyser delay's samples); None for another controller."""
    if s.controller != "mpc" or not s.Ts > 0:
        return None
    spec = SCHEMES[s.mpc_method]
    params = {**{f.key: f.default for f in spec.fields}, "N": s.mpc_N}
    net = build.network_of(s)
    n = (net.n1 + net.n2) * int(spec.nodes(params))
    return max(1, round(s.horizon / s.Ts)), n, n + 1 + round(s.delay / s.Ts)


def mpc_seconds(s: Settings) -> tuple[float, float]:
    """Seconds of an MPC run beyond its loop's samples: ``(filter, horizon)``, (0, 0) for another controller.

    The filter's part is its Riccati equation (0.1 us per cubed filter state) and its update at every sample;
    the horizon's its matrices (50 ns per float of G and Phi, Np (Np + n)) and the law reading Phi at every
    sample (7 ns per float).  Measured (fig5 at Ts = 0.5 h, one core): mpc_N = 40, 80, 160, 300 (filters of 81,
    161, 321, 601 states) ran in 1.2, 1.5, 3.1 and 25 s; horizon = 300 and 1000 h in 1.2 and 1.8 s; Ts = 0.1 h
    in 3.6 s.
    """
    size = mpc_size(s)
    if size is None:
        return 0.0, 0.0
    Np, n, nf = size
    samples = math.ceil(s.t_end / s.Ts - 1e-9)
    return 1e-7 * nf**3 + 7e-9 * samples * nf * nf, 5e-8 * Np * (Np + n) + 7e-9 * samples * Np * n


def grid_key(s: Settings) -> str | None:
    """The integer field of the grid a run of ``s`` integrates (``N``, ``elements`` rather than ``p`` ...; on its
    own plant ``plant_N`` ...), the field of the largest value; None for a scheme without one."""
    spec, params = build.simulated_system_spec(s)
    ints = [f.key for f in spec.fields if f.kind == "int"]
    if not ints:
        return None
    key = max(ints, key=lambda k: params[k])
    on_plant = CONTROLLERS[s.controller].closed_loop and s.plant != "same"
    return PLANT_PREFIX + key if on_plant else key


def mpc_key(s: Settings) -> str | None:
    """``mpc_N`` or ``horizon`` (``Ts`` at the default horizon) when the MPC's own work is at least half of a run of
    ``s`` (:func:`mpc_seconds`), the larger of the two; else None."""
    filt, horizon = mpc_seconds(s)
    if filt + horizon < 0.5 * predicted_seconds(s):
        return None
    if filt >= horizon:
        return "mpc_N"
    return "horizon" if s.horizon > FIELDS.spec("horizon").default else "Ts"


def cost_key(s: Settings) -> str:
    """The setting that drives the cost of a run of ``s``.

    ``A`` for a reference on a bed narrower than 1e-3 m^2 (its time step is
    dz A / F0), ``mpc_N`` or ``horizon`` when an MPC's own work is most of it
    (:func:`mpc_key`), ``Ts`` for a sampled loop whose samples themselves
    cost most, else the grid of the system the run integrates
    (:func:`grid_key`: ``N``, ``plant_N``, ``elements``), else ``t_end``.
    """
    e = estimate(s)
    if e.reference_work and s.A < 1e-3:
        return "A"
    mpc = mpc_key(s)
    if mpc is not None:
        return mpc
    if e.samples and e.samples * 1e-3 >= 0.5 * predicted_seconds(s):
        return "Ts"
    return grid_key(s) or "t_end"


def cost_keys(s: Settings) -> list[str]:
    """The keys that drive the cost of the stages of ``s``: :func:`cost_key`, the grid (:func:`grid_key`), an MPC's
    ``mpc_N`` and ``horizon``, and ``t_end``."""
    try:
        keys = [cost_key(s), grid_key(s), *(("mpc_N", "horizon") if mpc_size(s) is not None else ()), "t_end"]
    except (InputError, ValueError, KeyError):  # settings a stage could not even count: the run's length
        keys = ["t_end"]
    return [k for k in dict.fromkeys(keys) if k]


class OverBudget(InputError):
    """A run the dashboard does not start (or stopped): too heavy for it, not a bad value (fbr simulate runs it)."""


def within_counts(s: Settings) -> bool:
    """Whether a run of ``s`` passes fbr_core's counts against :data:`DASHBOARD_BUDGET`."""
    try:
        check_budget(s, DASHBOARD_BUDGET)
    except InputError:
        return False
    return True


def lighter(s: Settings, key: str, seconds: float) -> str:
    """What to change to make a run of ``s`` lighter: ``key`` at a value predicted to take at most ``seconds`` and
    within fbr_core's counts (:func:`~app.runtime.fits.fitting_value`), or a shorter run."""
    fit = fitting_value(s, key, lambda x: predicted_seconds(x) <= seconds and within_counts(x))
    if fit is None:
        change = "raise Ts" if key in LIGHTER_WHEN_LARGER else f"lower {key}"
    else:
        change = fitting_words(key, fit)
    return change if key in ("t_end", "mpc_N") else f"{change}, or shorten t_end"


class Refusals:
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
REFUSED = Refusals()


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
                         f"the dashboard's {DASHBOARD_SECONDS:g} s: {lighter(s, key, DASHBOARD_SECONDS)} "
                         "(fbr simulate runs it)")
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


def limit_refusal(key: Settings, what: str, limit: float) -> OverBudget:
    """The refusal of the run ``key`` once a child computing it was stopped at its ``"cpu"`` limit (``limit`` s) or
    its ``"memory"`` limit (``limit`` bytes): the key that drives its cost, at a value of half its predicted work."""
    k = cost_key(key)
    text = f"{limit:g} s of computing" if what == "cpu" else f"{limit / 2**30:g} GB of memory"
    return OverBudget(k, getattr(key, k), f"makes this run need more than {text}, the dashboard's limit: "
                      f"{lighter(key, k, 0.5 * predicted_seconds(key))} (half its work; fbr simulate runs it)")
