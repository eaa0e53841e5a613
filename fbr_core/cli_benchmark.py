"""``fbr benchmark``: every registered controller through the scenarios of protocol ``fbr-bench-1``.

Writes ``benchmark.md`` (the ranking and every run's scores),
``benchmark.json`` and ``benchmark.html`` (self-contained: one chart per
scenario and plant, and the ranking) into ``--out DIR``.  The runs go to
local processes (``--workers``) or to a Dask scheduler (``--scheduler``);
with ``--tuned`` each controller's best tuning on the dry-weather scenario
(:mod:`fbr_core.benchmark.tuning`) runs as one more entry;
the files are the same either way and on a rerun.  Bad input is one line
and exit 2; a failed open loop (nothing can be normalised) exit 3; a
controller that fails a scenario is a result (its run is "failed").
"""

from __future__ import annotations

import json
import os
import sys
import time

from fbr_core.errors import InputError

__all__ = ["add_benchmark_parser", "cmd_benchmark", "check_out_dir", "MAX_WORKERS"]

#: the most local processes ``--workers`` accepts
MAX_WORKERS = 256

def add_benchmark_parser(sub, run) -> None:
    """The ``fbr benchmark`` subcommand; ``run(args)`` carries it out."""
    bm = sub.add_parser("benchmark", help="every controller through the fixed-bed control benchmark fbr-bench-1")
    bm.add_argument("--controllers", metavar="NAME,NAME,...",
                    help="the controllers (default: every registered one); the open loop and the reference PI "
                    "always run: the scores are normalised by them")
    bm.add_argument("--workers", type=int, help="local processes (default: every core)")
    bm.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="run on the workers of this Dask scheduler")
    bm.add_argument("--json", action="store_true", help="also print the JSON document on stdout")
    bm.add_argument("--out", required=True, metavar="DIR", help="output directory (created if missing)")
    bm.add_argument("--tuned", action="store_true",
                    help="also each controller's best point of fbr tune's grid on the dry-weather scenario")
    bm.add_argument("--quick", action="store_true",
                    help="a smoke test: a coarse plant and every scenario cut 24 h after the warm-up "
                    "(not the protocol)")
    bm.add_argument("--quiet", action="store_true", help="no progress bar")
    bm.set_defaults(func=run)


def check_out_dir(out: str) -> None:
    """Create ``out`` if missing; InputError when it is not a writable directory."""
    if os.path.exists(out) and not os.path.isdir(out):
        raise InputError("--out", out, "a directory (this is a file)")
    try:
        os.makedirs(out, exist_ok=True)
    except OSError as exc:
        raise InputError("--out", out, f"a directory that can be created ({exc.strerror})") from None
    if not os.access(out, os.W_OK | os.X_OK):
        raise InputError("--out", out, "a writable directory")


def _workers(args) -> int:
    if args.workers is not None and args.scheduler:
        raise InputError("--workers", args.workers, "absent with --scheduler (the scheduler's workers run it)")
    if args.workers is None:
        return os.cpu_count() or 1
    if not 1 <= args.workers <= MAX_WORKERS:
        raise InputError("--workers", args.workers, f"an integer from 1 to {MAX_WORKERS}")
    return args.workers


def _controllers(args):
    if args.controllers is None:
        return None
    names = [n.strip() for n in args.controllers.split(",")]
    if not all(names):
        raise InputError("--controllers", args.controllers, "a comma-separated list of controller names")
    return names


def _split(grids: dict, results: list) -> dict:
    out, i = {}, 0
    for name, todo in grids.items():
        out[name], i = results[i:i + len(todo)], i + len(todo)
    return out


def _run_all(args, entry_list, workers: int, client, progress):
    """(results, tuning rows, runs of the tuning grids): with ``--tuned`` the grids first, then every entry (the
    tuned ones too)."""
    from fbr_core.benchmark.run import cases, run_cases
    from fbr_core.benchmark.tuning import grid_cases, tuned_entries

    def run(todo):
        return run_cases(todo, workers=max(1, min(workers, len(todo))), client=client,
                         progress=lambda r: progress.update(1))

    tuned, rows, grid_runs = [], [], 0
    if args.tuned:
        grids = grid_cases(entry_list, args.quick)
        grid_todo = [c for g in grids.values() for c in g]
        grid_runs = len(grid_todo)
        tuned, rows = tuned_entries(grids, _split(grids, run(grid_todo)))
    todo = cases([*entry_list, *tuned], quick=args.quick)
    progress.total = grid_runs + len(todo)
    progress.refresh()
    return run(todo), rows, grid_runs


def _write_outputs(args, results, tuning, colors) -> dict:
    from fbr_core.benchmark import report

    doc = report.payload(results, args.quick, tuning)
    with open(os.path.join(args.out, "benchmark.md"), "w", encoding="utf-8") as fh:
        fh.write(report.markdown(results, args.quick, tuning))
    with open(os.path.join(args.out, "benchmark.json"), "w", encoding="utf-8") as fh:
        json.dump(doc, fh, indent=1, sort_keys=True)
    report.write_html(results, os.path.join(args.out, "benchmark.html"), colors)
    return doc


def cmd_benchmark(args, bar) -> None:
    """Run the benchmark of ``args`` (see the module docstring); ``bar(args, total, desc, unit)`` the progress bar."""
    from fbr_core.benchmark import report
    from fbr_core.benchmark.run import entries
    from fbr_core.studies.sweep import check_scheduler_address, connect

    entry_list = entries(_controllers(args))
    workers = _workers(args)
    if args.scheduler:
        check_scheduler_address(args.scheduler)
    check_out_dir(args.out)
    client = connect(args.scheduler) if args.scheduler else None
    progress = bar(args, None, "fbr benchmark", "run")
    started = time.perf_counter()
    try:
        results, tuning, grid_runs = _run_all(args, entry_list, workers, client, progress)
    finally:
        progress.close()
        if client is not None:
            client.close()
    wall = time.perf_counter() - started
    colors = report.colors(results)
    doc = _write_outputs(args, results, tuning, colors)
    if args.json:
        print(json.dumps(doc, sort_keys=True))
    print(f"fbr benchmark: {len(results) + grid_runs} runs ({len(results)} scored, {grid_runs} of the tuning grids) "
          f"in {wall:.1f} s -> {args.out}", file=sys.stderr)
