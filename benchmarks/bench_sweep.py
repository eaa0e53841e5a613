"""Throughput of ``fbr_core.sweep``: points per second on 1 and 2 local workers and on a local Dask cluster.

Cases
-----
* ``fig5_100``: scenario fig5 (adaptive control, 250 h), lam = 0.5:5:25 x
  omega = 0.3,0.5,0.7,0.9 (100 points), measures S_out_final, iae_after
  (one closed-loop integration per point).
* ``verdicts_400``: scenario fig5, alpha = 0:4:20 x beta = 0:4:20 (400
  points), measures stable, max_real, minimum_phase, zero_dynamics_max_real,
  closed_loop_max_real (no time integration).

Each case runs in a fresh Python process (caches cold, imports done before
the clock starts); the time is the wall time of the ``sweep`` call, including
starting the local worker processes (fork) or sending the study to the Dask
workers.  Parallel efficiency = speedup / workers.  The Dask cluster is a
``dask scheduler`` and two single-threaded ``dask worker --no-nanny
--preload fbr_core`` processes (fbr_core imported before the clock starts),
started here for every repeat (cold caches), all on 127.0.0.1.  The first
line says how much parallelism the machine gives at the time (a pure-Python
loop on one and two processes): other work on the machine lowers it.  So
the table also gives the CPU seconds of the whole sweep (this process, its
worker processes, or the Dask scheduler and workers) and the CPU efficiency
(CPU of one process / CPU of the parallel run): the parallel efficiency the
sweep reaches when the cores are free, its overhead counted, the others'
load not.

Usage: ``.venv/bin/python benchmarks/bench_sweep.py [--repeats 3] [--no-dask]``
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CASES = {
    "fig5_100": ({"lam": "0.5:5:25", "omega": "0.3,0.5,0.7,0.9"}, ("S_out_final", "iae_after")),
    "verdicts_400": ({"alpha": "0:4:20", "beta": "0:4:20"},
                     ("stable", "max_real", "minimum_phase", "zero_dynamics_max_real", "closed_loop_max_real")),
}


def _one(case: str, workers: int, scheduler: str | None) -> dict:
    """Time one sweep in this process (called in a fresh process by :func:`_timed`)."""
    import fbr_core
    from fbr_core.experiment.scenarios import scenario_settings

    vary, measures = CASES[case]
    base = scenario_settings("fig5")
    c0 = _cpu_here()
    t0 = time.perf_counter()
    table = fbr_core.sweep(base, vary, measures, workers=None if scheduler else workers, scheduler=scheduler)
    seconds = time.perf_counter() - t0
    return {"case": case, "points": len(table), "seconds": seconds, "cpu": _cpu_here() - c0,
            "ok": int((table["status"] == "ok").sum())}


def _cpu_here() -> float:
    """CPU seconds of this process and of its finished children (the local worker processes)."""
    import resource

    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.process_time() + kids.ru_utime + kids.ru_stime


def _cpu_of(procs) -> float:
    """CPU seconds used so far by the processes ``procs`` (the Dask scheduler and workers)."""
    import psutil

    total = 0.0
    for p in procs:
        try:
            c = psutil.Process(p.pid).cpu_times()
            total += c.user + c.system
        except psutil.Error:
            continue
    return total


def _timed(case: str, workers: int, scheduler: str | None, repeats: int) -> dict:
    """The best of ``repeats`` fresh-process runs of one case."""
    best = None
    for _ in range(repeats):
        cmd = [sys.executable, __file__, "--one", case, "--workers", str(workers)]
        if scheduler:
            cmd += ["--scheduler", scheduler]
        out = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, check=True,
                             env={**os.environ, "OPENBLAS_NUM_THREADS": "1"})
        row = json.loads(out.stdout.strip().splitlines()[-1])
        if best is None or row["seconds"] < best["seconds"]:
            best = row
    return best


def _cluster(tmp: Path):
    """(address, processes) of a scheduler and two workers on 127.0.0.1."""
    dask = shutil.which("dask", path=os.path.dirname(sys.executable))
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "PYTHONPATH": str(ROOT)}
    file = tmp / "scheduler.json"
    file.unlink(missing_ok=True)
    procs = [subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                               "--scheduler-file", str(file)], env=env, cwd=ROOT,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    address = None
    while address is None:
        time.sleep(0.1)
        try:
            address = json.loads(file.read_text())["address"]
        except (OSError, ValueError, KeyError):
            continue
    for _ in range(2):
        procs.append(subprocess.Popen([dask, "worker", address, "--host", "127.0.0.1", "--nthreads", "1",
                                       "--no-nanny", "--no-dashboard", "--preload", "fbr_core"], env=env, cwd=ROOT,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
    from distributed import Client

    with Client(address, timeout="20s") as client:
        client.wait_for_workers(2, timeout=60)
    return address, procs


def _spin(n: int) -> int:
    s = 0
    for i in range(n):
        s += i
    return s


def machine_parallelism(n: int = 10_000_000) -> float:
    """Speedup of two processes over one on a pure-Python loop: what the machine gives right now (ideal 2)."""
    from concurrent.futures import ProcessPoolExecutor

    t0 = time.perf_counter()
    _spin(n), _spin(n)
    serial = time.perf_counter() - t0
    with ProcessPoolExecutor(2) as pool:
        t0 = time.perf_counter()
        list(pool.map(_spin, [n, n]))
        return serial / (time.perf_counter() - t0)


def _timed_dask(case: str, repeats: int) -> dict:
    """Like :func:`_timed` on a fresh local cluster for every repeat (the workers' caches start cold)."""
    best = None
    for _ in range(repeats):
        address, procs = _cluster(Path("/tmp"))
        try:
            c0 = _cpu_of(procs)
            row = _timed(case, 2, address, 1)
            row["cpu"] += _cpu_of(procs) - c0
        finally:
            _stop(procs)
        if best is None or row["seconds"] < best["seconds"]:
            best = row
    return best


def _stop(procs) -> None:
    for p in reversed(procs):
        p.terminate()
        p.wait(timeout=10)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--one", help=argparse.SUPPRESS)
    ap.add_argument("--workers", type=int, default=1, help=argparse.SUPPRESS)
    ap.add_argument("--scheduler", help=argparse.SUPPRESS)
    ap.add_argument("--repeats", type=int, default=3, help="fresh-process runs per row (best kept)")
    ap.add_argument("--no-dask", action="store_true", help="skip the Dask rows")
    args = ap.parse_args()
    if args.one:
        print(json.dumps(_one(args.one, args.workers, args.scheduler)))
        return
    print(f"machine now: two processes run a pure-Python loop {machine_parallelism():.2f}x faster than one "
          f"(ideal 2.00); load average {os.getloadavg()[0]:.1f}\n")
    print("| case | points | where | seconds | points/s | speedup | efficiency | CPU s | CPU efficiency |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for case in CASES:
        one = _timed(case, 1, None, args.repeats)
        runs = [("1 process", one, 1), ("2 processes", _timed(case, 2, None, args.repeats), 2)]
        if not args.no_dask:
            runs.append(("Dask, 2 workers", _timed_dask(case, args.repeats), 2))
        for where, row, n in runs:
            speedup = one["seconds"] / row["seconds"]
            print(f"| {case} | {row['points']} | {where} | {row['seconds']:.2f} | "
                  f"{row['points'] / row['seconds']:.1f} | {speedup:.2f} | {speedup / n:.2f} | {row['cpu']:.2f} | "
                  f"{one['cpu'] / row['cpu']:.2f} |", flush=True)


if __name__ == "__main__":
    main()
