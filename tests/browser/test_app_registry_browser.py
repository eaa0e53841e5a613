"""The served dashboard reads its choices from the registries: the second preset's fields in headless Chromium."""

import pytest

from tests.browser.served import BY_CLASS

pytestmark = pytest.mark.browser

SET_SELECT = ("([cls, value]) => { const m = [...Bokeh.documents[0]._all_models.values()].find(m => m.css_classes"
              " && m.css_classes.includes(cls) && m.options !== undefined); m.value = value; }")


def test_the_served_dashboard_runs_two_step_and_shows_its_fields(session):
    s = session("?scenario=fig3&model=two_step&t_end=20")
    assert s.message() == ""
    assert s.data("outlet", "t")[-1] == pytest.approx(20.0)
    assert s.page.evaluate(BY_CLASS, "fbr-model") == []  # the card opens collapsed, its fields not yet on the page
    s.page.get_by_text("Model", exact=True).first.click()
    s.page.wait_for_function("() => [...Bokeh.documents[0]._all_models.values()].some(m => m.css_classes &&"
                             " m.css_classes.includes('fbr-k2') && m.visible)")
    assert s.value("model") == "two_step"
    assert s.models("fbr-k2")[0]["visible"] and s.models("fbr-S2in")[0]["visible"]
    assert not s.models("fbr-kd")[0]["visible"]
    S_two = s.data("outlet", "S_out")
    s.page.evaluate(SET_SELECT, ["fbr-model", "digester"])
    s.wait_change("outlet", "S_out", S_two)
    s.page.wait_for_function("() => !window.location.search.includes('model=')")
    assert s.models("fbr-kd")[0]["visible"] and not s.models("fbr-k2")[0]["visible"]
    s.wait_ready()
    assert s.message() == ""
    s.check_clean()
