"""The page's controller on the control benchmark fbr-bench-1: its row beside the open loop's and the reference PI's.

The benchmark's runs are those of ``fbr benchmark`` (:func:`fbr_core.benchmark.run.run_case`): its plant, loop and
scenarios, whatever the page's plant, sampling or disturbance.  From the page's settings it takes the controller and
the values of that controller's own keys (the sliders of its card): the entry :func:`page_entry`.  The open loop
(the normalisation of every score) and the reference PI run once per server process and are kept, as are the last
entries' runs (:data:`KEPT_RUNS` runs in all), so that coming back to a controller shows its row at once.
"""

from __future__ import annotations

import math
import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from app.runtime.children import POOL
from app.runtime.job import PROGRESS, Job
from fbr_core.benchmark import protocol as P
from fbr_core.benchmark.report import columns, ranking
from fbr_core.benchmark.run import Case, Entry, cases, entries, run_case
from fbr_core.control.base import CONTROLLERS

__all__ = ["BenchmarkRow", "page_entry", "benchmark_todo", "run_group", "compute_row", "table_columns",
           "RUN_SECONDS", "KEPT_RUNS"]

#: seconds one benchmark run is predicted to take, for where it runs and the status line (measured on a 2-core
#: machine: 0.35 s a run for the open loop, the reference PI and the MPC; 1.5 s for a PI that drives the plug-flow
#: plant unstable)
RUN_SECONDS = 0.5
#: runs kept in the server process (a run keeps its series every 0.5 h: about 20 kB)
KEPT_RUNS = 600

_KEPT: OrderedDict = OrderedDict()
_LOCK = threading.Lock()


@dataclass(frozen=True)
class BenchmarkRow:
    """The benchmark of the page's controller.

    Attributes
    ----------
    entry : Entry
        The page's controller and its keys' values.
    results : list of dict
        Every run (:func:`~fbr_core.benchmark.run.run_case`) of the open loop, the reference PI and the entry,
        in that order: the input of :func:`~fbr_core.benchmark.report.ranking` and of the HTML report.
    rows : list of dict
        The ranking of the three entries, best first (IAE ratios to the open loop per ``scenario/plant``,
        ``overall``, ``vs_pi``, ``failed``); empty in a part (:attr:`complete` False).
    complete : bool
        False for the part shown while the runs still come.
    seconds : float
        Wall seconds the runs not kept took.
    """

    entry: Entry
    results: list
    rows: list
    complete: bool = True
    seconds: float = 0.0

    def row(self, name: str) -> dict:
        """The ranking's row of entry ``name``."""
        return next(r for r in self.rows if r["entry"] == name)


def page_entry(s) -> Entry | None:
    """The benchmark entry of settings ``s``: its controller with the settings' values of the controller's own keys
    (None for the open loop, which the benchmark runs anyway)."""
    spec = CONTROLLERS[s.controller]
    if not spec.closed_loop:
        return None
    return Entry(s.controller, s.controller, tuple(sorted(spec.params(s).items())))


def benchmark_todo(entry: Entry) -> list[Case]:
    """Every run of the open loop, the reference PI and ``entry``, entries outermost."""
    return cases([*entries([]), entry])


def run_group(todo: Sequence[Case], progress: Callable[[int, int], None] | None = None) -> list[dict]:
    """:func:`~fbr_core.benchmark.run.run_case` of each case in turn, ``progress(done, len(todo))`` after each."""
    out = []
    for case in todo:
        out.append(run_case(case))
        if progress is not None:
            progress(len(out), len(todo))
    return out


def kept(case: Case) -> dict | None:
    """The run of ``case`` kept in this process, or None."""
    with _LOCK:
        result = _KEPT.get(case)
        if result is not None:
            _KEPT.move_to_end(case)
        return result


def keep(case: Case, result: dict) -> None:
    """Keep the run of ``case`` (the oldest go past :data:`KEPT_RUNS`)."""
    with _LOCK:
        _KEPT[case] = result
        while len(_KEPT) > KEPT_RUNS:
            _KEPT.popitem(last=False)


def compute_row(s, job: Job = Job(), deliver: Callable[[BenchmarkRow], None] | None = None) -> BenchmarkRow | str:
    """The benchmark row of settings ``s``, or a sentence saying why there is none.

    Runs each entry's missing runs in one child process (:data:`~app.runtime.children.POOL`, the background slot),
    its progress to ``job``; ``deliver(part)`` with the runs so far after each entry.  A failed open-loop run
    raises :class:`~fbr_core.errors.SimulationError` (nothing can be normalised); a run the entry's values refuse
    is a failed run, as in ``fbr benchmark``.
    """
    entry = page_entry(s)
    if entry is None:
        return (f"The open loop is every benchmark score's denominator: choose a closed-loop controller to see its "
                f"row on {P.VERSION}.")
    todo = benchmark_todo(entry)
    started, done = time.perf_counter(), {}
    for c in todo:
        r = kept(c)
        if r is not None:
            done[c] = r
    groups: dict = {}
    for c in todo:
        if c not in done:
            groups.setdefault(c.entry, []).append(c)
    total, before = sum(len(g) for g in groups.values()), 0
    for group in groups.values():
        offset = before
        behind = job.behind_a_view(progress=lambda d, t, o=offset: job.report(o + d, total))
        results = POOL.compute(RUN_SECONDS * len(group), behind, run_group, group, PROGRESS)
        for c, r in zip(group, results):
            keep(c, r)
            done[c] = r
        before += len(group)
        if deliver is not None and before < total:
            deliver(BenchmarkRow(entry, [done[c] for c in todo if c in done], [], complete=False))
    results = [done[c] for c in todo]
    return BenchmarkRow(entry, results, ranking(results), seconds=time.perf_counter() - started if total else 0.0)


def _cell(v) -> str:
    if v is None:
        return "-"
    return "failed" if not math.isfinite(v) else f"{v:.3g}"


def table_columns(row: BenchmarkRow) -> dict:
    """The ``benchmark`` table's columns: ``entry``, one per ``scenario/plant``, ``overall`` and ``vs_pi`` (text:
    three significant digits, "failed", "-" for none, "..." for a run still to come)."""
    cols = columns(row.results) or columns([{"scenario": c.scenario, "plant": c.plant}
                                            for c in benchmark_todo(row.entry)])
    names = list(dict.fromkeys(["open", "pi_reference", row.entry.name]))
    if row.complete:
        ranked = {r["entry"]: r for r in row.rows}
        names = [r["entry"] for r in row.rows]
    out: dict = {"entry": [], **{c: [] for c in cols}, "overall": [], "vs_pi": []}
    for name in names:
        out["entry"].append(name)
        if row.complete:
            r = ranked[name]
            for c in cols:
                out[c].append(_cell(r["ratios"][c]))
            out["overall"].append(_cell(r["overall"]))
            out["vs_pi"].append(_cell(r["vs_pi"]))
            continue
        runs = {f"{x['scenario']}/{x['plant']}": x for x in row.results if x["entry"] == name}
        opened = {f"{x['scenario']}/{x['plant']}": x for x in row.results if x["entry"] == "open"}
        for c in cols:
            x, o = runs.get(c), opened.get(c)
            if x is None or o is None:
                out[c].append("...")
            elif x["status"] != "ok":
                out[c].append("failed")
            else:
                out[c].append(_cell(float(x["iae"]) / float(o["iae"])))
        out["overall"].append("...")
        out["vs_pi"].append("...")
    return out
