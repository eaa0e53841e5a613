"""The data view without a browser: a log loaded, drawn against the model and the plant, a fit and its values used."""

import html

import numpy as np
import pytest

from app import page
from app.stages import plant_settings
from app.views.data import DataView
from fbr_core.data.driven import run_on_log
from fbr_core.data.log import MAX_LOG_BYTES
from fbr_core.data.synthetic import default_inputs, synthetic_log
from fbr_core.experiment.build import plant_as_model
from fbr_core.experiment.settings import Settings

QUERY = {"scenario": "fig3", "t_end": "10"}


@pytest.fixture(scope="module")
def log_text():
    """A 24-h synthetic log (outlet hourly, a probe at 0.5 m every 6 h) of fig3's bed with kd = 0.06 1/h."""
    s = page.Dashboard(query=QUERY).state.settings
    t, F, Sin = default_inputs(24.0)
    text, _ = synthetic_log(Settings.from_mapping({"kd": 0.06}, s), t, F, Sin, probes=(0.5,), noise=0.004,
                            probe_every=6, seed=0)
    return text


@pytest.fixture
def dashboard():
    return page.Dashboard(query=QUERY)


def data_view(d) -> DataView:
    return next(v for v in d.views if isinstance(v, DataView))


def test_the_data_view_is_a_tab_of_the_page(dashboard):
    v = data_view(dashboard)
    assert dashboard.tabs[-1] is v.box and v.title == "Data"
    assert v.file.accept == ".csv,.txt"
    assert v.fitting.keys.value == ["kd", "mumax"] and "Kc" in v.fitting.keys.options  # the rates, 1/h
    assert v.fitting.fit_button.disabled and v.fitting.use_button.disabled


def test_a_good_log_fills_the_map_the_points_and_both_curves(dashboard, log_text):
    v = data_view(dashboard)
    assert v.load(log_text.encode(), "bed.csv")
    assert v.columns.value == "t=t,F=F,Sin=Sin,S_out=S_out,S@0.5=S@0.5"
    assert v.message.object == ""
    log = v.log
    points = v.figure.points.data
    assert len(points["t"]) == log.n_obs() == 25 + 5
    assert sorted(set(points["name"])) == ["measured S@0.5", "measured S_out"]
    s = dashboard.state.settings
    model, plant = run_on_log(s, log), run_on_log(plant_as_model(plant_settings(s)), log)
    for source, run in ((v.figure.model, model), (v.figure.plant, plant)):
        assert len(source.data["t"]) == len(log.t) == 25
        assert source.data["S_out"][12] == pytest.approx(run.result.S_out[12], rel=1e-9)
    assert "upwind2 N=400" in v.note.object and not v.fitting.fit_button.disabled
    # the settings change: the curves follow them
    dashboard.state.set_values(kd=0.04)
    assert v.figure.model.data["S_out"][12] != pytest.approx(model.result.S_out[12], rel=1e-6)


def test_a_bad_file_says_its_row_and_column_and_changes_nothing(dashboard, log_text):
    v = data_view(dashboard)
    assert v.load(log_text.encode(), "bed.csv")
    before, points = dashboard.state.settings, dict(v.figure.points.data)
    bad = log_text.splitlines()
    cells = bad[4].split(",")
    cells[1] = "lots"
    bad[4] = ",".join(cells)
    assert not v.load(("\n".join(bad) + "\n").encode(), "bad.csv")
    text = html.unescape(v.message.object)
    assert "row 5" in text and "'F'" in text and "lots" in text
    assert dashboard.state.settings is before and dashboard.state.message == ""
    assert len(v.figure.points.data["t"]) == len(points["t"])
    # a file over the limit, and a bad map, are refused the same way; the log on the page stays
    assert not v.load(b"t,S_out\n" + b"0" * MAX_LOG_BYTES, "huge.csv")
    assert "at most 20 MB" in html.unescape(v.message.object) and v.log is not None
    v.columns.value = "t=t,F=nowhere"
    assert "nowhere" in html.unescape(v.message.object) and v.log is not None


def test_a_fit_of_kd_finds_the_truth_and_its_values_go_into_the_settings(dashboard, log_text):
    v = data_view(dashboard)
    dashboard.state.set_values(kd=0.05)
    assert v.load(log_text.encode(), "bed.csv")
    v.fitting.keys.value = ["kd"]
    v.fitting.fit_button.clicks += 1
    r = v.fitting.result
    assert r is not None and r.keys == ("kd",) and r.label == "collocation p=4, alpha=1, beta=1, E=4"
    lo, hi = r.ci95["kd"]
    assert lo < 0.06 < hi and r.identifiable["kd"]
    table = v.fitting.table.object
    assert "<td>kd</td>" in table and f"{r.estimates['kd']:.4g}" in table and "<td>yes</td>" in table
    assert f"{r.runs} model runs" in v.fitting.line.object and "collocation p=4, alpha=1, beta=1, E=4" in v.fitting.line.object
    assert v.fitting.correlation.source.data["text"] == ["1.00"]
    assert not v.fitting.use_button.disabled and v.fitting.cancel_button.disabled
    v.fitting.use_button.clicks += 1
    kd = dashboard.state.settings.kd
    assert kd == pytest.approx(r.estimates["kd"], rel=1e-6) and kd != 0.05
    assert f"kd={kd!r}" in dashboard.state.query()


def test_cancel_stops_a_fit_and_leaves_no_result(dashboard, log_text):
    v = data_view(dashboard)
    assert v.load(log_text.encode(), "bed.csv")
    v.fitting.keys.value = ["kd", "mumax"]
    seen = []

    def cancel_early(text):  # the progress line comes from the fit: the user presses Cancel then
        seen.append(text)
        v.fitting.cancel_button.clicks += 1

    v.fitting.progress.pane.param.watch(lambda e: cancel_early(e.new) if "model runs" in e.new else None, "object")
    v.fitting.fit_button.clicks += 1
    assert seen and v.fitting.result is None
    assert "cancelled" in v.fitting.progress.object and not v.fitting.fit_button.disabled and v.fitting.use_button.disabled
    assert np.isfinite(v.figure.model.data["S_out"]).all()
