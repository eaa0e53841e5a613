"""The data view in headless Chromium: a log uploaded, drawn, fitted, and its estimate taken into the settings.

The page's requests all stay on the server; a screenshot of the view after the fit goes to
``assets/dashboard_data_view.png``.
"""

import html
import re
from pathlib import Path

import pytest

from app.session import DashboardState
from fbr_core.data.synthetic import default_inputs, synthetic_log
from fbr_core.experiment.settings import Settings
from tests.browser.served import FILLED

pytestmark = pytest.mark.browser

ROOT = Path(__file__).resolve().parents[2]
QUERY = "?scenario=fig3&t_end=10"
#: the text of the models carrying a CSS class
TEXT_OF = ("(cls) => [...Bokeh.documents[0]._all_models.values()].filter(m => m.css_classes &&"
           " m.css_classes.includes(cls)).map(m => m.text || '').join('')")


@pytest.fixture(scope="module")
def log_file(tmp_path_factory):
    """A 24-h synthetic log of fig3's bed with kd = 0.06 1/h (the page starts at kd = 0.05)."""
    state = DashboardState("fig3")
    t, F, Sin = default_inputs(24.0)
    text, log = synthetic_log(Settings.from_mapping({"kd": 0.06}, state.settings), t, F, Sin, probes=(0.5,),
                              noise=0.004, probe_every=6, seed=0)
    path = tmp_path_factory.mktemp("logs") / "bed_log.csv"
    path.write_text(text)
    return path, log


def text_of(s, cls) -> str:
    """The HTML of the panes carrying ``cls`` (their models hold it escaped, and the view escapes its texts)."""
    return html.unescape(html.unescape(s.page.evaluate(TEXT_OF, cls)))


def test_upload_fit_and_use_the_estimate(session, log_file):
    path, log = log_file
    s = session(QUERY)
    assert "kd=" not in s.page.url
    s.page.get_by_text("Data", exact=True).first.click()
    s.page.locator(".fbr-data-file input[type=file]").set_input_files(str(path))
    s.page.wait_for_function(FILLED, arg="data_points", timeout=30000)
    assert len(s.data("data_points", "t")) == log.n_obs()
    s.page.wait_for_function(FILLED, arg="data_plant", timeout=60000)
    assert len(s.data("data_model", "S_out")) == len(s.data("data_plant", "S_out")) == len(log.t)
    assert s.page.locator(".fbr-data-columns input").input_value() == "t=t,F=F,Sin=Sin,S_out=S_out,S@0.5=S@0.5"

    keys = s.page.locator(".fbr-data-keys")
    for key in ("mumax", "Kc"):
        keys.get_by_label(key, exact=True).uncheck()
    assert keys.get_by_label("kd", exact=True).is_checked()
    s.page.locator(".fbr-data-fit button").click()
    s.page.wait_for_function("(cls) => (" + TEXT_OF + ")(cls).includes('model runs')", arg="fbr-data-progress",
                             timeout=30000)
    s.page.wait_for_function("(cls) => (" + TEXT_OF + ")(cls).includes('identifiable')", arg="fbr-data-table",
                             timeout=60000)
    cells = re.findall(r"<td>([^<]*)</td>", text_of(s, "fbr-data-table"))
    assert cells[0] == "kd" and cells[3] == "yes"
    estimate = float(cells[1])
    lo, hi = (float(x) for x in cells[2].strip("[]").split(","))
    assert lo < 0.06 < hi and estimate == pytest.approx(0.06, rel=0.02)
    assert "collocation p=4, alpha=1, beta=1, E=4" in text_of(s, "fbr-data-fit-line")
    assert s.data("data_correlation", "text") == ["1.00"]

    s.page.set_viewport_size({"width": 1280, "height": 900})
    s.page.locator(".fbr-data-correlation").scroll_into_view_if_needed()
    s.page.wait_for_timeout(500)
    (ROOT / "assets").mkdir(exist_ok=True)
    s.page.screenshot(path=str(ROOT / "assets" / "dashboard_data_view.png"))

    s.page.locator(".fbr-data-use button").click()
    s.page.wait_for_function("() => /[?&]kd=0\\.0[56]/.test(window.location.search)", timeout=30000)
    shown = float(re.search(r"[?&]kd=([0-9.e-]+)", s.page.url).group(1))
    assert shown == pytest.approx(estimate, rel=1e-3)
    s.check_clean()


def test_a_bad_file_is_one_line_and_the_page_keeps_working(session, log_file, tmp_path):
    path, _ = log_file
    lines = path.read_text().splitlines()
    cells = lines[3].split(",")
    cells[2] = "warm"
    lines[3] = ",".join(cells)
    bad = tmp_path / "bad_log.csv"
    bad.write_text("\n".join(lines) + "\n")
    s = session(QUERY)
    url = s.page.url
    s.page.get_by_text("Data", exact=True).first.click()
    s.page.locator(".fbr-data-file input[type=file]").set_input_files(str(bad))
    s.page.wait_for_function("(cls) => (" + TEXT_OF + ")(cls).includes('not read')", arg="fbr-data-message",
                             timeout=30000)
    message = text_of(s, "fbr-data-message")
    assert "row 4" in message and "'Sin'" in message and "warm" in message
    assert s.data("data_points", "t") == []
    assert s.page.url == url  # no setting changed
    s.check_clean()
