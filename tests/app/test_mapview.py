"""The dashboard's stability map (app/maps.py and app/views/stability_map.py), without a browser.

The maps are on Fig. 5's scenario sampled every 0.5 h on the faithful plant (upwind2 N = 400): the plant's
response is built once per process (about 3 s), then a PI, GMV or adaptive point costs milliseconds.
"""

import math
import threading
import time
from dataclasses import replace

import numpy as np
import pytest
from bokeh.events import Tap
from bokeh.models import ColumnDataSource, LogScale

from app.maps import (
    FAILED_COLOR,
    FAITHFUL_PLANT,
    MAP_COLUMNS,
    STABLE_COLOR,
    UNSTABLE_COLORS,
    MapData,
    axis_edges,
    cell_color,
    compute_map,
    map_axes,
    map_keys,
    map_note,
    map_settings,
    snap,
)
from app.views.stability_map import MapFigure
from fbr_core.cancel import CancelToken, cancellable
from fbr_core.control.base import CONTROLLERS
from fbr_core.errors import Cancelled, InputError
from fbr_core.experiment.scenarios import scenario_settings
from fbr_core.experiment.settings import FIELDS, Settings
from fbr_core.experiment.verdicts import closed_loop_verdict_of

#: the PI `fbr tune` found on the faithful plant (docs/howto/tune-on-the-plant.md): stable there
TUNED = {"Kp": 0.00177, "Ti": 6.26}


def _fig5(controller="pi", **changes) -> Settings:
    return replace(scenario_settings("fig5"), controller=controller, Ts=0.5, **changes)


@pytest.fixture(scope="module")
def tuned_map() -> MapData:
    """A 5 x 5 PI map around the tuned PI (odd n: the current point is the middle grid point)."""
    return compute_map(_fig5(**TUNED), n=5)


@pytest.fixture(scope="module")
def paper_map() -> MapData:
    """A 6 x 6 PI map around the fig5 scenario's own PI gains (the paper's Kp = 0.1, Ti = 2 h)."""
    return compute_map(_fig5(), n=6)


def _cell_at(data: MapData, x: float, y: float) -> int:
    """The index of the cell whose edges contain (x, y)."""
    c = data.columns
    hits = np.flatnonzero((c["left"] <= x) & (x < c["right"]) & (c["bottom"] <= y) & (y < c["top"]))
    assert hits.size == 1
    return int(hits[0])


# ---------------------------------------------------------------- keys, settings, axes

def test_map_keys_are_the_controllers_own_keys_and_none_without_a_verdict():
    assert map_keys("pi") == ("Kp", "Ti")
    assert map_keys("gmv") == ("q", "lam")
    assert map_keys("mpc") == ("horizon", "move_penalty")
    assert map_keys("adaptive") == ("lam", "gamma")
    assert map_keys("open") is None and map_keys("no_such_controller") is None
    for name in CONTROLLERS.names():
        pair = map_keys(name)
        if pair is not None:
            assert len(set(pair)) == 2 and set(pair) <= set(CONTROLLERS[name].keys)


@pytest.mark.parametrize("name", [c for c in CONTROLLERS.names() if map_keys(c) is not None])
def test_the_verdict_is_computable_on_every_pair(name):
    data = compute_map(_fig5(name), n=2)
    assert data.total == 4 and data.failed == 0
    assert np.all(np.isfinite(data.columns["unstable"])) and math.isfinite(data.point_unstable)


def test_the_map_is_on_the_faithful_plant_unless_the_settings_name_one():
    s = _fig5()
    assert s.plant == "same"
    m = map_settings(s)
    assert (m.plant, m.plant_N) == (FAITHFUL_PLANT["plant"], FAITHFUL_PLANT["plant_N"])
    assert m.Kp == s.Kp and m.Ts == s.Ts
    other = replace(s, plant="upwind1", plant_N=200)
    assert map_settings(other) == other


@pytest.mark.parametrize("changes", [{}, {"Kp": 95.0, "Ti": 1e-3}, {"lam": 900.0, "gamma": 0.0}, {"kd_ctrl": None}])
def test_the_axes_bracket_the_current_value_and_stay_in_range(changes):
    s = _fig5(**changes)
    for keys in (("Kp", "Ti"), ("lam", "gamma"), ("horizon", "move_penalty"), ("lam", "kd_ctrl")):
        axes = map_axes(s, keys, n=7, decades=1.0)
        for key, values in zip(keys, axes):
            spec = FIELDS.spec(key)
            assert len(values) == 7 and np.all(np.diff(values) > 0) and np.all(values > 0)
            current = getattr(s, key)
            if current:  # 0 or auto: centred on the default or on what auto stands for
                assert values[0] <= current * (1 + 1e-12) and values[-1] >= current * (1 - 1e-12)
            for v in values:
                spec.coerce(float(v))  # no point is refused
                replace(s, **{key: float(v)})


def test_an_auto_or_zero_key_is_centred_on_what_it_stands_for():
    s = _fig5(gamma=0.0, kd_ctrl=None)
    _, gamma = map_axes(s, ("lam", "gamma"), n=5)
    assert gamma[2] == pytest.approx(FIELDS.spec("gamma").default)
    _, kd = map_axes(s, ("lam", "kd_ctrl"), n=5)
    assert kd[2] == pytest.approx(0.05)  # the digester's outlet death rate, 1/h


def test_an_integer_key_gets_distinct_integers_in_its_range():
    (values, _) = map_axes(_fig5("mpc", mpc_N=5), ("mpc_N", "horizon"), n=20, decades=1.0)
    assert all(isinstance(v, (int, np.integer)) for v in values)
    assert len(set(values.tolist())) == len(values) and values.min() >= FIELDS.spec("mpc_N").lo
    assert values.max() == 50


def test_the_edges_are_geometric_midpoints_with_mirrored_outer_edges():
    v = np.array([1.0, 10.0, 100.0])
    lo, hi = axis_edges(v)
    assert np.allclose(lo, [10 ** -0.5, 10 ** 0.5, 10 ** 1.5]) and np.allclose(hi, [10 ** 0.5, 10 ** 1.5, 10 ** 2.5])


# ---------------------------------------------------------------- the map

def test_a_map_has_n_squared_cells_with_edges_containing_them(paper_map):
    for data, n in ((paper_map, 6),):
        assert data.total == n * n and data.keys == ("Kp", "Ti") and data.plant == "upwind2 N=400"
        c = data.columns
        assert set(c) == set(MAP_COLUMNS) and all(len(c[k]) == n * n for k in MAP_COLUMNS)
        for value, low, high in (("x", "left", "right"), ("y", "bottom", "top")):
            assert np.all(c[low] < c[value]) and np.all(c[value] < c[high])
            grid = np.unique(c[value])
            lo, hi = np.unique(c[low]), np.unique(c[high])
            assert grid.size == n and np.all(np.diff(lo) > 0) and np.all(np.diff(hi) > 0)
            assert np.allclose(lo[1:], hi[:-1])  # neighbouring cells share their edge
        assert data.point == (0.1, 2.0) and data.seconds > 0


def test_the_tuned_pi_is_stable_and_the_papers_pi_is_unstable_on_the_faithful_plant(tuned_map, paper_map):
    i = _cell_at(tuned_map, *tuned_map.point)
    assert tuned_map.columns["x"][i] == pytest.approx(TUNED["Kp"]) and tuned_map.columns["y"][i] == pytest.approx(
        TUNED["Ti"])
    assert tuned_map.columns["stable"][i] == 1.0 and tuned_map.columns["unstable"][i] == 0
    assert tuned_map.point_unstable == 0
    j = _cell_at(paper_map, 0.1, 2.0)
    assert paper_map.columns["stable"][j] == 0.0 and paper_map.columns["unstable"][j] > 0
    assert paper_map.point_unstable == 20  # docs/explanation/sweeps.md: 20 unstable closed-loop multipliers
    assert 0 < tuned_map.stable < tuned_map.total


def test_the_map_agrees_with_the_dense_eigenvalue_verdict(tuned_map):
    c = tuned_map.columns
    base = map_settings(_fig5(**TUNED))
    stable = int(np.flatnonzero(c["stable"] == 1.0)[0])
    unstable = int(np.flatnonzero(c["stable"] == 0.0)[-1])
    for i in (stable, unstable):
        dense = closed_loop_verdict_of(replace(base, Kp=float(c["x"][i]), Ti=float(c["y"][i])))
        assert bool(dense.stable) == bool(c["stable"][i])
        assert np.count_nonzero(np.abs(dense.multipliers) >= 1 - 1e-12) == c["unstable"][i]


def test_the_colours_follow_the_verdicts(tuned_map, paper_map):
    for data in (tuned_map, paper_map):
        c = data.columns
        for stable, unstable, color in zip(c["stable"], c["unstable"], c["color"]):
            if not np.isfinite(stable):
                assert color == FAILED_COLOR
            elif stable:
                assert color == STABLE_COLOR and unstable == 0
            else:
                assert color in UNSTABLE_COLORS and unstable > 0
        assert data.stable == int(np.sum(c["stable"] == 1.0))
    reds = [UNSTABLE_COLORS.index(cell_color(0.0, k)) for k in (1, 2, 5, 10, 20, 200)]
    assert reds == sorted(reds) and reds[0] == 0 and reds[-1] == len(UNSTABLE_COLORS) - 1
    assert cell_color(math.nan, math.nan) == FAILED_COLOR and cell_color(1.0, 0.0) == STABLE_COLOR


def test_the_note_is_one_plain_line(tuned_map, paper_map):
    note = map_note(tuned_map)
    assert note.startswith("PI on upwind2 N=400: ") and f"of {tuned_map.total} points stable" in note
    assert "the current point is stable (0 unstable multipliers)" in note
    assert "\n" not in note and "<" not in note
    assert "the current point is unstable (20 unstable multipliers)" in map_note(paper_map)


def test_the_note_says_when_the_verdict_ignores_a_key():
    data = compute_map(_fig5("adaptive"), n=3)
    assert "the verdict does not change with gamma" in map_note(data)


def test_a_controller_without_a_map_or_a_refused_base_is_an_input_error():
    with pytest.raises(InputError, match="controller"):
        compute_map(_fig5("open"), n=2)
    t0 = time.perf_counter()
    with pytest.raises(InputError, match="Ts"):  # a discrete-time law refuses a continuous loop, before any work
        compute_map(replace(_fig5("gmv"), Ts=0.0), n=2)
    assert time.perf_counter() - t0 < 1.0


# ---------------------------------------------------------------- cancellation

def test_a_cancelled_token_stops_the_map_at_once():
    token = CancelToken("newer settings")
    token.cancel()
    t0 = time.perf_counter()
    with cancellable(token), pytest.raises(Cancelled):
        compute_map(_fig5(**TUNED), n=20)
    assert time.perf_counter() - t0 < 0.5


def test_a_token_cancelled_during_the_map_stops_it_at_the_next_point():
    token = CancelToken()
    seen = []

    def progress(done, total):
        seen.append(done)
        if done == 3:
            threading.Thread(target=token.cancel).start()
            time.sleep(0.05)

    with cancellable(token), pytest.raises(Cancelled):
        compute_map(_fig5(**TUNED), n=20, progress=progress)
    assert 3 <= max(seen) < 10


# ---------------------------------------------------------------- the figure

def _source(fig: MapFigure, name: str) -> ColumnDataSource:
    found = list(fig.figure.select({"type": ColumnDataSource, "name": name}))
    assert len(found) == 1
    return found[0]


def test_the_figure_shows_the_map_in_the_source_named_map(tuned_map):
    fig = MapFigure()
    f = fig.figure
    assert (f.width, f.height, f.sizing_mode) == (640, 480, "fixed")
    assert isinstance(f.x_scale, LogScale) and isinstance(f.y_scale, LogScale)
    assert len(_source(fig, "map").data["x"]) == 0
    fig.update(tuned_map)
    src = _source(fig, "map")
    assert len(src.data["x"]) == tuned_map.total and list(src.data["color"]) == list(tuned_map.columns["color"])
    point = _source(fig, "map_point").data
    assert list(point["x"]) == [TUNED["Kp"]] and list(point["y"]) == [TUNED["Ti"]]
    assert "upwind2 N=400" in f.title.text and "Kp" in f.title.text and "Ti" in f.title.text
    assert f.x_range.start == pytest.approx(src.data["left"].min()) and f.y_range.end == pytest.approx(
        src.data["top"].max())
    fig.mark(0.002, 5.0)
    assert list(_source(fig, "map_point").data["x"]) == [0.002]
    fig.mark(0.0, 5.0)  # not drawable on a log axis: hidden
    assert len(_source(fig, "map_point").data["x"]) == 0


def test_a_click_picks_the_nearest_grid_point_in_log_space(tuned_map):
    fig = MapFigure()
    picked = []
    fig.on_pick(lambda x, y: picked.append((x, y)))
    fig.figure._trigger_event(Tap(fig.figure, x=0.002, y=6.0))
    assert picked == []  # no map loaded yet: ignored
    fig.update(tuned_map)
    xs, ys = np.unique(tuned_map.columns["x"]), np.unique(tuned_map.columns["y"])
    # just right of the geometric midpoint between the first two Kp values: the second; the Ti nearest 6.0
    between = math.sqrt(xs[0] * xs[1]) * 1.01
    fig.figure._trigger_event(Tap(fig.figure, x=between, y=6.0))
    assert picked == [(float(xs[1]), float(ys[2]))]
    fig.figure._trigger_event(Tap(fig.figure, x=float(xs[-1]) * 100, y=6.0))  # outside the map: ignored
    assert len(picked) == 1
    assert snap(list(xs), xs[0] * 0.9) == float(xs[0]) and snap(list(xs), -1.0) is None


def test_the_map_and_its_function_travel_to_a_child_process(tuned_map):
    import pickle  # a child process (app.runtime.children) pickles the function and its result

    assert pickle.loads(pickle.dumps(compute_map)) is compute_map
    back = pickle.loads(pickle.dumps(tuned_map))
    assert back.keys == tuned_map.keys and list(back.columns["color"]) == list(tuned_map.columns["color"])
