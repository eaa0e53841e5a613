"""The comparison view's computation: collocation and a finite-difference scheme against the reference solution.

The reference and each scheme's row are cached apart (:data:`~app.runtime.cache.REFERENCES`,
:data:`~app.runtime.cache.SCHEME_ROWS`), so that a move of p, alpha or beta re-runs the collocation row only.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from fbr_core.errors import InputError, SimulationError, SteadyStateError
from fbr_core.experiment.settings import Settings
from fbr_core.results import SimulationResult, compacted
from fbr_core.spatial.base import SCHEMES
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

from .messages import describe_failure
from .runtime.budget import OverBudget, run_key
from .runtime.cache import REFERENCES, SCHEME_ROWS
from .runtime.job import Job
from .runtime.runs import budgeted

__all__ = ["DEFAULT_FD_SCHEME", "FD_SCHEMES", "REFERENCE_N", "Comparison", "comparison_keys", "compute_comparison"]

#: the comparison's finite-difference scheme when the URL names none: the first registered one
DEFAULT_FD_SCHEME = next(iter(FD_SCHEMES))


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


def reference_uncached(ref_key: Settings) -> SimulationResult:
    """The reference run of ``ref_key``, compacted (a plain function: a child runs it)."""
    return compacted(reference_run(ref_key))  # Dax > 0: upwind2 Richardson-extrapolated, its own grids


def reference_cost_key(ref_key: Settings) -> Settings:
    """The run whose budget stands for the reference's: itself, or for Dax > 0 one upwind2 run on the grid where
    the dispersive reference stops at Pe = 10 (N = 1600: 2.8 s on the Fig. 3 experiment; Pe = 100 goes on to
    6400, 12 s), so that a long one runs in a child and is stopped there at the child's limits."""
    return replace(ref_key, N=4 * DISPERSIVE_N_START) if ref_key.Dax > 0 else ref_key


def reference_of(ref_key: Settings, job: Job) -> SimulationResult:
    """The reference run of ``ref_key`` through its cache."""
    return REFERENCES.get(ref_key, lambda: budgeted(reference_cost_key(ref_key), job, reference_uncached, ref_key))


def measured(key: Settings, reference: SimulationResult) -> SchemeError:
    """The row of the scheme of ``key`` against ``reference`` (a plain function: a child runs it)."""
    err = scheme_error(key, reference)
    return err if err.result is None else replace(err, result=compacted(err.result))


def scheme_row(key: Settings, ref_key: Settings, job: Job) -> SchemeError:
    """One row of the comparison (cached); a row beyond the budget is reported in it, not cached."""
    try:
        return SCHEME_ROWS.get(key, lambda: budgeted(key, job, measured, key, reference_of(ref_key, job)))
    except OverBudget as exc:
        label = f"{key.method} " + ", ".join(f"{k}={v}" for k, v in SCHEMES[key.method].params(key).items())
        return SchemeError(label, None, np.nan, np.nan, np.nan, np.nan, None, f"{exc}")


def compute_comparison(s: Settings, fd_scheme: str, job: Job = Job()) -> Comparison | str:
    """Stage 3: collocation and ``fd_scheme`` against the reference; a message if the reference fails.

    The reference and each scheme are cached apart, so that a move of p,
    alpha or beta re-runs the collocation row only (for the default view
    the reference takes about 2 s and the finite-difference run 0.1 s).
    """
    if fd_scheme not in FD_SCHEMES:
        return describe_failure(InputError("fd_scheme", fd_scheme, "one of " + ", ".join(FD_SCHEMES)))
    try:
        colloc_key, fd_key, ref_key = comparison_keys(s, fd_scheme)
        return Comparison(reference=reference_of(ref_key, job), collocation=scheme_row(colloc_key, ref_key, job),
                          fd=scheme_row(fd_key, ref_key, job))
    except (InputError, SimulationError, SteadyStateError, np.linalg.LinAlgError, ValueError) as exc:
        return describe_failure(exc)

