"""A view is one module and one registration: a toy view, registered from the tests, joins the page."""

import html

import numpy as np
import pytest

from app import page
from app.runtime.job import Job
from app.views import VIEWS, View, ViewSpec
from fbr_core.experiment.build import steady_profile_of


class OutletView(View):
    """A toy view: the last outlet value of the main run, and (its stage) the steady outlet at F0 and Sin0."""

    title = "Toy outlet"
    has_stage = True
    runs_headless = True

    def __init__(self, **params):
        super().__init__(**params)
        self.last = self.text("fbr-toy-last")
        self.steady = self.text("fbr-toy-steady")
        self.state.param.watch(self._on_run, ["result"], onlychanged=False)

    def build(self):
        return [self.last, self.steady]

    def _on_run(self, event):
        self.last.object = html.escape(f"S_out(t_end) = {event.new.S_out[-1]:.10f}")

    def compute(self, request, job: Job):
        s = request.settings
        return float(steady_profile_of(s, [s.H])[1][0, -1])

    def show(self, outcome):
        self.steady.object = f"steady outlet = {outcome:.10f}"


@pytest.fixture
def toy_view():
    VIEWS.register(ViewSpec("toy_outlet", OutletView, "a toy view of the tests"))
    try:
        yield OutletView
    finally:
        VIEWS.unregister("toy_outlet")


def test_a_registered_view_gets_a_tab_reacts_to_the_state_and_runs_its_stage(toy_view):
    d = page.Dashboard(query={"scenario": "fig3", "t_end": "4"})
    titles = [v.title for v in d.views]
    assert titles[-1] == "Toy outlet" and len(d.tabs) == len(titles) == len(VIEWS)
    toy = d.views[-1]
    r = d.state.result
    assert toy.last.object == f"S_out(t_end) = {r.S_out[-1]:.10f}"
    s = d.state.settings
    steady = float(steady_profile_of(s, [s.H])[1][0, -1])
    assert toy.steady.object == f"steady outlet = {steady:.10f}"
    # fig3's open loop starts from its discrete steady state: at 4 h, before its Sin step at 5 h, it is still there
    assert r.S_out[-1] == pytest.approx(r.S_out[0], rel=1e-9)
    d.state.set_values(Sin0=5.5)  # a change reaches the toy view through the state alone
    assert toy.last.object == f"S_out(t_end) = {d.state.result.S_out[-1]:.10f}"
    higher = float(toy.steady.object.split("= ")[1])
    assert higher > steady  # a richer inlet gives a richer outlet at the same flow


def test_without_the_registration_the_page_has_the_views_of_the_package():
    d = page.Dashboard(query={"scenario": "fig3", "t_end": "10"})
    assert [type(v).__name__ for v in d.views] == ["ClosedLoopView", "ProfilesView", "ComparisonView", "LessonView",
                                                  "MapView", "BenchmarkView", "DataView"]
    assert np.isfinite(d.state.result.S_out).all()


def test_a_view_name_is_registered_once():
    with pytest.raises(ValueError, match="already registered"):
        VIEWS.register(ViewSpec("map", OutletView))


@pytest.mark.parametrize("query", [
    {"scenario": "fig3", "method": "upwind2", "N": "200", "Dax": "1e-12"},
    {"scenario": "fig3", "init": "exact", "method": "upwind2", "N": "100", "Dax": "1e-9"},
])
def test_a_steady_state_that_cannot_be_found_never_keeps_the_page_from_building(query):
    # the setpoint's automatic value is the steady outlet; at Pe = 1e11 the dispersive profile is not found
    d = page.Dashboard(query=query)
    assert d.sidebar.controls["S_star1"].value > 0
    if query.get("init") == "exact":
        assert "No steady state to start from" in d.messages.message.object
    else:
        assert d.state.result is not None and np.isfinite(d.state.result.S_out).all()
