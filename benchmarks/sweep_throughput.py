"""A long sweep's throughput over time: rows per second in successive windows, as the saved file grows.

``fbr sweep --scenario fig3 --vary Sin0=1:10:N --measures max_real --workers 2`` (one spectrum per point,
about a millisecond) runs in a child process; every ``--every`` seconds the rows in its ``--out`` file (the
checkpoint the sweep saves as it goes) are counted.  A sweep whose bookkeeping grows with the rows done
slows down as it goes; a flat column is the goal.

Run: ``.venv/bin/python benchmarks/sweep_throughput.py [--points 100000] [--every 10] [--fbr .venv/bin/fbr]``;
the results of this machine are in ``benchmarks/results/sweep_throughput.md``.
"""

from __future__ import annotations

import argparse
import os
import shlex
import subprocess
import tempfile
import time


def rows_in(path: str) -> int:
    try:
        with open(path, "rb") as fh:
            return max(0, sum(1 for _ in fh) - 1)
    except OSError:
        return 0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=100_000)
    ap.add_argument("--every", type=float, default=10.0)
    ap.add_argument("--fbr", default=os.path.join(os.path.dirname(__file__), "..", ".venv", "bin", "fbr"))
    args = ap.parse_args()
    out = os.path.join(tempfile.mkdtemp(), "rows.csv")
    cmd = [*shlex.split(args.fbr), "sweep", "--scenario", "fig3", "--vary", f"Sin0=1:10:{args.points}", "--measures", "max_real",
           "--workers", "2", "--quiet", "--out", out]
    t0 = time.monotonic()
    child = subprocess.Popen(cmd)
    last_t, last_n = t0, 0
    print(f"{'t s':>7s} {'rows':>8s} {'rows/s in the window':>22s}")
    while child.poll() is None:
        time.sleep(args.every)
        now, n = time.monotonic(), rows_in(out)
        print(f"{now - t0:7.0f} {n:8d} {(n - last_n) / (now - last_t):22.0f}", flush=True)
        last_t, last_n = now, n
    total = time.monotonic() - t0
    print(f"{args.points} points in {total:.0f} s ({args.points / total:.0f} rows/s overall), exit {child.returncode}")


if __name__ == "__main__":
    main()
