"""Verdicts and tables of the dashboard as small HTML fragments; every number comes from fbr_core.

Every controller's name comes from its registered spec
(:data:`fbr_core.control.base.CONTROLLERS`: ``label`` and
``verdict_label``); a name the registry does not know is shown as it is.
"""

from __future__ import annotations

import html
import math

import numpy as np

from fbr_core.control.base import CONTROLLERS
from fbr_core.experiment.settings import Settings

from .plotting import display_order

__all__ = ["closed_loop_html", "comparison_html", "performance_html", "plant_html", "zero_dynamics_html"]


def _name(c: str) -> str:
    """The controller's label ("adaptive linearizing", "PI"), or ``c`` itself if it is not registered."""
    spec = CONTROLLERS.get(c)
    return spec.label if spec is not None else c


def _verdict_name(c: str, s: Settings) -> str:
    """The line title of a controller's closed-loop verdict (``ControllerSpec.verdict_label``)."""
    spec = CONTROLLERS.get(c)
    if spec is None:
        return c
    return spec.verdict_label(spec.params(s)) or spec.label


def _needs_minimum_phase(spec) -> bool:
    """True for a controller that inverts the outlet dynamics (``ControllerSpec.needs_minimum_phase``): its law
    is a working design only on a minimum-phase model."""
    return spec.needs_minimum_phase


def _fmt(x, digits=3) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "–"
    return f"{x:.{digits}g}"


def _badge(ok: bool, yes: str, no: str) -> str:
    color = "#1a7f37" if ok else "#cf222e"
    return f'<b style="color:{color}">{html.escape(yes if ok else no)}</b>'


def _esc(x) -> str:
    return html.escape(str(x))


def _loop_line(name: str, v, s: Settings) -> str:
    if isinstance(v, str):
        return f"{_esc(name)}: {_esc(v)}"
    how = f"sampled, Ts = {v.Ts:g} h" if v.Ts > 0 else "continuous"
    return (f"{_esc(name)} ({how}, F* = {v.F:.4g} m³/h): {_badge(v.stable, 'stable', 'UNSTABLE')} ({_measure(v)})")


def _measure(v) -> str:
    return (f"max |multiplier| = {np.max(np.abs(v.multipliers)):.4g}" if v.multipliers is not None
            else f"max Re λ = {v.max_real:.3g} 1/h")


def closed_loop_html(s: Settings, spectrum, checks: dict, companions: dict) -> str:
    """The verdict lines of the closed-loop view: discretisation, minimum phase, linearised loops."""
    parts = []
    if spectrum is not None:
        parts.append(f"Controller's model ({_esc(spectrum.label)}), open loop: "
                     f"{_badge(spectrum.stable, 'stable', 'unstable')} (max Re λ = {spectrum.max_real:.3g} 1/h)")
    zd = checks.get("zero_dynamics")
    if isinstance(zd, str) and zd:
        parts.append(f"Minimum phase: {_esc(zd)}")
    elif zd is not None and not isinstance(zd, str):
        parts.append(f"Zero dynamics of the model at the operating point: "
                     f"{_badge(zd.minimum_phase, 'minimum phase', 'NOT minimum phase')} "
                     f"(max Re λ = {zd.max_real:.3g} 1/h)")
        if not zd.minimum_phase:
            parts.extend(_non_minimum_phase_warnings())
    after = checks.get("closed_loop_after", {})
    for c, v in checks.get("closed_loop", {}).items():
        line = _loop_line(_verdict_name(c, s), v, s)
        if c in after:
            s_after, v_after = after[c]
            where = (f"after the disturbance (Sin = {s_after.Sin0:g} g/l, S* = {s_after.S_star0:.4g} g/l)"
                     if s_after is not None else "after the disturbance")
            line += f"; {where}: " + (_esc(v_after) if isinstance(v_after, str) else
                                     _badge(v_after.stable, "stable", "UNSTABLE") + f" ({_measure(v_after)})")
        parts.append(line)
    if s.plant != "same":
        parts.append(f"Plant: {_esc(s.plant)} (the controller measures S at its own nodes on the plant's profile)")
    for c, r in companions.items():
        if isinstance(r, str):
            c = c.removesuffix("_failure")
            parts.append(f'<b style="color:#cf222e">{_esc(c)} run: {_esc(r)}</b>')
    return '<div class="fbr-verdicts">' + "<br>".join(parts) + "</div>"


def plant_html(s: Settings, label: str, checks: dict | None, runs: dict) -> str:
    """The verdict lines of the plant view: each linearised loop on the faithful plant ``label`` (``checks`` from
    :func:`app.stages.compute_verdicts` of the plant's settings; None while they compute) and the runs that failed.
    """
    parts = [f"<b>On the faithful plant ({_esc(label)})</b>, the controllers unchanged (designed on their own "
             "model):"]
    if checks is None:
        parts.append(f"computing the runs and the closed-loop verdicts on the plant ({len(runs)} runs so far) ...")
    else:
        after = checks.get("closed_loop_after", {})
        for c, v in checks.get("closed_loop", {}).items():
            line = _loop_line(_verdict_name(c, s), v, s)
            if c in after and not isinstance(after[c][1], str):
                line += "; after the disturbance: " + _badge(after[c][1].stable, "stable", "UNSTABLE")
            parts.append(line)
    for c, r in runs.items():
        if isinstance(r, str):
            parts.append(f'<b style="color:#cf222e">{_esc(_name(c.removesuffix("_failure")))} on the plant: '
                         f'{_esc(r)}</b>')
    return '<div class="fbr-verdicts">' + "<br>".join(parts) + "</div>"


def _non_minimum_phase_warnings() -> list:
    return [f'<b style="color:#cf222e">The {_esc(spec.label)} controller is built on a non-minimum-phase model: '
            "the law would drive the remaining states unstable; this is not a working design "
            "(change p, alpha, beta or N).</b>" for spec in CONTROLLERS.values() if _needs_minimum_phase(spec)]


def performance_html(s: Settings, perf: dict) -> str:
    """Performance indices side by side: the whole run, and the window after the Sin disturbance."""
    if not perf:
        return ""
    head = ("<tr><th>controller</th><th>IAE, whole run (g h/l)</th><th>IAE after Sin (g h/l)</th>"
            "<th>ISE after Sin (g² h/l²)</th><th>max |S_out − S*| after Sin (g/l)</th>"
            "<th>settling after Sin (h, ±1 %)</th><th>total variation of F (m³/h)</th></tr>")
    rows = []
    order = display_order()
    for c in (*(c for c in order if c in perf), *(c for c in perf if c not in order)):
        v = perf[c]
        if isinstance(v, str):
            rows.append(f"<tr><td>{_esc(_name(c))}</td><td colspan=6>{_esc(v)}</td></tr>")
            continue
        whole, after = v
        settle = _fmt(after.settling_time) + ("" if after.settled else " (not settled)")
        rows.append(f"<tr><td>{_esc(_name(c))}</td><td>{_fmt(whole.IAE)}</td><td>{_fmt(after.IAE)}</td>"
                    f"<td>{_fmt(after.ISE)}</td><td>{_fmt(after.max_deviation)}</td><td>{settle}</td>"
                    f"<td>{_fmt(whole.total_variation_F)}</td></tr>")
    note = f"<p>The disturbance window starts at Sin_t0 = {s.Sin_t0:g} h (fbr_core.control.performance_of).</p>"
    return f"<table>{head}{''.join(rows)}</table>{note}"


def zero_dynamics_html(checks: dict) -> str:
    """The minimum-phase verdict beside the spectrum plot."""
    zd = checks.get("zero_dynamics")
    if zd is None or isinstance(zd, str):
        return f"<p>Zero dynamics: {_esc(zd or 'not computed')}</p>"
    return (f"<p>Zero dynamics ({_esc(zd.label)}, outlet held at the setpoint, F* = {zd.F:.4g} m³/h): "
            f"{_badge(zd.minimum_phase, 'minimum phase', 'NOT minimum phase')}, "
            f"max Re λ = {zd.max_real:.3g} 1/h.</p>")


def comparison_html(cmp_) -> str:
    """Table of the comparison: error against the reference and computing time for each scheme."""
    rows = []
    ref = cmp_.reference
    rows.append(f"<tr><td>{html.escape(ref.label)} (reference)</td><td>0</td><td>0</td><td>0</td>"
                f"<td>{_fmt(ref.info.get('wall_time'))}</td><td>–</td></tr>")
    for entry in (cmp_.collocation, cmp_.fd):
        if entry.spectrum is not None:
            verdict = _badge(entry.spectrum.stable, "stable", "unstable") + f" ({entry.spectrum.max_real:.3g})"
        else:
            verdict = "–"
        if entry.result is None:
            rows.append(f"<tr><td>{html.escape(entry.label)}</td><td colspan=4>not simulated: "
                        f"{html.escape(entry.failure)}</td><td>{verdict}</td></tr>")
            continue
        rows.append(f"<tr><td>{html.escape(entry.label)}</td><td>{_fmt(entry.outlet_max_error)}</td>"
                    f"<td>{_fmt(entry.outlet_rms_error)}</td><td>{_fmt(entry.profile_max_error)}</td>"
                    f"<td>{_fmt(entry.wall_time)}</td><td>{verdict}</td></tr>")
    head = ("<tr><th>discretisation</th><th>max |ΔS_out| (g/l)</th><th>rms ΔS_out (g/l)</th>"
            "<th>max |ΔS(t,z)| (g/l)</th><th>computing time (s)</th><th>spectrum: max Re λ (1/h)</th></tr>")
    return f"<table>{head}{''.join(rows)}</table>"
