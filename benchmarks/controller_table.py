"""The controllers' table: each controller on the 4-point model and the faithful plant, Fig. 5's scenario, Ts = 0.5 h.

For each controller (the paper's adaptive law, the paper's PI, the best PI
``fbr tune --controller pi`` found, GMV and MPC with their defaults) x plant
(the 4-point model, upwind2 N = 400) x condition (nominal, ``kd_ctrl=0.06``,
``noise=0.002``, ``delay=0.5``): the linearised verdict (unstable closed-loop
eigenvalues before and after the ramp), the largest |S_out - S*| on 60-98 h
and on 150-250 h (g/l), the ramp's largest deviation and the IAE after it
(t >= 99 h; g/l and g h/l), the flow's range (m^3/h), and the time per
control step (the sample: measurement, law, bounds and update; ms).  The
last lines give MPC's ratios against the best PI of each condition
(``--pi-noise`` and ``--pi-delay``: the PI ``fbr tune`` finds with that noise
or delay; default: the noise-free one).

Usage: ``.venv/bin/python benchmarks/controller_table.py [--workers 2] [--pi-noise KP,TI] [--pi-delay KP,TI]``
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from fbr_core.errors import InputError, SimulationError, SteadyStateError  # noqa: E402
from fbr_core.experiment.response import closed_loop_unstable_of  # noqa: E402
from fbr_core.experiment.runner import run  # noqa: E402
from fbr_core.experiment.scenarios import scenario_settings  # noqa: E402
from fbr_core.experiment.settings import Settings  # noqa: E402
from fbr_core.experiment.verdicts import after_disturbance, performance_of  # noqa: E402
import fbr_core.solvers.closed_loop as closed_loop  # noqa: E402

#: the PI `fbr tune --controller pi` finds on upwind2 N = 400 at Ts = 0.5 h without noise or delay
#: (docs/howto/tune-on-the-plant.md)
BEST_PI = (0.00177, 6.26)
PLANTS = {"model": {}, "faithful": {"plant": "upwind2", "plant_N": 400}}
CONDITIONS = {"nominal": {}, "kd_ctrl=0.06": {"kd_ctrl": 0.06}, "noise=0.002": {"noise": 0.002},
              "delay=0.5": {"delay": 0.5}}


def controllers(pi_for: dict) -> dict:
    """name -> settings overrides, for one condition (``pi_for``: the best PI's (Kp, Ti) there)."""
    return {"adaptive": {"controller": "adaptive"}, "paper PI": {"controller": "pi"},
            "best PI": {"controller": "pi", "Kp": pi_for[0], "Ti": pi_for[1]},
            "GMV": {"controller": "gmv"}, "MPC": {"controller": "mpc"}}


def _timed_samples():
    """Wrap ClosedLoop.take_sample to sum its wall time; returns the list [seconds, count]."""
    acc = [0.0, 0]
    sample = closed_loop.ClosedLoop.take_sample

    def timed(self, k, a):
        t0 = time.perf_counter()
        try:
            return sample(self, k, a)
        finally:
            acc[0] += time.perf_counter() - t0
            acc[1] += 1

    closed_loop.ClosedLoop.take_sample = timed
    return acc


def row(args) -> dict:
    name, plant, cond, overrides = args
    s = Settings.from_mapping(overrides, base=scenario_settings("fig5", {"Ts": 0.5}))
    out = {"controller": name, "plant": plant, "condition": cond}
    try:
        out["unstable"] = (closed_loop_unstable_of(s), closed_loop_unstable_of(after_disturbance(s)))
    except (InputError, SimulationError, SteadyStateError, ValueError) as exc:
        out["unstable"] = f"no verdict ({str(exc)[:60]})"
    acc = _timed_samples()
    try:
        res = run(s, check=False)
    except (InputError, SimulationError, SteadyStateError) as exc:
        out["failure"] = str(exc).split(";")[0][:90]
        return out
    t, e = res.t, res.S_out - res.signals["S_star"]
    out["failure"] = res.info.get("failure", "").split(";")[0][:90]
    out["t_last"] = float(t[-1])
    for key, (a, b) in {"before": (60.0, 98.0), "after": (150.0, 250.0)}.items():
        sel = (t >= a) & (t <= b)
        out[key] = float(np.max(np.abs(e[sel]))) if sel.any() and t[-1] >= b else None
    if not out["failure"]:
        perf = performance_of(s, res)
        out["ramp_max"], out["IAE"] = perf.max_deviation, perf.IAE
    out["F"] = (float(np.min(res.F)), float(np.max(res.F)))
    out["ms_per_step"] = 1e3 * acc[0] / max(acc[1], 1)
    return out


def _fmt(x, spec=".3g") -> str:
    return "-" if x is None else format(x, spec)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--pi-noise", default=None, help="Kp,Ti of the best PI with noise=0.002")
    ap.add_argument("--pi-delay", default=None, help="Kp,Ti of the best PI with delay=0.5")
    args = ap.parse_args(argv)
    best = {c: BEST_PI for c in CONDITIONS}
    for cond, text in (("noise=0.002", args.pi_noise), ("delay=0.5", args.pi_delay)):
        if text:
            best[cond] = tuple(float(v) for v in text.split(","))
    jobs = [(name, plant, cond, {**ov, **pl, **co})
            for cond, co in CONDITIONS.items() for plant, pl in PLANTS.items()
            for name, ov in controllers(best[cond]).items()]
    start = time.perf_counter()
    with ProcessPoolExecutor(args.workers) as pool:
        rows = list(pool.map(row, jobs))
    print("Fig. 5's scenario, Ts = 0.5 h; best PI (Kp m^3/h per g/l, Ti h): "
          + ", ".join(f"{c}: {best[c][0]:g}, {best[c][1]:g}" for c in CONDITIONS))
    print("| condition | controller | plant | unstable (start, after) | max dev 60-98 h | max dev 150-250 h | "
          "ramp max dev | IAE after ramp | F range | ms/step | failure |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        F = r.get("F")
        print(f"| {r['condition']} | {r['controller']} | {r['plant']} | {r.get('unstable')} | {_fmt(r.get('before'))} | "
              f"{_fmt(r.get('after'))} | {_fmt(r.get('ramp_max'))} | {_fmt(r.get('IAE'))} | "
              f"{'-' if F is None else f'{F[0]:.3g}-{F[1]:.3g}'} | {_fmt(r.get('ms_per_step'), '.2f')} | "
              f"{r.get('failure') or ''} |")
    print()
    for cond in CONDITIONS:
        mpc = next(r for r in rows if (r["controller"], r["plant"], r["condition"]) == ("MPC", "faithful", cond))
        pi = next(r for r in rows if (r["controller"], r["plant"], r["condition"]) == ("best PI", "faithful", cond))
        if mpc.get("IAE") is not None and pi.get("IAE") is not None:
            print(f"{cond}: MPC / best PI on the faithful plant: ramp deviation {mpc['ramp_max'] / pi['ramp_max']:.2f}, "
                  f"IAE {mpc['IAE'] / pi['IAE']:.2f}")
    print(f"{len(rows)} runs in {time.perf_counter() - start:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
