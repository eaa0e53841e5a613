"""Screenshots of each dashboard view into assets/ (PNG), from a server this script starts and stops.

Run from the repository root: ``.venv/bin/python scripts/dashboard_screenshots.py``.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]
READY = ("() => window.Bokeh && Bokeh.documents[0] && [...Bokeh.documents[0]._all_models.values()].some("
         "m => m.css_classes && m.css_classes.includes('fbr-status') && (m.text || '').includes('ready'))")

#: the plant view has all its runs and verdicts (or there is none)
PLANT_DONE = ("() => { const m = [...Bokeh.documents[0]._all_models.values()].find(m => m.css_classes &&"
              " m.css_classes.includes('fbr-verdicts-plant')); return !!m && !!m.text && !m.text.includes('computing') }")

#: (file, query, tab, what to do before the shot)
SHOTS = (
    ("dashboard_closed_loop.png", "?scenario=fig8", "Closed loop", None),
    ("dashboard_profiles.png", "?scenario=fig5", "Profiles", "t40"),
    ("dashboard_collocation_vs_fd.png", "?scenario=fig3", "Collocation vs finite differences", None),
    ("dashboard_unstable.png", "?scenario=fig3", "Collocation vs finite differences", "p10"),
)


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def main() -> int:
    from playwright.sync_api import sync_playwright

    port = _port()
    panel = ROOT / ".venv" / "bin" / "panel"
    proc = subprocess.Popen([str(panel), "serve", "app", "--address", "127.0.0.1", "--port", str(port),
                             "--allow-websocket-origin", f"127.0.0.1:{port}"], cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    base = f"http://127.0.0.1:{port}/app"
    try:
        for _ in range(200):
            try:
                urllib.request.urlopen(base, timeout=5).close()
                break
            except OSError:
                time.sleep(0.3)
        out = ROOT / "assets"
        out.mkdir(exist_ok=True)
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=ARGS)
            for name, query, tab, action in SHOTS:
                page = browser.new_page(viewport={"width": 1500, "height": 1150})
                page.goto(base + query)
                page.wait_for_function(READY, timeout=120000)
                if action == "p10":
                    handle = page.locator(".fbr-p .noUi-handle")
                    handle.focus()
                    handle.press("PageUp")
                    handle.press("ArrowRight")
                    page.wait_for_function("() => window.location.search.includes('p=10')", timeout=60000)
                    page.wait_for_function(READY, timeout=120000)
                if tab in ("Closed loop", "Profiles"):
                    # the plant view's runs and verdicts (the first screen's point): wait until they are all in
                    page.wait_for_function(PLANT_DONE, timeout=900000)
                page.get_by_text(tab, exact=True).first.click()
                if action == "t40":
                    # the Fig. 6 instant t = 40 h: step the player back from the end
                    page.locator(".fbr-time button.first").click()
                    for _ in range(40):
                        page.locator(".fbr-time button.next").click()
                        page.wait_for_timeout(30)
                page.wait_for_timeout(1500)
                page.screenshot(path=str(out / name))
                print(out / name)
                page.close()
            browser.close()
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(timeout=20)
    return 0


if __name__ == "__main__":
    sys.exit(main())
