"""The Péclet study: from which dispersion on does the paper's plug-flow design stop holding?

Pe = (F/A) H / Dax (``fbr_core.model.dispersion.peclet``), here with F = F0 = 0.002 m^3/h, so Dax = 0.1 / Pe m^2/h.

a. Verdicts at the rest state (F0, Sin = 5 g COD/l) against Pe:
   * collocation (alpha, beta) in (0,0), (1,1), (2,2), (0,4), (1,0), p = 2..8: is the discretisation
     stable (its spectrum) and is the outlet's zero dynamics stable (minimum phase)?
   * the faithful plant (upwind2, N cells): the largest real part of its zero dynamics, 1/h.
b. The paper's loops designed on the plug-flow 4-point model (Dax = 0 on the controller's model) and run on
   a dispersive faithful plant (upwind2 N = 400, plant_Dax = 0.1 / Pe): Fig. 5 (adaptive law), Fig. 8 (the
   paper's PI, Kp = 0.1, Ti = 2 h, Ts = 0.5 h), and Fig. 5 sampled at Ts = 0.5 h under MPC and under the best
   PI (Kp = 0.00177, Ti = 6.26 h): does the run reach its end, the named failure and its time, the IAE after
   the disturbance (g h/l) and the largest |S_out - S*| after it (g/l).

Usage: ``python benchmarks/pe_study.py [--workers 2] [--out benchmarks/results/pe_study.txt]``
(it imports the fbr_core of its own checkout).
"""

from __future__ import annotations

import argparse
import re
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # this checkout's fbr_core, not an installed one

import numpy as np  # noqa: E402

from fbr_core.analysis.performance import performance  # noqa: E402
from fbr_core.experiment.verdicts import VERDICT_FAILURES  # noqa: E402
from fbr_core.experiment.runner import run_closed_loop, spectrum_of  # noqa: E402
from fbr_core.experiment.scenarios import scenario_settings  # noqa: E402
from fbr_core.experiment.settings import Settings  # noqa: E402
from fbr_core.experiment.verdicts import zero_dynamics_of  # noqa: E402

V_H = 0.1  # (F0/A) H, m^2/h: Dax = V_H / Pe
PE_A = (1, 2, 5, 10, 20, 50, 100, 200, 500, 1000, np.inf)
PAIRS = ((0.0, 0.0), (1.0, 1.0), (2.0, 2.0), (0.0, 4.0), (1.0, 0.0))
ORDERS = tuple(range(2, 9))
PE_B = (np.inf, 1000, 500, 200, 150, 100, 50, 20, 15, 10, 5, 2, 1)
PLANT = dict(plant="upwind2", plant_N=400)
LOOPS = {
    "fig5 adaptive": ("fig5", {}),
    "fig8 paper PI": ("fig8", {}),
    "fig5 MPC Ts=0.5": ("fig5", {"controller": "mpc", "Ts": 0.5}),
    "fig5 best PI Ts=0.5": ("fig5", {"controller": "pi", "Kp": 0.00177, "Ti": 6.26, "Ts": 0.5}),
}


def dax(pe: float) -> float:
    return 0.0 if np.isinf(pe) else V_H / pe


def collocation_cell(job) -> tuple:
    """(alpha, beta, p, Pe) -> (key, "s"/"U" stable discretisation, "m"/"N" minimum phase, or "?" with why)."""
    a, b, p, pe = job
    s = Settings(method="collocation", p=p, alpha=a, beta=b, Dax=dax(pe))
    try:
        stable = "s" if spectrum_of(s).stable else "U"
    except VERDICT_FAILURES as e:
        return job, "??", str(e)[:60]
    try:
        zd = zero_dynamics_of(s)
        mp = "m" if zd.minimum_phase else "N"
    except VERDICT_FAILURES as e:
        return job, stable + "?", str(e)[:60]
    return job, stable + mp, f"{zd.max_real:.3g}"


def faithful_cell(job) -> tuple:
    """(N, Pe) -> (key, largest real part of upwind2's zero dynamics (1/h), seconds)."""
    N, pe = job
    t0 = time.perf_counter()
    zd = zero_dynamics_of(Settings(method="upwind2", N=N, Dax=dax(pe)))
    return job, float(zd.max_real), time.perf_counter() - t0


def loop_cell(job) -> tuple:
    """(loop name, Pe) -> (key, dict of the run's outcome) on the plug-flow model and the dispersive plant."""
    name, pe = job
    scenario, over = LOOPS[name]
    s = scenario_settings(scenario, {**over, **PLANT, "plant_Dax": dax(pe)})
    t0 = time.perf_counter()
    try:
        res = run_closed_loop(s, on_failure="truncate")
    except AttributeError as e:  # closed_loop._integrate_ivp: a failure before a segment's first output time
        return job, {"status": "crash", "why": f"AttributeError {e}", "seconds": time.perf_counter() - t0}
    except VERDICT_FAILURES as e:
        return job, {"status": "refused", "why": str(e)[:80], "seconds": time.perf_counter() - t0}
    failure = res.info["failure"]
    at = re.search(r"at t = ([0-9.eE+-]+) h", failure)
    out = {"status": "fail" if failure else "ok", "t_fail": float(at.group(1)) if at else float(res.t[-1]),
           "why": failure[:60], "seconds": time.perf_counter() - t0}
    if res.t[-1] > s.Sin_t0:
        perf = performance(res, t_from=s.Sin_t0)
        out.update(iae=perf.IAE, maxdev=perf.max_deviation)
    if not failure:
        out["final"] = float(abs(res.S_out[-1] - res.signals["S_star"][-1]))
    return job, out


def _pe(pe) -> str:
    return "inf" if np.isinf(pe) else f"{pe:g}"


def collocation_tables(results: dict) -> list[str]:
    lines = ["a. Collocation at rest (F0 = 0.002, Sin = 5): 's'/'U' discretisation stable/unstable, "
             "'m'/'N' outlet minimum phase / not",
             "   (zero-dynamics max Re lambda < -1e-9 1/h); Pe = (F0/A) H / Dax, inf = plug flow."]
    head = "   p  " + " ".join(f"{_pe(pe):>5}" for pe in PE_A)
    for a, b in PAIRS:
        lines += ["", f"  (alpha, beta) = ({a:g}, {b:g})", head]
        for p in ORDERS:
            lines.append(f"   {p}  " + " ".join(f"{results[(a, b, p, pe)][0]:>5}" for pe in PE_A))
    return lines


def paper_nodes_row(results: dict) -> list[str]:
    """The zero dynamics' largest real part (1/h) of a few p = 4 node sets against Pe."""
    lines = ["", "  zero dynamics max Re lambda (1/h) at p = 4:", "   (a, b) " + " ".join(f"{_pe(pe):>8}" for pe in PE_A)]
    for a, b in ((0.0, 4.0), (1.0, 1.0), (2.0, 2.0)):
        lines.append(f"   ({a:g},{b:g})  " + " ".join(f"{results[(a, b, 4, pe)][1]:>8}" for pe in PE_A))
    return lines


def faithful_table(results: dict, grids) -> list[str]:
    lines = ["", "a'. Faithful plant upwind2: largest real part of the zero dynamics at rest, 1/h "
             "(dense eigenproblem; seconds in brackets)", "   Pe     " + "  ".join(f"N={N:<16}" for N in grids)]
    for pe in PE_A:
        cells = [f"{results[(N, pe)][0]:+.5f} ({results[(N, pe)][1]:4.1f} s)" for N in grids]
        lines.append(f"   {_pe(pe):>5}  " + "  ".join(f"{c:<18}" for c in cells))
    return lines


def loop_table(results: dict) -> list[str]:
    lines = ["", "b. Plug-flow 4-point model (the paper's design) on upwind2 N = 400 with plant_Dax = 0.1 / Pe:",
             "   outcome (ok, or the failure time, h), IAE after the disturbance (g h/l), max |S_out - S*| after it "
             "(g/l), |S_out - S*| at the end (g/l), run seconds"]
    for name in LOOPS:
        lines += ["", f"  {name}", "   Pe      outcome        IAE_after   maxdev_after   final_err  seconds"]
        for pe in PE_B:
            r = results[(name, pe)]
            what = "ok" if r["status"] == "ok" else (f"fails {r['t_fail']:.4g} h" if r["status"] == "fail"
                                                     else r["status"])
            iae = f"{r['iae']:.4g}" if "iae" in r else "-"
            dev = f"{r['maxdev']:.4g}" if "maxdev" in r else "-"
            fin = f"{r['final']:.3g}" if "final" in r else "-"
            lines.append(f"   {_pe(pe):>5}   {what:<14} {iae:>10}  {dev:>12}  {fin:>10}  {r['seconds']:7.1f}")
        why = sorted({r["why"] for (n, _), r in results.items() if n == name and r["status"] != "ok"})
        lines += [f"   why: {w}" for w in why]
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--grids", default="200,400", help="upwind2 grids of the faithful plant's zero dynamics")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "pe_study.txt"))
    ap.add_argument("--skip-loops", action="store_true")
    a = ap.parse_args(argv)
    grids = [int(g) for g in a.grids.split(",")]
    t_start = time.perf_counter()
    jobs_a = [(al, be, p, pe) for al, be in PAIRS for p in ORDERS for pe in PE_A]
    jobs_f = [(N, pe) for N in grids for pe in PE_A]
    jobs_b = [] if a.skip_loops else [(name, pe) for name in LOOPS for pe in PE_B]
    with ProcessPoolExecutor(a.workers) as pool:
        res_b = {pool.submit(loop_cell, j): j for j in jobs_b}  # the long runs first, the verdicts fill in
        res_a = {j: (code, detail) for j, code, detail in pool.map(collocation_cell, jobs_a, chunksize=11)}
        res_f = {j: (mr, sec) for j, mr, sec in pool.map(faithful_cell, jobs_f)}
        loops = {res_b[f]: f.result()[1] for f in res_b}
    total = time.perf_counter() - t_start
    lines = [f"benchmarks/pe_study.py, {time.strftime('%Y-%m-%d')}, {a.workers} worker processes on this 2-core "
             f"machine; total {total:.0f} s wall", ""]
    lines += collocation_tables(res_a) + paper_nodes_row(res_a)
    lines += faithful_table(res_f, grids)
    if jobs_b:
        lines += loop_table(loops)
    text = "\n".join(lines) + "\n"
    print(text)
    Path(a.out).write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
