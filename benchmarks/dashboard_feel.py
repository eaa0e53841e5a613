"""What a user feels of the dashboard, measured in headless Chromium: busy time, settle time, drag frames, load.

Starts ``panel serve app`` (as scripts/serve.sh does) on a free loopback port, opens the default scenario
and measures, all on the page's ``performance.now()`` clock:

* **a slider step**: ``--samples`` isolated presses on the ``--key`` handle, each from a settled page:
  right, left, ... (``--direction alternate``: the runs of the two values are computed once, then served
  from the caches), or right (``up``) or left (``down``) every time: every press is a setting not run
  before, so the plant view's runs are computed for it (start far enough from the slider's end, e.g.
  ``--query "?scenario=fig5&controller=mpc&Ts=0.5&move_penalty=200000" --direction down``).  *Busy* is the sum of the main thread's long tasks (a ``PerformanceObserver`` on
  ``longtask``: tasks over 50 ms) after the press until the model's view has settled; *data* is when the
  ``outlet`` source first holds the new run; *settled* is the last change of the model's view (every model
  but the status line, before the plant view's first change: what follows that is the plant's) or the end
  of the long task it caused, whichever is later; *plant* is when ``outlet_plant`` first holds a run of the new setting (its
  runs come later, by design).  Each press waits until the plant view is done and the whole page has been
  quiet for 1.5 s.
* **a drag**: the handle dragged with the mouse across ``--drag-px`` pixels in 2 s (40 moves); *frames* is
  the number of times the ``outlet`` data changed between the press of the button and its release, and the
  final value of the slider is checked against the settings of the run on the page.
* **a burst**: ten presses 150 ms apart; *settled* is counted from the last press.
* **page load** (``--loads``, 5 by default; ``--loads-only``): navigation to the first plot with data, long tasks
  until then, and the document's models; the first load also fills the server's caches of the scenario.

Run from the repository root::

    .venv/bin/python benchmarks/dashboard_feel.py [--samples 10] [--key lam] [--query "?scenario=fig5"] [--json F]

Timings depend on the machine's load: the load average is printed with them.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import statistics
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]

#: installed before any page script: the long tasks, and the document's changes once Bokeh has one
INIT = """
window.__lt = [];
new PerformanceObserver(list => { for (const e of list.getEntries()) window.__lt.push([e.startTime, e.duration]); })
  .observe({type: 'longtask', buffered: true});
window.__changes = []; window.__outlet = []; window.__apart = []; window.__plant = []; window.__plantv = [];
window.__plantCurve = [];
window.__hook = () => {
  const d = window.Bokeh && Bokeh.documents[0];
  if (!d || window.__hooked) return !!window.__hooked;
  const o = d.get_model_by_name('outlet');
  if (!o) return false;
  window.__hooked = true;
  // the plant view's own changes (its source, its verdicts) and the status line come after the model's view has
  // settled: they are timed apart
  const plant = (m) => !!m && (m.name === 'outlet_plant' || (m.css_classes || []).includes('fbr-verdicts-plant'));
  const apart = (m) => !!m && (m.css_classes || []).includes('fbr-status');
  // the plant's figure joins the page after the first plot: its source is hooked when it is there
  const hookPlant = () => { if (window.__plantHooked) return; const p = d.get_model_by_name('outlet_plant');
    if (p) { window.__plantHooked = true; p.connect(p.properties.data.change, () => { const t = performance.now();
      window.__plant.push(t); const y = p.data.S_out || [];
      if (Array.from(y).some(v => Number.isFinite(v))) window.__plantCurve.push(t); }); } };
  d.on_change((e) => { const t = performance.now(); hookPlant();
    for (const x of (e.events || [e])) {
      if (plant(x.model)) window.__plantv.push(t);
      (plant(x.model) || apart(x.model) ? window.__apart : window.__changes).push(t); } }, true);
  hookPlant();
  o.connect(o.properties.data.change, () => window.__outlet.push(performance.now()));
  return true;
};
"""
RENDERED = ("() => { window.__hook(); const d = window.Bokeh && Bokeh.documents[0]; if (!d) return false;"
            " const o = d.get_model_by_name('outlet'); return !!o && o.data.t.length > 0 }")
READY = ("() => [...Bokeh.documents[0]._all_models.values()].some(m => m.css_classes &&"
         " m.css_classes.includes('fbr-status') && (m.text || '').includes('ready'))")
#: [settled: the last change of the model's view or the end of a long task it caused, busy ms after t0 until then,
#:  long tasks, first outlet change after t0, outlet changes, first plant data after t0, last change of any kind,
#:  last plant data after t0: when the plant view holds every run of the new setting and its verdicts,
#:  first plant data after t0 holding the page's controller's curve on the plant]
SINCE = """(t0) => {
  // what follows the plant view's first change after t0 is the plant's (its figure's ranges, its redraws)
  const pv = window.__plantv.filter(c => c > t0);
  const cut = pv.length ? Math.min(...pv) : Infinity;
  const changes = window.__changes.filter(c => c > t0 && c < cut);
  const last = changes.length ? Math.max(...changes) : t0;
  const lt = window.__lt.filter(([s, d]) => s + d > t0 && s <= last + 50 && s < cut);
  const busy = lt.reduce((a, [s, d]) => a + d - Math.max(0, t0 - s), 0);
  const settled = Math.max(last, ...lt.map(([s, d]) => s + d));
  const outlet = window.__outlet.filter(c => c > t0);
  const plant = window.__plant.filter(c => c > t0);
  const all = window.__lt.filter(([s, d]) => s + d > t0).map(([s, d]) => s + d)
    .concat(window.__changes.filter(c => c > t0), window.__apart.filter(c => c > t0));
  const curve = window.__plantCurve.filter(c => c > t0);
  return [settled, busy, lt.length, outlet.length ? outlet[0] : null, outlet.length, plant.length ? plant[0] : null,
          all.length ? Math.max(...all) : t0, plant.length ? Math.max(...plant) : null,
          curve.length ? curve[0] : null];
}"""
#: the plant view has all its runs and verdicts (or there is none)
PLANT_DONE = ("() => { const m = [...Bokeh.documents[0]._all_models.values()].find(m => m.css_classes &&"
              " m.css_classes.includes('fbr-verdicts-plant')); return !m || !(m.text || '').includes('computing') }")
VALUE = ("(cls) => { const m = [...Bokeh.documents[0]._all_models.values()]"
         ".find(m => m.css_classes && m.css_classes.includes(cls)); return m ? m.value : null }")


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _quiet(page, t0: float, quiet_ms: float = 1500, timeout_s: float = 120) -> list:
    """Wait until nothing changed (the plant view and the status line included) and no long task ran for
    ``quiet_ms``; the SINCE figures from ``t0``."""
    deadline = time.monotonic() + timeout_s
    while True:
        figures = page.evaluate(SINCE, t0)
        now = page.evaluate("() => performance.now()")
        if (now - figures[6] >= quiet_ms and page.evaluate(PLANT_DONE)) or time.monotonic() > deadline:
            return figures
        page.wait_for_timeout(200)


def _new_page(browser, url):
    page = browser.new_page(viewport={"width": 1400, "height": 1000})
    page.add_init_script(INIT)
    page.goto(url)
    page.wait_for_function(RENDERED, timeout=120000)
    return page


def _open_groups(page) -> None:
    """Open the control groups that start collapsed (their widgets reach the page when first opened)."""
    sys.path.insert(0, str(ROOT))
    from app.views.sidebar import COLLAPSED_GROUPS

    for title in COLLAPSED_GROUPS:
        header = page.get_by_text(title, exact=True)
        if header.count():
            header.first.click()


def measure(url: str, samples: int, key: str, drag_px: int, loads_n: int = 5, loads_only: bool = False,
            direction: str = "alternate") -> dict:
    from playwright.sync_api import sync_playwright

    out: dict = {}
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=ARGS)
        # page load, loads_n times (the first also warms the server's caches of this scenario)
        loads = []
        for _ in range(loads_n):
            page = _new_page(browser, url)
            first = page.evaluate("() => performance.now()")
            busy = page.evaluate(f"() => window.__lt.filter(([s, d]) => s < {first}).reduce((a, [s, d]) => a + d, 0)")
            models = page.evaluate("() => Bokeh.documents[0]._all_models.size")
            page.wait_for_function(READY, timeout=120000)
            last = _quiet(page, 0)[6]
            loads.append({"first_plot_ms": first, "busy_before_first_plot_ms": busy, "models": models,
                          "settled_ms": last})
            page.close()
        out["load"] = loads
        if loads_only:
            browser.close()
            return out

        page = _new_page(browser, url)
        page.wait_for_function(READY, timeout=120000)
        _quiet(page, 0)
        handle = page.locator(f".fbr-{key} .noUi-handle")
        if not handle.count():  # a key of a control group that starts collapsed: open the groups first
            _open_groups(page)
            handle.wait_for(timeout=30000)
            _quiet(page, 0)
        steps = []
        for i in range(samples):
            handle.focus()
            t0 = page.evaluate("() => performance.now()")
            right = direction == "up" or (direction == "alternate" and i % 2 == 0)
            handle.press("ArrowRight" if right else "ArrowLeft")
            last, busy, n_lt, data, _, plant, _, plant_last, curve = _quiet(page, t0)
            steps.append({"busy_ms": busy, "long_tasks": n_lt, "data_ms": None if data is None else data - t0,
                          "settled_ms": last - t0, "plant_ms": None if plant is None else plant - t0,
                          "plant_last_ms": None if plant_last is None else plant_last - t0,
                          "plant_curve_ms": None if curve is None else curve - t0})
        out["steps"] = steps

        # a drag of the handle across drag_px pixels in 2 s, then back to settle
        box = handle.bounding_box()
        x0, y0 = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
        t0 = page.evaluate("() => performance.now()")
        page.mouse.move(x0, y0)
        page.mouse.down()
        moves = 40
        for j in range(1, moves + 1):
            page.mouse.move(x0 + drag_px * j / moves, y0)
            page.wait_for_timeout(2000 / moves)
        t_up = page.evaluate("() => performance.now()")
        page.mouse.up()
        during = page.evaluate("(a) => window.__outlet.filter(c => c > a[0] && c <= a[1]).length", [t0, t_up])
        last, busy, _, _, n_outlet, _, _, _, _ = _quiet(page, t_up)
        released = page.evaluate(VALUE, f"fbr-{key}")
        shown = page.evaluate("() => window.location.search")
        out["drag"] = {"frames_during": during, "outlet_changes_total": n_outlet + during,
                       "settled_after_release_ms": last - t_up, "released_value": released, "url": shown}

        # a burst of ten presses 150 ms apart
        handle.focus()
        t0 = page.evaluate("() => performance.now()")
        for i in range(10):
            handle.press("ArrowLeft")
            page.wait_for_timeout(150)
        t_last = page.evaluate("() => performance.now()") - 150
        last, busy, _, _, n_outlet, _, _, _, _ = _quiet(page, t_last)
        out["burst"] = {"settled_after_last_press_ms": last - t_last, "busy_after_last_ms": busy,
                        "outlet_changes": n_outlet, "value": page.evaluate(VALUE, f"fbr-{key}"),
                        "url": page.evaluate("() => window.location.search")}
        browser.close()
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=10, help="isolated key presses (at least 10)")
    ap.add_argument("--key", default="lam", help="settings key of the slider to press and drag")
    ap.add_argument("--query", default="", help="URL query, e.g. ?scenario=fig3 (default: the default scenario)")
    ap.add_argument("--drag-px", type=int, default=120, help="pixels the drag moves the handle")
    ap.add_argument("--url", default=None, help="measure an already served dashboard at this address instead")
    ap.add_argument("--json", default=None, help="also write the figures to this file")
    ap.add_argument("--loads", type=int, default=5, help="page loads (the first warms the server's caches)")
    ap.add_argument("--loads-only", action="store_true", help="measure the page loads only")
    ap.add_argument("--direction", choices=("alternate", "up", "down"), default="alternate",
                    help="the presses: right and left in turn (two values, cached after the first two), or all "
                         "right or all left (a new setting each)")
    args = ap.parse_args(argv)
    proc = None
    if args.url is None:
        port = _port()
        proc = subprocess.Popen([str(ROOT / ".venv" / "bin" / "panel"), "serve", "app", "--setup", "app/main.py",
                                 "--address", "127.0.0.1", "--port", str(port), "--allow-websocket-origin",
                                 f"127.0.0.1:{port}"], cwd=ROOT, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL, start_new_session=True,
                                env={"MALLOC_ARENA_MAX": "2", "OPENBLAS_NUM_THREADS": "1", **os.environ})
        url = f"http://127.0.0.1:{port}/app{args.query}"
        for _ in range(300):
            try:
                urllib.request.urlopen(url, timeout=5).close()
                break
            except OSError:
                time.sleep(0.2)
    else:
        url = args.url + args.query
    try:
        r = measure(url, max(10, args.samples), args.key, args.drag_px, max(2, args.loads), args.loads_only,
                    args.direction)
    finally:
        if proc is not None:
            os.killpg(proc.pid, signal.SIGTERM)
            proc.wait(timeout=20)
    r["load_average"] = os.getloadavg()
    r["cores"] = os.cpu_count()

    def _each(rows, k):
        return " ".join("-" if x[k] is None else f"{x[k]:.0f}" for x in rows)

    def med(rows, k):
        vals = [x[k] for x in rows if x[k] is not None]
        return statistics.median(vals) if vals else float("nan")

    if "steps" in r:
        st = r["steps"]
        print(f"slider step on {args.key} ({len(st)} isolated presses): busy median {med(st, 'busy_ms'):.0f} ms "
              f"(each: {_each(st, 'busy_ms')}), data {med(st, 'data_ms'):.0f} ms, "
              f"settled median {med(st, 'settled_ms'):.0f} ms (each: {_each(st, 'settled_ms')}); the plant's first "
              f"change after {med(st, 'plant_ms'):.0f} ms, its last (every run of the new setting drawn) after "
              f"{med(st, 'plant_last_ms'):.0f} ms (each: {_each(st, 'plant_last_ms')}); the page's controller's new "
              f"curve on the plant after {med(st, 'plant_curve_ms'):.0f} ms (each: {_each(st, 'plant_curve_ms')})")
        d = r["drag"]
        print(f"2-s drag over {args.drag_px} px: {d['frames_during']} outlet updates during the drag, settled "
              f"{d['settled_after_release_ms']:.0f} ms after release; slider {d['released_value']}, "
              f"address {d['url']}")
        b = r["burst"]
        print(f"ten presses 150 ms apart: settled {b['settled_after_last_press_ms']:.0f} ms after the last, "
              f"{b['outlet_changes']} outlet updates after it; slider {b['value']}, address {b['url']}")
    ld = r["load"]
    print(f"page load: first plot with data median {med(ld, 'first_plot_ms'):.0f} ms over {len(ld)} loads, "
          f"{med(ld[1:], 'first_plot_ms'):.0f} ms over the {len(ld) - 1} after the first "
          f"({_each(ld, 'first_plot_ms')}),"
          f" long tasks before it {med(ld, 'busy_before_first_plot_ms'):.0f} ms, {ld[-1]['models']} Bokeh models at "
          f"first plot, settled {med(ld, 'settled_ms'):.0f} ms")
    la = r["load_average"]
    print(f"load average (1, 5, 15 min): {la[0]:.2f} {la[1]:.2f} {la[2]:.2f} on {r['cores']} cores")
    if args.json:
        Path(args.json).write_text(json.dumps(r, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
