"""The Lesson view: collocation step by step for a lecture, for the sidebar's p, alpha and beta.

1. the nodes on [0, 1] and the Jacobi weight; 2. the interpolant through the discrete steady profile's nodal values
and its derivative, against the exact steady profile; 3. the largest real part of the spectrum as p grows and the
eigenvalues at the current p; 4. the work-precision chart of the study with the current setting and the
finite-difference grids of equal error.  Each step's words carry its numbers (:mod:`app.lesson`); the figures
draw the sources of :mod:`fbr_core.studies.lesson_plots` (their names are the tests').  "Export this view as a
notebook" downloads the ``fbr_core`` calls that reproduce it (:func:`app.notebooks.lesson_notebook`).
"""

from __future__ import annotations

import html
import io

import panel as pn
from bokeh.models import ColumnDataSource

from app.lesson import STUDY_FILE, compute_lesson, settings_note, step_texts, study
from app.notebooks import lesson_notebook, notebook_text
from app.runtime.job import Job
from fbr_core.studies.lesson import Lesson
from fbr_core.studies.lesson_plots import SOURCE_NAMES, empty_columns, lesson_columns, lesson_figures

from . import VIEWS
from .base import Request, View, ViewSpec

__all__ = ["LessonView"]

#: the sources that hold data once the lesson is complete (the current setting's star is empty when it is unstable,
#: an equal grid when none of the study brackets its error)
FILLED_SOURCES = ("lesson_nodes", "lesson_weight", "lesson_profile", "lesson_nodal", "lesson_stability",
                  "lesson_eigenvalues", "lesson_study")


class LessonView(View):
    """The lesson of the current settings, computed while open (in tests and notebooks at once)."""

    title = "Lesson"
    has_stage = True
    runs_headless = True

    def __init__(self, **params):
        super().__init__(**params)
        self.sources = {name: ColumnDataSource(empty_columns(name), name=name) for name in SOURCE_NAMES}
        self.note = self.text("fbr-lesson-note")
        self.steps = [self.text("fbr-lesson-step", f"fbr-lesson-step{k}") for k in range(1, 5)]
        self.download = pn.widgets.FileDownload(callback=self.notebook, filename="fbr_lesson.ipynb",
                                                label="Export this view as a notebook", button_type="primary",
                                                css_classes=["fbr-lesson-export"], width=280)
        self.state.param.watch(self._on_lesson, ["lesson", "lesson_message"], onlychanged=False)

    def build(self) -> list:
        fn, fv, fd, fs, fe, fw = (pn.pane.Bokeh(f, sizing_mode="stretch_width")
                                  for f in lesson_figures(self.sources, sizing_mode="stretch_width"))
        intro = self.text(text="<p>Orthogonal collocation, step by step, for the sidebar's p, alpha and beta (move "
                               "them and every step follows). The words under each step give its numbers.</p>")
        intro.show(True)
        s1, s2, s3, s4 = self.steps
        return [intro, self.download, self.note, s1, fn, s2, pn.Row(fv, fd, sizing_mode="stretch_width"), s3,
                pn.Row(fs, fe, sizing_mode="stretch_width"), s4, fw]

    # ---- the stage
    def stage_text(self, request: Request) -> str:
        s = request.settings
        return f"lesson: collocation p={s.p}, alpha={s.alpha:g}, beta={s.beta:g} ..."

    def compute(self, request: Request, job: Job) -> Lesson | str:
        return compute_lesson(request.settings, job)

    def show(self, outcome: Lesson | str) -> None:
        self.state.accept_lesson(outcome)

    def missing(self) -> str:
        les = self.state.lesson
        if self.state.lesson_message:
            return "not available, see its note"
        if les is None:
            return "no lesson yet"
        return "computing the work-precision chart" if les.chart is None else ""

    # ---- reactions
    def _on_lesson(self, *events) -> None:
        st = self.state
        les = st.lesson
        if st.lesson_message:
            kept = " The figures show the last lesson computed." if les is not None else ""
            self.note.object = (f"<p><b>Lesson not available:</b> {html.escape(st.lesson_message)}{kept}</p>")
            return
        if les is None:
            return
        for name, data in lesson_columns(les, study()).items():
            self.sources[name].data = data
        texts = step_texts(les)
        for k, box in enumerate(self.steps):
            box.object = texts[k] if k < len(texts) else "<p>computing ...</p>"
        self.note.object = settings_note(st.settings)

    def notebook(self):
        """The ``.ipynb`` of the lesson shown (the download's callback)."""
        les = self.state.lesson
        s = les.settings if les is not None else self.state.settings
        texts = step_texts(les) if les is not None and les.chart is not None else ()
        return io.StringIO(notebook_text(lesson_notebook(s, STUDY_FILE, texts)))


VIEWS.register(ViewSpec("lesson", LessonView, "collocation step by step: nodes, interpolant, spectrum, work-precision"))
