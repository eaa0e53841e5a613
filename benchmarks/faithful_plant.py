"""Is upwind2 on 400 cells faithful enough to judge a design?  The verdicts as the plant's grid is refined.

At Fig. 5's operating point (S* = 0.26 g COD/l, Sin = 5 and 6 g COD/l), sampled every 0.5 h:

* the largest real part of the zero dynamics of upwind2 / upwind1 on N cells (the right-half-plane zeros
  that limit every design, SPEC section 8), 1/h;
* the stability boundary of the PI at Ti = 6.26 h (the tuning ``fbr tune`` finds on N = 400): the largest
  stable Kp on the plant, by bisection on the argument-principle verdict, m^3/h per g COD/l;
* the unstable closed-loop eigenvalues of GMV and MPC with their defaults, and of the paper's PI.

Usage: ``.venv/bin/python benchmarks/faithful_plant.py [--grids 100,200,400,800]``
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from fbr_core.experiment.keys import clear_caches
from fbr_core.experiment.response import closed_loop_unstable_of
from fbr_core.experiment.scenarios import scenario_settings
from fbr_core.experiment.settings import Settings
from fbr_core.experiment.verdicts import after_disturbance, zero_dynamics_of


def _with(s, **kw):
    return Settings.from_mapping(kw, base=s)


def largest_stable_kp(s, lo=1e-4, hi=0.05, steps=20) -> float:
    """Bisection in log Kp of the PI's stability boundary on the settings' plant (before and after the ramp)."""
    def stable(kp):
        t = _with(s, Kp=kp)
        return closed_loop_unstable_of(t) == 0 and closed_loop_unstable_of(after_disturbance(t)) == 0

    if not stable(lo):
        return float("nan")
    for _ in range(steps):
        mid = float(np.sqrt(lo * hi))
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return lo


def row(scheme: str, N: int) -> dict:
    clear_caches()
    base = _with(scenario_settings("fig5"), Ts=0.5, plant=scheme, plant_N=N)
    t0 = time.perf_counter()
    out = {"scheme": scheme, "N": N}
    out["zero_dynamics_max_real"] = float(zero_dynamics_of(_with(base, method=scheme, N=N)).max_real) \
        if N <= 800 else float("nan")
    pi = _with(base, controller="pi", Ti=6.26)
    out["pi_largest_stable_Kp"] = largest_stable_kp(pi)
    out["paper_pi_unstable"] = closed_loop_unstable_of(_with(base, controller="pi"))
    for c in ("gmv", "mpc", "adaptive"):
        out[f"{c}_unstable"] = closed_loop_unstable_of(_with(base, controller=c))
    out["seconds"] = round(time.perf_counter() - t0, 1)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grids", default="100,200,400,800")
    ap.add_argument("--schemes", default="upwind2,upwind1")
    a = ap.parse_args(argv)
    for scheme in a.schemes.split(","):
        for N in (int(x) for x in a.grids.split(",")):
            print(row(scheme, N), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
