"""Sampled closed loops on a 400-cell plant: the banded Radau path against BDF restarted at every sample.

The target: Fig. 8's PI sampled on upwind1 N = 400 (200 h) in at most
0.5 s.  Each case runs both integrators, alternating, ``--repeats`` times
(default 3) and prints the median wall and CPU time, the steps and right-hand
sides, and the largest difference of S_out between the two (g/l).  The CPU
time (``time.process_time``) is the steadier figure on a shared machine.

* ``auto``: what ``run()`` does now: :class:`fbr_core.solvers.radau.BandedRadau`
  on the node-major banded plant, its step size carried across samples;
* ``BDF``: :func:`scipy.integrate.solve_ivp` BDF on each held segment with the
  plant's analytic sparse Jacobian (the path before, still taken with
  ``SolverOptions(method="BDF")``).

Cases: Fig. 8's PI (Kp = 0.1, Ti = 2 h: unstable on this plant, it cycles
between the flow bounds), the tuned PI of the same scenario (Kp = 0.0017,
Ti = 6.3 h: stable), and Fig. 5's scenario at Ts = 0.5 h on upwind2 N = 400
under GMV and MPC with their defaults.

Run from the repository root: ``.venv/bin/python benchmarks/bench_loops.py [--repeats 3] [--only NAME]``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import fbr_core.solvers.closed_loop as closed_loop  # noqa: E402
from fbr_core.experiment.runner import run  # noqa: E402
from fbr_core.experiment.scenarios import scenario_settings  # noqa: E402

CASES = {
    "fig8_pi": ("fig8", dict(plant="upwind1", plant_N=400, t_end=200.0)),
    "fig8_tuned_pi": ("fig8", dict(plant="upwind1", plant_N=400, t_end=200.0, Kp=0.0017, Ti=6.3)),
    "fig5_gmv": ("fig5", dict(plant="upwind2", plant_N=400, Ts=0.5, controller="gmv")),
    "fig5_mpc": ("fig5", dict(plant="upwind2", plant_N=400, Ts=0.5, controller="mpc")),
}


def _run_with(method: str, s):
    """run(s) with the closed loop's integrator forced to ``method``; (result, wall s, cpu s, stats)."""
    kw = closed_loop.simulate_closed_loop.__kwdefaults__
    original = kw["method"]
    kw["method"] = method
    stats = {}
    init = closed_loop.ClosedLoop.run

    def counted(self, *args, **kwargs):
        try:
            return init(self, *args, **kwargs)
        finally:
            stats.update(self.stats, steps=self.radau.nsteps if self.radau is not None else None)

    closed_loop.ClosedLoop.run = counted
    try:
        w, c = time.perf_counter(), time.process_time()
        res = run(s, check=False)
        return res, time.perf_counter() - w, time.process_time() - c, stats
    finally:
        kw["method"] = original
        closed_loop.ClosedLoop.run = init


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--only", choices=sorted(CASES))
    args = ap.parse_args(argv)
    print(f"load average {os.getloadavg()[0]:.2f}, OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}")
    print(f"{'case':15s} {'path':5s} {'wall s':>7s} {'cpu s':>7s} {'nfev':>7s} {'steps':>6s}  max |dS_out| g/l")
    for name, (scenario, overrides) in CASES.items():
        if args.only and name != args.only:
            continue
        s = scenario_settings(scenario, overrides)
        run(s, check=False)  # warm the caches (steady state, operators) for both
        times = {"auto": [], "BDF": []}
        outs = {}
        for _ in range(args.repeats):
            for method in ("auto", "BDF"):
                res, wall, cpu, stats = _run_with(method, s)
                times[method].append((wall, cpu))
                outs[method] = (res.S_out, stats)
        diff = float(np.max(np.abs(outs["auto"][0] - outs["BDF"][0])))
        for method in ("auto", "BDF"):
            wall = statistics.median(w for w, _ in times[method])
            cpu = statistics.median(c for _, c in times[method])
            stats = outs[method][1]
            steps = stats.get("steps")
            print(f"{name:15s} {method:5s} {wall:7.2f} {cpu:7.2f} {stats['nfev']:7d} "
                  f"{steps if steps is not None else '-':>6}  {diff:.2e}")
    print(f"load average {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
