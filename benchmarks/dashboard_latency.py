"""Measure the dashboard's page load time and its slider-to-plot latency in headless Chromium.

Starts ``panel serve app`` on a free loopback port (and stops it), opens the
default scenario, then presses ArrowRight on a slider handle ``--samples``
times, waiting after each press until every stage has finished (one change
at a time, as a user watching the plots would).  The latency of a press is
the time from just before the key press to the moment the ``outlet`` data
source in the browser holds the new run, both read from the page's
``performance.now()`` clock.  Page load is measured from navigation start to
the first rendered plot with data, and to the end of all stages.

Run from the repository root::

    .venv/bin/python benchmarks/dashboard_latency.py [--samples 12] [--key lam] [--query "?scenario=fig5"]

Timings depend on the machine's load (other processes share the cores):
say so when you quote them.
"""

from __future__ import annotations

import argparse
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
RENDERED = ("() => { const d = window.Bokeh && Bokeh.documents[0]; if (!d) return false;"
            " const o = d.get_model_by_name('outlet'); return !!o && o.data.t.length > 0 }")
READY = ("() => [...Bokeh.documents[0]._all_models.values()].some(m => m.css_classes &&"
         " m.css_classes.includes('fbr-status') && (m.text || '').includes('ready'))")
VALUE = ("(cls) => { const m = [...Bokeh.documents[0]._all_models.values()]"
         ".find(m => m.css_classes && m.css_classes.includes(cls)); return m ? m.value : null }")
ARM = ("() => { const o = Bokeh.documents[0].get_model_by_name('outlet'); window.__seen = null;"
       " if (!window.__armed) { window.__armed = true;"
       " o.connect(o.properties.data.change, () => { if (window.__seen === null) window.__seen = performance.now(); }); }"
       " return performance.now(); }")


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class NoNewData(RuntimeError):
    """A key press that did not change the outlet data (a refused setting leaves the last good run)."""


def measure(samples: int, key: str, query: str, alternate: bool = False) -> dict:
    from playwright.sync_api import sync_playwright

    port = _port()
    proc = subprocess.Popen([str(ROOT / ".venv" / "bin" / "panel"), "serve", "app", "--address", "127.0.0.1",
                             "--port", str(port), "--allow-websocket-origin", f"127.0.0.1:{port}"], cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
                            env={"MALLOC_ARENA_MAX": "2", "OPENBLAS_NUM_THREADS": "1", **os.environ})  # as scripts/serve.sh
    url = f"http://127.0.0.1:{port}/app{query}"
    try:
        for _ in range(300):
            try:
                urllib.request.urlopen(url, timeout=5).close()  # also warms the server's imports
                break
            except OSError:
                time.sleep(0.2)
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=ARGS)
            loads, readies = [], []
            for _ in range(3):
                page = browser.new_page(viewport={"width": 1400, "height": 1000})
                page.goto(url)
                page.wait_for_function(RENDERED, timeout=120000)
                page.wait_for_function("() => Bokeh.documents[0].is_idle")  # every root view has rendered
                loads.append(page.evaluate("() => performance.now()"))
                page.wait_for_function(READY, timeout=120000)
                readies.append(page.evaluate("() => performance.now()"))
                page.close()
            page = browser.new_page(viewport={"width": 1400, "height": 1000})
            page.goto(url)
            page.wait_for_function(RENDERED, timeout=120000)
            page.wait_for_function(READY, timeout=120000)
            handle = page.locator(f".fbr-{key} .noUi-handle")
            latencies = []
            for i in range(samples):
                handle.focus()
                t0 = page.evaluate(ARM)
                handle.press("ArrowLeft" if alternate and i % 2 else "ArrowRight")
                try:
                    page.wait_for_function("() => window.__seen !== null", timeout=60000)
                except Exception as exc:  # playwright's TimeoutError
                    value = page.evaluate(VALUE, f"fbr-{key}")
                    raise NoNewData(f"press {i + 1} on {key} (now {value}) brought no new outlet data within 60 s: "
                                    "the setting was probably refused (the page says why); try --alternate or "
                                    "another key") from exc
                latencies.append(page.evaluate("() => window.__seen") - t0)
                page.wait_for_function(READY, timeout=120000)
                page.wait_for_timeout(200)
            browser.close()
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(timeout=20)
    return {"latency_ms": latencies, "load_ms": loads, "ready_ms": readies}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=12, help="key presses (at least 10)")
    ap.add_argument("--key", default="lam", help="settings key of the slider to press")
    ap.add_argument("--query", default="", help="URL query, e.g. ?scenario=fig3 (default: the default scenario)")
    ap.add_argument("--alternate", action="store_true",
                    help="press right, left, right, ... (for keys such as p whose higher values are refused; the "
                         "runs after the first two come from the cache)")
    args = ap.parse_args(argv)
    try:
        r = measure(max(10, args.samples), args.key, args.query, args.alternate)
    except NoNewData as exc:
        print(f"dashboard_latency: {exc}", file=sys.stderr)
        return 1
    lat = r["latency_ms"]
    print(f"slider {args.key}, {len(lat)} key presses: median {statistics.median(lat):.0f} ms, "
          f"min {min(lat):.0f} ms, max {max(lat):.0f} ms")
    print("  each (ms): " + " ".join(f"{x:.0f}" for x in lat))
    print(f"page load to first plot with data ({len(r['load_ms'])} loads): median {statistics.median(r['load_ms']):.0f} ms "
          f"({' '.join(f'{x:.0f}' for x in r['load_ms'])})")
    print(f"page load to all stages ready: median {statistics.median(r['ready_ms']):.0f} ms "
          f"({' '.join(f'{x:.0f}' for x in r['ready_ms'])})")
    try:
        print(f"load average (1, 5, 15 min): {' '.join(f'{x:.2f}' for x in os.getloadavg())} on {os.cpu_count()} cores")
    except OSError:
        pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
