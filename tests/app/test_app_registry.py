"""The dashboard reads every choice from the registries and the field table: no hand-kept name lists."""

from dataclasses import replace

import numpy as np
import pytest

from app import fields, page, pipeline, plotting, stages, verdicts
from app.fields import CONTROLS, GROUPS, SPECS
from app.plotting import CONTROLLER_COLORS, CONTROLLER_NAMES, OUTLET_COLUMNS, outlet_data
from app.runtime import budget
from app.runtime.budget import run_key
from app.comparison import Comparison
from app.session import DashboardState
from app.stages import compute_verdicts
from app.views.closed_loop import ClosedLoopView
from fbr_core.control.base import CONTROLLERS
from fbr_core.experiment import build
from fbr_core.experiment.scenarios import SCENARIOS
from fbr_core.experiment.settings import FIELDS, GROUP_ORDER
from fbr_core.experiment.verdicts import assess
from fbr_core.model.base import MODELS
from tests.app import toy_parts


@pytest.fixture
def toys():
    """The toy scheme and controller of tests/app/toy_parts.py, registered for one test."""
    toy_parts.register()
    try:
        yield toy_parts
    finally:
        toy_parts.unregister()


def test_controls_groups_and_specs_come_from_the_field_table():
    assert dict(CONTROLS) == {f.key: tuple(f.ui) for f in FIELDS if f.ui is not None}
    assert list(SPECS) == list(FIELDS.keys()) and all(SPECS[f.key] is f for f in FIELDS)
    grouped = [k for _, keys in GROUPS for k in keys]
    assert sorted(grouped) == sorted(FIELDS.keys())  # every field in exactly one group, choices included
    titles = [title for title, _ in GROUPS]
    known = [t for t in titles if t in GROUP_ORDER]
    assert known == [t for t in GROUP_ORDER if t in known] and titles[:len(known)] == known
    order = {k: i for i, k in enumerate(FIELDS.keys())}
    for _, keys in GROUPS:
        assert [order[k] for k in keys] == sorted(order[k] for k in keys)
    model_card = dict(GROUPS)["Model"]
    assert "model" in model_card and {"kd", "k2", "mu1max"} <= set(model_card)


def test_every_registered_controller_has_a_colour_a_name_and_a_line():
    p = ClosedLoopView(state=DashboardState())
    assert set(CONTROLLER_COLORS) == set(CONTROLLERS.names()) == set(p.controllers)
    legend = {item.label["value"] for item in p.figure.legend[0].items}
    for name in CONTROLLERS.names():
        spec = CONTROLLERS[name]
        assert CONTROLLER_COLORS[name] == spec.color and CONTROLLER_NAMES[name] == spec.label
        assert spec.label in legend
        assert f"S_out_{name}" in OUTLET_COLUMNS and f"F_{name}" in p.outlet.data


def test_the_model_select_offers_every_model_preset():
    assert SPECS["model"].choices == MODELS.names()
    assert set(MODELS.names()) >= {"digester", "two_step"}


def test_a_controller_registered_later_appears_everywhere_without_a_key_error():
    before = ClosedLoopView(state=DashboardState())  # built before the registration: the toy's runs are left out of its source, no KeyError
    toy_parts.register()
    try:
        _check_toy_controller(before)
    finally:
        toy_parts.unregister()


def _check_toy_controller(before: ClosedLoopView):
    s = replace(SCENARIOS["fig5"].settings(), t_end=30.0, controller="toy_p", toy_gain=0.002)
    assert "toy_p" in fields.controllers() and "toy_gain" in CONTROLS and "toy_cells" in CONTROLS
    assert "toy_gain" in dict(GROUPS)["Controller"] and "toy_cells" in dict(GROUPS)["Discretisation"]
    st = DashboardState(scenario="fig5", overrides={"t_end": 30.0, "controller": "toy_p", "toy_gain": 0.002})
    assert st.recompute(), st.message
    assert st.settings == s and np.all(np.isfinite(st.result.S_out))
    data = outlet_data(st.result, "toy_p", st.companions)
    assert set(data) == set(OUTLET_COLUMNS) and np.array_equal(data["S_out_toy_p"], data["S_out"])
    before.state.accept_main(stages.compute_main(s), (st.companions, st.checks, st.performance))
    assert len(before.outlet.data["t"]) == st.result.t.size
    assert "S_out_toy_p" not in before.outlet.data and set(before.outlet.data) == set(plotting.outlet_columns(
        before.controllers))
    assert CONTROLLER_COLORS["toy_p"] == "#2ca02c"
    after = ClosedLoopView(state=DashboardState())
    after.state.accept_main(stages.compute_main(s), (st.companions, st.checks, st.performance))
    assert np.array_equal(after.outlet.data["S_out_toy_p"], st.result.S_out)
    html = verdicts.closed_loop_html(s, st.spectrum, st.checks, st.companions)
    assert "toy P (gain = 0.002)" in html and "toy proportional" in verdicts.performance_html(s, st.performance)
    # a run on the toy scheme: its unread keys are reset in the run key like any other scheme's
    fd = replace(s, controller="open", method="toy_upwind", toy_cells=40)
    assert run_key(replace(fd, p=3, N=120)) == run_key(fd) and run_key(replace(fd, toy_cells=50)) != run_key(fd)
    st.set_values(controller="open", method="toy_upwind")  # a finite-difference scheme: the comparison takes it
    assert st.fd_scheme == "toy_upwind" and st.recompute(), st.message
    assert st.comparison.fd.label == "toy_upwind cells=40" and st.comparison_message == ""


def test_the_bound_warning_gives_the_controllers_own_hint(toys):
    s = replace(SCENARIOS["fig5"].settings(), t_end=30.0, controller="toy_p", toy_gain=0.01, S_star1=0.5,
                Fmax=0.003)
    out = stages.compute_main(s)
    assert out.error == ""
    assert any("upper bound Fmax" in w and "a smaller toy_gain" in w for w in out.warnings), out.warnings


def test_run_key_resets_exactly_the_keys_a_run_does_not_read():
    s = SCENARIOS["fig3"].settings()  # digester, open loop, collocation
    assert run_key(replace(s, k2=0.6)) == run_key(s)  # a two_step parameter: not read by the digester
    assert run_key(replace(s, lam=3.0, Kp=0.3, plant_N=300)) == run_key(s)
    assert run_key(replace(s, kd=0.06)) != run_key(s)
    two = replace(s, model="two_step")
    assert run_key(two) != run_key(s)
    assert run_key(replace(two, k2=0.6)) != run_key(two) and run_key(replace(two, S2in=0.5)) != run_key(two)
    assert run_key(replace(two, kd=0.06, mumax=0.4)) == run_key(two)  # the digester's own: not read
    assert run_key(replace(two, k1=0.5)) != run_key(two)  # shared by both presets


def test_state_count_is_the_one_of_fbr_core_and_decides_the_synchronous_first_run():
    assert budget.state_count is build.state_count
    s = SCENARIOS["fig5"].settings()
    assert build.state_count(s) == 10 <= pipeline.SYNC_STATES
    assert build.state_count(replace(s, method="upwind1", N=5000)) > pipeline.SYNC_STATES
    assert build.state_count(replace(SCENARIOS["fig3"].settings(), method="upwind1", N=3000)) > pipeline.SYNC_STATES


def test_compute_verdicts_is_the_shared_assembler():
    s = SCENARIOS["fig9"].settings()
    checks, v = compute_verdicts(s), assess(s, max_states=stages.VERDICT_MAX_STATES)
    assert set(checks) == {"zero_dynamics", "zero_dynamics_eigenvalues", "closed_loop", "closed_loop_after"}
    assert set(checks["closed_loop"]) == set(v.closed_loop) == set(CONTROLLERS.names(lambda c: c.linearised))
    np.testing.assert_array_equal(checks["zero_dynamics_eigenvalues"], v.zero_dynamics.eigenvalues)
    for c in v.closed_loop:
        assert checks["closed_loop"][c].stable == v.closed_loop[c].stable
    ref = compute_verdicts(replace(s, controller="open", method="characteristics"))
    assert isinstance(ref["zero_dynamics"], str) and ref["zero_dynamics_eigenvalues"] is None


@pytest.mark.parametrize("scenario", ["fig3", "fig5"])
def test_two_step_runs_end_to_end_in_the_dashboard_state(scenario):
    st = DashboardState(scenario=scenario, overrides={"model": "two_step", "t_end": "30"})
    assert st.settings.model == "two_step"
    assert st.recompute(), st.message
    assert st.message == ""
    r = st.result
    assert r.xi2.shape[1] == 2 and r.xi1.shape[1] == 2  # S1, S2 and X1, X2
    assert np.all(np.isfinite(r.S_out)) and np.all(np.isfinite(r.xi2[:, 1, -1]))  # S1 and S2 at the outlet
    assert not isinstance(st.checks["zero_dynamics"], str)
    assert isinstance(st.comparison, Comparison)
    data = outlet_data(r, st.settings.controller, st.companions)
    assert set(data) == set(OUTLET_COLUMNS)


def test_the_model_card_shows_the_selected_presets_fields_only():
    d = page.Dashboard(query={"scenario": "fig3", "model": "two_step", "t_end": "10"})
    assert d.state.message == "" and d.state.result.xi2.shape[1] == 2
    select = d.sidebar.controls["model"]
    assert list(select.options) == list(MODELS.names()) and select.value == "two_step"
    shown = {k for k, w in d.sidebar.controls.items() if w.visible}
    assert {"k1", "k2", "mu1max", "S2in"} <= shown and not {"kd", "mumax", "Kc"} & shown
    select.value = "digester"
    shown = {k for k, w in d.sidebar.controls.items() if w.visible}
    assert {"k1", "kd", "mumax", "Kc"} <= shown and not {"k2", "mu1max", "S2in"} & shown
    assert d.state.settings.model == "digester" and d.state.result.xi2.shape[1] == 1
    assert all(c.visible == any(w.visible for w in c.objects) for c in d.sidebar.cards)
    # an 'auto' kd_ctrl shows the preset's outlet death rate
    assert d.sidebar.controls["kd_ctrl"].value == pytest.approx(build.preset_of(d.state.settings).outlet_death_rate)
