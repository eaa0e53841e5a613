"""The fit's speed: a 240-h hourly log, three keys, the default fitting discretisation.

The log is written by the faithful plant (upwind2 on 400 cells) with mumax = 0.30 1/h, Kc = 0.5, kd = 0.06 1/h
and σ = 0.004 g COD/l of noise (the outlet hourly, a probe at 0.5 m every 6 h); the fit starts from the paper's
digester and estimates σ.  Printed: the wall time, the model runs and the time per run, with and without the
profile likelihood.

Run: ``.venv/bin/python benchmarks/fit_speed.py [--hours 240] [--profile] [--workers 2]``; the results of this machine are in
``benchmarks/results/fit.md``.
"""

from __future__ import annotations

import argparse
import time

from fbr_core.data.fit import fit, fit_settings
from fbr_core.data.synthetic import default_inputs, synthetic_log
from fbr_core.experiment.settings import Settings

TRUTH = {"mumax": 0.30, "Kc": 0.5, "kd": 0.06}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=240.0)
    ap.add_argument("--profile", action="store_true")
    ap.add_argument("--workers", type=int, default=1)
    args = ap.parse_args()
    t, F, Sin = default_inputs(args.hours)
    _, log = synthetic_log(Settings.from_mapping(TRUTH), t, F, Sin, probes=(0.5,), probe_every=6, noise=0.004,
                           seed=42)
    s = fit_settings(Settings())
    t0 = time.perf_counter()
    r = fit(s, log, ("mumax", "Kc", "kd"), profile=args.profile, workers=args.workers)
    wall = time.perf_counter() - t0
    print(f"{args.hours:g}-h log ({log.n_obs()} values), {r.label}, profile={args.profile}, {args.workers} process(es): "
          f"{wall:.1f} s, "
          f"{r.runs} model runs, {1e3 * wall / r.runs:.0f} ms per run")
    for k in r.keys:
        extra = f", profile [{r.profile_ci95[k][0]:.4g}, {r.profile_ci95[k][1]:.4g}]" if r.profile_ci95 else ""
        print(f"  {k} = {r.estimates[k]:.4g} (truth {TRUTH[k]:g}), 95 % [{r.ci95[k][0]:.4g}, {r.ci95[k][1]:.4g}]"
              f"{extra}, identifiable {r.identifiable[k]}")


if __name__ == "__main__":
    main()
