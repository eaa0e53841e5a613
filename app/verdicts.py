"""Verdicts and tables of the dashboard as small HTML fragments; every number comes from fbr_core."""

from __future__ import annotations

import html
import math

import numpy as np

from fbr_core.settings import Settings

__all__ = ["closed_loop_verdicts", "closed_loop_html", "performance_html", "zero_dynamics_html", "comparison_html"]


def _fmt(x, digits=3) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "–"
    return f"{x:.{digits}g}"


def _badge(ok: bool, yes: str, no: str) -> str:
    color = "#1a7f37" if ok else "#cf222e"
    return f'<b style="color:{color}">{html.escape(yes if ok else no)}</b>'


def closed_loop_verdicts(s: Settings) -> dict:
    """Verdicts that decide whether to trust a design at the operating point of ``s``."""
    return {}


def closed_loop_html(s: Settings, spectrum, checks: dict, companions: dict) -> str:
    """The verdict line of the closed-loop view."""
    parts = []
    if spectrum is not None:
        parts.append(f"Discretisation ({html.escape(spectrum.label)}): "
                     f"{_badge(spectrum.stable, 'stable', 'unstable')} (max Re λ = {spectrum.max_real:.3g} 1/h)")
    for c, r in companions.items():
        if isinstance(r, str):
            parts.append(f"{html.escape(c)}: {html.escape(r)}")
    return '<div class="fbr-verdicts">' + "<br>".join(parts) + "</div>"


def performance_html(s: Settings, result, companions: dict) -> str:
    """Table of performance indices side by side (empty until fbr_core provides them)."""
    return ""


def zero_dynamics_html(checks: dict) -> str:
    """The minimum-phase verdict beside the spectrum plot."""
    return ""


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
