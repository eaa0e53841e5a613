"""``fbr benchmark --tuned``: each controller's best tuning on the dry-weather scenario, as one more entry.

The grid is ``fbr tune``'s (:func:`fbr_core.studies.tune.default_axes`:
log-spaced values of the controller's tuned keys, :data:`TUNE_GRID` per
key); each point is scored by the benchmark's own run of ``dry_weather`` on
the plug-flow plant (:func:`~fbr_core.benchmark.run.run_case`), and the
point of least IAE becomes the entry ``NAME_tuned``.  This is not
``fbr tune`` itself: that one scores the settings' own disturbance and
refines by Nelder-Mead; here the benchmark's loop and influent decide.  A
controller whose tuned keys ``fbr tune`` cannot name by default (more than
three of them, as the adaptive law's) gets no tuned entry.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from fbr_core.benchmark.run import Case, Entry
from fbr_core.errors import InputError
from fbr_core.studies.sweep import points_of
from fbr_core.studies.tune import default_axes

__all__ = ["TUNE_GRID", "TUNE_SCENARIO", "TUNE_PLANT", "grid_cases", "tuned_entries"]

#: values per tuned key of the grid
TUNE_GRID = 6
#: the scenario and the plant a tuning is scored on
TUNE_SCENARIO, TUNE_PLANT = "dry_weather", "plug"


def grid_cases(entry_list: Sequence[Entry], quick: bool = False) -> dict[str, list[Case]]:
    """The grid's cases of every entry with the registered defaults of a tunable controller, by controller."""
    out = {}
    for e in entry_list:
        if e.controller == "open" or e.params or e.controller in out:
            continue
        try:
            axes = default_axes(e.controller, TUNE_GRID)
        except InputError:  # no default grid (too many keys): no tuned entry
            continue
        points = points_of(axes)
        out[e.controller] = [Case(Entry(f"{e.controller}_grid", e.controller, tuple(sorted(p.items()))),
                                  TUNE_SCENARIO, TUNE_PLANT, quick) for p in points]
    return out


def tuned_entries(grids: dict[str, list[Case]], results: dict[str, list[dict]]) -> tuple[list[Entry], list[dict]]:
    """The tuned entries (the least-IAE completed point of each grid) and a summary row per controller.

    ``results[name]`` are the runs of ``grids[name]``, in order.  A controller none of whose points completed
    gets no entry (its row says so).
    """
    entries, rows = [], []
    for name, todo in grids.items():
        done = [(r["iae"], c) for c, r in zip(todo, results[name]) if r["status"] == "ok" and math.isfinite(r["iae"])]
        row = {"controller": name, "points": len(todo), "completed": len(done), "best": None, "iae": None}
        if done:
            iae, case = min(done, key=lambda x: x[0])
            entries.append(Entry(f"{name}_tuned", name, case.entry.params))
            row.update(best=dict(case.entry.params), iae=iae)
        rows.append(row)
    return entries, rows
