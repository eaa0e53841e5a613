"""The work and memory a run will take, estimated from the settings alone, and refused beyond a budget.

A run is refused before it starts (an :class:`~fbr_core.errors.InputError`
naming the setting that drives the cost and what to change) rather than
found out after minutes or gigabytes.  The estimates are counts, not
seconds, so they do not depend on the machine:

* ``stored`` — floats the result holds: output rows x states;
* ``samples`` — controller samples of a sampled loop, t_end / Ts (each is
  one integration between two samples);
* ``sample_work`` — samples x states integrated per sample;
* ``reference_work`` — cells x time steps of the characteristics reference
  (its step is fixed by v dt = dz);
* ``reference_steps`` — the reference's time steps alone: each costs the
  same whatever the grid (two reaction half-steps of four rate
  evaluations), so a long run on a coarse grid is bounded by its steps, not
  by its cell-steps (the cost of a step and of a cell-step:
  ``benchmarks/results/design_notes.md``, Budget.reference_steps).

:data:`CLI_BUDGET` bounds what ``fbr`` and the API will start (minutes of
work at most); the dashboard passes its own, tighter budget.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from fbr_core.control.base import CONTROLLERS
from fbr_core.errors import InputError
from fbr_core.experiment.build import state_count
from fbr_core.spatial.base import SCHEMES

__all__ = ["Estimate", "Budget", "estimate", "check_budget", "CLI_BUDGET"]


@dataclass(frozen=True)
class Estimate:
    """Counts of one run (see the module docstring)."""

    states: int
    rows: int
    stored: int
    samples: int
    sample_work: int
    reference_work: float
    reference_steps: float


@dataclass(frozen=True)
class Budget:
    """Largest counts a run may reach (see the module docstring)."""

    stored: float = 1.0e8
    sample_work: float = 5.0e7
    reference_work: float = 2.0e9
    reference_steps: float = 2.5e5


#: what the command line and the Python API start: about 800 MB of results and minutes of work at most
CLI_BUDGET = Budget()


def estimate(s) -> Estimate:
    """The counts of a run of ``s`` (settings already valid)."""
    states = state_count(s)
    rows = int(math.floor(s.t_end / s.dt_out + 1e-9)) + 2
    sampled = CONTROLLERS[s.controller].closed_loop and s.Ts > 0
    samples = int(math.ceil(s.t_end / s.Ts - 1e-9)) if sampled else 0
    ref = steps = 0.0
    if not SCHEMES[s.method].ode:
        cells = states  # the grid's nodes times components, as state_count counts them
        steps = s.t_end * s.F0 / (s.A * s.H / max(1, s.N))
        ref = cells * steps
    return Estimate(states, rows, rows * states, samples, samples * states, ref, steps)


def check_budget(s, budget: Budget = CLI_BUDGET) -> Estimate:
    """Raise :class:`InputError` when a run of ``s`` would exceed ``budget``; return the estimate."""
    e = estimate(s)
    if e.stored > budget.stored:
        raise InputError("dt_out", s.dt_out, f"gives {e.rows} output rows of {e.states} states "
                         f"({e.stored * 8 / 1e6:.0f} MB; at most {budget.stored * 8 / 1e6:.0f} MB): raise dt_out "
                         "or use a coarser grid")
    if e.sample_work > budget.sample_work:
        raise InputError("Ts", s.Ts, f"gives {e.samples} samples of a {e.states}-state plant over t_end = "
                         f"{s.t_end:g} h ({e.sample_work:.3g} sample-states; at most {budget.sample_work:.3g}): "
                         "raise Ts, shorten t_end or use a coarser plant")
    if e.reference_work > budget.reference_work:
        key = "A" if s.A < 1e-3 else "N"
        raise InputError(key, getattr(s, key), f"makes the characteristics reference take {e.reference_work:.3g} "
                         f"cell-steps (at most {budget.reference_work:.3g}; its step is dz A / F0): "
                         "lower N, raise A or lower F0")
    if e.reference_steps > budget.reference_steps:
        key = "A" if s.A < 1e-3 else "t_end"
        fits = s.t_end * budget.reference_steps / e.reference_steps
        raise InputError(key, getattr(s, key), f"makes the characteristics reference take {e.reference_steps:.3g} "
                         f"time steps of dz A / F0 = {s.t_end / e.reference_steps:.3g} h (at most "
                         f"{budget.reference_steps:.3g}): t_end <= {fits:.4g} h at this N, A and F0, or lower N, "
                         "raise A or lower F0")
    return e
