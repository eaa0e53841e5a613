"""Why collocation p = 4 loses the Figs 3-4 work-precision study: where the error sits in time.

Prints, for a few discretisations, the relative RMS error of S_out split
into time windows (before the step, while the Sin front crosses the bed,
its arrival at the outlet, the slow approach to the new steady state) and
the error of the same experiment with the Sin step replaced by a smooth
ramp over 10 h (``Sin_t1 = 15``), each against its own characteristics
reference (Richardson, N = 800 / 1600).

Run: ``.venv/bin/python benchmarks/front_analysis.py``.
"""

from __future__ import annotations

import numpy as np

from fbr_core.experiment.build import initial_state, inputs_of, system_of
from fbr_core.experiment.settings import Settings
from fbr_core.solvers.open_loop import simulate
from fbr_core.studies import bench as B

CASES = [dict(method="collocation", p=4, alpha=0.0, beta=4.0), dict(method="collocation", p=7, alpha=1.0, beta=1.0),
         dict(method="upwind1", N=500), dict(method="upwind2", N=25), dict(method="upwind2", N=200)]
WINDOWS = [(0.0, 5.0), (5.0, 14.0), (14.0, 20.0), (20.0, 80.0)]


def outlet(kw, base):
    s = Settings.from_mapping(kw, base)
    system = system_of(s)
    return simulate(system, inputs_of(s), initial_state(s, system), s.t_end, s.dt_out)


def main() -> int:
    step = B.base_settings()
    ramp = Settings.from_mapping({"Sin_t1": 15.0}, step)
    t, ref_step = B.reference_outlet(step)
    _, ref_ramp = B.reference_outlet(ramp)
    m = float(np.mean(ref_step))
    head = "".join(f"{f'[{a:g},{b:g}) h':>12}" for a, b in WINDOWS)
    print(f"{'discretisation':<34}{'step':>9}{head}{'ramp 5-15 h':>13}")
    for kw in CASES:
        res = outlet(kw, step)
        e = res.S_out - ref_step
        # contribution of each window to the whole-run relative RMS (they add up in squares)
        parts = [np.sqrt(np.sum(e[(t >= a) & (t < b)] ** 2) / t.size) / m for a, b in WINDOWS]
        er = B.relative_rms(outlet(kw, ramp).S_out, ref_ramp)
        print(f"{res.label:<34}{B.relative_rms(res.S_out, ref_step):>9.2e}" + "".join(f"{p:>12.2e}" for p in parts)
              + f"{er:>13.2e}")
    jump = ref_step[(t > 15.0) & (t < 15.2)][0] - ref_step[(t > 14.8) & (t < 15.0)][-1]
    print(f"# the reference outlet jumps by {jump:.4f} g COD/l when the front arrives at t = 15 h "
          f"(mean S_out {m:.3f} g COD/l)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
