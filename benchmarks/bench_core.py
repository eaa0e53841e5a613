"""Speed table of the core: each speed target (``TARGETS_MS``, ms per run) against its measurement.

Every case is timed in-process: one warm-up, then ``--repeats`` runs
(default 15); the table gives the median and the spread (min - max), in ms.
Other processes may run on the machine at the same time, so look at the
minimum as well as the median.

Cases
-----
* ``colloc_p4``: collocation p = 4, alpha = 0, beta = 4, 80 h open loop
  (scenario fig3), :func:`fbr_core.simulate.simulate` from the prepared
  initial state (what ``fbr bench`` times) and :func:`fbr_core.run.run`
  (settings to result, including the steady state and the stability check).
* ``upwind1_N500``: the same with upwind1, N = 500 (scenario fig4); target
  150 ms per run.
* ``fig5``: ``run(scenario fig5)``, adaptive control, p = 4, 250 h; target
  10 ms per run (only when the scenario exists).  "caches cold" empties
  fbr_core's caches (the spectrum of the discretisation, operating points)
  before each run, as for the first run of new settings.
* ``dashboard``: what the dashboard computes on one slider move of its
  default view (scenario fig5), ``app.session.DashboardState.recompute``
  with the reference solution cached, as in a live session; target 50 ms
  (only when ``app/`` is importable).  "lam move" sets a new lambda before
  each recompute (the adaptive run and the verdicts are recomputed, the
  PI and open-loop runs come from the dashboard's cache); "any move, runs
  uncached" clears the dashboard's run cache and fbr_core's operating-point
  cache first (a change of p, alpha, beta or a model value: every run and
  every verdict is recomputed; the comparison view's cache is kept, as before).
  "p move, all stages" is a real move of p (3 <-> 4): every run, every
  verdict and the collocation row of the comparison are new, the reference
  and the finite-difference row (which do not read p) come from the cache.
  A move of a model value (kd) changes everything: "closed-loop view" is
  stages 1-2 (what the default tab shows), "comparison stage" stage 3 (the
  reference, characteristics on 400 cells, and both rows), which the page
  receives afterwards.

The header gives the load average before and after and the BLAS thread
setting: on a few shared cores OpenBLAS's worker threads compete with the
Python thread, and ``OPENBLAS_NUM_THREADS=1`` gives steadier timings.

Run from the repository root: ``.venv/bin/python benchmarks/bench_core.py``
(``--json`` for machine-readable output, ``--only NAME`` to run one case).
Pointing ``PYTHONPATH`` at another checkout measures that one (how the
"before" column of docs/explanation/performance.md was taken).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

TARGETS_MS = {"upwind1_N500 run": 150.0, "fig5 run": 10.0, "dashboard lam move": 50.0,
              "dashboard any move, runs uncached": 50.0, "dashboard p move, all stages": 50.0,
              "dashboard model move (kd), closed-loop view": 50.0}


def _load(new: str, old: str, *names):
    """``names`` from module ``new`` (fbr_core split into subpackages, 86015e1) or, on an older checkout, ``old``."""
    import importlib

    try:
        mod = importlib.import_module(new)
    except ImportError:
        mod = importlib.import_module(old)
    return [getattr(mod, n) for n in names]


def _time(fn, repeats: int) -> dict:
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(1e3 * (time.perf_counter() - t0))
    return {"median_ms": float(np.median(times)), "min_ms": float(min(times)), "max_ms": float(max(times)),
            "repeats": repeats}


def _clear_caches():
    """fbr_core's cache-emptying function, or a no-op for a checkout without caches."""
    try:
        (clear_caches,) = _load("fbr_core.experiment.keys", "fbr_core.control", "clear_caches")
    except (ImportError, AttributeError):
        return lambda: None
    return clear_caches


def _open_loop_cases(repeats: int) -> dict:
    initial_state, inputs_of, system_of = _load("fbr_core.experiment.build", "fbr_core.run", "initial_state",
                                                "inputs_of", "system_of")
    (run,) = _load("fbr_core.experiment.runner", "fbr_core.run", "run")
    (scenario_settings,) = _load("fbr_core.experiment.scenarios", "fbr_core.scenarios", "scenario_settings")
    (simulate,) = _load("fbr_core.solvers.open_loop", "fbr_core.simulate", "simulate")

    out = {}
    for name, scen in (("colloc_p4", "fig3"), ("upwind1_N500", "fig4")):
        s = scenario_settings(scen)
        system = system_of(s)
        x0 = initial_state(s, system)
        inputs = inputs_of(s)
        out[f"{name} simulate"] = _time(lambda: simulate(system, inputs, x0, s.t_end, s.dt_out), repeats)
        out[f"{name} run"] = _time(lambda: run(s), repeats)
    return out


def _fig5(repeats: int) -> dict:
    (run,) = _load("fbr_core.experiment.runner", "fbr_core.run", "run")
    SCENARIOS, scenario_settings = _load("fbr_core.experiment.scenarios", "fbr_core.scenarios", "SCENARIOS",
                                         "scenario_settings")

    if "fig5" not in SCENARIOS:
        return {}
    clear_caches = _clear_caches()
    s = scenario_settings("fig5")

    def cold():
        clear_caches()
        return run(s)

    return {"fig5 run": _time(lambda: run(s), repeats), "fig5 run, caches cold": _time(cold, repeats)}


def _dashboard(repeats: int) -> dict:
    if ROOT not in sys.path:
        sys.path.insert(0, ROOT)
    from app.runtime import cache
    from app.session import DashboardState

    state = DashboardState()
    state.recompute()  # the reference solution of the comparison view is computed once per session
    lams = iter(2.0 + 0.001 * np.arange(1, repeats + 2))

    def lam_move():
        state.set_values(lam=float(next(lams)))
        state.recompute()

    clear_caches = _clear_caches()

    def fresh_runs():
        cache.RUNS.clear()
        clear_caches()

    def uncached_move():
        fresh_runs()
        state.recompute()

    out = {"dashboard lam move": _time(lam_move, repeats),
           "dashboard any move, runs uncached": _time(uncached_move, repeats)}
    out.update(_dashboard_moves(state, fresh_runs, repeats))
    for v in out.values():
        v["scenario"] = state.scenario
    return out


def _dashboard_moves(state, fresh_runs, repeats: int) -> dict:
    """A move of p and a move of a model value, each finding in the caches only what it does not change."""
    from dataclasses import replace

    from app.comparison import comparison_keys, compute_comparison
    from app.runtime import cache
    from app.stages import compute_companions, compute_main, compute_performance, compute_verdicts

    def closed_loop_view(s):  # stages 1 and 2: what the default tab shows
        main = compute_main(s)
        comp = compute_companions(s)
        compute_verdicts(s)
        compute_performance(s, {s.controller: main.result, **comp})

    base = state.settings
    ps = iter([3, 4] * (repeats + 1))

    def p_move():
        # every run, verdict and the collocation row are new; the reference and the FD row do not read p
        s = replace(base, p=next(ps))
        fd_key = comparison_keys(s, state.fd_scheme)[1]
        fd_row = cache.SCHEME_ROWS.get(fd_key, lambda: compute_comparison(s, state.fd_scheme).fd)
        fresh_runs()
        cache.SCHEME_ROWS.clear()
        cache.SCHEME_ROWS.store(fd_key, fd_row)
        closed_loop_view(s)
        compute_comparison(s, state.fd_scheme)

    kds = iter(0.05 + 1e-4 * np.arange(1, 2 * repeats + 4))

    def model_move_view():
        fresh_runs()
        closed_loop_view(replace(base, kd=float(next(kds))))

    def model_move_comparison():
        s = replace(base, kd=float(next(kds)))
        cache.SCHEME_ROWS.clear()
        cache.REFERENCES.clear()
        compute_comparison(s, state.fd_scheme)

    return {"dashboard p move, all stages": _time(p_move, repeats),
            "dashboard model move (kd), closed-loop view": _time(model_move_view, repeats),
            "dashboard model move (kd), comparison stage": _time(model_move_comparison, max(3, repeats // 5))}


CASES = {"open_loop": _open_loop_cases, "fig5": _fig5, "dashboard": _dashboard}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--only", choices=tuple(CASES), action="append")
    args = ap.parse_args(argv)
    results = {}
    load_before = os.getloadavg()
    for key, fn in CASES.items():
        if args.only and key not in args.only:
            continue
        results.update(fn(args.repeats))
    load = {"before": load_before, "after": os.getloadavg(), "OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS")}
    if args.json:
        print(json.dumps({"cases": results, "load": load}))
        return 0
    import fbr_core

    print(f"# fbr_core from {os.path.dirname(fbr_core.__file__)}, {args.repeats} repeats after one warm-up")
    print(f"# load average (1, 5, 15 min) before {' '.join(f'{x:.2f}' for x in load['before'])}, after "
          f"{' '.join(f'{x:.2f}' for x in load['after'])}; OPENBLAS_NUM_THREADS={load['OPENBLAS_NUM_THREADS'] or 'unset'}")
    print("| case | target (ms) | median (ms) | min - max (ms) |")
    print("| --- | ---: | ---: | ---: |")
    for key, r in results.items():
        target = TARGETS_MS.get(key)
        tgt = f"<= {target:g}" if target else "-"
        print(f"| {key} | {tgt} | {r['median_ms']:.1f} | {r['min_ms']:.1f} - {r['max_ms']:.1f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
