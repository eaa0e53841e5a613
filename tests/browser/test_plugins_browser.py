"""Out-of-tree plug-ins through the served dashboard: a scheme and a view from an installed distribution."""

import os

import pytest

from tests.browser.served import CHROMIUM, CHROMIUM_ARGS, Session, served_app
from tests.plugin_toy import write_toy_distribution

pytestmark = pytest.mark.browser

#: a dashboard view the toy distribution registers beside its scheme, controller and preset
VIEW_SOURCE = '''

import html as _html

from app.views import VIEWS, View, ViewSpec


class PluginOutletView(View):
    """The last outlet value of the main run, as text."""

    title = "Plug-in outlet"

    def __init__(self, **params):
        super().__init__(**params)
        self.last = self.text("fbr-plugin-last")
        self.state.param.watch(self._on_run, ["result"], onlychanged=False)

    def build(self):
        return [self.last]

    def _on_run(self, event):
        self.last.object = _html.escape(f"plug-in view: S_out(t_end) = {event.new.S_out[-1]:.8f}")


VIEWS.register(ViewSpec("plugin_outlet", PluginOutletView, "a view from a plug-in"))
'''

TEXT = ("() => { const m = [...Bokeh.documents[0]._all_models.values()].find(m => m.css_classes &&"
        " m.css_classes.includes('fbr-plugin-last')); return m ? m.text : null }")


@pytest.fixture(scope="module")
def plugin_server(tmp_path_factory):
    folder = write_toy_distribution(tmp_path_factory.mktemp("plugins"), VIEW_SOURCE)
    env = {**os.environ, "PYTHONPATH": str(folder), "FBR_DASHBOARD_PLANT": "0"}
    with served_app(env=env) as srv:
        yield srv


@pytest.fixture(scope="module")
def plugin_browser():
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        yield b
        b.close()


def test_a_plugin_scheme_runs_and_a_plugin_view_shows_in_its_own_tab(plugin_browser, plugin_server):
    s = Session(plugin_browser, plugin_server, "?scenario=fig3&method=plugin_upwind&plugin_cells=60&t_end=20")
    try:
        assert s.message() == ""
        S_out = s.data("outlet", "S_out")
        assert len(S_out) > 10 and all(v == v for v in S_out)  # finite, no NaN
        s.page.get_by_text("Plug-in outlet", exact=True).first.click()
        s.page.wait_for_function(TEXT.replace("return m ? m.text : null", "return !!m && m.text.length > 0"),
                                 timeout=60000)
        text = s.page.evaluate(TEXT)
        assert f"S_out(t_end) = {S_out[-1]:.8f}" in text.replace("&lt;", "<")
        assert s.value("method") == "plugin_upwind"
        s.check_clean()
    finally:
        s.close()
