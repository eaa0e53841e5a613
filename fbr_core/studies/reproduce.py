"""``fbr reproduce``: the paper's Figs 3-9, each as a self-contained HTML page, its CSV, and summary.md.

Every page is a Bokeh document with its JavaScript inline
(``bokeh.resources.INLINE``): it opens offline.  Each figure's data is
written beside it as CSV (one time column and one column per curve; Fig. 6
has z instead of t).  ``summary.md`` sets the paper's claims beside the
numbers this run measured, and the measurements are also returned as a dict.

Besides the paper's own runs (plant = the controller's 4-point model), the
closed-loop figures are repeated on a faithful plant (upwind2, N =
``faithful_N``), as the paper did not do; a loop that fails there is shown up
to its failure and the failure is reported.  One more page,
``controllers.html``, runs Fig. 5's scenario sampled every 0.5 h under every
registered closed-loop controller with its defaults, on the model and on the
faithful plant, with each one's verdict and performance after the ramp.
"""

from __future__ import annotations

import csv
import io
import os
from dataclasses import replace

import numpy as np

from fbr_core.control.base import CONTROLLERS
from fbr_core.errors import InputError, SimulationError
from fbr_core.experiment.response import closed_loop_unstable_of
from fbr_core.experiment.runner import run
from fbr_core.experiment.scenarios import scenario_settings
from fbr_core.experiment.settings import Settings
from fbr_core.experiment.verdicts import closed_loop_verdict_of, performance_of, zero_dynamics_of
from fbr_core.results import SimulationResult
from fbr_core.studies.evaluate import Study, evaluate

__all__ = ["reproduce", "FIGURES", "STAGES", "COMPARISON_TS", "minimum_phase_table"]

FIGURES = ("fig3", "fig4", "fig5", "fig6", "fig7", "fig8", "fig9")

_COLORS = ("#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#17becf", "#7f7f7f")


def _csv(columns: dict) -> str:
    keys = list(columns)
    n = max(len(np.atleast_1d(v)) for v in columns.values())
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(keys)
    for i in range(n):
        row = []
        for k in keys:
            v = np.atleast_1d(columns[k])
            row.append(f"{float(v[i]):.10g}" if i < v.size and np.isfinite(v[i]) else "")
        w.writerow(row)
    return buf.getvalue()


def _write_csv(path: str, cols: dict) -> None:
    with open(path, "w") as fh:
        fh.write(_csv(cols))


def _page(title: str, note: str, panels: list, path: str) -> None:
    """Write a Bokeh page: ``panels`` is a list of (y_label, x_label, [(name, x, y), ...])."""
    from bokeh.layouts import column
    from bokeh.models import Div
    from bokeh.plotting import figure

    from fbr_core.studies.pages import write_page

    items = [Div(text=f"<h2>{title}</h2><p>{note}</p>", width=900)]
    for ylab, xlab, curves in panels:
        fig = figure(width=900, height=300, x_axis_label=xlab, y_axis_label=ylab, tools="pan,box_zoom,reset,save")
        for k, (name, x, y) in enumerate(curves):
            fig.line(np.asarray(x, float), np.asarray(y, float), legend_label=name, color=_COLORS[k % len(_COLORS)],
                     line_width=2, name=name)
        fig.legend.location = "top_right"
        fig.legend.click_policy = "hide"
        items.append(fig)
    write_page(column(*items), title, path)


def _rms(a, b) -> float:
    return float(np.sqrt(np.mean((np.asarray(a) - np.asarray(b)) ** 2)))


def minimum_phase_table(pairs=((0, 0), (1, 1), (2, 2), (0, 4), (0, 2), (0, 1), (1, 0)), ps=range(1, 9),
                        base: Settings | None = None) -> dict:
    """Zero-dynamics max Re (1/h) of collocation (alpha, beta, p) at the steady state F0, Sin0."""
    study = Study(("zero_dynamics_max_real",), base=base or Settings())
    out = {}
    for a, b in pairs:
        for p in ps:
            point = {"method": "collocation", "alpha": float(a), "beta": float(b), "p": int(p)}
            out[(a, b, p)] = study.evaluate(point, strict=True)["zero_dynamics_max_real"]
    return out


def _closed(s: Settings) -> SimulationResult:
    """The closed loop of ``s``, unchecked, a breakdown returned up to the failure."""
    return evaluate(s, ("result",), check=False, on_failure="truncate", strict=True)["result"]


def _failure_text(res: SimulationResult) -> str:
    f = res.info.get("failure", "")
    return f"fails at t = {res.t[-1]:.1f} h ({f.split(';')[0]})" if f else "runs to the end"


def _prepare(out_dir: str) -> None:
    try:
        os.makedirs(out_dir, exist_ok=True)
    except OSError as exc:
        raise InputError("--out", out_dir, f"a directory that can be created and written ({exc.strerror})") from None
    if not os.access(out_dir, os.W_OK):
        raise InputError("--out", out_dir, "a writable directory")


#: the stages of :func:`reproduce`, in order (each announced to ``progress`` before it starts)
STAGES = ("fig3", "fig4", "fig5", "fig6", "fig7", "fig8", "fig9", "controllers", "minimum phase")

#: the sampling period of the side-by-side comparison of every controller (h): GMV and MPC are sampled only
COMPARISON_TS = 0.5


def reproduce(out_dir: str, faithful_N: int = 400, progress=None) -> dict:
    """Write every figure (3-9) to ``out_dir`` and return the measured numbers.

    Parameters
    ----------
    out_dir : str
        An existing or creatable, writable directory.
    faithful_N : int
        Grid of the faithful upwind2 plant the closed loops are also run on.
    progress : callable, optional
        Called with the name of each stage of :data:`STAGES` before it starts, then with "done".
    """
    _prepare(out_dir)
    say = progress or (lambda msg: None)
    out = lambda name: os.path.join(out_dir, name)  # noqa: E731
    m: dict = {}
    say("fig3")
    ref = run(scenario_settings("reference", dict(N=1600)))
    m["fig3"] = _fig3(out, ref)
    say("fig4")
    m["fig4"] = _fig4(out, ref)
    say("fig5")
    m["fig5"], r5 = _fig5(out, faithful_N)
    say("fig6")
    m["fig6"] = _fig6(out, r5)
    say("fig7")
    m["fig7"] = _fig7(out, r5, m["fig5"]["model"])
    say("fig8")
    m["fig8"] = _fig8(out, faithful_N)
    say("fig9")
    m["fig9"] = _fig9(out)
    say("controllers")
    m["controllers"] = _controllers(out, faithful_N)
    say("minimum phase")
    m["minimum_phase"] = minimum_phase_table()
    m["faithful_N"] = faithful_N
    with open(out("summary.md"), "w", encoding="utf-8") as fh:
        fh.write(summary_markdown(m))
    say("done")
    return m


def _faithful(N: int) -> dict:
    """The faithful plant the closed loops are repeated on: upwind2 on N points."""
    return dict(plant="upwind2", plant_N=N)


def _fig3(out, ref: SimulationResult) -> dict:
    """Fig. 3: collocation p = 4 with three (alpha, beta), against the reference."""
    t = ref.t
    cols3 = {"t": t, "S_out_reference": ref.S_out}
    curves3 = [("reference (characteristics N=1600)", t, ref.S_out)]
    m3 = {}
    for a, b in ((0, 0), (2, 2), (0, 4)):
        r = run(scenario_settings("fig3", dict(alpha=a, beta=b)))
        key = f"alpha={a}, beta={b}"
        cols3[f"S_out_a{a}b{b}"] = r.S_out
        curves3.append((f"collocation p=4, {key}", r.t, r.S_out))
        m3[key] = {"rms_error": _rms(r.S_out, ref.S_out), "wall_time": r.info["wall_time"]}
    _write_csv(out("fig3.csv"), cols3)
    _page("Fig. 3: open loop, Sin step 5 -> 6 g/l at t = 5 h, collocation p = 4",
          "Outlet substrate for three Jacobi (alpha, beta); the reference is the method of characteristics.",
          [("S_out (g COD/l)", "t (h)", curves3)], out("fig3.html"))
    return m3


def _fig4(out, ref: SimulationResult) -> dict:
    """Fig. 4: upwind1 on N points against collocation p = 4."""
    t = ref.t
    coll = run(scenario_settings("fig3"))
    e_coll = _rms(coll.S_out, ref.S_out)
    cols4 = {"t": t, "S_out_reference": ref.S_out, "S_out_collocation_p4": coll.S_out}
    curves4 = [("reference", t, ref.S_out), ("collocation p=4 (0, 4)", t, coll.S_out)]
    scan = {}
    for N in (50, 100, 200, 500, 1000, 2000):
        r = run(scenario_settings("fig4", dict(N=N)))
        scan[N] = {"rms_error": _rms(r.S_out, ref.S_out), "wall_time": r.info["wall_time"]}
        if N in (50, 200, 500):
            cols4[f"S_out_upwind1_N{N}"] = r.S_out
            curves4.append((f"upwind1 N={N}", t, r.S_out))
    match = next((N for N in sorted(scan) if scan[N]["rms_error"] <= e_coll), None)
    t_coll = coll.info["wall_time"]
    m4 = {"collocation_rms_error": e_coll, "collocation_wall_time": t_coll, "upwind1": scan,
          "N_match": match,
          "time_ratio_at_match": (scan[match]["wall_time"] / t_coll) if match else None,
          "time_ratio_N500": scan[500]["wall_time"] / t_coll}
    _write_csv(out("fig4.csv"), cols4)
    _page("Fig. 4: open loop, first-order upwind finite differences",
          f"RMS outlet error against the reference: collocation p=4 {e_coll:.2e} g/l; upwind1 "
          + ", ".join(f"N={N}: {v['rms_error']:.2e}" for N, v in scan.items()) + ".",
          [("S_out (g COD/l)", "t (h)", curves4)], out("fig4.html"))
    return m4


def _fig5(out, faithful_N: int) -> tuple[dict, SimulationResult]:
    """Fig. 5: adaptive control on the 4-point model and on the faithful plant; returns (numbers, the model run)."""
    faithful = _faithful(faithful_N)
    s5 = scenario_settings("fig5")
    r5 = _closed(s5)
    r5f = _closed(replace(s5, **faithful))
    m5 = {"model": _adaptive_numbers(s5, r5), "faithful": _adaptive_numbers(replace(s5, **faithful), r5f),
          "zero_dynamics_model": zero_dynamics_of(s5).max_real,
          "zero_dynamics_faithful": zero_dynamics_of(replace(s5, method="upwind2", N=faithful_N)).max_real,
          "closed_loop_model": closed_loop_verdict_of(s5).max_real,
          "closed_loop_faithful": closed_loop_verdict_of(replace(s5, **faithful)).max_real}
    with open(out("fig5.csv"), "w") as fh:
        fh.write(r5.to_csv())
    with open(out("fig5_faithful_plant.csv"), "w") as fh:
        fh.write(r5f.to_csv())
    _page("Fig. 5: adaptive linearizing control",
          "S* from S_out(0) to 0.26 g/l at 24 h, Sin ramp 5 -> 6 g/l at 99-100 h; plant = the 4-point model "
          f"(as in the paper) and a faithful upwind2 N={faithful_N} plant, which {_failure_text(r5f)}.",
          [("S_out (g COD/l)", "t (h)", [("S_out (4-point plant)", r5.t, r5.S_out), ("S*", r5.t, r5.signals["S_star"]),
                                         (f"S_out (upwind2 N={faithful_N} plant)", r5f.t, r5f.S_out)]),
           ("F (m^3/h)", "t (h)", [("F (4-point plant)", r5.t, r5.F), (f"F (upwind2 N={faithful_N})", r5f.t, r5f.F)]),
           ("rho (l/g/h)", "t (h)", [("rho^", r5.t, r5.signals["rho_hat"]),
                                     ("rho true", r5.t, r5.signals["rho_true"])]),
           ("Z (g COD/l)", "t (h)", [("Z^", r5.t, r5.signals["Z_hat"]), ("Z true", r5.t, r5.signals["Z_true"])])],
          out("fig5.html"))
    return m5, r5


def _controller_numbers(s: Settings, res: SimulationResult) -> dict:
    """A comparison row: verdict, failure, performance after the disturbance, flow range."""
    failure = res.info.get("failure", "")
    try:
        unstable = closed_loop_unstable_of(s)
    except (InputError, SimulationError, ValueError) as exc:
        unstable = f"no verdict ({exc})"
    row = {"unstable_eigenvalues": unstable, "failure": failure.split(";")[0], "t_last": float(res.t[-1]),
           "F_min": float(np.min(res.F)), "F_max": float(np.max(res.F)), "S_min": float(np.min(res.S_out))}
    perf = None if failure or row["S_min"] < 0 else performance_of(s, res)
    row["performance_after_disturbance"] = None if perf is None else perf.to_dict()
    return row


def _controllers(out, faithful_N: int) -> dict:
    """Fig. 5's scenario sampled every COMPARISON_TS h: every closed-loop controller with its defaults, on the
    4-point model and on the faithful plant, side by side."""
    base = replace(scenario_settings("fig5"), Ts=COMPARISON_TS)
    plants = {"model": {}, "faithful": _faithful(faithful_N)}
    numbers, panels, cols = {}, [], {}
    for where, plant in plants.items():
        curves = []
        for name in CONTROLLERS.names(lambda c: c.closed_loop):
            s = replace(base, controller=name, **plant)
            try:
                res = _closed(s)
            except SimulationError as exc:  # e.g. a negative concentration: upwind2 is not positivity-preserving
                numbers[(name, where)] = {"unstable_eigenvalues": closed_loop_unstable_of(s), "refused": str(exc)}
                curves.append((f"{name}: refused ({str(exc).split(':')[-1].strip()[:60]})", [], []))
                continue
            numbers[(name, where)] = _controller_numbers(s, res)
            curves.append((f"{name}: {_failure_text(res)}", res.t, res.S_out))
            cols[f"S_out_{name}_{where}"] = res.S_out
            if res.t.size > cols.get("t", res.t[:0]).size:
                cols["t"] = res.t  # a loop that failed has the first rows of the others' grid
        curves.append(("S*", cols["t"], np.interp(cols["t"], res.t, res.signals["S_star"])))
        title = "4-point model (as in the paper)" if where == "model" else f"faithful plant (upwind2 N={faithful_N})"
        panels.append((f"S_out (g COD/l), {title}", "t (h)", curves))
    _write_csv(out("controllers.csv"), {"t": cols.pop("t"), **cols})
    _page(f"Every controller on the model and on the faithful plant (Fig. 5's scenario, Ts = {COMPARISON_TS:g} h)",
          "Each controller with its defaults; a loop that fails is drawn up to its failure. The paper judged its "
          "designs on the 4-point model only.", panels, out("controllers.html"))
    return numbers


def _fig6(out, r5: SimulationResult) -> dict:
    """Fig. 6: the substrate profiles of the Fig. 5 run at t = 0, 40 and 250 h."""
    cols6 = {"z": r5.z_fine}
    curves6 = []
    for tt in (0.0, 40.0, 250.0):
        i = int(np.argmin(np.abs(r5.t - tt)))
        cols6[f"S_t{int(tt)}"] = r5.flowing_profile[i, 0]
        curves6.append((f"t = {r5.t[i]:g} h", r5.z_fine, r5.flowing_profile[i, 0]))
    _write_csv(out("fig6.csv"), cols6)
    _page("Fig. 6: substrate profiles S(z) of the Fig. 5 run",
          "Through the collocation interpolant of the 4-point model.",
          [("S (g COD/l)", "z (m)", curves6)], out("fig6.html"))
    return {"S_in_bed_t250": float(r5.flowing_profile[-1, 0, 0]), "S_out_t250": float(r5.S_out[-1])}


def _fig7(out, r5: SimulationResult, fig5_model: dict) -> dict:
    """Fig. 7: kd = 0.06 inside the controller, against the Fig. 5 run."""
    s7 = scenario_settings("fig7")
    r7 = _closed(s7)
    m7 = {"model": _adaptive_numbers(s7, r7), "fig5_model": fig5_model,
          "max_difference_from_fig5": float(np.max(np.abs(r7.S_out - r5.S_out))) if r7.t.size == r5.t.size
          else None}
    with open(out("fig7.csv"), "w") as fh:
        fh.write(r7.to_csv())
    _page("Fig. 7: robustness, kd = 0.06 1/h inside the controller (plant 0.05)",
          "Compared with Fig. 5 (exact kd).",
          [("S_out (g COD/l)", "t (h)", [("kd_ctrl = 0.06", r7.t, r7.S_out),
                                         ("Fig. 5 (kd_ctrl = 0.05)", r5.t, r5.S_out),
                                         ("S*", r7.t, r7.signals["S_star"])]),
           ("rho^ (l/g/h)", "t (h)", [("kd_ctrl = 0.06", r7.t, r7.signals["rho_hat"]),
                                      ("Fig. 5", r5.t, r5.signals["rho_hat"])])],
          out("fig7.html"))
    return m7


def _pi_on_faithful_plant(s8: Settings, faithful_N: int):
    """(run, plant, refusal) of the PI on the faithful plant, or on upwind1 when upwind2 goes negative there.

    Driven bang-bang by the unstable PI, the upwind2 plant undershoots below
    zero at the sharp fronts (it is not positivity-preserving): then the
    loop is shown on the monotone upwind1 plant of the same grid.
    """
    try:
        return _closed(replace(s8, **_faithful(faithful_N))), _faithful(faithful_N), ""
    except SimulationError as exc:
        plant = dict(plant="upwind1", plant_N=faithful_N)
        return _closed(replace(s8, **plant)), plant, str(exc)


def _fig8(out, faithful_N: int) -> dict:
    """Fig. 8: the PI against the adaptive controller, on the model and on the faithful plant."""
    faithful = _faithful(faithful_N)
    s8 = scenario_settings("fig8")
    s8a = replace(s8, controller="adaptive", Ts=0.0)
    r8, r8a = _closed(s8), _closed(s8a)
    r8af = _closed(replace(s8a, **faithful))
    r8f, pi_plant, pi_negative = _pi_on_faithful_plant(s8, faithful_N)
    pi_plant_label = f"{pi_plant['plant']} N={faithful_N}"
    m8 = {"pi": _pi_numbers(s8, r8), "adaptive": _pi_numbers(s8a, r8a), "pi_faithful_plant": pi_plant_label,
          "pi_faithful_negative": pi_negative,
          "pi_faithful": _pi_numbers(replace(s8, **pi_plant), r8f),
          "adaptive_faithful": _pi_numbers(replace(s8a, **faithful), r8af),
          "pi_closed_loop_Sin6": closed_loop_verdict_of(replace(s8, Sin0=6.0, S_star0=float(r8.S_out[0]))).max_real,
          "pi_faithful_closed_loop": closed_loop_verdict_of(replace(s8, **faithful)).max_real}
    _write_csv(out("fig8.csv"), {"t": r8.t, "S_out_pi": r8.S_out, "F_pi": r8.F,
                                 "S_out_adaptive": _on(r8a, r8.t, r8a.S_out), "F_adaptive": _on(r8a, r8.t, r8a.F),
                                 "S_star": r8.signals["S_star"]})
    _write_csv(out("fig8_faithful_plant.csv"), {"t": r8.t, "S_out_pi": _on(r8f, r8.t, r8f.S_out),
                                                "S_out_adaptive": _on(r8af, r8.t, r8af.S_out)})
    _page("Fig. 8: PI (Kp = 0.1, Ti = 2 h, Ts = 0.5 h) against the adaptive controller",
          f"Sin ramp 5 -> 6 g/l at 39-40 h. On the faithful {pi_plant_label} plant the PI "
          f"{_failure_text(r8f)}; on the upwind2 N={faithful_N} plant the adaptive controller {_failure_text(r8af)}."
          + (f" (The PI run on the upwind2 plant was refused: {pi_negative})" if pi_negative else ""),
          [("S_out (g COD/l)", "t (h)", [("PI", r8.t, r8.S_out), ("adaptive", r8a.t, r8a.S_out),
                                         ("S*", r8.t, r8.signals["S_star"])]),
           ("F (m^3/h)", "t (h)", [("PI", r8.t, r8.F), ("adaptive", r8a.t, r8a.F)]),
           ("S_out, faithful plant (g COD/l)", "t (h)", [("PI", r8f.t, r8f.S_out), ("adaptive", r8af.t, r8af.S_out)])],
          out("fig8.html"))
    return m8


def _fig9(out) -> dict:
    """Fig. 9: the PI of Kp = 0.15, Ti = 0.8 h sampled and continuous, with its verdicts at Sin = 5 and 6."""
    s9 = scenario_settings("fig9")
    r9, r9c = _closed(s9), _closed(replace(s9, Ts=0.0))
    m9 = {"sampled": _pi_numbers(s9, r9), "continuous": _pi_numbers(replace(s9, Ts=0.0), r9c),
          "closed_loop_Sin5": closed_loop_verdict_of(replace(s9, S_star0=float(r9.S_out[0]))).max_real,
          "closed_loop_Sin6": closed_loop_verdict_of(replace(s9, Sin0=6.0, S_star0=float(r9.S_out[0]))).max_real,
          "closed_loop_continuous_Sin6": closed_loop_verdict_of(
              replace(s9, Ts=0.0, Sin0=6.0, S_star0=float(r9.S_out[0]))).max_real}
    _write_csv(out("fig9.csv"), {"t": r9.t, "S_out_sampled": r9.S_out, "F_sampled": r9.F,
                                 "S_out_continuous": _on(r9c, r9.t, r9c.S_out), "F_continuous": _on(r9c, r9.t, r9c.F),
                                 "S_star": r9.signals["S_star"]})
    _page("Fig. 9: PI with Kp = 0.15, Ti = 0.8 h: unstable when sampled (Ts = 0.5 h)",
          "The same gains run continuously (Ts = 0) are stable on the 4-point model.",
          [("S_out (g COD/l)", "t (h)", [("sampled Ts = 0.5 h", r9.t, r9.S_out), ("continuous", r9c.t, r9c.S_out),
                                         ("S*", r9.t, r9.signals["S_star"])]),
           ("F (m^3/h)", "t (h)", [("sampled Ts = 0.5 h", r9.t, r9.F), ("continuous", r9c.t, r9c.F)])],
          out("fig9.html"))
    return m9


def _on(res: SimulationResult, t, y):
    """y of a (possibly truncated) run on the grid t, NaN past its end."""
    out = np.full(np.size(t), np.nan)
    n = min(res.t.size, np.size(t))
    out[:n] = np.asarray(y)[:n]
    return out


def _adaptive_numbers(s: Settings, r: SimulationResult) -> dict:
    d = {"t_last": float(r.t[-1]), "failure": r.info.get("failure", ""), "F_min": float(r.F.min()),
         "F_max": float(r.F.max())}
    if not d["failure"]:
        i24 = r.t < s.S_star_t
        d.update({"S_out_end": float(r.S_out[-1]), "error_end": float(r.S_out[-1] - r.signals["S_star"][-1]),
                  "initial_dip": float(np.min(r.S_out[i24] - r.signals["S_star"][i24])),
                  "rho_hat_end": float(r.signals["rho_hat"][-1]), "rho_true_end": float(r.signals["rho_true"][-1]),
                  "Z_hat_end": float(r.signals["Z_hat"][-1]), "Z_true_end": float(r.signals["Z_true"][-1]),
                  "performance_after_disturbance": performance_of(s, r).to_dict()})
    else:
        d["max_abs_error_before_failure"] = float(np.max(np.abs(r.S_out - r.signals["S_star"])))
    return d


def _pi_numbers(s: Settings, r: SimulationResult) -> dict:
    d = {"t_last": float(r.t[-1]), "failure": r.info.get("failure", ""), "F_min": float(r.F.min()),
         "F_max": float(r.F.max()), "samples_at_bound": r.info.get("samples_at_bound", 0)}
    after = r.t >= s.Sin_t0
    before = (r.t >= 5.0) & (r.t < s.Sin_t0)
    e = r.S_out - r.signals["S_star"]
    d["max_abs_error_before"] = float(np.max(np.abs(e[before]))) if before.any() else None
    d["max_abs_error_after"] = float(np.max(np.abs(e[after]))) if after.any() else None
    tail = r.t >= r.t[-1] - 20.0
    d["max_abs_error_last_20h"] = float(np.max(np.abs(e[tail])))
    if after.sum() >= 2:
        d["performance_after_disturbance"] = performance_of(s, r).to_dict()
    return d


def _fmt(x, spec=".3g"):
    return "n/a" if x is None else format(x, spec)


def summary_markdown(m: dict) -> str:
    """The claims of the paper beside the numbers of ``m`` (as returned by :func:`reproduce`)."""
    L = ["# fbr reproduce: the paper's claims and what this run measured", "",
         "Timings are single runs on a shared machine: read ratios, not absolute numbers.", ""]
    for section in _SECTIONS:
        L += section(m)
    return "\n".join(L)


def _summary_fig3(m: dict) -> list[str]:
    f3, mp = m["fig3"], m["minimum_phase"]
    L = ["## Fig. 3 (open loop, collocation p = 4)", "",
         "Paper: alpha = 0, beta = 4 is the best choice of the three.", "",
         "| (alpha, beta) | RMS outlet error vs reference (g/l) | time (s) |", "| --- | --- | --- |"]
    for k, v in f3.items():
        L.append(f"| {k} | {v['rms_error']:.3e} | {v['wall_time']:.3f} |")
    best = min(f3, key=lambda k: f3[k]["rms_error"])
    L += ["", f"Measured: the most accurate is {best}. Of the three only (0, 4) is minimum phase at p = 4 "
          f"(zero-dynamics max Re {mp[(0, 4, 4)]:+.3f} 1/h against {mp[(0, 0, 4)]:+.3f} for (0, 0) and "
          f"{mp[(2, 2, 4)]:+.3f} for (2, 2)): the paper's choice suits the linearizing controller more than "
          "the accuracy of the open-loop simulation.", ""]
    return L


def _summary_fig4(m: dict) -> list[str]:
    f4 = m["fig4"]
    L = ["## Fig. 4 (open loop, upwind1 finite differences)", "",
         "Paper: about N = 500 points are needed to look as good as collocation p = 4, at more than ten times "
         "the computing time.", "",
         "| N | RMS outlet error (g/l) | time (s) |", "| --- | --- | --- |"]
    for Nn, v in f4["upwind1"].items():
        L.append(f"| {Nn} | {v['rms_error']:.3e} | {v['wall_time']:.3f} |")
    L += [f"| collocation p = 4 | {f4['collocation_rms_error']:.3e} | {f4['collocation_wall_time']:.3f} |", "",
          f"Measured: upwind1 first matches collocation p = 4 at N = {f4['N_match'] if f4['N_match'] else '> 2000'}"
          + (f", {f4['time_ratio_at_match']:.1f} times its computing time" if f4["N_match"] else "")
          + f"; at N = 500 the time ratio is {f4['time_ratio_N500']:.1f}.", ""]
    return L


def _summary_fig5(m: dict) -> list[str]:
    N, f5 = m["faithful_N"], m["fig5"]
    a, af = f5["model"], f5["faithful"]
    return ["## Fig. 5 (adaptive linearizing control)", "",
            "Paper: the controller drives the output to the new setpoint and rejects the Sin ramp despite 10 % "
            "errors on rho(0) and Z(0); the response is second order with damped oscillations.", "",
            "Settings: lam = 2 1/h, omega = 0.5 1/h, gamma = 0.1 1/h, Gamma0 = 1, continuous (Ts = 0) "
            "(the paper gives none of omega, gamma, Gamma0, Ts; see fbr_core/experiment/scenarios.py for why "
            "these).", "",
            f"Measured on the paper's 4-point plant: initial dip {_fmt(a.get('initial_dip'), '+.4f')} g/l, "
            f"S_out(250 h) - S* = {_fmt(a.get('error_end'), '+.1e')} g/l, "
            f"rho^(250 h) = {_fmt(a.get('rho_hat_end'), '.4f')} "
            f"(true {_fmt(a.get('rho_true_end'), '.4f')}), Z^(250 h) = {_fmt(a.get('Z_hat_end'), '.4f')} "
            f"(true {_fmt(a.get('Z_true_end'), '.4f')}), max deviation after the ramp "
            f"{_fmt(a.get('performance_after_disturbance', {}).get('max_deviation'), '.2e')} g/l, "
            f"F in [{a['F_min']:.5f}, {a['F_max']:.5f}] m^3/h.", "",
            f"Zero dynamics: max Re = {f5['zero_dynamics_model']:+.4f} 1/h for the 4-point model (minimum phase), "
            f"{f5['zero_dynamics_faithful']:+.4f} 1/h for upwind2 N = {N} (NOT minimum phase: the distributed "
            "plant has a chain of unstable zeros spaced by 2 pi / residence time). Linearised closed loop "
            f"(non-adaptive law): {f5['closed_loop_model']:+.4f} 1/h on the model, "
            f"{f5['closed_loop_faithful']:+.4f} 1/h on the faithful plant.", "",
            f"**On the faithful plant (upwind2 N = {N})** the same controller "
            + (f"fails at t = {af['t_last']:.1f} h: {af['failure'].split(';')[0]}; before that the outlet oscillated "
               f"with growing amplitude (max |S_out - S*| = {_fmt(af.get('max_abs_error_before_failure'), '.3f')} g/l)."
               if af["failure"]
               else f"runs to the end (S_out(end) - S* = {_fmt(af.get('error_end'), '+.1e')} g/l)."), ""]


def _summary_fig6_7(m: dict) -> list[str]:
    f7 = m["fig7"]
    b = f7["model"]
    return ["## Fig. 6 (profiles of the Fig. 5 run)", "",
            f"Measured: at 250 h S(0) = {m['fig6']['S_in_bed_t250']:.3f} g/l (the inlet) decreasing to "
            f"S(H) = {m['fig6']['S_out_t250']:.4f} g/l.", "",
            "## Fig. 7 (kd = 0.06 in the controller)", "",
            "Paper: performance very close to Fig. 5.", "",
            f"Measured: max |S_out(Fig. 7) - S_out(Fig. 5)| = {_fmt(f7['max_difference_from_fig5'], '.2e')} g/l, "
            f"S_out(250 h) - S* = {_fmt(b.get('error_end'), '+.1e')} g/l; rho^ absorbs the model error "
            f"(rho^(250 h) = {_fmt(b.get('rho_hat_end'), '.4f')} against a true "
            f"{_fmt(b.get('rho_true_end'), '.4f')}).", ""]


def _ends(d: dict) -> str:
    """How a closed loop of the Fig. 8 comparison ends: its failure time, or its error over the last 20 h."""
    if d["failure"]:
        return f"fails at t = {d['t_last']:.1f} h"
    return f"ends with max |S_out - S*| over the last 20 h = {d['max_abs_error_last_20h']:.2e} g/l"


def _summary_fig8(m: dict) -> list[str]:
    N, f8 = m["faithful_N"], m["fig8"]
    p8, a8 = f8["pi"], f8["adaptive"]
    af = f8["adaptive_faithful"]
    pi_run = (f"simulated there, the PI's bang-bang flow drives the upwind2 plant below zero at the sharp fronts "
              f"({f8['pi_faithful_negative'].split(' (')[0]}: upwind2 is not positivity-preserving), so the run is "
              f"shown on the monotone {f8['pi_faithful_plant']} plant, where it stays positive and "
              if f8["pi_faithful_negative"] else "the PI run ")
    adaptive_run = f"{_ends(af)} ({af['failure'].split(';')[0]})" if af["failure"] else _ends(af)
    return ["## Fig. 8 (PI Kp = 0.1, Ti = 2 h against the adaptive controller)", "",
            "Paper: the PI's performance degrades (sluggish) while the adaptive controller holds the output.", "",
            "Settings: PI sampled with Ts = 0.5 h (zero-order hold); adaptive continuous.", "",
            f"Measured: PI max |S_out - S*| after the ramp {_fmt(p8['max_abs_error_after'], '.2e')} g/l, "
            f"IAE {_fmt(p8.get('performance_after_disturbance', {}).get('IAE'), '.3g')} g h/l; adaptive "
            f"{_fmt(a8['max_abs_error_after'], '.2e')} g/l, IAE "
            f"{_fmt(a8.get('performance_after_disturbance', {}).get('IAE'), '.3g')} g h/l. Linearised sampled PI at "
            f"Sin = 6: max Re = {f8['pi_closed_loop_Sin6']:+.4f} 1/h (stable).", "",
            f"**On the faithful plant (upwind2 N = {N})**: linearised continuous-time verdict for the sampled PI "
            f"{f8['pi_faithful_closed_loop']:+.4f} 1/h; " + pi_run + _ends(f8["pi_faithful"])
            + "; the adaptive run " + adaptive_run + ".", ""]


def _summary_fig9(m: dict) -> list[str]:
    f9 = m["fig9"]
    s9, c9 = f9["sampled"], f9["continuous"]
    return ["## Fig. 9 (PI Kp = 0.15, Ti = 0.8 h)", "",
            "Paper: the loop becomes unstable.", "",
            f"Measured (Ts = 0.5 h): linearised max Re = {f9['closed_loop_Sin5']:+.4f} 1/h at Sin = 5 (stable) and "
            f"{f9['closed_loop_Sin6']:+.4f} 1/h at Sin = 6 (unstable): the run is quiet before the ramp "
            f"(max |e| = {_fmt(s9['max_abs_error_before'], '.1e')} g/l) and oscillates after it "
            f"(max |e| = {_fmt(s9['max_abs_error_after'], '.3f')} g/l, F at a bound in {s9['samples_at_bound']} "
            "samples). "
            f"The same gains run continuously: max Re = {f9['closed_loop_continuous_Sin6']:+.4f} 1/h at Sin = 6, "
            "max |e| "
            f"after the ramp {_fmt(c9['max_abs_error_after'], '.1e')} g/l: on the 4-point model the instability comes "
            "from the sampling.", ""]


def _summary_minimum_phase(m: dict) -> list[str]:
    mp = m["minimum_phase"]
    L = ["## Minimum phase (paper condition C5)", "",
         "Zero-dynamics max Re (1/h) of collocation at the steady state F0 = 0.002, Sin = 5; negative = minimum "
         "phase.", "", "| (alpha, beta) | " + " | ".join(f"p={p}" for p in range(1, 9)) + " |",
         "| --- |" + " --- |" * 8]
    for ab in sorted({(k[0], k[1]) for k in mp}):
        L.append(f"| {ab} | " + " | ".join(f"{mp[(ab[0], ab[1], p)]:+.3f}" for p in range(1, 9)) + " |")
    L += ["", "Only a few (alpha, beta, p) are minimum phase; the paper's (0, 4) with p <= 4 is among them, "
          "(0, 0), (1, 1), (2, 2) at p = 4 are not.", ""]
    return L


#: the sections of summary.md, in order
def _summary_controllers(m: dict) -> list[str]:
    rows = m["controllers"]
    L = [f"## Every controller on the model and on the faithful plant (Fig. 5's scenario, Ts = {COMPARISON_TS:g} h)",
         "", "Not in the paper, which judged its designs on its 4-point model only. Each controller with its "
         "defaults; performance after the Sin ramp (analysis.performance).", "",
         "| controller | plant | unstable closed-loop eigenvalues | outcome | IAE after (g h/l) | "
         "max deviation after (g/l) | F range (m^3/h) |", "| --- | --- | --- | --- | --- | --- | --- |"]
    for (name, where), r in rows.items():
        if "refused" in r:
            L.append(f"| {name} | {where} | {r['unstable_eigenvalues']} | refused: {r['refused']} | n/a | n/a | n/a |")
            continue
        perf = r["performance_after_disturbance"] or {}
        outcome = (f"fails at t = {r['t_last']:.1f} h ({r['failure']})" if r["failure"]
                   else "negative S_out" if r["S_min"] < 0 else "runs to the end")
        L.append(f"| {name} | {where} | {r['unstable_eigenvalues']} | {outcome} | {_fmt(perf.get('IAE'), '.3g')} | "
                 f"{_fmt(perf.get('max_deviation'), '.3g')} | {r['F_min']:.5f} - {r['F_max']:.5f} |")
    return [*L, ""]


_SECTIONS = (_summary_fig3, _summary_fig4, _summary_fig5, _summary_fig6_7, _summary_fig8, _summary_fig9,
             _summary_controllers, _summary_minimum_phase)
