"""The Lesson view in headless Chromium: moving p or alpha moves the nodes and the numbers; the status line says
"ready" only when every figure of the view holds data; the page asks nothing of any other server; the Lesson and
the Comparison views download their notebooks for the settings on the page.  The screenshot
script's picture of the view is taken only with every figure on the screen holding data, and the record of the
pictures in assets/ says the same of each of them."""

import json
import time
from pathlib import Path

import nbformat
import pytest

from scripts.screenshots import FIGURES, SHOTS, STATUS, holds_data, shoot
from tests.browser.served import DATA

pytestmark = pytest.mark.browser

ROOT = Path(__file__).resolve().parents[2]
#: the text of the panes carrying a CSS class, as plain text
TEXT_OF = ("(cls) => [...Bokeh.documents[0]._all_models.values()].filter(m => m.css_classes &&"
           " m.css_classes.includes(cls)).map(m => { const d = document.createElement('div'); d.innerHTML ="
           " m.text || ''; d.innerHTML = d.textContent; return d.textContent }).join(' ')")
#: seconds the lesson may take to settle on a loaded 2-core machine
SETTLE_SECONDS = 120.0


def _watch(page, done, seconds=SETTLE_SECONDS) -> tuple[float, list]:
    """Poll the status line and the view's figures until ``done(status, figures)``; returns the seconds it took and
    every ``(status, figures hold data)`` seen on the way."""
    seen, t0 = [], time.monotonic()
    while time.monotonic() - t0 < seconds:
        status, figures = page.evaluate(STATUS), page.evaluate(FIGURES, True)
        seen.append((status, holds_data(figures) and len(figures) == 6))
        if done(status, figures):
            return time.monotonic() - t0, seen
        time.sleep(0.1)
    raise AssertionError(f"not settled after {seconds} s: {seen[-3:]}")


def _settled(nodes: int):
    def done(status, figures):
        return status.startswith("ready") and len(figures) == 6 and holds_data(figures) and \
            figures[0]["sources"][1]["rows"] == nodes
    return done


def test_moving_p_and_alpha_moves_the_nodes_and_the_numbers_and_ready_means_every_figure_holds_data(session):
    s = session("?scenario=fig3")
    s.page.get_by_text("Lesson", exact=True).first.click()
    # the tab's stage says so at once: from here on the status line describes the lesson
    s.page.wait_for_function(f"() => !({STATUS})().startsWith('ready')", timeout=30000)
    took, seen = _watch(s.page, _settled(6))
    print(f"lesson first shown in {took:.1f} s")
    nodes = s.page.evaluate(DATA, ["lesson_nodes", "x"])
    words = s.page.evaluate(TEXT_OF, "fbr-lesson-step")
    assert [round(z, 4) for z in nodes[1:-1]] == [0.3121, 0.5789, 0.8129, 0.9627]
    assert "z/H = 0.3121, 0.5789, 0.8129, 0.9627" in words and "every p up to 7 is stable" in words
    assert "upwind1 needs N = 208 points" in words

    s.press("p")  # p = 5
    took_p, seen_p = _watch(s.page, _settled(7))
    print(f"lesson settled {took_p:.2f} s after p moved to 5")
    assert "z/H = 0.2" in s.page.evaluate(TEXT_OF, "fbr-lesson-step1") and "p = 5" in s.page.evaluate(
        TEXT_OF, "fbr-lesson-step3")
    before = s.page.evaluate(DATA, ["lesson_nodes", "x"])
    s.press("alpha")  # alpha = 0.5: the same number of nodes, drawn towards the inlet
    took_a, seen_a = _watch(s.page, lambda st, f: _settled(7)(st, f) and s.page.evaluate(
        DATA, ["lesson_nodes", "x"]) != before)
    print(f"lesson settled {took_a:.2f} s after alpha moved to 0.5")
    after = s.page.evaluate(DATA, ["lesson_nodes", "x"])
    assert all(a < b for a, b in zip(after[1:-1], before[1:-1]))
    assert "(alpha, beta) = (0.5, 4)" in s.page.evaluate(TEXT_OF, "fbr-lesson-step1")
    for status, filled in seen + seen_p + seen_a:
        assert filled or not status.startswith("ready"), status
    assert s.message() == ""
    with s.page.expect_download() as got:
        s.page.locator(".fbr-lesson-export button").click()
    nb = nbformat.read(got.value.path(), as_version=4)
    nbformat.validate(nb)
    code = "".join(c.source for c in nb.cells if c.cell_type == "code")
    assert got.value.suggested_filename == "fbr_lesson.ipynb" and "lesson_numbers(les)" in code
    assert "'p': 5," in code and "'alpha': 0.5," in code  # the settings on the page
    s.check_clean()


def test_the_screenshot_of_the_lesson_is_taken_with_every_figure_holding_data(browser, server, tmp_path):
    shot = next(x for x in SHOTS if x.file == "dashboard_lesson.png")
    record = shoot(browser, server["base"], shot, tmp_path)
    assert (tmp_path / shot.file).stat().st_size > 50_000
    assert record["status"].startswith("ready") and len(record["figures"]) == 6 and holds_data(record["figures"])


def test_every_picture_in_assets_was_taken_with_every_figure_on_its_screen_holding_data():
    record = json.loads((ROOT / "assets" / "screenshots.json").read_text())
    pictures = sorted(p.name for p in (ROOT / "assets").glob("*.png"))
    assert sorted(record) == pictures
    for name, shown in record.items():
        assert holds_data(shown["figures"]), name
        if name.startswith("dashboard_"):
            assert shown["status"].startswith("ready"), name


def test_the_comparison_view_exports_its_notebook_for_the_settings_on_the_page(session):
    s = session("?scenario=fig3&p=5")
    s.open_tab("Collocation vs finite differences")
    with s.page.expect_download() as got:
        s.page.locator(".fbr-comparison-export button").click()
    nb = nbformat.read(got.value.path(), as_version=4)
    nbformat.validate(nb)
    code = "".join(c.source for c in nb.cells if c.cell_type == "code")
    assert got.value.suggested_filename == "fbr_comparison.ipynb" and "comparison_numbers(collocation, fd)" in code
    assert "'method': 'collocation', 'p': 5," in code and "'method': 'characteristics'" in code
    s.check_clean()
