"""The served dashboard in headless Chromium: rendering, live updates, bad settings, sessions, offline.

A module fixture starts ``panel serve app`` on a free loopback port and
always stops it; every page records its requests and console errors, and
each test checks that none left the server and none was an error.
"""

import html
import subprocess
import time
import urllib.request
from pathlib import Path

import pytest

from fbr_core.experiment.scenarios import SCENARIOS
from fbr_core.experiment.settings import settings_from_json
from tests.browser.served import SLIDERS, Session

pytestmark = pytest.mark.browser

ROOT = Path(__file__).resolve().parents[2]
SELECTS = ["method", "controller", "plant", "scenario", "fd_scheme"]

@pytest.fixture(scope="module")
def default_page(browser, server):
    """One page on the default scenario, for the tests that only look."""
    s = Session(browser, server)
    yield s
    s.close()


def test_page_renders_the_default_scenario(default_page):
    s = default_page
    t, S = s.data("outlet", "t"), s.data("outlet", "S_out")
    cfg = SCENARIOS["fig5"].settings()
    assert t[0] == 0.0 and t[-1] == pytest.approx(cfg.t_end)
    assert len(S) == len(t) == round(cfg.t_end / cfg.dt_out) + 1
    assert S[int(95 / cfg.dt_out)] == pytest.approx(0.26, abs=2e-3)  # tracks S* = 0.26 g/l set at 24 h
    assert len(s.data("profile", "z")) == 101 and len(s.data("nodes", "z")) == 6
    assert len(s.data("compare", "S_ref")) == len(t)
    assert "minimum phase" in s.models("fbr-verdicts-closed-loop")[0]["text"]
    assert s.message() == ""
    s.check_clean()


def test_every_listed_control_exists(default_page):
    s = default_page
    s.open_cards()
    for key in SLIDERS:
        assert s.page.locator(f".fbr-{key}").count() == 1, key
        assert s.page.locator(f".fbr-{key} .noUi-handle").count() == 1, key
    for key in SELECTS:
        assert s.page.locator(f".fbr-{key} select").count() == 1, key
    s.check_clean()


def test_moving_lam_and_p_changes_the_data_and_the_url(session):
    s = session(ready=False)
    S0, rho0 = s.data("outlet", "S_out"), s.data("outlet", "rho_hat")
    s.press("lam")
    s.wait_change("outlet", "S_out", S0)
    assert s.value("lam") == pytest.approx(2.1)
    assert s.data("outlet", "rho_hat") != rho0
    s.page.wait_for_function("() => window.location.search.includes('lam=2.1')")
    prof = s.data("profile", "S")
    s.press("p")
    s.page.wait_for_function("() => Bokeh.documents[0].get_model_by_name('nodes').data.z.length === 7")
    assert s.data("profile", "S") != prof
    s.page.wait_for_function("() => window.location.search.includes('p=5')")
    s.wait_ready()
    # the link reproduces the view in a new session
    url = s.page.url
    assert "p=5" in url and "lam=2.1" in url
    again = session(url[url.index("?"):])
    assert again.value("lam") == pytest.approx(2.1) and again.value("p") == 5
    s.open_tab("Closed loop")  # a hidden view's figures are off the page: the outlet comes back with its view
    s.page.wait_for_timeout(500)
    assert again.data("outlet", "S_out") == pytest.approx(s.data("outlet", "S_out"), abs=1e-12, nan_ok=True)
    s.check_clean()
    again.check_clean()


def test_preset_switch_sets_the_controls(session):
    s = session(ready=False)
    s.page.locator(".fbr-scenario select").select_option(label="fig9: Fig. 9")
    cfg = SCENARIOS["fig9"].settings()
    s.page.wait_for_function("(t_end) => { const t = Bokeh.documents[0].get_model_by_name('outlet').data.t;"
                             " return t[t.length - 1] === t_end }", arg=cfg.t_end, timeout=60000)
    assert "scenario=fig9" in s.page.url
    assert s.value("controller") == "pi"
    assert s.value("Kp") == pytest.approx(cfg.Kp) and s.value("Ti") == pytest.approx(cfg.Ti)
    assert s.value("Ts") == pytest.approx(cfg.Ts) and s.value("t_end") == pytest.approx(cfg.t_end)
    s.check_clean()


def test_unstable_setting_shows_the_message_and_the_page_keeps_working(session):
    s = session("?scenario=fig3", ready=False)
    good = s.data("outlet", "S_out")
    s.press("p", "PageUp")  # p = 4 -> 9
    s.page.wait_for_function("() => [...Bokeh.documents[0]._all_models.values()].some(m => m.css_classes &&"
                             " m.css_classes.includes('fbr-message') && m.visible)", timeout=30000)
    assert s.value("p") == 9
    msg = s.message()
    assert "Unstable discretisation" in msg and "p=9" in msg and "use p <= 7" in msg and "last good run" in msg
    assert s.data("outlet", "S_out") == good  # the last good plots stay
    s.press("p", "PageDown")  # back to p = 4: the message goes and the session works
    s.page.wait_for_function("() => [...Bokeh.documents[0]._all_models.values()].some(m => m.css_classes &&"
                             " m.css_classes.includes('fbr-message') && !m.visible)", timeout=30000)
    s.press("Sin1")
    s.wait_change("outlet", "S_out", good)
    s.check_clean()


def test_two_sessions_are_independent(session):
    a, b = session(ready=False), session(ready=False)
    Sb = b.data("outlet", "S_out")
    Sa = a.data("outlet", "S_out")
    assert Sa == Sb
    a.press("lam", "ArrowLeft")
    a.wait_change("outlet", "S_out", Sa)
    time.sleep(0.5)
    assert b.data("outlet", "S_out") == Sb
    assert b.value("lam") == pytest.approx(2.0) and a.value("lam") == pytest.approx(1.9)
    assert "lam" not in b.page.url
    a.check_clean()
    b.check_clean()


def test_downloads_give_the_run_and_settings_fbr_accepts(session, tmp_path):
    s = session("?scenario=fig8", ready=False)
    with s.page.expect_download() as dl:
        s.page.locator(".fbr-download-csv button").click()
    lines = Path(dl.value.path()).read_text().splitlines()
    assert lines[0].startswith("t,S_out,F,Sin,S_star")
    assert len(lines) == len(s.data("outlet", "t")) + 1
    assert float(lines[-1].split(",")[1]) == pytest.approx(s.data("outlet", "S_out")[-1], rel=1e-9)
    with s.page.expect_download() as dl:
        s.page.locator(".fbr-download-json button").click()
    text = Path(dl.value.path()).read_text()
    assert settings_from_json(text) == SCENARIOS["fig8"].settings()
    path = tmp_path / "settings.json"
    path.write_text(text)
    fbr = ROOT / ".venv" / "bin" / "fbr"
    out = subprocess.run([str(fbr) if fbr.exists() else "fbr", "simulate", "--settings", str(path), "--out", "-"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.splitlines()[-1] == lines[-1]
    s.check_clean()


def test_profiles_player_moves_the_profile_in_time(default_page):
    s = default_page
    s.page.get_by_text("Profiles", exact=True).first.click()
    S0, marker = s.data("profile", "S"), s.page.evaluate(
        "() => [...Bokeh.documents[0]._all_models.values()].find(m => m.type === 'Span' && m.line_color === 'white').location")
    assert marker == pytest.approx(SCENARIOS["fig5"].settings().t_end)
    s.page.locator(".fbr-time button.first").click()
    s.wait_change("profile", "S", S0)
    S_first = s.data("profile", "S")
    assert S_first[0] == pytest.approx(SCENARIOS["fig5"].settings().Sin0)  # the inlet at t = 0
    s.page.locator(".fbr-time button.play").click()
    s.wait_change("profile", "S", S_first)  # playing moves the time on
    s.page.locator(".fbr-time button.pause").click()
    s.page.get_by_text("Closed loop", exact=True).first.click()
    s.check_clean()


def test_no_request_leaves_the_server_and_no_console_errors(default_page):
    s = default_page
    for tab in ("Profiles", "Collocation vs finite differences", "Closed loop"):
        s.page.get_by_text(tab, exact=True).first.click()
        s.page.wait_for_timeout(300)
    assert s.requests and all("127.0.0.1" in u or u.startswith("data:") for u in s.requests)
    s.check_clean()


def test_heavy_setting_shows_progress_and_the_server_keeps_answering(session, server):
    s = session("?scenario=fig3&method=upwind1&N=3000", ready=False, rendered=False)
    s.page.wait_for_function("() => [...Bokeh.documents[0]._all_models.values()].some(m => m.css_classes &&"
                             " m.css_classes.includes('fbr-status') && (m.text || '').includes('simulating'))",
                             timeout=30000)
    start = time.monotonic()
    with urllib.request.urlopen(server["base"] + "/app/", timeout=30) as r:  # another user gets a page meanwhile
        assert r.status == 200
    assert time.monotonic() - start < 5.0
    s.open_tab("Profiles")  # its profile arrives with the run
    # the cached run keeps node values at 101 of the 3000 grid points (fbr_core.results.compacted): the node
    # markers are that many plus the inlet; the profile itself comes from every node
    assert len(s.data("nodes", "z")) == 102
    assert len(s.data("profile", "z")) == 101
    s.wait_ready(timeout=90000)
    s.check_clean()


def test_comparison_with_dispersion_is_against_the_named_richardson_reference(session):
    # Dax = 0.01 m^2/h (Pe = 10): the view measures against upwind2 Richardson-extrapolated, and says so
    s = session("?scenario=fig3&Dax=0.01")
    t = s.data("outlet", "t")
    S_ref = s.data("compare", "S_ref")
    assert len(S_ref) == len(t)
    assert S_ref[0] == pytest.approx(0.4294003432, abs=1e-7)  # the closed-form steady outlet at Pe = 10
    text = html.unescape(s.models("fbr-comparison")[0]["text"])
    assert "upwind2 Richardson N=800/1600 (estimated error 1.3e-07) (reference)" in text
    assert s.message() == ""
    s.check_clean()
