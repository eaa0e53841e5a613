"""A view exported as a Jupyter notebook: the ``fbr_core`` calls that reproduce its figures and numbers for the
settings on the page (the Lesson and the Comparison views' "Export this view as a notebook").

Each notebook's first code cell computes ``numbers`` (a dict of plain JSON values, the same function the view's
numbers come from) and prints it as JSON; the next draws the view's figures with Bokeh, its resources inlined so
that the notebook opens offline.  It runs where ``fbr_core`` imports (the repository's environment).
"""

from __future__ import annotations

import nbformat
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

__all__ = ["comparison_notebook", "lesson_notebook", "notebook_text"]

_SHOW = ("from bokeh.io import output_notebook, show\n"
         "from bokeh.resources import INLINE\n\n"
         "output_notebook(INLINE, hide_banner=True)\n")


def _settings_cell(name: str, s, width: int = 110) -> str:
    """``name = Settings.from_mapping({...})`` with every key of ``s`` written out (a Python literal), a few keys a
    line."""
    lines, line = [], ""
    for key, value in s.to_dict().items():
        item = f"{key!r}: {value!r}, "
        if line and len(line) + len(item) > width:
            lines.append(line.rstrip())
            line = ""
        line += item
    lines.append(line.rstrip().rstrip(","))
    body = "\n    ".join(lines)
    return f"{name} = Settings.from_mapping({{\n    {body}}})\n"


def _notebook(cells) -> nbformat.NotebookNode:
    nb = new_notebook(cells=cells)
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    nb.metadata["language_info"] = {"name": "python"}
    return nb


def lesson_notebook(s, study_file, texts=()) -> nbformat.NotebookNode:
    """The Lesson view for the settings ``s``: its four steps (:func:`fbr_core.studies.lesson.lesson`), their numbers
    (:func:`~fbr_core.studies.lesson.lesson_numbers`) and figures, the study's rows read from ``study_file``;
    ``texts`` (HTML of the view's words) go in as markdown cells before the figures."""
    compute = ("import json\n\n"
               "from fbr_core.experiment.settings import Settings\n"
               "from fbr_core.studies.lesson import lesson, lesson_numbers, study_rows\n\n"
               + _settings_cell("settings", s)
               + f"rows = study_rows({str(study_file)!r})\n"
               "les = lesson(settings, rows)\n"
               "numbers = lesson_numbers(les)\n"
               "print(json.dumps(numbers))\n")
    draw = (_SHOW + "from bokeh.layouts import column\n"
            "from bokeh.models import ColumnDataSource\n"
            "from fbr_core.studies.lesson_plots import lesson_columns, lesson_figures\n\n"
            "sources = {name: ColumnDataSource(data) for name, data in lesson_columns(les, rows).items()}\n"
            "show(column(*lesson_figures(sources, width=820)))\n")
    head = (f"# The lesson: collocation p = {s.p}, (alpha, beta) = ({s.alpha:g}, {s.beta:g})\n\n"
            "Exported from the fbr dashboard's Lesson view. The first cell computes every number the view shows; "
            "the second draws its figures.")
    return _notebook([new_markdown_cell(head), new_code_cell(compute), *(new_markdown_cell(t) for t in texts),
                      new_code_cell(draw)])


def comparison_notebook(keys, fd_scheme: str) -> nbformat.NotebookNode:
    """The Comparison view: the collocation and ``fd_scheme`` runs of ``keys`` = (collocation, finite differences,
    reference) run keys (:func:`app.comparison.comparison_keys`), measured against the reference
    (:func:`fbr_core.studies.compare.scheme_error`), their numbers
    (:func:`~fbr_core.studies.compare.comparison_numbers`) and figures."""
    colloc, fd, ref = keys
    compute = ("import json\n\n"
               "from fbr_core.experiment.settings import Settings\n"
               "from fbr_core.results import compacted\n"
               "from fbr_core.studies.compare import comparison_numbers, reference_run, scheme_error\n\n"
               + _settings_cell("collocation_key", colloc) + _settings_cell("fd_key", fd)
               + _settings_cell("reference_key", ref)
               + "reference = compacted(reference_run(reference_key))\n"
               "collocation = scheme_error(collocation_key, reference)\n"
               "fd = scheme_error(fd_key, reference)\n"
               "numbers = comparison_numbers(collocation, fd)\n"
               "print(json.dumps(numbers))\n")
    draw = (_SHOW + "from bokeh.layouts import column\n"
            "from bokeh.plotting import figure\n\n"
            "fo = figure(title='Open-loop outlet S(t)', x_axis_label='t (h)', y_axis_label='S_out (g COD/l)', "
            "width=820, height=300)\n"
            "fo.line(reference.t, reference.S_out, color='black', line_width=3, alpha=0.5, legend_label='reference')\n"
            "fe = figure(title='Error against the reference', x_axis_label='t (h)', "
            "y_axis_label='S_out - S_ref (g COD/l)', width=820, height=240, x_range=fo.x_range)\n"
            "fs = figure(title='Spectra at the steady state', x_axis_label='Re lambda (1/h)', "
            "y_axis_label='Im lambda (1/h)', width=820, height=300)\n"
            "for row, colour, name in ((collocation, '#1f77b4', 'collocation'), (fd, '#d62728', "
            f"{fd_scheme!r})):\n"
            "    if row.result is not None:\n"
            "        fo.line(row.result.t, row.result.S_out, color=colour, line_width=2, legend_label=name)\n"
            "        fe.line(row.result.t, row.result.S_out - reference.S_out, color=colour, line_width=2, "
            "legend_label=name)\n"
            "    if row.spectrum is not None:\n"
            "        ev = row.spectrum.eigenvalues\n"
            "        fs.scatter(ev.real, ev.imag, color=colour, size=7, legend_label=name)\n"
            "show(column(fo, fe, fs))\n")
    head = (f"# Collocation p = {colloc.p}, (alpha, beta) = ({colloc.alpha:g}, {colloc.beta:g}) against {fd_scheme} "
            f"N = {fd.N}\n\nExported from the fbr dashboard's Comparison view: the open-loop experiment of the "
            "settings, both schemes against the reference. The first cell computes the view's numbers; the second "
            "draws its figures.")
    return _notebook([new_markdown_cell(head), new_code_cell(compute), new_code_cell(draw)])


def notebook_text(nb: nbformat.NotebookNode) -> str:
    """The notebook as the text of an ``.ipynb`` file (nbformat 4, validated)."""
    nbformat.validate(nb)
    return nbformat.writes(nb)
