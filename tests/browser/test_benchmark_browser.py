"""The Benchmark view in headless Chromium: the MPC's row on fbr-bench-1 comes beside the open loop's and the
reference PI's, the status line says "ready" only once the whole row is on the page, a move of one of the
controller's keys gives its new row, and the report downloads as a page that fetches nothing."""

import re
import time

import pytest

from tests.browser.served import DATA, HAS_SOURCE, STATUS, plain

pytestmark = pytest.mark.browser

MPC = "?scenario=fig5&controller=mpc&Ts=0.5"
#: seconds the 36 runs may take on a loaded 2-core machine (about 13 s on a quiet one)
ROW_SECONDS = 240.0


def _watch(s, done) -> tuple[float, list]:
    """Poll the table and the status line until ``done(table, status)``: the seconds and every (rows complete,
    status) seen."""
    seen, t0 = [], time.monotonic()
    while time.monotonic() - t0 < ROW_SECONDS:
        table = {c: s.page.evaluate(DATA, ["benchmark", c]) for c in ("entry", "overall", "setpoint/Pe50")}
        status = plain(s.page.evaluate(STATUS))
        complete = len(table["entry"]) == 3 and "..." not in table["overall"]
        seen.append((complete, status))
        if done(table, status):
            return time.monotonic() - t0, seen
        time.sleep(0.25)
    raise AssertionError(f"no row after {ROW_SECONDS} s: {seen[-3:]}")


def _row_done(table, status) -> bool:
    return len(table["entry"]) == 3 and "..." not in table["overall"] and status.startswith("ready")


def test_the_mpc_row_comes_beside_the_open_loop_and_the_reference_pi_and_ready_waits_for_it(session):
    s = session(MPC)
    s.page.get_by_text("Benchmark", exact=True).first.click()
    s.page.wait_for_function(HAS_SOURCE, arg="benchmark", timeout=60000)
    took, seen = _watch(s, _row_done)
    table = {c: s.page.evaluate(DATA, ["benchmark", c]) for c in ("entry", "overall", "vs_pi")}
    print(f"benchmark row of the MPC after {took:.1f} s; statuses {sorted(set(st for _, st in seen))[:5]}")
    assert table["entry"] == ["mpc", "pi_reference", "open"] and table["overall"][2] == "1"
    assert float(table["overall"][0]) < float(table["overall"][1]) < 1 and table["vs_pi"][1] == "1"
    assert [st for done, st in seen if not done and st.startswith("ready")] == []
    assert len(s.page.evaluate(DATA, ["benchmark_ratios", "x"])) == 24
    note = plain(s.models("fbr-benchmark-note")[0]["text"])
    assert note.startswith("mpc (horizon = 30") and "on fbr-bench-1: overall" in note
    with s.page.expect_download() as got:
        s.page.locator(".fbr-benchmark-report button").click()
    page = open(got.value.path(), encoding="utf-8").read()
    assert got.value.suggested_filename == "benchmark.html" and "Benchmark fbr-bench-1" in page
    assert re.findall(r"<script[^>]*\ssrc=", page) == []

    before = table["overall"][0]
    s.press("move_penalty", "ArrowLeft")
    took2, seen2 = _watch(s, lambda t, st: _row_done(t, st) and t["overall"][t["entry"].index("mpc")] != before)
    print(f"new row {took2:.1f} s after a move-penalty press")
    assert [st for done, st in seen2[1:] if not done and st.startswith("ready")] == []
    assert "Internal error" not in s.message()
    s.check_clean()
