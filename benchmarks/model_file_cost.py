"""What a model file costs against the built-in preset it reproduces: loading, runs and spectra.

For each shipped file with a built-in twin (``models/digester.toml`` and
``models/two_step.toml``), the best of ``--repeats`` wall times of: a run at
the default settings, the paper's fig5 (adaptive control) and fig9 (the
sampled loop), and a spectrum; then the time to read, check and compile each
file (a fresh process would pay it once per file).  Printed as a table, with
the largest relative difference of the outlet between the two.

Run: ``.venv/bin/python benchmarks/model_file_cost.py [--repeats 5]``; the results of this machine are in
``benchmarks/results/model_files.md``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from fbr_core.experiment.runner import clear_spectrum_cache, run, spectrum_of
from fbr_core.experiment.scenarios import scenario_settings
from fbr_core.experiment.settings import Settings
from fbr_core.model.files import PREFIX, model_from_text

MODELS = Path(__file__).resolve().parents[1] / "models"


def best(f, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
    return min(times)


def spectrum(s):
    clear_spectrum_cache()
    return spectrum_of(s)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    print(f"{'model':10s} {'case':10s} {'built-in s':>11s} {'file s':>9s} {'ratio':>6s} {'max |dS_out|/max S_out':>24s}")
    for name in ("digester", "two_step"):
        ref = f"{PREFIX}{MODELS / (name + '.toml')}"
        cases = {"default": {}, "fig5": scenario_settings("fig5").to_dict(), "fig9": scenario_settings("fig9").to_dict()}
        for case, base in cases.items():
            b = Settings.from_mapping({**base, "model": name})
            f = Settings.from_mapping({"model": ref}, b)
            rb, rf = run(b), run(f)
            diff = float(np.max(np.abs(rb.S_out - rf.S_out)) / np.max(np.abs(rb.S_out)))
            tb, tf = best(lambda: run(b), args.repeats), best(lambda: run(f), args.repeats)
            print(f"{name:10s} {case:10s} {tb:11.4f} {tf:9.4f} {tf / tb:6.2f} {diff:24.2e}")
        b, f = Settings(model=name), Settings(model=ref)
        tb, tf = best(lambda: spectrum(b), args.repeats), best(lambda: spectrum(f), args.repeats)
        print(f"{name:10s} {'spectrum':10s} {tb:11.4f} {tf:9.4f} {tf / tb:6.2f}")
    for path in sorted(MODELS.glob("*.toml")):
        data = path.read_bytes()
        t = best(lambda: model_from_text(data, f"{PREFIX}{path}"), args.repeats)
        print(f"load {path.name}: {1e3 * t:.0f} ms (read, check, compile)")


if __name__ == "__main__":
    main()
