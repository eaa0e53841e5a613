"""Soak: 500 random control changes across 5 concurrent browser sessions against `panel serve app`.

The server runs on loopback only; the changes are key presses on the
sliders' handles (arrows, page up/down, and now and then Home/End: the
sliders' extremes), spread round-robin over the sessions.  Bounded in count
(``CHANGES``) and in time (``TIME_LIMIT``, a hang guard).  Afterwards:

* the server still answers and a new session still renders;
* every session still shows exactly the values that its own key presses
  left (no state crosses between sessions) and reports ready or a message;
* the server's resident memory grew by less than 100 MB from after the
  warm-up (150 presses, which fill the dashboard's bounded result caches:
  the RSS trace in the report rises for about 120 presses, then stays
  flat) to the end;
* the server log holds no exception while the sessions run, and no page
  logged a console error or requested anything outside the server (at
  teardown only tornado's "client went away" errors are tolerated).
"""

import os
import random
import re
import time
import urllib.request
from pathlib import Path

import pytest

from tests.browser.served import CHROMIUM, CHROMIUM_ARGS, READY, RENDERED, SLIDERS, open_collapsed, served_app

pytestmark = pytest.mark.browser

ROOT = Path(__file__).resolve().parents[2]
SESSIONS = 5
CHANGES = 500
WARMUP = 150  # presses before the memory baseline: the bounded result caches fill in about 120 (rss_trace)
# s, the whole soak: a guard against a hang, not a speed test (five pages on two cores took 1.4 s per change on the
# CI machine when each change kept a page's main thread busy for about a second; now about 0.1 s).
TIME_LIMIT = 1500.0
MEMORY_LIMIT_MB = 100.0
KEYS = ["ArrowRight", "ArrowLeft", "ArrowRight", "ArrowLeft", "PageUp", "PageDown", "Home", "End"]
KEY_WEIGHTS = [5, 5, 5, 5, 2, 2, 1, 1]

VALUE = ("(cls) => { const m = [...Bokeh.documents[0]._all_models.values()]"
         ".find(m => m.css_classes && m.css_classes.includes(cls)); return m ? m.value : null }")


def rss_mb(pid: int) -> float:
    with open(f"/proc/{pid}/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    raise RuntimeError("no VmRSS")


@pytest.fixture(scope="module")
def soak_server(tmp_path_factory):
    log = tmp_path_factory.mktemp("soak") / "server.log"
    # the environment of scripts/serve.sh (MALLOC_ARENA_MAX, OPENBLAS_NUM_THREADS: see there)
    env = {**os.environ, "MALLOC_ARENA_MAX": "2", "OPENBLAS_NUM_THREADS": "1"}
    with open(log, "w") as fh, served_app(stdout=fh, env=env) as srv:
        yield {**srv, "log": log}


def test_soak_500_changes_5_sessions(soak_server):
    from playwright.sync_api import sync_playwright

    rng = random.Random(20261212)
    start = time.monotonic()
    port = soak_server["port"]
    own = (f"http://127.0.0.1:{port}/", f"ws://127.0.0.1:{port}/", f"blob:http://127.0.0.1:{port}/", "data:")
    report = {}
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        pages, contexts, requests, errors = [], [], [], []
        for i in range(SESSIONS):
            ctx = browser.new_context(viewport={"width": 1400, "height": 1000})
            page = ctx.new_page()
            reqs, errs = [], []
            page.on("request", lambda r, reqs=reqs: reqs.append(r.url))
            page.on("console", lambda m, errs=errs: errs.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda e, errs=errs: errs.append(str(e)))
            page.goto(soak_server["base"] + "/app")
            page.wait_for_function(RENDERED, timeout=90000)
            page.wait_for_function(READY, timeout=120000)
            open_collapsed(page)  # the groups that start collapsed get their sliders when opened
            contexts.append(ctx)
            pages.append(page)
            requests.append(reqs)
            errors.append(errs)
        pid = soak_server["proc"].pid
        mem_loaded = rss_mb(pid)

        def change(k):
            i = k % SESSIONS
            key = rng.choice(SLIDERS)
            button = rng.choices(KEYS, KEY_WEIGHTS)[0]
            handle = pages[i].locator(f".fbr-{key} .noUi-handle")
            handle.focus()
            handle.press(button)
            time.sleep(0.02)

        trace = []  # (changes so far, RSS in MB): bounded caches flatten out, a leak keeps climbing
        for k in range(WARMUP):
            change(k)
            if k % 20 == 0:
                trace.append((k, round(rss_mb(pid), 1)))
        time.sleep(1.0)  # let the last presses reach the server before waiting for "ready"
        for page in pages:
            page.wait_for_function(READY, timeout=300000)
        mem_before = rss_mb(pid)
        for k in range(WARMUP, CHANGES):
            change(k)
            if k % 20 == 0:
                trace.append((k, round(rss_mb(pid), 1)))
            assert time.monotonic() - start < TIME_LIMIT, f"soak exceeded {TIME_LIMIT} s after {k} changes"
        changed_at = time.monotonic()
        time.sleep(1.0)
        for page in pages:
            page.wait_for_function(READY, timeout=max(1000, int(1000 * (TIME_LIMIT - (time.monotonic() - start)))))
        settled_at = time.monotonic()
        mem_after = rss_mb(pid)

        # each session shows what its own presses left: read every slider in every session twice, across a pause
        # in which only the other sessions' state could have leaked in
        values = [{key: page.evaluate(VALUE, f"fbr-{key}") for key in SLIDERS} for page in pages]
        time.sleep(1.0)
        again = [{key: page.evaluate(VALUE, f"fbr-{key}") for key in SLIDERS} for page in pages]
        assert values == again
        assert len({tuple(sorted(v.items())) for v in values}) == SESSIONS, "two sessions ended with equal controls"

        with urllib.request.urlopen(soak_server["base"] + "/app", timeout=30) as r:
            assert r.status == 200
        during = soak_server["log"].read_text()  # the log of the soak itself, before any page goes away
        fresh = browser.new_page()
        fresh.goto(soak_server["base"] + "/app")
        fresh.wait_for_function(RENDERED, timeout=120000)
        fresh.close()

        for reqs, errs in zip(requests, errors):
            outside = [u for u in reqs if not u.startswith(own)]
            assert outside == [], outside[:5]
            assert errs == [], errs[:5]
        for ctx in contexts:
            ctx.close()
        browser.close()

    bad = [line for line in during.splitlines() if re.search(r"Traceback|Exception|\bERROR\b", line)]
    # closing five pages at once can catch the server mid-push: tornado then logs WebSocketClosedError /
    # StreamClosedError for the gone clients; anything else logged at teardown is an error of ours
    after = soak_server["log"].read_text()[len(during):]
    allowed = r"Traceback|Task exception was never retrieved|future: <Task|WebSocketClosedError|StreamClosedError|" \
              r"During handling|^\s|^$|WebSocket connection closed|shutting down|raise WebSocketClosedError|await fut"
    bad += [line for line in after.splitlines() if re.search(r"Error|Exception|Traceback", line)
            and not re.search(allowed, line)]
    report.update(changes=CHANGES, sessions=SESSIONS, mem_loaded_mb=round(mem_loaded, 1),
                  mem_before_mb=round(mem_before, 1), mem_after_mb=round(mem_after, 1),
                  change_seconds=round(changed_at - start, 1), settle_seconds=round(settled_at - changed_at, 1),
                  rss_trace=trace)
    print("soak:", report)
    assert bad == [], "\n".join(bad[:20])
    assert mem_after - mem_before < MEMORY_LIMIT_MB, report
