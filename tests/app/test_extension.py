"""A scheme and a controller added from the tests folder only run through run(), the CLI and the dashboard state."""

import json

import numpy as np
import pytest

from fbr_core.experiment.runner import run, spectrum_of
from fbr_core.experiment.scenarios import scenario_settings
from fbr_core.experiment.settings import FIELDS, Settings
from fbr_core.experiment.verdicts import assess
from tests.app import toy_parts
from tests.helpers import cli


@pytest.fixture
def toys():
    toy_parts.register()
    yield
    toy_parts.unregister()


def test_the_toy_parts_declare_their_own_settings_and_leave_none_behind(toys):
    keys = FIELDS.keys()
    assert "toy_cells" in keys and "plant_toy_cells" in keys and "toy_gain" in keys
    assert "toy_upwind" in FIELDS.spec("method").choices and "toy_p" in FIELDS.spec("controller").choices
    with pytest.raises(Exception, match="toy_cells"):
        Settings(method="toy_upwind", toy_cells=1)


def test_toy_scheme_matches_the_built_in_upwind1_on_the_same_grid(toys):
    s = scenario_settings("fig3", {"t_end": 30.0})
    toy = run(Settings.from_mapping({"method": "toy_upwind", "toy_cells": 60}, s))
    ref = run(Settings.from_mapping({"method": "upwind1", "N": 60}, s))
    assert toy.label == "toy_upwind cells=60"
    np.testing.assert_allclose(toy.S_out, ref.S_out, rtol=1e-6, atol=1e-9)


def test_toy_scheme_has_a_spectrum_and_verdicts(toys):
    s = Settings(method="toy_upwind", toy_cells=50)
    sp_ = spectrum_of(s)
    ref = spectrum_of(Settings(method="upwind1", N=50))
    assert sp_.stable and sp_.max_real == pytest.approx(ref.max_real, rel=1e-6)
    v = assess(Settings(method="toy_upwind", toy_cells=50, controller="pi"))
    assert not isinstance(v.zero_dynamics, str) and set(v.closed_loop) >= {"pi", "adaptive", "toy_p"}


def test_toy_controller_closes_the_loop_on_collocation_and_on_a_toy_plant(toys):
    s = scenario_settings("fig8", {"controller": "toy_p", "toy_gain": 0.002, "t_end": 80.0})
    res = run(s)
    assert res.info["controller"] == "toy P gain=0.002" and res.is_finite()
    e = res.signals["e"]
    assert abs(e[-1]) < abs(np.min(e)) and abs(e[-1]) < 0.05  # proportional: a small offset, no blow-up
    on_toy = run(Settings.from_mapping({"plant": "toy_upwind", "plant_toy_cells": 80}, s))
    assert on_toy.info["plant"] == "toy_upwind cells=80"
    assert on_toy.F.min() >= s.Fmin and on_toy.F.max() <= s.Fmax


def test_toy_parts_through_fbr_simulate_and_fbr_spectrum(toys, tmp_path):
    out = tmp_path / "toy.csv"
    code, _, err = cli("simulate", "--scenario", "fig3", "--set", "method=toy_upwind", "--set", "toy_cells=30",
                        "--set", "t_end=10", "--out", str(out))
    assert code == 0, err
    assert out.read_text().splitlines()[0].startswith("t,")
    code, text, err = cli("spectrum", "--set", "method=toy_upwind", "--set", "toy_cells=30",
                           "--set", "controller=toy_p", "--json")
    assert code == 0, err
    payload = json.loads(text)
    assert payload["stable"] and "closed_loop_stable" in payload
    code, _, err = cli("simulate", "--set", "method=toy_upwind", "--set", "toy_cells=1")
    assert code == 2 and "toy_cells" in err


def test_toy_parts_in_the_dashboard_state(toys):
    from app.fields import CONTROLS
    from app.session import DashboardState

    assert "toy_cells" in CONTROLS and "toy_gain" in CONTROLS
    st = DashboardState(scenario="fig8")
    assert st.set_values(controller="toy_p", toy_gain=0.002, method="toy_upwind", toy_cells=40) is not None
    assert st.recompute(), st.message
    assert st.result.info["controller"].startswith("toy P")
    assert "toy_p" not in st.companions and "pi" in st.companions
    assert "toy_p" in st.checks["closed_loop"]
