"""No URL, setting or closed tab can freeze, exhaust or inject into the served dashboard (headless Chromium).

A module fixture starts ``panel serve app`` on a free loopback port with its
log in a file and always stops it; every page records its requests and
console errors, and the tests check that none left the server (traffic to
127.0.0.1 only, bounded waits).  Heavy runs are computed in child processes
of the server (app.runtime.children.ChildPool); the tests find them in /proc as the
server's grandchildren (the fork server's children).
"""

import html
import os
import re
import signal
import statistics
import subprocess
import time
import urllib.parse
import urllib.request
from pathlib import Path

import pytest
from playwright.sync_api import TimeoutError as PlaywrightTimeout

from fbr_core.experiment.scenarios import SCENARIOS
from fbr_core.experiment.settings import settings_from_json
from tests.browser.served import RENDERED, Session, served_app, stop
from tests.helpers import DIGITS, alive, children, cli_error, grandchildren

pytestmark = pytest.mark.browser

ROOT = Path(__file__).resolve().parents[2]
# the heaviest sampled loop the settings allow (20000 samples) on the Python kernel: about 20 s (the compiled
# kernels run it in 1.2 s, too short to stand for a heavy run)
HEAVY = "?scenario=fig9&Ts=0.01&kernel=python"
SET_SELECT = ("([cls, value]) => { const m = [...Bokeh.documents[0]._all_models.values()].find(m => m.css_classes"
              " && m.css_classes.includes(cls) && m.options !== undefined); m.value = value; }")
# every element of the page, shadow roots included, that shows an image or a link to the address given
LINKED = ("(addr) => { const out = []; const walk = (root) => root.querySelectorAll('*').forEach(e => {"
          " if ((e.tagName === 'IMG' && (e.src || '').includes(addr)) || (e.tagName === 'A' &&"
          " (e.href || '').includes(addr))) out.push(e.outerHTML); if (e.shadowRoot) walk(e.shadowRoot); });"
          " walk(document); return out; }")
# the text of the visible message box (its HTML pane renders in a shadow root)
SHOWN = ("() => { let out = ''; const walk = (root) => root.querySelectorAll('*').forEach(e => {"
         " if (e.classList && e.classList.contains('fbr-alert-danger')) out += e.textContent;"
         " if (e.shadowRoot) walk(e.shadowRoot); }); walk(document); return out; }")
MESSAGE_SHOWN = ("() => [...Bokeh.documents[0]._all_models.values()].some(m => m.css_classes &&"
                 " m.css_classes.includes('fbr-message') && m.visible)")
STATUS = ("() => [...Bokeh.documents[0]._all_models.values()].find(m => m.css_classes &&"
          " m.css_classes.includes('fbr-status')).text")


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    log = tmp_path_factory.mktemp("safety") / "server.log"
    env = {**os.environ, "MALLOC_ARENA_MAX": "2", "OPENBLAS_NUM_THREADS": "1"}  # as scripts/serve.sh
    with open(log, "w") as fh, served_app(stdout=fh, env=env) as srv:
        yield {**srv, "log": log}


def _plain(text: str) -> str:
    """The text of an HTML pane's model: Panel escapes the pane's HTML, whose text the dashboard escaped."""
    return html.unescape(re.sub(r"<[^>]*>", "", html.unescape(text or "")))


def _message(s) -> str:
    m = s.models("fbr-message")[0]
    return _plain(m["text"]) if m["visible"] else ""


def _children(server, timeout=30.0):
    """The server's child computations, waiting up to ``timeout`` for one to start."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        kids = grandchildren(server["proc"].pid)
        if kids:
            return kids
        time.sleep(0.1)
    return []


def _gone_within(pids, timeout) -> float | None:
    start = time.monotonic()
    while time.monotonic() - start < timeout:
        if not alive(pids):
            return time.monotonic() - start
        time.sleep(0.05)
    return None


def _fetch_seconds(url) -> float:
    start = time.monotonic()
    with urllib.request.urlopen(url, timeout=60) as r:
        assert r.status == 200
        r.read()
    return time.monotonic() - start


def _no_traceback(server, since=0):
    text = server["log"].read_text()[since:]
    assert not re.search(r"Traceback|Exception|\bERROR\b", text), text[-3000:]


# ---------------------------------------------------------------- injection

@pytest.mark.parametrize("value", ["![i](http://127.0.0.1:5112/pixel.png)", "[ok](http://127.0.0.1:5112/phish)"])
def test_markdown_in_a_link_is_shown_as_text_and_requests_nothing(session, value):
    s = session("?Z0=" + urllib.parse.quote(value))
    assert value in s.page.evaluate(SHOWN)  # the text itself, literally
    assert s.page.evaluate(LINKED, "127.0.0.1:5112") == []  # no image, no link
    assert not [u for u in s.requests if ":5112" in u]
    s.check_clean()  # every request of the page went to the server itself


# ---------------------------------------------------------------- invalid links

@pytest.mark.parametrize(("query", "argv", "scenario"), [
    ("?scenario=fig8&controller=PI", ["--scenario", "fig8", "--set", "controller=PI"], "fig8"),
    ("?scenario=fig8&method=upwind3", ["--scenario", "fig8", "--set", "method=upwind3"], "fig8"),
    ("?scenario=fig5&plant=Upwind1", ["--scenario", "fig5", "--set", "plant=Upwind1"], "fig5"),
    ("?scenario=nosuch", ["--scenario", "nosuch"], "fig5"),
    ("?lamda=3", ["--set", "lamda=3"], "fig5"),
])
def test_an_invalid_link_gets_the_clis_message_and_good_settings_shown(session, query, argv, scenario):
    s = session(query)
    assert cli_error(*argv).removeprefix("--") in _message(s)
    cfg = SCENARIOS[scenario].settings()
    for key in ("controller", "method", "plant"):
        assert s.value(key) == getattr(cfg, key), key  # the selects show valid values: the scenario's
    s.page.wait_for_function("(q) => window.location.search === q", arg=f"?scenario={scenario}", timeout=10000)
    assert s.data("outlet", "t")[-1] == pytest.approx(cfg.t_end)  # the plots show those settings
    s.press("Sin1")  # the page works, and the next change clears the message
    s.page.wait_for_function(MESSAGE_SHOWN.replace("m.visible)", "!m.visible)"), timeout=30000)
    s.check_clean()


def test_a_5000_digit_value_and_5000_keys_give_one_line_and_no_traceback(session, server):
    since = len(server["log"].read_text())
    s = session("?alpha=" + DIGITS)
    assert "alpha='1111" in _message(s) and "64 characters" in _message(s)
    s.page.wait_for_function("() => window.location.search === '?scenario=fig5'", timeout=10000)
    keys = "?" + "&".join(f"k{i}=1" for i in range(5000))
    assert _fetch_seconds(server["base"] + "/app" + keys) < 10  # an HTTP 200 with the page, not a bare 400
    t = session(keys)
    assert "k0='1' is not allowed: unknown key" in _message(t)
    S = t.data("outlet", "S_out")
    t.press("lam")
    t.wait_change("outlet", "S_out", S)
    _no_traceback(server, since)
    s.check_clean()
    t.check_clean()


# ---------------------------------------------------------------- heavy work

def test_a_refused_heavy_link_answers_at_once_naming_ts_and_t_end(session):
    start = time.monotonic()
    s = session("?scenario=fig9&Ts=0.0021")
    assert time.monotonic() - start < 20
    msg = _message(s)
    assert "Ts=0.0021" in msg and "t_end" in msg and "\n" not in msg
    assert s.value("Ts") == pytest.approx(SCENARIOS["fig9"].settings().Ts)
    s.check_clean()


def test_a_heavy_run_blocks_neither_other_sessions_nor_static_files(session, server):
    base = server["base"]
    start = time.monotonic()
    heavy = session(HEAVY, ready=False, rendered=False)
    assert time.monotonic() - start < 15  # the page comes up at once: the run is not part of the page request
    assert "simulating pi loop" in heavy.page.evaluate(STATUS)
    kids = _children(server)
    assert kids, "the heavy run is not computed in a child process"
    assert _fetch_seconds(base + "/static/js/bokeh.min.js") < 1.0
    assert _fetch_seconds(base + "/app") < 5.0
    other = session(ready=False)  # another user's first plot
    S = other.data("outlet", "S_out")
    other.press("lam")
    other.wait_change("outlet", "S_out", S, timeout=10000)
    assert alive(kids), "the heavy run ended before the other session was measured"
    heavy.page.wait_for_function(RENDERED, timeout=120000)
    assert heavy.data("outlet", "t")[-1] == pytest.approx(200.0)
    heavy.check_clean()
    other.check_clean()


def test_a_newer_setting_kills_the_older_work_and_a_closed_page_kills_its_own(session, server):
    s = session(HEAVY, ready=False, rendered=False)
    kids = _children(server)
    assert kids
    s.page.evaluate(SET_SELECT, ["fbr-controller", "open"])  # a newer, light setting
    took = _gone_within(kids, 3.0)
    assert took is not None, "the older run's child kept computing"
    s.page.wait_for_function(RENDERED, timeout=30000)
    s.page.wait_for_function("() => window.location.search.includes('controller=open')", timeout=10000)
    s.check_clean()
    # its companions, the PI and adaptive loops sampled every 0.01 h, are heavy too: children again
    kids = _children(server)
    assert kids
    s.close()  # the tab is closed
    closed = _gone_within(kids, 5.0)
    assert closed is not None, "a closed page's runs kept computing"
    print(f"older run's child stopped {took:.2f} s after the newer setting; a closed page's {closed:.2f} s after")


def test_sigterm_stops_the_server_promptly_while_a_heavy_run_computes(browser):
    with served_app() as srv:
        s = Session(browser, srv, HEAVY, ready=False, rendered=False)
        kids = _children(srv)
        assert kids
        tree = [srv["proc"].pid, *grandchildren(srv["proc"].pid), *kids]
        start = time.monotonic()
        os.kill(srv["proc"].pid, signal.SIGTERM)  # the server only, not its process group
        srv["proc"].wait(timeout=30)
        took = time.monotonic() - start
        left = _gone_within(tree, 5.0)
        s.close()
        stop(srv["proc"])
    print(f"SIGTERM to exit: {took:.2f} s; every child gone {left:.2f} s later")
    assert took < 5.0 and left is not None


# ---------------------------------------------------------------- downloads

def test_after_a_refused_setting_both_downloads_describe_the_last_good_run(session, tmp_path):
    s = session("?scenario=fig3")
    good = s.data("outlet", "S_out")
    s.press("p", "PageUp")  # p = 4 -> 9: unstable, refused
    try:  # a key press on a page that has just rendered can be lost under load: press again only then
        s.page.wait_for_function("() => [...Bokeh.documents[0]._all_models.values()].some(m => m.css_classes"
                                 " && m.css_classes.includes('fbr-p') && m.value === 9)", timeout=10000)
    except PlaywrightTimeout:
        s.press("p", "PageUp")
    try:
        s.page.wait_for_function(MESSAGE_SHOWN, timeout=60000)
    except PlaywrightTimeout:
        pytest.fail(f"no message 60 s after p = 4 -> 9: p = {s.value('p')}, status {s.page.evaluate(STATUS)!r}")
    assert s.value("p") == 9 and "both downloads" in _message(s)
    note = s.models("fbr-downloads-note")[0]
    assert note["visible"] and "p=4" in _plain(note["text"])
    with s.page.expect_download() as dl:
        s.page.locator(".fbr-download-csv button").click()
    csv = Path(dl.value.path()).read_text().splitlines()
    assert len(csv) == len(good) + 1 and float(csv[-1].split(",")[1]) == pytest.approx(good[-1], rel=1e-9)
    with s.page.expect_download() as dl:
        s.page.locator(".fbr-download-json button").click()
    text = Path(dl.value.path()).read_text()
    assert settings_from_json(text) == SCENARIOS["fig3"].settings()  # p = 4, the run the CSV holds
    path = tmp_path / "settings.json"
    path.write_text(text)
    fbr = ROOT / ".venv" / "bin" / "fbr"
    out = subprocess.run([str(fbr) if fbr.exists() else "fbr", "simulate", "--settings", str(path), "--out", "-"],
                         capture_output=True, text=True, timeout=120, check=False)
    assert out.returncode == 0, out.stderr
    assert out.stdout.splitlines()[-1] == csv[-1]
    s.check_clean()


# ---------------------------------------------------------------- soak: one heavy session beside a light one

def _ticks(pid) -> int:
    """CPU clock ticks of ``pid`` and of its reaped children (utime, stime, cutime, cstime)."""
    try:
        f = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0
    return sum(int(x) for x in f[11:15])


def _tree_cpu(pid) -> int:
    """Ticks of the server, its children (the fork server) and grandchildren (the computations)."""
    return _ticks(pid) + sum(_ticks(c) for c in children(pid)) + sum(_ticks(g) for g in grandchildren(pid))


def _cpu_share(pid, seconds=1.0) -> float:
    """Cores the server, its fork server and their children used over ``seconds``."""
    a, t0 = _tree_cpu(pid), time.monotonic()
    time.sleep(seconds)
    return (_tree_cpu(pid) - a) / os.sysconf("SC_CLK_TCK") / (time.monotonic() - t0)


def _rss_mb(pid) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    raise RuntimeError("no VmRSS")


def _first_plot(browser, srv) -> float:
    start = time.monotonic()
    s = Session(browser, srv, ready=False)
    took = time.monotonic() - start
    s.close()
    return took


def _key_presses(s, count=2) -> list:
    """Seconds from a key press to new outlet data, each press from a settled session (every stage of the
    previous change done: else a press that lands while the last one's comparison still computes measures
    that work too, and the figures split into 0.3-0.5 s and 1.3-2.3 s)."""
    out = []
    for _ in range(count):
        s.wait_ready(timeout=120000)
        S = s.data("outlet", "S_out")
        start = time.monotonic()
        s.press("lam")  # lam up by 0.1: a new run each time
        s.wait_change("outlet", "S_out", S, timeout=60000)
        out.append(time.monotonic() - start)
        time.sleep(0.3)
    return out


def measure_heavy_beside_light(browser, srv, pairs=3) -> dict:
    """Idle and loaded figures of a light session (first plot, key-press latency) and the server's recovery.

    The figures are taken in pairs, idle then beside a heavy session
    (the heaviest sampled loop: 20000 samples, a new Ts each time so that
    none comes from the cache), so that a change of the machine's load
    between the two weighs on both.
    """
    pid = srv["proc"].pid
    _first_plot(browser, srv)  # warm-up: imports, caches, the fork server
    time.sleep(2.0)
    idle_cpu, rss0 = _cpu_share(pid), _rss_mb(pid)
    light = Session(browser, srv)
    idle, loaded = {"first_plot": [], "keys": []}, {"first_plot": [], "keys": []}
    still, loaded_cpu, recovered = True, [], []
    for i in range(pairs):
        idle["first_plot"].append(_first_plot(browser, srv))
        idle["keys"] += _key_presses(light)
        heavy = Session(browser, srv, f"?scenario=fig9&Ts={0.01 + 0.0001 * i:.4f}&kernel=python", ready=False, rendered=False)
        kids = _children(srv)
        loaded["first_plot"].append(_first_plot(browser, srv))
        loaded["keys"] += _key_presses(light)
        loaded_cpu.append(_cpu_share(pid, 0.5))
        still = still and bool(alive(kids))
        start = time.monotonic()
        heavy.close()
        while _cpu_share(pid, 0.5) > max(0.1, 2 * idle_cpu) and time.monotonic() - start < 30:
            pass
        recovered.append(time.monotonic() - start)  # from the close to the server's idle CPU
    light.close()
    return {"idle_first_plot_s": round(statistics.median(idle["first_plot"]), 2),
            "loaded_first_plot_s": round(statistics.median(loaded["first_plot"]), 2),
            "idle_key_s": round(statistics.median(idle["keys"]), 3),
            "loaded_key_s": round(statistics.median(loaded["keys"]), 3),
            "heavy_still_running": still, "idle_cpu_cores": round(idle_cpu, 3),
            "loaded_cpu_cores": round(statistics.median(loaded_cpu), 3),
            "cpu_idle_after_close_s": round(max(recovered), 2),
            "rss_baseline_mb": round(rss0, 1), "rss_after_close_mb": round(_rss_mb(pid), 1),
            "load_average": Path("/proc/loadavg").read_text().split()[:3], "raw": {"idle": idle, "loaded": loaded}}


def _pooled(a: dict, b: dict) -> dict:
    """The figures of two measurements together: medians of all their raw figures, the worse of the others."""
    raw = {side: {k: a["raw"][side][k] + b["raw"][side][k] for k in a["raw"][side]} for side in ("idle", "loaded")}
    return {**b, "raw": raw, "heavy_still_running": a["heavy_still_running"] and b["heavy_still_running"],
            "cpu_idle_after_close_s": max(a["cpu_idle_after_close_s"], b["cpu_idle_after_close_s"]),
            "rss_baseline_mb": a["rss_baseline_mb"],
            **{f"{side}_{what}": round(statistics.median(raw[side][key]), 3)
               for side in ("idle", "loaded") for what, key in (("first_plot_s", "first_plot"), ("key_s", "keys"))}}


@pytest.mark.slow
def test_a_heavy_session_leaves_a_light_one_within_twice_its_idle_figures(browser, tmp_path):
    """Measured (this 2-core machine, while two other test suites kept both cores busy, load average 4):
    first plot 4.4 s idle, 5.9 s beside the heavy session; key press 0.52 s idle, 0.71 s beside it; the heavy child
    used 0.97 cores; the server's CPU idle 1.7 s after the close; RSS 152 MB at the start, 225 MB at the end.
    With the heavy run in the server's threads instead (FBR_DASHBOARD_CHILDREN=0): 3.98 -> 5.51 s and
    0.48 -> 0.78 s (1.6x), idle 3.3 s after the close."""
    # without the plant view: it gives the light session a heavy stage of its own after every press (in a child
    # that queues for the one slot behind the heavy session's), so the CPU after the close and the heavy run's end
    # would measure the light session's own plant runs; with it the key press was 0.25 -> 0.35 s (1.38x) and the
    # first plot 2.45 -> 3.85 s (1.57x)
    env = {**os.environ, "MALLOC_ARENA_MAX": "2", "OPENBLAS_NUM_THREADS": "1", "FBR_DASHBOARD_PLANT": "0"}
    with open(tmp_path / "server.log", "w") as fh, served_app(stdout=fh, env=env) as srv:
        m = measure_heavy_beside_light(browser, srv)
        if m["loaded_key_s"] > 2 * m["idle_key_s"] or m["loaded_first_plot_s"] > 2 * m["idle_first_plot_s"]:
            # three pairs give six presses a side, whose medians move by tens of percent with the machine's other
            # load: measure three more pairs and judge the medians of all (the first figures are printed too)
            print("heavy beside light, first three pairs:", m)
            m = _pooled(m, measure_heavy_beside_light(browser, srv))
    print("heavy beside light:", m)
    assert m["heavy_still_running"], m
    assert m["loaded_first_plot_s"] <= 2 * m["idle_first_plot_s"], m
    assert m["cpu_idle_after_close_s"] <= 5.0, m
    assert m["rss_after_close_mb"] - m["rss_baseline_mb"] < 200.0, m
    assert m["loaded_key_s"] <= 2 * m["idle_key_s"], m
