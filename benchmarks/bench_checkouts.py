"""The same runs timed in two checkouts of fbr, alternating, each in a fresh process: before and after a change.

``--before DIR`` is another checkout (e.g. ``git worktree add ../fbr-before <commit>``); this one is the
after.  Each case runs in a subprocess of this interpreter with the checkout first on ``sys.path``, one
warm-up and then ``--repeats`` timed runs in that process; the rounds alternate the checkouts, so that both
see the same load.  The table gives the median CPU time per run (``time.process_time``) over every timed run.

Run from the repository root:
``OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/bench_checkouts.py --before ../fbr-before [--rounds 3]``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys

#: name -> (scenario, overrides): the runs of the speed targets
CASES = {
    "fig5_mpc": ("fig5", dict(plant="upwind2", plant_N=400, Ts=0.5, controller="mpc")),
    "fig8_pi": ("fig8", dict(plant="upwind1", plant_N=400, t_end=200.0)),
    "fig8_tuned_pi": ("fig8", dict(plant="upwind1", plant_N=400, t_end=200.0, Kp=0.0017, Ti=6.3)),
    "fig5_4point": ("fig5", {}),
    "upwind1_N500": ("fig4", dict(method="upwind1", N=500)),
}

_CHILD = """
import json, sys, time
sys.path.insert(0, {root!r})
from fbr_core.experiment.runner import run
from fbr_core.experiment.scenarios import scenario_settings
s = scenario_settings({scenario!r}, {overrides!r})
run(s, check=False)
times = []
for _ in range({repeats}):
    c = time.process_time()
    res = run(s, check=False)
    times.append(time.process_time() - c)
print(json.dumps(dict(times=times, nfev=int(res.info.get("nfev", 0)), S_end=float(res.S_out[-1]))))
"""


def _measure(root: str, scenario: str, overrides: dict, repeats: int) -> dict:
    code = _CHILD.format(root=os.path.abspath(root), scenario=scenario, overrides=overrides, repeats=repeats)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=root)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", required=True, help="the other checkout's directory")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--repeats", type=int, default=2, help="timed runs per process")
    ap.add_argument("--only", choices=sorted(CASES))
    args = ap.parse_args(argv)
    after = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    print(f"load average {os.getloadavg()[0]:.2f}, OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}")
    print(f"{'case':14s} {'before s':>9s} {'after s':>9s} {'speed-up':>9s} {'nfev before':>12s} {'nfev after':>11s}"
          f"  S_out(end) before, after")
    for name, (scenario, overrides) in CASES.items():
        if args.only and name != args.only:
            continue
        runs = {"before": [], "after": []}
        last = {}
        for _ in range(args.rounds):
            for which, root in (("before", args.before), ("after", after)):
                got = _measure(root, scenario, overrides, args.repeats)
                runs[which] += got["times"]
                last[which] = got
        b, a = statistics.median(runs["before"]), statistics.median(runs["after"])
        print(f"{name:14s} {b:9.3f} {a:9.3f} {b / a:9.1f} {last['before']['nfev']:12d} {last['after']['nfev']:11d}"
              f"  {last['before']['S_end']:.10g}, {last['after']['S_end']:.10g}")
    print(f"load average {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
