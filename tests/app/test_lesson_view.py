"""The Lesson view without a browser: its figures hold the lesson's data, its words the lesson's numbers; moving p,
alpha or beta moves them; an unstable p or a refused value is one message and the view keeps working.  An exported
notebook (Lesson and Comparison views) executes and prints the view's numbers; the dashboard builds in a notebook."""

import json
import time
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient
from numpy.testing import assert_allclose

from app.jupyter import dashboard
from app.runtime.job import Job
from app.views.base import Request
from fbr_core.experiment.settings import Settings
from app.lesson import step_texts
from fbr_core.studies.compare import comparison_numbers
from fbr_core.studies.lesson import lesson_numbers
from fbr_core.studies.lesson_plots import SOURCE_NAMES

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def board():
    return dashboard({"scenario": "fig3"})


def _view(board, title):
    return next(v for v in board.views if v.title == title)


def _execute(nb, timeout=240):
    """Run ``nb`` in the venv's ``python3`` kernel from the repository root; returns the notebook and its seconds."""
    start = time.perf_counter()
    NotebookClient(nb, timeout=timeout, kernel_name="python3", resources={"metadata": {"path": str(ROOT)}}).execute()
    return nb, time.perf_counter() - start


def _printed(nb, cell: int):
    """The JSON the notebook's code cell number ``cell`` printed."""
    code = [c for c in nb.cells if c.cell_type == "code"][cell]
    return json.loads("".join(o.get("text", "") for o in code.outputs if o.output_type == "stream"))


def test_every_figure_of_the_lesson_holds_data_and_its_words_give_its_numbers(board):
    view = _view(board, "Lesson")
    assert board.state.lesson.chart is not None and view.missing() == ""
    for name in SOURCE_NAMES:
        assert len(next(iter(view.sources[name].data.values()))) > 0, name
    numbers = lesson_numbers(board.state.lesson)
    words = [box.object for box in view.steps]
    assert words == step_texts(board.state.lesson)
    assert "0.3121, 0.5789, 0.8129, 0.9627" in words[0]
    assert f"{numbers['value_error']:.3g} g COD/l" in words[1] and "every p up to 7 is stable" in words[2]
    assert f"{numbers['error']:.3e}" in words[3] and f"N = {numbers['equal_N']['upwind1']:.0f}" in words[3]


def test_moving_p_then_beta_moves_the_nodes_and_the_numbers(board):
    view, st = _view(board, "Lesson"), board.state
    before = list(view.sources["lesson_nodes"].data["x"])
    st.set_values(p=5)
    after = list(view.sources["lesson_nodes"].data["x"])
    assert len(after) == 7 and after != before and st.lesson.nodes.p == 5
    st.set_values(beta=2.0)
    assert st.lesson.nodes.beta == 2.0 and list(view.sources["lesson_nodes"].data["x"]) != after
    assert "(alpha, beta) = (0, 2)" in view.steps[0].object
    st.set_values(p=4, beta=4.0)


def test_an_unstable_p_is_explained_and_a_refused_value_leaves_the_lesson_as_it_was(board):
    view, st = _view(board, "Lesson"), board.state
    st.set_values(p=10)
    assert "unstable" in st.message and "<b>unstable</b>" in view.steps[2].object
    assert "has no point" in view.steps[3].object and view.missing() == ""
    assert len(view.sources["lesson_current"].data["error"]) == 0
    assert len(view.sources["lesson_study"].data["xs"]) > 0
    shown = st.lesson
    assert st.set_values(p=0) is None and "p=0" in st.message
    assert st.lesson is shown and "Traceback" not in st.message
    st.set_values(p=4)
    assert st.lesson.nodes.p == 4 and view.missing() == ""


def test_a_setting_without_an_exact_steady_profile_is_one_note_and_the_next_setting_is_a_lesson_again(board):
    view, st = _view(board, "Lesson"), board.state
    # Pe = 1e11: the dispersive steady profile is not found (the view's stage alone, without the page's other runs)
    bad = Settings.from_mapping({"Dax": 1e-12}, st.settings)
    view.show(view.compute(Request(bad, st.fd_scheme), Job()))
    assert "dispersive steady profile" in st.lesson_message and "\n" not in st.lesson_message
    assert view.note.object.startswith("<p><b>Lesson not available:</b>") and view.missing()
    assert "Traceback" not in view.note.object and st.lesson is not None  # the figures keep the last lesson
    view.show(view.compute(Request(st.settings, st.fd_scheme), Job()))
    assert st.lesson_message == "" and st.lesson.chart is not None and view.missing() == ""


def test_the_exported_lesson_notebook_executes_and_prints_the_views_numbers(board):
    view = _view(board, "Lesson")
    nb = nbformat.reads(view.notebook().getvalue(), as_version=4)
    nb, seconds = _execute(nb)
    print(f"lesson notebook executed in {seconds:.1f} s")
    got, want = _printed(nb, 0), lesson_numbers(board.state.lesson)
    assert got.keys() == want.keys()
    for key in ("value_error", "slope_error", "outlet_error", "error"):
        assert_allclose(got[key], want[key], rtol=1e-9)
    assert_allclose(got["nodes"], want["nodes"], rtol=1e-12)
    assert got["stable"] == want["stable"] and got["largest_stable_p"] == want["largest_stable_p"]
    assert_allclose(got["equal_N"]["upwind1"], want["equal_N"]["upwind1"], rtol=1e-9)
    figures = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs if o.output_type == "display_data"]
    assert figures, "the figures' cell shows nothing"


def test_the_exported_comparison_notebook_executes_and_prints_the_views_numbers(board):
    view, cmp_ = _view(board, "Collocation vs finite differences"), board.state.comparison
    nb = nbformat.reads(view.notebook().getvalue(), as_version=4)
    nb, seconds = _execute(nb)
    print(f"comparison notebook executed in {seconds:.1f} s")
    got, want = _printed(nb, 0), comparison_numbers(cmp_.collocation, cmp_.fd)
    for row in ("collocation", "fd"):
        assert got[row]["label"] == want[row]["label"] and got[row]["stable"] == want[row]["stable"]
        for key in ("outlet_max_error", "outlet_rms_error", "profile_max_error", "max_real"):
            assert_allclose(got[row][key], want[row][key], rtol=1e-9, err_msg=f"{row} {key}")


def test_the_dashboard_builds_in_a_notebook_cell_with_every_view_and_its_data():
    cells = ["from app.jupyter import dashboard\nboard = dashboard({'scenario': 'fig3', 'p': 5})\nboard",
             "import json\n"
             "lesson = next(v for v in board.views if v.title == 'Lesson')\n"
             "print(json.dumps({'tabs': [o.name for o in board.tabs.objects], 'views': [v.title for v in board.views],\n"
             "                  'nodes': len(lesson.sources['lesson_nodes'].data['x']), 'status': board.state.status,\n"
             "                  'outlet': len(board.views[0].outlet.data['t'])}))"]
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(c) for c in cells])
    nb, seconds = _execute(nb)
    print(f"dashboard notebook executed in {seconds:.1f} s")
    got = _printed(nb, 1)
    assert got["views"] == got["tabs"] and "Lesson" in got["views"] and "Collocation vs finite differences" in got["views"]
    assert got["nodes"] == 7 and got["outlet"] > 0 and got["status"].startswith("ready")
    shown = [o for o in nb.cells[0].outputs if o.output_type in ("display_data", "execute_result")]
    assert shown and any("application/vnd.holoviews_load.v0+json" in o.get("data", {}) or "text/html" in
                         o.get("data", {}) for o in shown)
