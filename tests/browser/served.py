"""The served dashboard for the browser tests: start `panel serve app` on a free loopback port and always stop
it (:func:`served_app`), and drive one page of it in headless Chromium (:class:`Session`, with the JavaScript
snippets it evaluates and the names of the dashboard's controls)."""

import contextlib
import html
import re
import os
import signal
import socket
import subprocess
import time
import urllib.request
from pathlib import Path

from app.views.sidebar import COLLAPSED_GROUPS

ROOT = Path(__file__).resolve().parents[2]

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]

SLIDERS = ["alpha", "beta", "p", "N", "lam", "omega", "gamma", "Gamma0", "kd_ctrl", "Kp", "Ti", "Ts", "Fmin", "Fmax",
           "S_star1", "S_star_t", "Sin1", "Sin_t0", "Sin_t1", "t_end", "plant_p", "plant_N"]
# JavaScript helpers: data of a named source; the Bokeh models carrying a CSS class
DATA = "([name, col]) => Array.from(Bokeh.documents[0].get_model_by_name(name).data[col])"
BY_CLASS = ("(cls) => [...Bokeh.documents[0]._all_models.values()]"
            ".filter(m => m.css_classes && m.css_classes.includes(cls))"
            ".map(m => ({value: m.value ?? null, text: m.text ?? null, visible: m.visible}))")
RENDERED = ("() => { const d = window.Bokeh && Bokeh.documents[0]; if (!d) return false;"
            " const o = d.get_model_by_name('outlet'); return !!o && o.data.t.length > 0 &&"
            " document.querySelectorAll('canvas').length + [...document.querySelectorAll('*')]"
            ".filter(e => e.shadowRoot).length > 0 }")
HAS_SOURCE = "(name) => !!(window.Bokeh && Bokeh.documents[0] && Bokeh.documents[0].get_model_by_name(name))"
FILLED = ("(name) => { const m = window.Bokeh && Bokeh.documents[0] && Bokeh.documents[0].get_model_by_name(name);"
          " return !!m && m.data[Object.keys(m.data)[0]].length > 0 }")
#: the sources of the views that start hidden, and the tab that brings each to the page
TAB_OF_SOURCE = {"profile": "Profiles", "nodes": "Profiles", "heatmap": "Profiles",
                 "compare": "Collocation vs finite differences",
                 "spectrum_collocation": "Collocation vs finite differences",
                 "spectrum_fd": "Collocation vs finite differences",
                 "spectrum_zero": "Collocation vs finite differences",
                 "map": "Map: closed-loop stability", "map_point": "Map: closed-loop stability",
                 "benchmark": "Benchmark", "benchmark_ratios": "Benchmark"}
#: the status line's text as the model holds it (HTML-escaped; :func:`plain` reads it)
STATUS = ("() => [...Bokeh.documents[0]._all_models.values()].find(m => m.css_classes &&"
          " m.css_classes.includes('fbr-status')).text || ''")
READY = ("() => [...Bokeh.documents[0]._all_models.values()].some(m => m.css_classes &&"
         " m.css_classes.includes('fbr-status') && (m.text || '').includes('ready'))")


def plain(text: str) -> str:
    """A model's HTML text as plain text (tags dropped, entities unescaped)."""
    return html.unescape(re.sub(r"<[^>]*>", "", html.unescape(text or "")))


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def served_app(stdout=subprocess.PIPE, env=None, timeout=60.0, serve_args=(), app_args=()):
    """Yield ``{"base", "port", "proc"}`` of a running `panel serve app`; stop its process group afterwards.

    ``stdout`` receives the server's output and log (a file, or a pipe by default); ``serve_args`` go to
    ``panel serve`` (``--num-procs 2``), ``app_args`` to the app after ``--args`` (``--scheduler ADDRESS``).
    """
    port = free_port()
    panel = ROOT / ".venv" / "bin" / "panel"
    # --setup: the server-wide settings before the first request, as scripts/serve.sh starts it (app/main.py)
    cmd = [str(panel) if panel.exists() else "panel", "serve", "app", "--setup", "app/main.py", "--address",
           "127.0.0.1", "--port", str(port), "--allow-websocket-origin", f"127.0.0.1:{port}", *serve_args,
           *(("--args", *app_args) if app_args else ())]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=stdout, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True, env=env)
    base = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + timeout
        while True:
            try:
                with urllib.request.urlopen(base + "/app", timeout=5) as r:
                    if r.status == 200:
                        break
            except OSError:
                pass
            if proc.poll() is not None or time.monotonic() > deadline:
                out = proc.stdout.read() if stdout is subprocess.PIPE and proc.stdout else ""
                raise RuntimeError("panel serve did not answer: " + out)
            time.sleep(0.3)
        yield {"base": base, "port": port, "proc": proc}
    finally:
        stop(proc)


def stop(proc, timeout: float = 10.0) -> None:
    """SIGTERM to the server's process group (the server, its fork server and children), SIGKILL after ``timeout``;
    a group already gone (a test stopped the server itself) is fine."""
    try:
        os.killpg(proc.pid, signal.SIGTERM)
    except ProcessLookupError:
        pass
    try:
        proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    try:  # a child the server left behind
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass


def open_collapsed(page):
    """Open every control group that starts collapsed, and wait for their sliders to reach the page."""
    for title in COLLAPSED_GROUPS:
        header = page.get_by_text(title, exact=True)
        if header.count():
            header.first.click()
    page.wait_for_function("(keys) => keys.every(k => [...Bokeh.documents[0]"
                           "._all_models.values()].some(m => m.css_classes && m.css_classes.includes('fbr-' + k)))",
                           arg=SLIDERS, timeout=30000)


class Session:
    """One browser context and page with its request and console log."""

    def __init__(self, browser, server, query="", ready=True, rendered=True):
        self.server = server
        self.ctx = browser.new_context(accept_downloads=True, viewport={"width": 1400, "height": 1000})
        self.page = self.ctx.new_page()
        self.requests, self.errors = [], []
        self.page.on("request", lambda r: self.requests.append(r.url))
        self.page.on("console", lambda m: self.errors.append(m.text) if m.type == "error" else None)
        self.page.on("pageerror", lambda e: self.errors.append(str(e)))
        self._cards_open = False
        self.page.goto(server["base"] + "/app" + query)
        self.page.wait_for_function(RENDERED if rendered else "() => window.Bokeh && Bokeh.documents.length > 0",
                                    timeout=60000)
        if ready:
            self.wait_ready()

    def wait_ready(self, timeout=60000):
        self.page.wait_for_function(READY, timeout=timeout)

    def data(self, name, col):
        if name in TAB_OF_SOURCE and not self.page.evaluate(HAS_SOURCE, name):
            self.open_tab(TAB_OF_SOURCE[name])  # a view's figures reach the page when it is first opened
        return self.page.evaluate(DATA, [name, col])

    def open_tab(self, title, source=None):
        """Click the tab ``title`` and wait for its first source to be on the page."""
        self.page.get_by_text(title, exact=True).first.click()
        name = source or next((n for n, t in TAB_OF_SOURCE.items() if t == title), None)
        if name is not None:
            self.page.wait_for_function(FILLED, arg=name, timeout=60000)

    def open_cards(self):
        """Open every control group that starts collapsed (its widgets reach the page on first opening)."""
        if self._cards_open:
            return
        self._cards_open = True
        open_collapsed(self.page)

    def models(self, cls):
        found = self.page.evaluate(BY_CLASS, cls)
        if not found and cls.startswith("fbr-") and not self._cards_open:
            self.open_cards()
            found = self.page.evaluate(BY_CLASS, cls)
        return found

    def value(self, key):
        return self.models(f"fbr-{key}")[0]["value"]

    def press(self, key, button="ArrowRight"):
        handle = self.page.locator(f".fbr-{key} .noUi-handle")
        if not handle.count():
            self.open_cards()
        handle.focus()
        handle.press(button)

    def wait_change(self, name, col, before, timeout=30000):
        self.page.wait_for_function(
            "([name, col, before]) => { const d = Bokeh.documents[0].get_model_by_name(name).data[col];"
            " return d.length !== before.length || Array.from(d).some((v, i) => v !== before[i]) }",
            arg=[name, col, before], timeout=timeout)

    def message(self):
        """The visible error message as plain text (the model holds it HTML-escaped)."""
        m = self.models("fbr-message")[0]
        return html.unescape(html.unescape(m["text"])) if m["visible"] else ""

    def check_clean(self):
        port = self.server["port"]
        own = (f"http://127.0.0.1:{port}/", f"ws://127.0.0.1:{port}/", f"blob:http://127.0.0.1:{port}/", "data:")
        outside = [u for u in self.requests if not u.startswith(own)]
        assert outside == [], f"requests outside the server: {outside}"
        assert self.errors == [], f"console errors: {self.errors}"

    def close(self):
        self.ctx.close()
