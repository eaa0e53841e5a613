"""The bias of a fit's discretisation: fits of a noise-free log written by the faithful plant.

A log without sharp fronts (``fbr_core.data.synthetic.default_inputs``: 240 h, hourly, daily flow cycles and
slow inlet cycles; the outlet every hour and a probe at z = 0.5 m every 6 h) is written by upwind2 on 400 cells with
parameters the script picks.  Each candidate discretisation fits mumax, Kc and kd to it; with no noise, the
distance of its estimates from the truth is the bias the discretisation alone causes.  It is printed beside the
95 % half-width a noise of 0.004 g COD/l gives on the same log, and the fit's time and model runs.

Run: ``.venv/bin/python benchmarks/fit_discretisation.py [--hours 240]``; the results of this machine are in
``benchmarks/results/fit.md``.
"""

from __future__ import annotations

import argparse
import time

from fbr_core.data.fit import fit
from fbr_core.data.synthetic import default_inputs, synthetic_log
from fbr_core.experiment.settings import Settings

TRUTH = {"mumax": 0.30, "Kc": 0.5, "kd": 0.06}
START = Settings()  # the paper's digester: mumax 0.35, Kc 0.4, kd 0.05
KEYS = ("mumax", "Kc", "kd")
CANDIDATES = (
    {"method": "collocation", "p": 4},
    {"method": "collocation", "p": 6},
    {"method": "collocation", "p": 4, "elements": 4},
    {"method": "collocation", "p": 4, "alpha": 1, "beta": 1, "elements": 4},
    {"method": "collocation", "p": 6, "alpha": 1, "beta": 1, "elements": 3},
    {"method": "upwind1", "N": 200},
    {"method": "upwind2", "N": 25},
    {"method": "upwind2", "N": 50},
    {"method": "upwind2", "N": 100},
    {"method": "upwind2", "N": 200},
)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=240.0)
    ap.add_argument("--only", action="append", metavar="LABEL", help="only the candidates whose label starts so")
    args = ap.parse_args()
    t, F, Sin = default_inputs(args.hours)
    truth = Settings.from_mapping(TRUTH)
    _, clean = synthetic_log(truth, t, F, Sin, probes=(0.5,), probe_every=6, noise=0.0)
    _, noisy = synthetic_log(truth, t, F, Sin, probes=(0.5,), probe_every=6, noise=0.004, seed=7)
    print(f"| discretisation | bias mumax | bias Kc | bias kd | RMS residual S_out (g/l) | 95 % half-width at "
          f"σ = 0.004 (mumax, Kc, kd) | seconds | runs |")
    print("|---|---|---|---|---|---|---|---|")
    for cand in CANDIDATES:
        s = Settings.from_mapping(cand, START)
        if args.only and not any(_label(s).startswith(o) for o in args.only):
            continue
        t0 = time.perf_counter()
        try:
            r = fit(s, clean, KEYS, sigma={"S_out": 0.004, "S@0.5": 0.004})
        except Exception as exc:  # a candidate that cannot run is reported, not hidden
            print(f"| {cand} | failed: {exc} |")
            continue
        sec = time.perf_counter() - t0
        rn = fit(s, noisy, KEYS, sigma={"S_out": 0.004, "S@0.5": 0.004})
        bias = [100 * (r.estimates[k] / TRUTH[k] - 1) for k in KEYS]
        half = [100 * (rn.ci95[k][1] - rn.ci95[k][0]) / 2 / rn.estimates[k] for k in KEYS]
        print(f"| {r.label} | " + " | ".join(f"{b:+.2f} %" for b in bias)
              + f" | {r.rmse['S_out']:.2e} | " + ", ".join(f"{h:.1f} %" for h in half)
              + f" | {sec:.1f} | {r.runs} |", flush=True)


def _label(s: Settings) -> str:
    from fbr_core.experiment.build import system_of
    return system_of(s).label


if __name__ == "__main__":
    main()
