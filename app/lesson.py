"""The Lesson view's computation and its words: the steps of :mod:`fbr_core.studies.lesson` for the settings, and
two or three sentences per step with the numbers computed.

The work-precision chart draws the rows of the study ``fbr bench --json`` kept in :data:`STUDY_FILE` (the study
behind ``assets/work_precision.png``); the current setting is measured now on the study's experiment.
"""

from __future__ import annotations

import html
from dataclasses import replace
from functools import lru_cache
from pathlib import Path

from fbr_core.cancel import checkpoint
from fbr_core.experiment.build import network_of
from fbr_core.studies import bench
from fbr_core.studies.lesson import (
    STEP_FAILURES,
    Lesson,
    chart_step,
    interpolant_step,
    lesson_settings,
    nodes_step,
    spectrum_step,
    study_rows,
)

from .messages import describe_failure
from .runtime.job import Job

__all__ = ["STUDY_FILE", "compute_lesson", "settings_note", "step_texts", "study"]

#: the rows of the work-precision study the chart draws (``fbr bench --json``)
STUDY_FILE = Path(__file__).resolve().parent.parent / "benchmarks" / "results" / "bench_after.json"


@lru_cache(maxsize=2)
def study(path: str = str(STUDY_FILE)) -> tuple:
    """The study's rows of ``path`` (read once)."""
    return tuple(study_rows(path))


def compute_lesson(s, job: Job = Job(), rows=None) -> Lesson | str:
    """The lesson of the settings ``s``: the nodes, the interpolant and the spectra first (handed to
    ``job.deliver``), then the chart; a message when a step fails on these settings."""
    rows = study() if rows is None else rows
    ls = lesson_settings(s)
    try:
        les = Lesson(ls, nodes_step(ls.p, ls.alpha, ls.beta), interpolant_step(ls), spectrum_step(ls))
        checkpoint()
        job.deliver(les)
        return replace(les, chart=chart_step(ls, rows))
    except STEP_FAILURES as exc:
        return describe_failure(exc)


def _g(x, digits: int = 3) -> str:
    return f"{x:.{digits}g}"


def _nodes_text(les: Lesson) -> str:
    n = les.nodes
    roots = ", ".join(f"{z:.4f}" for z in n.roots)
    return (f"<p><b>Step 1, the nodes.</b> With p = {n.p} and (alpha, beta) = ({n.alpha:g}, {n.beta:g}) the interior "
            f"nodes are the roots of the Jacobi polynomial P<sub>{n.p}</sub><sup>({n.alpha:g}, {n.beta:g})</sup>, "
            f"orthogonal on [0, 1] for the weight z<sup>{n.beta:g}</sup> (1 - z)<sup>{n.alpha:g}</sup>: z/H = {roots}; "
            "the inlet 0 and the outlet 1 are added. A larger beta draws the nodes towards the outlet, a larger alpha "
            f"towards the inlet, and each component is then known at the p + 1 = {n.p + 1} nodes after the inlet.</p>")


def _interpolant_text(les: Lesson) -> str:
    it, s = les.interpolant, les.settings
    unit = "g/l" if it.component != "S" else "g COD/l"
    return (f"<p><b>Step 2, the interpolant.</b> The polynomial of degree p + 1 = {les.nodes.p + 1} through the "
            f"nodal values of {html.escape(it.component)} at the discrete steady state (F0 = {s.F0:g} m<sup>3</sup>/h, "
            f"Sin0 = {s.Sin0:g}) is within {_g(it.value_error)} {unit} of the exact steady profile "
            f"({_g(it.outlet_error)} {unit} at the outlet). Its derivative, which the transport term -(F/A) dS/dz "
            f"uses (the derivative matrix B times the nodal values), is within {_g(it.slope_error)} {unit} per m of "
            "the exact one.</p>")


def _spectrum_text(les: Lesson) -> str:
    sp_, n = les.spectra, les.nodes
    states = sp_.eigenvalues.size
    now = (f"at p = {n.p} the largest real part of its {states} eigenvalues is "
           f"{_g(sp_.max_real[n.p - 1], 4)} 1/h: <b>{'stable' if sp_.current_stable else 'unstable'}</b>"
           if states else f"at p = {n.p} it has no steady state: {html.escape(sp_.failures.get(n.p, ''))}")
    best = sp_.largest_stable
    if best is None:
        reach = f"with (alpha, beta) = ({n.alpha:g}, {n.beta:g}) even p = 1 is unstable"
    elif best >= sp_.ps[-1]:
        reach = f"with (alpha, beta) = ({n.alpha:g}, {n.beta:g}) every p up to {best} is stable"
    else:
        reach = (f"with (alpha, beta) = ({n.alpha:g}, {n.beta:g}) every p up to {best} is stable and p = {best + 1} "
                 f"is not (max Re lambda = {_g(sp_.max_real[best], 4)} 1/h)")
    return (f"<p><b>Step 3, the spectrum.</b> The discretised system linearised at its steady state: {now}; {reach}. "
            "An unstable discretisation diverges from round-off, so the dashboard refuses to simulate it.</p>")


def _equal_words(scheme: str, found, chart) -> str:
    row = chart.row
    if found is not None:
        N, seconds = found
        return (f"{scheme} needs N = {N:.0f} points for the same error, {seconds * 1e3:.3g} ms in the study "
                f"({seconds / row.seconds:.3g} times the collocation's)")
    grid = chart.fd_rows.get(scheme, [])
    if not grid:
        return f"the study has no {scheme} rows"
    if row.error > grid[0][1]:
        return f"{scheme} has no grid in the study as inaccurate (its coarsest, N = {grid[0][0]}, gives {grid[0][1]:.2e})"
    return f"{scheme} reaches no such error in the study (its finest, N = {grid[-1][0]}, gives {grid[-1][1]:.2e})"


def _chart_text(les: Lesson) -> str:
    chart = les.chart
    row = chart.row
    head = "<p><b>Step 4, work and precision.</b> "
    experiment = ("on the study's experiment (scenario fig3: Sin steps from 5 to 6 g COD/l at 5 h, 80 h; the lines are "
                  f"the study's rows, {html.escape(bench.reference_note())})")
    if row.error is None:
        why = "it is unstable there" if not row.stable else "its run failed"
        return head + f"Collocation p = {row.p}, ({row.alpha:g}, {row.beta:g}) has no point {experiment}: {why}.</p>"
    words = "; ".join(_equal_words(k, v, chart) for k, v in chart.equal.items())
    when = ("the study's median" if chart.timed == "study"
            else "median measured now; the study has no row of this setting")
    return (head + f"Collocation p = {row.p}, ({row.alpha:g}, {row.beta:g}) {experiment} has a relative RMS error of "
            f"S_out of {row.error:.3e} (measured now), in {row.seconds * 1e3:.3g} ms per simulation ({when}). {words}.</p>")


def step_texts(les: Lesson) -> list[str]:
    """The words of each computed step of ``les`` (HTML; the model's names escaped)."""
    out = [_nodes_text(les)]
    if les.interpolant is not None:
        out.append(_interpolant_text(les))
    if les.spectra is not None:
        out.append(_spectrum_text(les))
    if les.chart is not None:
        out.append(_chart_text(les))
    return out


def settings_note(s) -> str:
    """What of the sidebar's settings the lesson does not follow (empty when it follows them all)."""
    notes = []
    if s.method != "collocation":
        notes.append(f"method = {s.method}")
    if getattr(s, "elements", 1) != 1:
        notes.append(f"elements = {s.elements}")
    if not notes:
        return ""
    return (f"<p><i>The lesson is of the global collocation (one element) with the sidebar's p, alpha and beta; "
            f"{', '.join(notes)} is not used here. Model: {html.escape(network_of(s).name)}.</i></p>")
