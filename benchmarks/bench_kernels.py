"""The compiled kernels against the Python path, on the runs whose speed decides whether tuning feels live.

Each case runs with ``kernel = compiled`` and ``kernel = python`` (the
Python objects: the code path before the kernels, unchanged), alternating,
``--repeats`` times after one warm-up each, and the table gives the median
CPU time (``time.process_time``; the steadier figure on a shared machine),
the median wall time, the right-hand-side calls, and the largest difference
of S_out between the two paths.

The physical floor of a run is ``states x right-hand-side calls x flops per
state`` at this machine's measured flop rate (a single-threaded matrix
product, :func:`flop_rate`); the flops per state of the digester's
right-hand side are counted from the kernel (:data:`FLOPS_PER_STATE`).  It
leaves out the band factorisations and solves, so it is a floor, not an
estimate.

Run from the repository root:
``OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/bench_kernels.py [--repeats 3] [--only NAME]``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from fbr_core.experiment.runner import run  # noqa: E402
from fbr_core.experiment.scenarios import scenario_settings  # noqa: E402
from fbr_core.experiment.settings import Settings  # noqa: E402

CASES = {
    "fig5_mpc": lambda k: scenario_settings("fig5", dict(plant="upwind2", plant_N=400, Ts=0.5, controller="mpc",
                                                         kernel=k)),
    "fig5_gmv": lambda k: scenario_settings("fig5", dict(plant="upwind2", plant_N=400, Ts=0.5, controller="gmv",
                                                         kernel=k)),
    "fig8_pi": lambda k: scenario_settings("fig8", dict(plant="upwind1", plant_N=400, t_end=200.0, kernel=k)),
    "fig8_tuned_pi": lambda k: scenario_settings("fig8", dict(plant="upwind1", plant_N=400, t_end=200.0,
                                                              Kp=0.0017, Ti=6.3, kernel=k)),
    "fig5_4point": lambda k: scenario_settings("fig5", dict(kernel=k)),
    "upwind1_N500": lambda k: Settings(method="upwind1", N=500, kernel=k),
    # dense operators: the compiled plant keeps them in band storage
    "colloc_p20_open": lambda k: Settings(method="collocation", p=20, alpha=1, beta=1, kernel=k),
    "fig5_mpc_4point_plant": lambda k: scenario_settings("fig5", dict(plant="collocation", plant_p=4, Ts=0.5,
                                                                      controller="mpc", kernel=k)),
}

#: flops of one right-hand side per state, digester on upwind (per node: 10 in the kinetics and the yields,
#: 11 in the transport of S: two or three diagonals, the inlet column, the flow scale and the source)
FLOPS_PER_STATE = 10.5


def flop_rate(size: int = 600, repeats: int = 5) -> float:
    """This machine's flop rate, flop/s: the best of ``repeats`` products of two ``size`` x ``size`` matrices."""
    a = np.random.default_rng(0).random((size, size))
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        a @ a
        best = min(best, time.perf_counter() - t)
    return 2 * size ** 3 / best


def _timed(s):
    w, c = time.perf_counter(), time.process_time()
    res = run(s, check=False)
    return res, time.perf_counter() - w, time.process_time() - c


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--only", choices=sorted(CASES))
    args = ap.parse_args(argv)
    rate = flop_rate()
    print(f"load average {os.getloadavg()[0]:.2f}, OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}, "
          f"flop rate {rate / 1e9:.1f} Gflop/s")
    print(f"{'case':14s} {'kernel':8s} {'cpu s':>8s} {'wall s':>8s} {'nfev':>7s} {'states':>6s} {'floor ms':>9s} "
          f"{'ratio':>7s}  max |dS_out| g/l")
    for name, make in CASES.items():
        if args.only and name != args.only:
            continue
        times, outs = {"compiled": [], "python": []}, {}
        for k in times:
            _timed(make(k))  # warm-up: steady states, operators, the kernel's first call
        for _ in range(args.repeats):
            for k in times:
                res, wall, cpu = _timed(make(k))
                times[k].append((wall, cpu))
                outs[k] = res
        diff = float(np.max(np.abs(outs["compiled"].S_out - outs["python"].S_out)))
        for k in times:
            res = outs[k]
            cpu = statistics.median(c for _, c in times[k])
            wall = statistics.median(w for w, _ in times[k])
            states = res.xi1.shape[1] * res.xi1.shape[2] + res.xi2.shape[1] * res.xi2.shape[2]
            nfev = int(res.info.get("nfev", 0))
            floor = states * nfev * FLOPS_PER_STATE / rate
            print(f"{name:14s} {k:8s} {cpu:8.3f} {wall:8.3f} {nfev:7d} {states:6d} {floor * 1e3:9.2f} "
                  f"{cpu / floor if floor else float('nan'):7.0f}  {diff:.2e}")
    print(f"load average {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
