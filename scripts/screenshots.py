"""Regenerate the screenshots in assets/: each view of the dashboard, and the work-precision charts of the study.

Run from the repository root: ``.venv/bin/python scripts/screenshots.py [--only NAME ...] [--out DIR]``.

The script serves the dashboard itself (``panel serve app`` on a free loopback port, stopped at the end) and drives
Debian's Chromium headless.  A picture is taken only when the page says "ready" (its status text, HTML-escaped,
read as plain text) *and* every figure on the screen holds data: each Bokeh figure whose view is laid out inside
the viewport has a glyph whose source has rows.  What each picture shows is recorded beside it in
``screenshots.json`` (file -> figures on the screen, each with its title and the rows of its sources), which the
tests read.  A picture whose figures stay empty is not written and the script exits 1.

The charts (``work_precision*.png``) draw the rows of the study (``fbr bench --json``) kept in
``benchmarks/results/`` as :func:`fbr_core.studies.bench.write_plot` does, opened from a file with its JavaScript
inline.  Every page is refused any request outside the server (or outside the file, for the charts).
"""

from __future__ import annotations

import argparse
import html
import json
import re
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]

#: the status line's text as plain text (its model holds escaped HTML)
STATUS = ("() => { const m = window.Bokeh && Bokeh.documents[0] && [...Bokeh.documents[0]._all_models.values()]"
          ".find(m => m.css_classes && m.css_classes.includes('fbr-status')); if (!m) return '';"
          " let text = m.text || ''; for (let i = 0; i < 3 && /[<&]/.test(text); i++) {"
          " const d = document.createElement('div'); d.innerHTML = text; text = d.textContent } return text.trim() }")
#: every Bokeh figure laid out inside the viewport (anywhere on the page with the argument true): its title and the
#: rows of each glyph's source
FIGURES = ("(anywhere) => { if (!window.Bokeh || !Bokeh.index) return []; const out = [];"
           " for (const v of Bokeh.index.query(v => v.model && v.model.renderers !== undefined"
           " && v.model.x_range !== undefined && v.model.toolbar !== undefined)) {"
           " const r = v.el.getBoundingClientRect();"
           " if (!v.el.isConnected || r.width < 2 || r.height < 2) continue;"
           " if (!anywhere && (r.top >= innerHeight || r.bottom <= 0)) continue;"
           " const sources = v.model.renderers.filter(g => g.data_source).map(g => { const d = g.data_source.data;"
           " const k = Object.keys(d); return {name: g.data_source.name || '', rows: k.length ? d[k[0]].length : 0} });"
           " out.push({title: v.model.title ? (v.model.title.text || '') : '', sources}) } return out }")
#: the plant view has all its runs and verdicts (or there is none)
PLANT_DONE = ("() => { const m = [...Bokeh.documents[0]._all_models.values()].find(m => m.css_classes &&"
              " m.css_classes.includes('fbr-verdicts-plant')); return !!m && !!m.text && !m.text.includes('computing') }")


def holds_data(figures: list) -> bool:
    """Whether there are figures on the screen and each has a glyph whose source has rows."""
    return bool(figures) and all(any(s["rows"] > 0 for s in f["sources"]) for f in figures)


@dataclass(frozen=True)
class Shot:
    """One picture of the dashboard: the link, the tab, what to do before it, the window.

    ``action`` names a step of :data:`ACTIONS`, taken on the tab (``before_tab``: on the first tab, before the
    tab is opened); ``plant`` waits for the plant view's runs and verdicts first.
    """

    file: str
    query: str
    tab: str
    action: str | None = None
    plant: bool = False
    viewport: tuple = (1500, 1150)
    before_tab: bool = False


SHOTS = (
    Shot("dashboard_closed_loop.png", "?scenario=fig8", "Closed loop", plant=True),
    Shot("dashboard_profiles.png", "?scenario=fig5", "Profiles", action="t40", plant=True),
    Shot("dashboard_collocation_vs_fd.png", "?scenario=fig3", "Collocation vs finite differences"),
    Shot("dashboard_unstable.png", "?scenario=fig3", "Collocation vs finite differences", action="p10",
         before_tab=True),
    Shot("dashboard_lesson.png", "?scenario=fig3", "Lesson", viewport=(1500, 1950)),
    Shot("dashboard_data_view.png", "?scenario=fig3&t_end=10", "Data", action="fit", viewport=(1280, 900)),
)


@dataclass(frozen=True)
class Chart:
    """One work-precision chart: the study's rows (a file of ``benchmarks/results``) and the experiment's changes."""

    file: str
    rows: str
    changes: dict = field(default_factory=dict)


CHARTS = (
    Chart("work_precision.png", "bench_after.json"),
    Chart("work_precision_Pe10.png", "bench_Pe10.json", {"Dax": 0.01}),
    Chart("work_precision_Pe100.png", "bench_Pe100.json", {"Dax": 0.001}),
)


def _t40(page) -> None:
    """The profiles' player at the Fig. 6 instant t = 40 h: back to the start, then 40 steps."""
    page.locator(".fbr-time button.first").click()
    for _ in range(40):
        page.locator(".fbr-time button.next").click()
        page.wait_for_timeout(30)


def _p10(page) -> None:
    """p moved from 4 to 10 on its slider (PageUp, then one step right): the last good run stays on the page."""
    handle = page.locator(".fbr-p .noUi-handle")
    handle.focus()
    handle.press("PageUp")
    handle.press("ArrowRight")
    page.wait_for_function("() => window.location.search.includes('p=10')", timeout=60000)


def _fit(page) -> None:
    """A 24-h synthetic log of the fig3 bed with kd = 0.06 1/h uploaded, kd fitted alone, the correlation shown."""
    from app.session import DashboardState
    from fbr_core.data.synthetic import default_inputs, synthetic_log
    from fbr_core.experiment.settings import Settings

    t, F, Sin = default_inputs(24.0)
    truth = Settings.from_mapping({"kd": 0.06}, DashboardState("fig3").settings)
    text, _ = synthetic_log(truth, t, F, Sin, probes=(0.5,), noise=0.004, probe_every=6, seed=0)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bed_log.csv"
        path.write_text(text)
        page.locator(".fbr-data-file input[type=file]").set_input_files(str(path))
    keys = page.locator(".fbr-data-keys")
    keys.wait_for(timeout=60000)
    for key in ("mumax", "Kc"):
        keys.get_by_label(key, exact=True).uncheck()
    page.locator(".fbr-data-fit button").click()
    page.wait_for_function("() => [...Bokeh.documents[0]._all_models.values()].some(m => m.css_classes &&"
                           " m.css_classes.includes('fbr-data-table') && (m.text || '').includes('identifiable'))",
                           timeout=120000)
    page.locator(".fbr-data-correlation").scroll_into_view_if_needed()


ACTIONS = {"t40": _t40, "p10": _p10, "fit": _fit}


def only_local(page, allowed: tuple) -> list:
    """Abort every request of ``page`` outside ``allowed`` (URL prefixes); returns the list the refused go to."""
    refused = []

    def route(r):
        if r.request.url.startswith(allowed):
            r.continue_()
        else:
            refused.append(r.request.url)
            r.abort()

    page.route("**/*", route)
    return refused


def settle(page, timeout_s: float = 300.0) -> list:
    """Wait until the status says "ready" and the figures on the screen hold data, and stay so for 0.5 s; returns
    them (TimeoutError when they do not)."""
    js = f"() => ({STATUS})().startsWith('ready') && (({FIGURES})(false)).length > 0 && (({FIGURES})(false)).every(" \
         "f => f.sources.some(s => s.rows > 0))"
    page.wait_for_function(js, timeout=timeout_s * 1000)
    page.wait_for_timeout(500)
    page.wait_for_function(js, timeout=timeout_s * 1000)
    return page.evaluate(FIGURES, False)


def shoot(browser, base: str, shot: Shot, out: Path) -> dict:
    """Take ``shot`` of the dashboard served at ``base`` into ``out``; returns its record (figures, status)."""
    port = base.rsplit(":", 1)[1]
    own = (f"http://127.0.0.1:{port}/", f"ws://127.0.0.1:{port}/", f"blob:http://127.0.0.1:{port}/", "data:")
    width, height = shot.viewport
    page = browser.new_page(viewport={"width": width, "height": height})
    refused = only_local(page, own)
    try:
        page.goto(base + "/app" + shot.query)
        page.wait_for_function("() => window.Bokeh && Bokeh.documents.length > 0", timeout=120000)
        page.wait_for_function(f"() => ({STATUS})().startsWith('ready')", timeout=300000)
        if shot.plant:
            page.wait_for_function(PLANT_DONE, timeout=900000)
        if shot.action and shot.before_tab:
            ACTIONS[shot.action](page)
        if shot.tab != "Closed loop":
            page.get_by_text(shot.tab, exact=True).first.click()
        if shot.action and not shot.before_tab:  # on the tab's first screen (the data view is empty until a log)
            page.wait_for_timeout(1000)
            ACTIONS[shot.action](page)
        figures = settle(page)
        page.wait_for_timeout(1000)  # the canvases repaint after the last patch
        figures, status = page.evaluate(FIGURES, False), page.evaluate(STATUS)
        if not holds_data(figures) or refused:
            raise RuntimeError(f"{shot.file}: not taken (empty figures or requests outside the server): "
                               f"{figures} {refused}")
        page.screenshot(path=str(out / shot.file))
        return {"figures": figures, "status": status, "query": shot.query, "tab": shot.tab}
    finally:
        page.close()


def chart(browser, item: Chart, out: Path) -> dict:
    """The work-precision chart of ``item`` into ``out``; returns its record."""
    from fbr_core.experiment.settings import Settings
    from fbr_core.studies import bench
    from fbr_core.studies.lesson import study_rows

    rows = study_rows(ROOT / "benchmarks" / "results" / item.rows)
    base = Settings.from_mapping(item.changes, bench.base_settings())
    with tempfile.TemporaryDirectory() as tmp:
        page_file = Path(tmp) / "chart.html"
        bench.write_plot(rows, str(page_file), title=bench.title_of(base))
        page = browser.new_page(viewport={"width": 860, "height": 600})
        refused = only_local(page, (page_file.as_uri(), "data:", "blob:"))
        try:
            page.goto(page_file.as_uri())
            page.wait_for_function(f"() => ({FIGURES})(false).length > 0", timeout=60000)
            page.wait_for_timeout(500)
            figures = page.evaluate(FIGURES, False)
            if not holds_data(figures) or refused:
                raise RuntimeError(f"{item.file}: not taken: {figures} {refused}")
            page.screenshot(path=str(out / item.file))
            return {"figures": figures, "rows": f"benchmarks/results/{item.rows}"}
        finally:
            page.close()


def _arguments(argv):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    names = [s.file for s in SHOTS] + [c.file for c in CHARTS]
    ap.add_argument("--only", nargs="+", metavar="FILE", choices=names, help="these pictures only (default: all)")
    ap.add_argument("--out", default=str(ROOT / "assets"), help="directory of the pictures (default: assets/)")
    return ap.parse_args(argv)


def main(argv=None) -> int:
    from playwright.sync_api import sync_playwright

    from tests.browser.served import served_app

    args = _arguments(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    wanted = set(args.only or [s.file for s in SHOTS] + [c.file for c in CHARTS])
    record_file = out / "screenshots.json"
    record = json.loads(record_file.read_text()) if record_file.exists() else {}
    failed = 0
    with served_app(timeout=120) as srv, sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        jobs = [(s.file, lambda s=s: shoot(browser, srv["base"], s, out)) for s in SHOTS if s.file in wanted]
        jobs += [(c.file, lambda c=c: chart(browser, c, out)) for c in CHARTS if c.file in wanted]
        for name, job in jobs:
            try:
                record[name] = job()
                print(out / name, flush=True)
            except Exception as exc:  # one picture's failure is reported; the others are still taken
                failed += 1
                print(f"{name}: {html.unescape(re.sub(r'<[^>]*>', '', str(exc)))[:600]}", file=sys.stderr)
        browser.close()
    record_file.write_text(json.dumps(dict(sorted(record.items())), indent=1) + "\n")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
