"""A settings' run for the dashboard: named by its run key, budgeted, cached, computed here or in a child."""

from __future__ import annotations

import collections
import threading
from dataclasses import replace

import numpy as np

from fbr_core.analysis.stability import Spectrum
from fbr_core.control.base import CONTROLLERS
from fbr_core.errors import SimulationError, SteadyStateError
from fbr_core.experiment.budget import check_spectrum_budget, spectrum_states
from fbr_core.experiment.runner import run, run_closed_loop, spectrum_of
from fbr_core.experiment.settings import Settings
from fbr_core.results import SimulationResult, compacted

from .budget import REFUSED, check_dashboard_budget, limit_refusal, run_key, spectrum_seconds
from .cache import PLANT_RUNS, RUNS, SPECTRA
from .children import POOL, OverLimit
from .job import Job

__all__ = ["PLANT_PROFILE_POINTS", "budgeted", "cached_run", "plant_run", "run_spectrum", "run_uncached", "thinned"]


def budgeted(key: Settings, job: Job, fn, *args):
    """``fn(*args)``, the computation of the run ``key``, within the dashboard's budget.

    Refused up front by :func:`~app.runtime.budget.check_dashboard_budget`;
    run here or in a child by :meth:`~app.runtime.children.ChildPool.compute`;
    a child stopped at its limits makes the run refused (and remembered in
    :data:`~app.runtime.budget.REFUSED`).
    """
    seconds = check_dashboard_budget(key)
    try:
        return POOL.compute(seconds, job, fn, *args)
    except OverLimit as exc:
        error = limit_refusal(key, exc.what, exc.limit)
        REFUSED.add(key, error)
        raise error from None


def run_uncached(key: Settings) -> SimulationResult:
    """The run of ``key``, compacted; a closed loop that breaks down is kept up to the failure
    (``info["failure"]`` says why), not hidden."""
    if CONTROLLERS[key.controller].closed_loop:
        return compacted(run_closed_loop(key, on_failure="truncate"))
    return compacted(run(key))


def cached_run(s: Settings, job: Job = Job()) -> SimulationResult:
    """``run(s)`` through the cache keyed by :func:`~app.runtime.budget.run_key` (sessions share results).

    A run beyond the dashboard's budget raises
    :class:`~app.runtime.budget.OverBudget`; a heavy one is computed in a
    child process; a cancelled one raises Cancelled and is never cached.
    """
    key = run_key(s)
    found = RUNS.lookup(key)
    if found is not None:
        return found
    seconds = check_dashboard_budget(key)
    if not POOL.in_thread(seconds, job):
        return RUNS.store(key, budgeted(key, job, run_uncached, key))
    # computed here: run_uncached written out, so that a quick run is one call from the stage to fbr_core
    if CONTROLLERS[key.controller].closed_loop:
        return RUNS.store(key, compacted(run_closed_loop(key, on_failure="truncate")))
    return RUNS.store(key, compacted(run(key)))


def run_spectrum(s: Settings, job: Job = Job()) -> Spectrum:
    """:func:`~fbr_core.experiment.runner.spectrum_of` for the dashboard: a dense eigenproblem that takes more than
    THREAD_SECONDS (:func:`~app.runtime.budget.spectrum_seconds`) is computed in a child, where a withdrawal kills
    it (a thread would compute it to the end: it has no checkpoint), and kept in
    :data:`~app.runtime.cache.SPECTRA`; a cheaper one here, in fbr_core's cache."""
    seconds = spectrum_seconds(spectrum_states(s))
    if POOL.in_thread(seconds, job):
        return spectrum_of(s)
    key = run_key(s)
    check_spectrum_budget(s)  # a refusal is a count, made here

    def computed():
        try:
            return POOL.compute(seconds, job, spectrum_of, s)
        except OverLimit as exc:
            raise limit_refusal(key, exc.what, exc.limit) from None

    return SPECTRA.get(key, computed)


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


def thinned_run(key: Settings) -> SimulationResult:
    """:func:`run_uncached`, :func:`thinned` (computed in a child, so that only the thin copy comes back)."""
    return thinned(run_uncached(key))


class _Failures:
    """The last runs of the plant view that failed, and how: a design unstable on the plant can take seconds to
    drive S negative, and fails again at once."""

    def __init__(self, max_items: int = 64):
        self._data: collections.OrderedDict = collections.OrderedDict()
        self._lock = threading.Lock()
        self.max_items = max_items

    def raise_if_failed(self, key: Settings) -> None:
        with self._lock:
            failed = self._data.get(key)
        if failed is not None:
            raise failed

    def add(self, key: Settings, exc: BaseException) -> None:
        with self._lock:
            self._data[key] = exc
            while len(self._data) > self.max_items:
                self._data.popitem(last=False)


PLANT_FAILURES = _Failures()


def plant_run(s: Settings, job: Job = Job()) -> SimulationResult:
    """A run of the plant view: ``run(s)`` through its own cache (:data:`~app.runtime.cache.PLANT_RUNS`),
    thinned; a run that failed fails again at once."""
    key = run_key(s)
    PLANT_FAILURES.raise_if_failed(key)
    try:
        return PLANT_RUNS.get(key, lambda: budgeted(key, job, thinned_run, key))
    except (SimulationError, SteadyStateError, np.linalg.LinAlgError) as exc:
        PLANT_FAILURES.add(key, exc)
        raise
