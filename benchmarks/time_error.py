"""Time-integration error of each integrator on every stable row of ``fbr bench``.

For each discretisation of the work-precision study, S_out is computed by
LSODA at rtol = 1e-11, atol = 1e-14 (the time-converged semi-discrete
solution) and compared with the integrators under test; the table gives the
relative RMS difference (same norm as the bench error) for

* ``old``: the previous default, solve_ivp DOP853 (collocation) or BDF with
  the analytical sparse Jacobian (finite differences), rtol 1e-6, atol 1e-9;
* ``lsoda6``: LSODA at rtol 1e-6, atol 1e-9;
* ``lsoda7``: LSODA at rtol 1e-7, atol 1e-10.

It also prints the bench error of the time-converged solution, so that one
can see which integrator's bench error is closest to the semi-discrete
truth.  Run: ``.venv/bin/python benchmarks/time_error.py [--quick]``.
"""

from __future__ import annotations

import json
import sys

import numpy as np

from fbr_core.analysis.stability import spectrum
from fbr_core.experiment.build import initial_state, inputs_of, system_of
from fbr_core.experiment.settings import Settings
from fbr_core.solvers.open_loop import simulate
from fbr_core.studies import bench as B


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    base = B.base_settings()
    _, S_ref = B.reference_outlet(base)
    cases = B.quick_cases() if "--quick" in argv else B.all_cases()
    rows = []
    print(f"{'case':<36}{'tight err':>11}{'old':>10}{'lsoda6':>10}{'lsoda7':>10}")
    for case in cases:
        s = Settings.from_mapping(case.overrides(), base)
        system = system_of(s)
        x0 = initial_state(s, system)
        if not spectrum(system, s.F0, [s.Sin0], x=x0).stable:
            continue
        inputs = inputs_of(s)
        old_method = "BDF" if system.scheme.sparse else "DOP853"
        tight = simulate(system, inputs, x0, s.t_end, s.dt_out, rtol=1e-11, atol=1e-14).S_out
        m = float(np.mean(tight))
        out = {"case": system.label, "tight_error": B.relative_rms(tight, S_ref)}
        for key, meth, rtol, atol in (("old", old_method, 1e-6, 1e-9), ("lsoda6", "LSODA", 1e-6, 1e-9),
                                      ("lsoda7", "LSODA", 1e-7, 1e-10)):
            S = simulate(system, inputs, x0, s.t_end, s.dt_out, method=meth, rtol=rtol, atol=atol).S_out
            out[key] = float(np.sqrt(np.mean((S - tight) ** 2)) / m)
        rows.append(out)
        print(f"{out['case']:<36}{out['tight_error']:>11.4e}{out['old']:>10.1e}{out['lsoda6']:>10.1e}"
              f"{out['lsoda7']:>10.1e}", flush=True)
    for key in ("old", "lsoda6", "lsoda7"):
        vals = np.array([r[key] for r in rows])
        print(f"# {key}: time-integration error median {np.median(vals):.1e}, max {vals.max():.1e}")
    worse = [r["case"] for r in rows if r["lsoda6"] > r["old"]]
    print(f"# rows where lsoda6 is less accurate than old: {len(worse)} {worse}")
    worse = [r["case"] for r in rows if r["lsoda7"] > r["old"]]
    print(f"# rows where lsoda7 is less accurate than old: {len(worse)} {worse}")
    if "--json" in argv:
        print(json.dumps(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
