"""The figures of the lesson (:mod:`fbr_core.studies.lesson`): their column data and the Bokeh figures drawing it.

:func:`lesson_columns` turns a :class:`~fbr_core.studies.lesson.Lesson` into the columns of every named source
(a step not computed yet gives empty columns); :func:`lesson_figures` draws figures on sources of those names.
The dashboard's Lesson view builds its figures once on empty sources and then only assigns ``source.data``; an
exported notebook builds the same figures on sources filled at once.

Source names (and columns): ``lesson_nodes`` (x, y), ``lesson_weight`` (z, w), ``lesson_profile`` (z, exact,
interpolant, exact_slope, slope), ``lesson_nodal`` (z, value, slope), ``lesson_stability`` (p, max_real, color),
``lesson_eigenvalues`` (re, im), ``lesson_study`` (xs, ys, family, color), ``lesson_current`` (seconds, error,
label), ``lesson_equal`` (seconds, error, label).
"""

from __future__ import annotations

import numpy as np

from fbr_core.spatial.base import SCHEMES
from fbr_core.studies import bench
from fbr_core.studies.compare import FD_FAMILY

__all__ = ["SOURCE_NAMES", "empty_columns", "lesson_columns", "lesson_figures", "study_lines"]

#: the sources of the lesson's figures, in the order of the steps
SOURCE_NAMES = ("lesson_nodes", "lesson_weight", "lesson_profile", "lesson_nodal", "lesson_stability",
                "lesson_eigenvalues", "lesson_study", "lesson_current", "lesson_equal")
_EMPTY = {"lesson_nodes": ("x", "y"), "lesson_weight": ("z", "w"),
          "lesson_profile": ("z", "exact", "interpolant", "exact_slope", "slope"),
          "lesson_nodal": ("z", "value", "slope"), "lesson_stability": ("p", "max_real", "color"),
          "lesson_eigenvalues": ("re", "im"), "lesson_study": ("xs", "ys", "family", "color"),
          "lesson_current": ("seconds", "error", "label"), "lesson_equal": ("seconds", "error", "label")}
_STABLE, _UNSTABLE = "#2ca02c", "#d62728"
_GREYS = ("#000000", "#555555", "#999999")
_PALETTE = ("#1f77b4", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#17becf", "#bcbd22")


def empty_columns(name: str) -> dict:
    """The columns of the source ``name`` with no rows (a step not computed yet)."""
    return {c: [] for c in _EMPTY[name]}


def _weight(nodes) -> dict:
    """The Jacobi weight z^beta (1 - z)^alpha on [0, 1], scaled to a maximum of 1 (dimensionless)."""
    z = np.linspace(0.0, 1.0, 201)
    with np.errstate(divide="ignore", invalid="ignore"):
        w = z**nodes.beta * (1.0 - z) ** nodes.alpha
    w = np.where(np.isfinite(w), w, np.nan)
    top = np.nanmax(w[1:-1])
    return {"z": z, "w": np.minimum(w / top, 1.5)}


def study_lines(rows) -> dict:
    """The study's rows as one line per family (``xs`` seconds, ``ys`` error), unstable and failed rows left out."""
    families = {}
    for r in rows:
        if r.error is not None and r.seconds is not None:
            families.setdefault(bench.family_of(r), []).append(r)
    out = {"xs": [], "ys": [], "family": [], "color": []}
    for k, (fam, pts) in enumerate(families.items()):
        pts.sort(key=lambda r: (r.p or 0, r.elements or 0, r.N or 0))
        out["xs"].append([r.seconds for r in pts])
        out["ys"].append([r.error for r in pts])
        out["family"].append(fam)
        grey = getattr(SCHEMES.get(pts[0].method), "family", "") == FD_FAMILY
        out["color"].append(_GREYS[k % len(_GREYS)] if grey else _PALETTE[k % len(_PALETTE)])
    return out


def _chart_columns(les, rows) -> dict:
    chart = les.chart
    row = chart.row
    current = empty_columns("lesson_current")
    if row.error is not None:
        current = {"seconds": [row.seconds], "error": [row.error], "label": [f"p={row.p} ({row.alpha:g},{row.beta:g})"]}
    equal = {"seconds": [], "error": [], "label": []}
    for scheme, found in chart.equal.items():
        if found is not None:
            equal["seconds"].append(found[1])
            equal["error"].append(row.error)
            equal["label"].append(f"{scheme} N={found[0]:.0f}")
    return {"lesson_study": study_lines(rows), "lesson_current": current, "lesson_equal": equal}


def lesson_columns(les, rows) -> dict:
    """name -> columns of every lesson source for the lesson ``les`` and the study's ``rows``."""
    out = {name: empty_columns(name) for name in SOURCE_NAMES}
    n = les.nodes
    out["lesson_nodes"] = {"x": n.nodes, "y": np.zeros(n.nodes.size)}
    out["lesson_weight"] = _weight(n)
    it = les.interpolant
    if it is not None:
        out["lesson_profile"] = {"z": it.z, "exact": it.exact, "interpolant": it.interpolant,
                                 "exact_slope": it.exact_slope, "slope": it.slope}
        out["lesson_nodal"] = {"z": it.z_nodes, "value": it.nodal, "slope": it.nodal_slope}
    sp_ = les.spectra
    if sp_ is not None:
        keep = np.isfinite(sp_.max_real)
        out["lesson_stability"] = {"p": sp_.ps[keep], "max_real": sp_.max_real[keep],
                                   "color": [_STABLE if s else _UNSTABLE for s in sp_.stable[keep]]}
        out["lesson_eigenvalues"] = {"re": sp_.eigenvalues.real, "im": sp_.eigenvalues.imag}
    if les.chart is not None:
        out.update(_chart_columns(les, rows))
    return out


def _figure(title, x_label, y_label, **kw):
    from bokeh.plotting import figure

    f = figure(title=title, x_axis_label=x_label, y_axis_label=y_label, tools="pan,wheel_zoom,box_zoom,reset,save",
               height=kw.pop("height", 260), **kw)
    f.toolbar.logo = None
    return f


def lesson_figures(sources: dict, **kw) -> list:
    """The lesson's figures, in the order of the steps, drawing the named ``sources`` (name -> ColumnDataSource);
    ``kw`` goes to every figure (``sizing_mode="stretch_width"``, ``width=...``)."""
    from bokeh.models import BasicTickFormatter, FixedTicker, Span

    s = sources
    fn = _figure("Step 1: the collocation nodes on [0, 1] and the Jacobi weight", "z / H", "weight (scaled)",
                 height=220, x_range=(-0.03, 1.03), **kw)
    fn.line("z", "w", source=s["lesson_weight"], color="#999999", line_width=2, legend_label="z^beta (1-z)^alpha")
    fn.scatter("x", "y", source=s["lesson_nodes"], size=11, color="#1f77b4", legend_label="nodes")
    fv = _figure("Step 2: the interpolant through the nodal values", "z (m)", "S (g COD/l)", **kw)
    fv.line("z", "exact", source=s["lesson_profile"], color="black", line_width=3, alpha=0.5, legend_label="exact")
    fv.line("z", "interpolant", source=s["lesson_profile"], color="#1f77b4", line_width=2, legend_label="interpolant")
    fv.scatter("z", "value", source=s["lesson_nodal"], size=9, color="#1f77b4", legend_label="nodal values")
    fd = _figure("... and its derivative", "z (m)", "dS/dz (g COD/l per m)", x_range=fv.x_range, **kw)
    fd.line("z", "exact_slope", source=s["lesson_profile"], color="black", line_width=3, alpha=0.5,
            legend_label="exact")
    fd.line("z", "slope", source=s["lesson_profile"], color="#d62728", line_width=2, legend_label="interpolant's")
    fd.scatter("z", "slope", source=s["lesson_nodal"], size=8, color="#d62728", legend_label="at the nodes")
    fs = _figure("Step 3: largest real part of the spectrum as p grows", "p", "max Re lambda (1/h)", **kw)
    fs.line("p", "max_real", source=s["lesson_stability"], color="#999999")
    fs.scatter("p", "max_real", source=s["lesson_stability"], color="color", size=10)
    fs.add_layout(Span(location=0.0, dimension="width", line_color="black", line_width=1))
    fe = _figure("... and the eigenvalues at the current p", "Re lambda (1/h)", "Im lambda (1/h)", **kw)
    fe.scatter("re", "im", source=s["lesson_eigenvalues"], size=8, color="#1f77b4")
    fe.add_layout(Span(location=0.0, dimension="height", line_color="black", line_width=1))
    fw = _figure("Step 4: work-precision of the study, the current setting and finite differences of equal error",
                 "seconds per simulation", "relative RMS error of S_out", x_axis_type="log", y_axis_type="log",
                 height=380, **kw)
    fw.multi_line("xs", "ys", source=s["lesson_study"], color="color", line_width=2, alpha=0.7,
                  legend_field="family")
    fw.scatter("seconds", "error", source=s["lesson_current"], marker="star", size=24, fill_color="#d62728",
               fill_alpha=1.0, line_color="black", legend_label="current setting")
    fw.scatter("seconds", "error", source=s["lesson_equal"], marker="diamond", size=18, fill_color="#ffdd00",
               fill_alpha=1.0, line_color="black", legend_label="finite differences, equal error")
    for f in (fn, fv, fd, fw):
        f.legend.background_fill_alpha = 0.6
        f.legend.click_policy = "hide"
    fw.add_layout(fw.legend[0], "right")
    ticks = [m * 10.0**e for e in range(-8, 3) for m in (1, 2, 5)]  # labelled 1-2-5 ticks, as the study's chart
    for axis in (fw.xaxis, fw.yaxis):
        axis.ticker = FixedTicker(ticks=ticks)
        axis.formatter = BasicTickFormatter(use_scientific=False)
    return [fn, fv, fd, fs, fe, fw]
