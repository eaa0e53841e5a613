"""The paper's cost claim on this machine, from a saved ``fbr bench --json`` file.

For collocation p = 4 (alpha = 0, beta = 4; the paper's choice) and for the
most accurate stable collocation row, prints the upwind1 / upwind2 grid
with the same error (log-log interpolation, :func:`fbr_core.bench.equivalent_fd`)
and how many times cheaper collocation is at that error.

Run: ``.venv/bin/python benchmarks/claims.py benchmarks/results/bench_after.json``.
"""

from __future__ import annotations

import json
import sys

from fbr_core.studies.bench import BenchRow, equivalent_fd, family_of


def main(path: str) -> int:
    rows = [BenchRow(**d) for d in json.load(open(path, encoding="utf-8"))]
    colloc = [r for r in rows if r.method == "collocation" and r.error is not None]
    paper = next(r for r in colloc if (r.p, r.alpha, r.beta) == (4, 0.0, 4.0))
    best = min(colloc, key=lambda r: r.error)
    for r in (paper, best):
        print(f"{family_of(r)} p={r.p}: error {r.error:.3g}, {1e3 * r.seconds:.1f} ms")
        for scheme in ("upwind1", "upwind2"):
            eq = equivalent_fd(rows, r, scheme)
            if eq is None:
                fd = [x for x in rows if x.method == scheme and x.error is not None]
                coarse = max(fd, key=lambda x: x.error)
                print(f"  {scheme}: no grid of the study is as inaccurate; the coarsest, N={coarse.N}, has error "
                      f"{coarse.error:.3g} in {1e3 * coarse.seconds:.1f} ms "
                      f"({coarse.seconds / r.seconds:.2g} x the collocation time)")
            else:
                N, sec = eq
                print(f"  {scheme}: same error at N ~ {N:.0f}, {1e3 * sec:.1f} ms -> collocation {sec / r.seconds:.2g} x cheaper")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1]))
