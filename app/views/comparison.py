"""The comparison view: the open-loop experiment by collocation and by finite differences, both against the
reference solution, with their spectra and the zero dynamics.

Source names the tests read: ``compare`` (t, S_ref, S_colloc, S_fd, err_colloc, err_fd), ``spectrum_collocation``,
``spectrum_fd`` and ``spectrum_zero``.
"""

from __future__ import annotations

import html
import io

import panel as pn
from bokeh.models import ColumnDataSource, Span

from app import verdicts
from app.comparison import REFERENCE_N, Comparison, comparison_keys, compute_comparison
from app.notebooks import comparison_notebook, notebook_text
from app.plotting import comparison_data, empty_columns, legend_outside, new_figure, spectrum_data
from app.runtime.job import Job

from . import VIEWS
from .base import Request, View, ViewSpec

__all__ = ["ComparisonView"]


class ComparisonView(View):
    """Collocation (p, alpha, beta) against the finite-difference scheme of the sidebar, computed while open."""

    title = "Collocation vs finite differences"
    has_stage = True
    runs_headless = True

    def __init__(self, **params):
        super().__init__(**params)
        self.compare = ColumnDataSource(empty_columns(("t", "S_ref", "S_colloc", "S_fd", "err_colloc", "err_fd")),
                                        name="compare")
        self.spectra = {k: ColumnDataSource(spectrum_data(None), name=f"spectrum_{k}")
                        for k in ("collocation", "fd", "zero")}
        self.table = self.text("fbr-table", "fbr-comparison")
        self.zero_dynamics = self.text("fbr-verdicts-comparison")
        self.download = pn.widgets.FileDownload(callback=self.notebook, filename="fbr_comparison.ipynb",
                                                label="Export this view as a notebook", button_type="primary",
                                                css_classes=["fbr-comparison-export"], width=280)
        self.state.param.watch(self._on_checks, ["checks"], onlychanged=False)
        self.state.param.watch(self._on_comparison, ["comparison", "comparison_message"], onlychanged=False)

    def build(self) -> list:
        src = self.compare
        fo = new_figure("Open-loop outlet S(t): collocation and finite differences against the reference", "t (h)",
                        "S_out (g COD/l)", height=280)
        fo.line("t", "S_ref", source=src, color="black", line_width=3, alpha=0.5, legend_label="reference")
        fo.line("t", "S_colloc", source=src, color="#1f77b4", line_width=2, legend_label="collocation")
        fo.line("t", "S_fd", source=src, color="#d62728", line_width=2, line_dash="dashed",
                legend_label="finite differences")
        legend_outside(fo)
        fe = new_figure("Error against the reference", "t (h)", "S_out - S_ref (g COD/l)", x_range=fo.x_range,
                        height=220)
        fe.line("t", "err_colloc", source=src, color="#1f77b4", line_width=2, legend_label="collocation")
        fe.line("t", "err_fd", source=src, color="#d62728", line_width=2, legend_label="finite differences")
        legend_outside(fe)
        fsp = new_figure("Spectra at the steady state", "Re lambda (1/h)", "Im lambda (1/h)", height=300)
        fsp.scatter("re", "im", source=self.spectra["collocation"], size=8, color="#1f77b4",
                    legend_label="collocation")
        fsp.scatter("re", "im", source=self.spectra["fd"], size=5, marker="x", color="#d62728",
                    legend_label="finite differences")
        fsp.scatter("re", "im", source=self.spectra["zero"], size=9, marker="triangle", color="#9467bd",
                    legend_label="zero dynamics")
        fsp.add_layout(Span(location=0.0, dimension="height", line_color="black", line_width=1))
        legend_outside(fsp)
        intro = self.text(text=f"<p>The open-loop experiment of the current settings (flow held at F0), by "
                               f"collocation (p, alpha, beta) and by finite differences (scheme below the presets, N "
                               f"points), both against the method of characteristics on {REFERENCE_N} cells.</p>")
        intro.show(True)
        return [intro, self.download, self.table, pn.pane.Bokeh(fo, sizing_mode="stretch_width"),
                pn.pane.Bokeh(fe, sizing_mode="stretch_width"),
                pn.Row(pn.pane.Bokeh(fsp, sizing_mode="stretch_width"), self.zero_dynamics,
                       sizing_mode="stretch_width")]

    # ---- the stage
    def stage_text(self, request: Request) -> str:
        s = request.settings
        ref = "upwind2 Richardson-extrapolated, Dax > 0" if s.Dax > 0 else f"characteristics N={REFERENCE_N}"
        return f"collocation vs {request.fd_scheme} vs reference ({ref}) ..."

    def compute(self, request: Request, job: Job) -> Comparison | str:
        return compute_comparison(request.settings, request.fd_scheme, job)

    def show(self, outcome: Comparison | str) -> None:
        self.state.accept_comparison(outcome)

    def missing(self) -> str:
        if self.state.comparison_message:
            return "not available, see its note"
        return "no comparison yet" if self.state.comparison is None else ""

    # ---- reactions
    def _on_checks(self, event) -> None:
        checks = event.new or {}
        self.spectra["zero"].data = spectrum_data(checks.get("zero_dynamics_eigenvalues"))
        self.zero_dynamics.object = verdicts.zero_dynamics_html(checks)

    def _on_comparison(self, *events) -> None:
        st = self.state
        if st.comparison_message:
            self.table.object = f"<p><b>Comparison not available:</b> {html.escape(st.comparison_message)}</p>"
            return
        cmp_ = st.comparison
        if cmp_ is None:
            return
        self.compare.data = comparison_data(cmp_)
        for key, entry in (("collocation", cmp_.collocation), ("fd", cmp_.fd)):
            self.spectra[key].data = spectrum_data(entry.spectrum.eigenvalues if entry.spectrum is not None else None)
        self.table.object = verdicts.comparison_html(cmp_)

    def notebook(self):
        """The ``.ipynb`` of the comparison for the current settings (the download's callback)."""
        st = self.state
        return io.StringIO(notebook_text(comparison_notebook(comparison_keys(st.settings, st.fd_scheme),
                                                             st.fd_scheme)))


VIEWS.register(ViewSpec("comparison", ComparisonView, "collocation against finite differences and the reference"))
