"""``fbr benchmark``: every registered controller through the scenarios of protocol ``fbr-bench-1``.

Writes ``benchmark.md`` (the ranking and every run's scores),
``benchmark.json`` and ``benchmark.html`` (self-contained: one chart per
scenario and plant, and the ranking) into ``--out DIR``.  The runs go to
local processes (``--workers``) or to a Dask scheduler (``--scheduler``);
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

#: the report's colour of the benchmark's reference PI (the registered controllers have their own)
REFERENCE_COLOR = "#17becf"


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
    bm.add_argument("--quick", action="store_true",
                    help="a smoke test: a coarse plant and every scenario cut 24 h after the warm-up (not the protocol)")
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


def cmd_benchmark(args, bar) -> None:
    """Run the benchmark of ``args`` (see the module docstring); ``bar(args, total, desc, unit)`` the progress bar."""
    from fbr_core.benchmark import report
    from fbr_core.benchmark.run import cases, entries, run_cases
    from fbr_core.control.base import CONTROLLERS
    from fbr_core.studies.sweep import check_scheduler_address, connect

    todo = cases(entries(_controllers(args)), quick=args.quick)
    workers = _workers(args)
    if args.scheduler:
        check_scheduler_address(args.scheduler)
    check_out_dir(args.out)
    client = connect(args.scheduler) if args.scheduler else None
    progress = bar(args, len(todo), "fbr benchmark", "run")
    started = time.perf_counter()
    try:
        results = run_cases(todo, workers=min(workers, len(todo)), client=client,
                            progress=lambda r: progress.update(1))
    finally:
        progress.close()
        if client is not None:
            client.close()
    wall = time.perf_counter() - started
    colors = {e.name: (REFERENCE_COLOR if e.name == "pi_reference" else CONTROLLERS[e.controller].color)
              for e in {c.entry for c in todo}}
    doc = report.payload(results, args.quick)
    with open(os.path.join(args.out, "benchmark.md"), "w", encoding="utf-8") as fh:
        fh.write(report.markdown(results, args.quick))
    with open(os.path.join(args.out, "benchmark.json"), "w", encoding="utf-8") as fh:
        json.dump(doc, fh, indent=1, sort_keys=True)
    report.write_html(results, os.path.join(args.out, "benchmark.html"), colors)
    if args.json:
        print(json.dumps(doc, sort_keys=True))
    print(f"fbr benchmark: {len(todo)} runs in {wall:.1f} s -> {args.out}", file=sys.stderr)
