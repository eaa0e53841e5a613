"""Coverage of the fit's 95 % intervals: how often they contain the truth over noisy replicates of one log.

The log (``default_inputs``: hourly, daily flow cycles, slow inlet cycles; the outlet every hour and a probe at
z = 0.5 m every 6 h) is written once by the faithful plant (upwind2 on 400 cells) with the parameters below;
each replicate adds new Gaussian noise (σ = 0.004 g COD/l) and fits mumax, Kc and kd on the fit's default
discretisation, σ estimated from the residuals.  A calibrated interval contains the truth in about 95 % of the
replicates; the count per key, the estimates' spread and the fit's time and model runs are printed, and the
table in Markdown at the end.

Run: ``.venv/bin/python benchmarks/fit_coverage.py [--replicates 100] [--hours 96] [--workers 2]``; the
results of this machine are in ``benchmarks/results/fit.md``.
"""

from __future__ import annotations

import argparse
import statistics
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from fbr_core.data.fit import fit, fit_settings
from fbr_core.data.log import read_log
from fbr_core.data.synthetic import default_inputs, log_csv, synthetic_log
from fbr_core.experiment.settings import Settings

TRUTH = {"mumax": 0.30, "Kc": 0.5, "kd": 0.06}
KEYS = ("mumax", "Kc", "kd")
NOISE = 0.004


def _replicate(job) -> dict:
    clean_text, seed = job
    clean = read_log(clean_text, _columns(), source="clean")
    rng = np.random.default_rng(seed)
    measured = {}
    for name, (times, values) in clean.measured.items():
        full = np.full(clean.t.size, np.nan)
        full[np.searchsorted(clean.t, times)] = np.clip(values + NOISE * rng.standard_normal(values.size), 0, None)
        measured[name] = full
    log = read_log(log_csv(clean.t, clean.F, clean.Sin, measured), _columns(), source=f"replicate {seed}")
    t0 = time.perf_counter()
    r = fit(fit_settings(Settings()), log, KEYS)
    return {"seed": seed, "seconds": time.perf_counter() - t0, "runs": r.runs,
            "estimates": r.estimates, "ci95": r.ci95, "identifiable": r.identifiable}


def _columns():
    from fbr_core.data.log import parse_columns
    return parse_columns("t=t,F=F,Sin=Sin,S_out=S_out,S@0.5=S@0.5")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--replicates", type=int, default=100)
    ap.add_argument("--hours", type=float, default=96.0)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    t, F, Sin = default_inputs(args.hours)
    clean_text, _ = synthetic_log(Settings.from_mapping(TRUTH), t, F, Sin, probes=(0.5,), probe_every=6)
    jobs = [(clean_text, 1000 + i) for i in range(args.replicates)]
    start = time.perf_counter()
    rows = []
    with ProcessPoolExecutor(args.workers) as pool:
        for row in pool.map(_replicate, jobs):
            rows.append(row)
            inside = " ".join(f"{k}:{'in' if row['ci95'][k][0] < TRUTH[k] < row['ci95'][k][1] else 'OUT'}"
                              for k in KEYS)
            print(f"replicate {row['seed']}: {inside}, {row['runs']} runs, {row['seconds']:.1f} s", flush=True)
    wall = time.perf_counter() - start
    print(f"\n{len(rows)} replicates of a {args.hours:g}-h log, {wall:.0f} s on {args.workers} processes\n")
    print("| key | truth | coverage of the 95 % interval | mean estimate | spread (std) of the estimates | "
          "median half-width |")
    print("|---|---|---|---|---|---|")
    for k in KEYS:
        est = [r["estimates"][k] for r in rows]
        cover = sum(r["ci95"][k][0] < TRUTH[k] < r["ci95"][k][1] for r in rows)
        half = statistics.median((r["ci95"][k][1] - r["ci95"][k][0]) / 2 for r in rows)
        print(f"| {k} | {TRUTH[k]:g} | {cover} / {len(rows)} ({100 * cover / len(rows):.0f} %) | "
              f"{statistics.mean(est):.5g} | {statistics.stdev(est):.3g} | {half:.3g} |")
    secs = [r["seconds"] for r in rows]
    runs = [r["runs"] for r in rows]
    print(f"\nper fit: median {statistics.median(secs):.1f} s (max {max(secs):.1f} s), median "
          f"{statistics.median(runs):.0f} model runs (max {max(runs)})")


if __name__ == "__main__":
    main()
