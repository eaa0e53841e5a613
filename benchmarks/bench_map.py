"""A 40 x 40 closed-loop stability map of a PI's (Kp, Ti) on the faithful plant, and what one dense verdict costs.

Case: Fig. 5's scenario, ``controller=pi``, ``plant=upwind2``, ``plant_N=400``
(800 plant states), Ts = 0.5 h (and Ts = 0), Kp = 1e-4 ... 1e-2 m^3/h per g/l
and Ti = 0.5 ... 50 h, 40 log-spaced values each; measures
``closed_loop_stable`` and ``closed_loop_unstable`` (argument principle on the
plant's response, computed once per worker: fbr_core.loops.nyquist).

Each sweep runs in a fresh Python process (imports done before the clock
starts, caches cold); the time is the wall time of the ``sweep`` call with
its worker processes.  Beside it: the time of the dense verdict
(``closed_loop_max_real``: the eigenvalues of the joint Jacobian, or of the
one-period map) for a few points, and whether the two verdicts agree there.

Usage: ``.venv/bin/python benchmarks/bench_map.py [--workers 1,2] [--spot 6]``
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
VARY = {"Kp": "1e-4:1e-2:40:log", "Ti": "0.5:50:40:log"}
BASE = {"controller": "pi", "plant": "upwind2", "plant_N": 400}


def _base(Ts: float):
    from fbr_core.experiment.scenarios import scenario_settings
    from fbr_core.experiment.settings import Settings

    return Settings.from_mapping({**BASE, "Ts": Ts}, base=scenario_settings("fig5"))


def _map(Ts: float, workers: int) -> dict:
    import fbr_core

    t0 = time.perf_counter()
    table = fbr_core.sweep(_base(Ts), VARY, ("closed_loop_stable", "closed_loop_unstable"), workers=workers)
    seconds = time.perf_counter() - t0
    ok = table[table.status == "ok"]
    stable = ok[ok.closed_loop_stable.astype(bool)]
    return {"seconds": round(seconds, 2), "points": len(table), "ok": len(ok), "stable": len(stable),
            "Kp_max_stable": float(stable.Kp.max()) if len(stable) else None,
            "most_unstable": int(ok.closed_loop_unstable.max())}


def _spot(Ts: float, count: int) -> dict:
    import numpy as np

    from fbr_core.experiment.response import closed_loop_unstable_of
    from fbr_core.experiment.settings import Settings
    from fbr_core.experiment.verdicts import closed_loop_verdict_of

    base = _base(Ts)
    rng = np.random.default_rng(7)
    dense, fast, agree = [], [], 0
    closed_loop_unstable_of(base)  # the plant's response, once
    for _ in range(count):
        s = Settings.from_mapping({"Kp": float(10 ** rng.uniform(-4, -2)), "Ti": float(10 ** rng.uniform(-0.3, 1.7))},
                                  base=base)
        t0 = time.perf_counter()
        n = closed_loop_unstable_of(s)
        fast.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        v = closed_loop_verdict_of(s)
        dense.append(time.perf_counter() - t0)
        agree += (n == 0) == bool(v.stable)
    return {"dense_s_per_point": round(float(np.median(dense)), 3),
            "fast_ms_per_point": round(1e3 * float(np.median(fast)), 2), "agree": f"{agree}/{count}"}


def _fresh(kind: str, Ts: float, arg: int) -> dict:
    out = subprocess.run([sys.executable, __file__, "--one", kind, str(Ts), str(arg)], capture_output=True,
                         text=True, check=True, cwd=ROOT)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", default="1,2")
    ap.add_argument("--spot", type=int, default=6)
    ap.add_argument("--one", nargs=3, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.one:
        kind, Ts, arg = a.one[0], float(a.one[1]), int(a.one[2])
        import fbr_core  # noqa: F401  (imports before the clock)

        print(json.dumps(_map(Ts, arg) if kind == "map" else _spot(Ts, arg)))
        return 0
    print(f"load average {os.getloadavg()[0]:.2f}, {os.cpu_count()} cores")
    for Ts in (0.5, 0.0):
        for w in (int(x) for x in a.workers.split(",")):
            print(f"Ts={Ts} workers={w}:", _fresh("map", Ts, w), flush=True)
        print(f"Ts={Ts} spot check:", _fresh("spot", Ts, a.spot), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
