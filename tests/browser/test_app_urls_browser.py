"""No address keeps the page from rendering: a steady state that cannot be found while the controls get their
automatic values is a message, and the run goes on as the command line runs it."""

import pytest

pytestmark = pytest.mark.browser

MESSAGE_SHOWN = ("() => [...Bokeh.documents[0]._all_models.values()].some(m => m.css_classes &&"
                 " m.css_classes.includes('fbr-message') && m.visible && (m.text || '').length > 0)")


@pytest.mark.parametrize("query, says", [
    ("?scenario=fig3&method=upwind2&N=200&Dax=1e-12", ""),  # the CLI runs it with exit 0: so does the page
    ("?scenario=fig3&init=exact&method=upwind2&N=100&Dax=1e-9", "No steady state to start from"),
])
def test_an_address_whose_steady_state_cannot_be_found_still_renders(session, query, says):
    s = session(query, ready=not says, rendered=not says)  # without a steady state there is no outlet to draw
    if says:
        s.page.wait_for_function(MESSAGE_SHOWN, timeout=60000)
    assert s.value("Dax") == pytest.approx(float(query.rsplit("Dax=", 1)[1]))
    if says:
        assert says in s.message() and "use init=discrete" in s.message()
    else:
        assert s.message() == ""
        assert len(s.data("outlet", "t")) > 10
    s.check_clean()
