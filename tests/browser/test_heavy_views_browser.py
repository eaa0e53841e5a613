"""Heavy views in headless Chromium: the MPC's stability map on its defaults, and a map too heavy to compute.

The map of the MPC on fig5 sampled every 0.5 h takes about 30 s of CPU (36 points of about 0.6 s on the faithful
plant); it is drawn part by part as its points come.  While the open map is empty or computing the status line
names it and never says "ready"; a map too heavy says in one line which setting makes it so and what value fits.
"""

import time

import pytest

from tests.browser.served import DATA, HAS_SOURCE, STATUS, plain

pytestmark = pytest.mark.browser

MPC = "?scenario=fig5&controller=mpc&Ts=0.5"
MAP_TAB = "Map: closed-loop stability"
#: seconds the MPC map may take on a loaded 2-core machine (about 30 s on a quiet one)
MAP_SECONDS = 180.0


def _note(s) -> str:
    found = s.models("fbr-map-note")
    return plain(found[0]["text"]) if found else ""


def _open_map(s) -> None:
    s.page.get_by_text(MAP_TAB, exact=True).first.click()
    s.page.wait_for_function(HAS_SOURCE, arg="map", timeout=60000)
    # the tab's stage says so at once: from here on the status line describes the map
    s.page.wait_for_function(f"() => !({STATUS})().startsWith('ready')", timeout=30000)


def test_the_mpc_map_draws_on_its_defaults_and_the_status_never_says_ready_while_it_is_empty(session):
    s = session(MPC)
    _open_map(s)
    seen = []  # (cells drawn, status line)
    t0 = time.monotonic()
    while time.monotonic() - t0 < MAP_SECONDS:
        cells, status = len(s.page.evaluate(DATA, ["map", "x"])), plain(s.page.evaluate(STATUS))
        seen.append((cells, status))
        if cells == 36 and status.startswith("ready"):
            break
        time.sleep(0.25)
    took = time.monotonic() - t0
    first = next((i for i, (c, _) in enumerate(seen) if c), None)
    print(f"MPC map: all 36 cells after {took:.1f} s; first cells after {first and first * 0.25:.1f} s of polling; "
          f"statuses {sorted(set(st for _, st in seen))[:6]}")
    assert seen[-1][0] == 36 and seen[-1][1].startswith("ready"), seen[-3:]
    assert [st for c, st in seen if c < 36 and st.startswith("ready")] == []
    assert any(0 < c < 36 for c, _ in seen), "the map was not drawn as its points came"
    assert "of 36 points stable" in _note(s) and "Internal error" not in s.message()
    s.check_clean()


def test_an_mpc_map_or_run_too_heavy_says_in_one_line_which_setting_and_what_fits(session):
    s = session(MPC + "&mpc_N=80")
    _open_map(s)
    s.page.wait_for_function("() => [...Bokeh.documents[0]._all_models.values()].some(m => m.css_classes &&"
                             " m.css_classes.includes('fbr-map-note') && (m.text || '').includes('fits'))",
                             timeout=60000)
    note = _note(s)
    assert note.startswith("No map:") and "mpc_N=80" in note and "mpc_N <= 64 fits" in note and "\n" not in note
    s.page.wait_for_function(f"() => ({STATUS})().includes('no map')", timeout=30000)
    assert plain(s.page.evaluate(STATUS)) == f"{MAP_TAB}: no map, see its note"
    assert len(s.page.evaluate(DATA, ["map", "x"])) == 0 and "Internal error" not in s.message()
    s.check_clean()
    t = session(MPC + "&horizon=10000", ready=False)  # the run itself: refused naming horizon, not Ts
    msg = t.message()
    assert "horizon=10000" in msg and "Change horizon." in msg and "Ts=" not in msg and "\n" not in msg
    t.check_clean()
