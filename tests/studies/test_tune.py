"""fbr tune: the best IAE after the disturbance among tunings stable on the plant and on the model."""

import json

import numpy as np
import pytest

from fbr_core.cli import main
from fbr_core.experiment.scenarios import SCENARIOS
from fbr_core.experiment.settings import Settings
from fbr_core.experiment.verdicts import after_disturbance, closed_loop_verdict_of
from fbr_core.studies.tune import default_axes, tune

# a short Fig. 5 on a coarse faithful plant: the same non-minimum-phase bed, seconds per run
BASE = Settings.from_mapping(dict(plant="upwind2", plant_N=30, controller="pi", Ts=0.5, t_end=160.0),
                             base=SCENARIOS["fig5"].settings())


def _stable_everywhere(s) -> bool:
    model = Settings.from_mapping({"plant": "same"}, base=s)
    return all(closed_loop_verdict_of(x).stable for x in (s, after_disturbance(s), model, after_disturbance(model)))


@pytest.fixture(scope="module")
def tuned():
    return tune(BASE, vary={"Kp": "2e-4:2e-2:4:log", "Ti": "1:20:3:log"}, refine=6, workers=1)


def test_the_tuning_is_stable_on_plant_and_model_and_beats_every_stable_grid_point(tuned):
    assert tuned.best is not None and tuned.grid_points == 12
    best = Settings.from_mapping(tuned.best, base=BASE)
    assert _stable_everywhere(best)
    grid = tuned.table.iloc[: tuned.stable_points]
    assert 0 < tuned.stable_points < tuned.grid_points  # the screen removed some points, kept others
    assert tuned.iae_after <= float(np.nanmin(grid.iae_after.astype(float))) + 1e-12
    assert tuned.simulations == len(tuned.table) and tuned.simulations > tuned.stable_points  # the refinement ran


def test_the_screen_keeps_exactly_the_points_stable_by_the_dense_verdict(tuned):
    kept = {(round(r.Kp, 12), round(r.Ti, 12)) for r in tuned.table.iloc[: tuned.stable_points].itertuples()}
    for kp in np.geomspace(2e-4, 2e-2, 4):
        for ti in np.geomspace(1, 20, 3):
            s = Settings.from_mapping({"Kp": float(kp), "Ti": float(ti)}, base=BASE)
            assert ((round(float(kp), 12), round(float(ti), 12)) in kept) == _stable_everywhere(s)


def test_the_paper_pi_is_not_what_it_finds_on_the_faithful_plant(tuned):
    paper = Settings.from_mapping({}, base=BASE)  # Kp = 0.1, Ti = 2 h: the paper's tuning
    assert not closed_loop_verdict_of(paper).stable
    assert tuned.best["Kp"] < 0.02


def test_default_axes_span_the_sliders_log_spaced():
    axes = {a.key: a for a in default_axes("pi", 5)}
    assert set(axes) == {"Kp", "Ti"}
    assert axes["Kp"].log and axes["Kp"].values[0] == pytest.approx(5e-5) and axes["Kp"].values[-1] == 5.0
    assert len(axes["Ti"].values) == 5


def test_cli_tune_prints_the_settings_and_json(capsys):
    argv = ["tune", "--scenario", "fig5", "--set", "plant=upwind2", "--set", "plant_N=30", "--set", "Ts=0.5",
            "--set", "t_end=160", "--controller", "pi", "--vary", "Kp=2e-4:2e-2:3:log", "--vary", "Ti=2,10",
            "--refine", "0", "--workers", "1", "--json", "--quiet"]
    assert main(argv) == 0
    out = capsys.readouterr()
    d = json.loads(out.out)
    assert d["controller"] == "pi" and set(d["best"]) == {"Kp", "Ti"} and d["grid_points"] == 6
    assert d["simulations"] == d["stable_points"] and out.err == ""


@pytest.mark.parametrize(("extra", "word"), [
    (["--grid", "1"], "--grid"),
    (["--refine", "-1"], "--refine"),
    (["--controller", "open"], "--controller"),
    (["--set", "Sin1=5"], "Sin1"),
    (["--vary", "Kp=1:2:x"], "Kp"),
])
def test_cli_tune_bad_input_exits_2_with_one_line(capsys, extra, word):
    assert main(["tune", "--scenario", "fig5", "--quiet", *extra]) == 2
    err = capsys.readouterr().err
    assert word in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_no_stable_tuning_exits_3_naming_the_grid(capsys):
    argv = ["tune", "--scenario", "fig5", "--controller", "pi", "--set", "plant=upwind2", "--set", "plant_N=30", "--set", "Ts=0.5",
            "--vary", "Kp=1:5:2", "--vary", "Ti=0.1,0.2", "--quiet"]
    assert main(argv) == 3
    err = capsys.readouterr().err
    assert "4-point grid" in err and "stable" in err


def test_gmv_and_mpc_name_their_tuned_keys_and_their_grid_spans_the_sliders():
    from fbr_core.control.base import CONTROLLERS
    from fbr_core.experiment.settings import FIELDS

    for name, keys in (("gmv", ("q", "lam")), ("mpc", ("move_penalty", "horizon"))):
        assert CONTROLLERS[name].tuned == keys  # more than three tunable fields: the spec names the two to tune
        axes = default_axes(name, 4)
        assert tuple(a.key for a in axes) == keys
        for a in axes:
            start, end = FIELDS.spec(a.key).ui[:2]
            assert a.log and len(a.values) == 4 and a.values[-1] == pytest.approx(end)
            assert a.values[0] == pytest.approx(start if start > 0 else end * 1e-4)
            assert np.allclose(np.diff(np.log(a.values)), np.log(a.values[1] / a.values[0]))


def test_gmv_tunes_with_its_default_grid_and_the_best_is_stable_everywhere():
    base = Settings.from_mapping({"controller": "gmv"}, base=BASE)
    found = tune(base, n=3, refine=0, workers=1)
    assert found.grid_points == 9 and found.best is not None and set(found.best) == {"q", "lam"}
    assert _stable_everywhere(Settings.from_mapping(found.best, base=base))
    grid = found.table.iloc[: found.stable_points]
    assert found.iae_after == pytest.approx(float(np.nanmin(grid.iae_after.astype(float))))


def test_the_refinement_stays_inside_each_fields_range():
    """A best grid point at the end of a field's range (Ti <= 1e5 h) does not end the tuning with a refusal."""
    result = tune(BASE, vary={"Kp": "2e-4,4e-4", "Ti": "8e4,9e4"}, refine=8, workers=1)  # exp(0.3) 8e4 > 1e5
    assert result.best is not None
    assert float(result.table.Ti.astype(float).max()) <= 1e5
    assert result.simulations > result.stable_points  # the refinement ran


def test_only_the_controllers_own_keys_are_tuned_unless_asked(capsys):
    with pytest.raises(ValueError, match="a key of the pi controller: one of Kp, Ti"):
        tune(BASE, vary={"kd": "0.04,0.05"}, refine=0, workers=1)
    assert main(["tune", "--scenario", "fig5", "--controller", "pi", "--vary", "kd=0.04,0.05"]) == 2
    assert "--any-key" in capsys.readouterr().err
