"""A model file uploaded in the Model group, in headless Chromium: its sliders, its run and its link.

The server stores the upload in a directory of the test's own (``FBR_MODEL_DIR``); the page's requests all stay on
the server.
"""

import html
import os
import time
from pathlib import Path

import pytest

from tests.browser.served import FILLED, served_app

pytestmark = pytest.mark.browser

ROOT = Path(__file__).resolve().parents[2]
TFBBR = ROOT / "models" / "tfbbr.toml"
QUERY = "?scenario=fig3&t_end=20"
#: the sliders carrying a CSS class: their range, step, title and visibility
SLIDER_OF = ("(cls) => [...Bokeh.documents[0]._all_models.values()].filter(m => m.css_classes &&"
             " m.css_classes.includes(cls) && m.start !== undefined).map(m => ({start: m.start, end: m.end,"
             " step: m.step, title: m.title, value: m.value, visible: m.visible}))")
#: the status line says ready and the address bar names a model file
READY_ON_FILE = ("() => window.location.search.includes('model=file%3A') && [...Bokeh.documents[0]._all_models"
                 ".values()].some(m => m.css_classes && m.css_classes.includes('fbr-status') &&"
                 " (m.text || '').includes('ready'))")


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    """The served dashboard, storing uploaded model files in a directory of this module's own."""
    uploads = tmp_path_factory.mktemp("fbr-models")
    with served_app(env={**os.environ, "FBR_MODEL_DIR": str(uploads)}) as srv:
        srv["uploads"] = uploads
        yield srv


def test_an_uploaded_model_file_gets_its_sliders_runs_and_goes_into_the_link(session, server):
    s = session(QUERY)
    before = s.data("outlet", "S_out")
    s.page.get_by_text("Model", exact=True).first.click()
    upload = s.page.locator(".fbr-model-file input[type=file]")
    upload.wait_for(state="attached", timeout=30000)
    start = time.monotonic()
    upload.set_input_files(str(TFBBR))
    s.wait_change("outlet", "S_out", before, timeout=120000)
    drawn = time.monotonic() - start
    s.page.wait_for_function(READY_ON_FILE, timeout=120000)
    print(f"upload to the outlet drawn: {drawn:.1f} s, to ready: {time.monotonic() - start:.1f} s")

    s.page.wait_for_function("(cls) => (" + SLIDER_OF + ")(cls).length > 0", arg="fbr-mu0", timeout=30000)
    (mu0,) = s.page.evaluate(SLIDER_OF, "fbr-mu0")
    assert (mu0["start"], mu0["end"], mu0["step"], mu0["title"], mu0["value"]) == (0.05, 1.0, 0.01, "mu0 (1/h)", 0.4)
    assert mu0["visible"]
    (kd,) = s.page.evaluate(SLIDER_OF, "fbr-kd")  # shared with the digester: as the file reads it
    assert (kd["start"], kd["end"], kd["step"], kd["value"]) == (0.002, 0.05, 0.001, 0.01)
    s.page.wait_for_function(FILLED, arg="outlet", timeout=30000)
    t, S = s.data("outlet", "t"), s.data("outlet", "S_out")
    assert len(t) == len(S) > 100 and t[-1] == pytest.approx(20.0)
    assert all(x == x and x >= 0 for x in S) and S != before
    stored = list(server["uploads"].iterdir())
    assert [p.suffix for p in stored] == [".toml"] and stored[0].read_bytes() == TFBBR.read_bytes()
    assert f"model=file%3A{str(stored[0]).replace('/', '%2F')}" in s.page.url
    assert s.message() == ""
    assert "Model tfbbr from tfbbr.toml" in "".join(m["text"] or "" for m in s.models("fbr-model-message"))
    s.check_clean()


def test_a_broken_model_file_is_refused_in_one_line_and_the_page_keeps_its_model(session, server, tmp_path):
    broken = tmp_path / "mine.toml"
    broken.write_text(TFBBR.read_text().replace("mu0 * S / (KS * X + S", "mu0 * S / (KS * X + Y", 1))
    s = session(QUERY)
    s.page.get_by_text("Model", exact=True).first.click()
    upload = s.page.locator(".fbr-model-file input[type=file]")
    upload.wait_for(state="attached", timeout=30000)
    upload.set_input_files(str(broken))
    said = ("() => [...Bokeh.documents[0]._all_models.values()].some(m => m.css_classes && "
            "m.css_classes.includes('fbr-model-message') && (m.text || '').includes('Not loaded'))")
    s.page.wait_for_function(said, timeout=60000)
    text = html.unescape(html.unescape("".join(m["text"] or "" for m in s.models("fbr-model-message"))))
    assert "mine.toml" in text and "reactions.growth.rate: unknown name 'Y'" in text and "stays digester" in text
    assert "model=file" not in s.page.url
    s.page.wait_for_function(FILLED, arg="outlet", timeout=60000)
    s.check_clean()
