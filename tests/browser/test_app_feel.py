"""The dashboard follows the hand and shows the real bed (headless Chromium against `panel serve app`).

Each curve the page shows is compared with the same run computed here by fbr_core, not with another of the
page's own numbers.  The latency figures themselves are measured by benchmarks/dashboard_feel.py (not timed here).
"""

import time
from dataclasses import replace

import numpy as np
import pytest

from app.runtime.budget import run_key
from app.stages import FAITHFUL_PLANT
from fbr_core.experiment.runner import run, run_closed_loop
from fbr_core.experiment.scenarios import SCENARIOS
from tests.browser.served import BY_CLASS, FILLED, HAS_SOURCE

pytestmark = pytest.mark.browser

#: the plant view has all its runs and verdicts
PLANT_DONE = ("() => [...Bokeh.documents[0]._all_models.values()].some(m => m.css_classes &&"
              " m.css_classes.includes('fbr-verdicts-plant') && (m.text || '').includes('faithful plant') &&"
              " !(m.text || '').includes('computing'))")

#: counts the outlet source's data changes from the moment it is armed
ARM = ("() => { const o = Bokeh.documents[0].get_model_by_name('outlet'); window.__n = 0;"
       " if (!window.__armed) { window.__armed = true; o.connect(o.properties.data.change, () => window.__n++); } }")


def _finite(values) -> np.ndarray:
    v = np.array([np.nan if x is None else x for x in values], float)
    return v[np.isfinite(v)]


def _expected(**changes):
    """The default view's main run with ``changes``, computed here (the run the page should show) on the output
    grid the dashboard keeps (:func:`app.runtime.budget.run_key`: a fine plant's output is thinned to bound memory)."""
    return run_closed_loop(run_key(replace(SCENARIOS["fig5"].settings(), **changes)), on_failure="truncate")


def _shows_run_of(s, lam: float, timeout_s: float = 30.0) -> None:
    """The page's outlet becomes the run of ``lam`` (a quick run keeps the status at "ready" while it computes,
    so the last value's curve may land a few ms after the address bar shows it)."""
    want = _expected(lam=lam).S_out
    deadline = time.monotonic() + timeout_s
    while True:
        got = _finite(s.data("outlet", "S_out"))
        if (got.size == want.size and np.allclose(got, want, rtol=0, atol=1e-9)) or time.monotonic() > deadline:
            break
        s.page.wait_for_timeout(100)
    assert got.size == want.size and np.allclose(got, want, rtol=0, atol=1e-9)


def test_the_default_view_shows_each_design_on_the_model_and_on_the_faithful_plant(session):
    s = session()
    s.page.wait_for_function(FILLED, arg="outlet_plant", timeout=120000)
    s.page.wait_for_function(PLANT_DONE, timeout=120000)  # the plant's runs and verdicts
    # the adaptive law on the plant, as fbr_core computes it: it breaks down at about 38 h (the outlet
    # gradient it divides by changes sign)
    plant = _expected(**FAITHFUL_PLANT)
    on_plant = _finite(s.data("outlet_plant", "S_out_adaptive"))
    assert on_plant.size == plant.t.size and np.allclose(on_plant, plant.S_out, rtol=0, atol=1e-9)
    assert 30.0 < plant.t[-1] < 45.0
    on_model = _finite(s.data("outlet", "S_out_adaptive"))
    assert on_model.size == _expected().t.size  # on its own model the same design runs to the end (250 h)
    text = s.models("fbr-verdicts-plant")[0]["text"]
    assert "faithful plant (upwind2 N=400)" in text and "UNSTABLE" in text and "broke down" in text
    # the open loop on the plant: the whole run, finite
    assert _finite(s.data("outlet_plant", "S_out_open")).size == len(s.data("outlet_plant", "t"))
    s.check_clean()


def test_a_mouse_drag_shows_intermediate_curves_and_ends_on_the_released_value(session):
    s = session()
    handle = s.page.locator(".fbr-lam .noUi-handle")
    box = handle.bounding_box()
    x0, y0 = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    s.page.evaluate(ARM)
    s.page.mouse.move(x0, y0)
    s.page.mouse.down()
    for j in range(1, 41):  # 2 s
        s.page.mouse.move(x0 + 120 * j / 40, y0)
        s.page.wait_for_timeout(50)
    during = s.page.evaluate("() => window.__n")
    s.page.mouse.up()
    assert during >= 8, f"{during} curves during a 2-s drag"
    lam = s.value("lam")
    assert lam > 2.5
    s.page.wait_for_function("(lam) => window.location.search.includes('lam=' + lam)", arg=lam, timeout=30000)
    s.wait_ready(timeout=120000)
    _shows_run_of(s, lam)
    s.check_clean()


def test_a_burst_of_presses_ends_on_the_data_of_the_last(session):
    s = session()
    handle = s.page.locator(".fbr-lam .noUi-handle")
    handle.focus()
    for _ in range(10):
        handle.press("ArrowLeft")
        s.page.wait_for_timeout(150)
    s.page.wait_for_function("() => window.location.search.includes('lam=1.0')", timeout=30000)
    s.wait_ready(timeout=120000)
    assert s.value("lam") == pytest.approx(1.0)
    _shows_run_of(s, 1.0)
    s.check_clean()


def test_the_hidden_views_are_built_when_opened_and_render_correctly(session):
    s = session()
    page = s.page
    assert not page.evaluate(HAS_SOURCE, "profile") and not page.evaluate(HAS_SOURCE, "compare")
    before = page.evaluate("() => Bokeh.documents[0]._all_models.size")
    t = s.data("outlet", "t")
    s.open_tab("Profiles")
    assert page.evaluate("() => Bokeh.documents[0]._all_models.size") > before
    cfg = SCENARIOS["fig5"].settings()
    assert s.data("profile", "S")[0] == pytest.approx(_expected().inlet[-1, 0])  # the inlet at the last time
    assert len(s.data("nodes", "z")) == 6
    s.open_tab("Collocation vs finite differences")  # its stage is computed now
    page.wait_for_function(FILLED, arg="compare", timeout=120000)
    assert len(s.data("compare", "S_ref")) == len(t)
    assert "minimum phase" in s.models("fbr-verdicts-comparison")[0]["text"]
    s.open_tab("Closed loop", source="outlet")
    assert s.data("outlet", "t")[-1] == pytest.approx(cfg.t_end)
    canvases = page.evaluate(BY_CLASS, "fbr-verdicts-closed-loop")
    assert canvases and "minimum phase" in canvases[0]["text"]
    s.check_clean()


#: the page position (px) of the data point (x, y) on the map figure
MAP_XY = ("([x, y]) => { const m = [...Bokeh.documents[0]._all_models.values()].find(m => m.type === 'Figure' &&"
          " m.title && (m.title.text || '').includes('stability')); const v = Bokeh.index.find_one(m);"
          " const r = v.canvas_view.el.getBoundingClientRect();"
          " return [r.left + v.frame.x_scale.compute(x), r.top + v.frame.y_scale.compute(y)] }")


def test_the_map_view_marks_the_point_and_a_click_sets_the_two_controls(session):
    from fbr_core.experiment.verdicts import closed_loop_verdict_of

    s = session("?scenario=fig5&controller=pi&Ts=0.5&Kp=0.00177&Ti=6.26")
    s.open_tab("Map: closed-loop stability", source="map")
    cols = {c: s.data("map", c) for c in ("x", "y", "stable", "unstable")}
    assert len(cols["x"]) == 400
    assert s.data("map_point", "x") == pytest.approx([0.00177]) and s.data("map_point", "y") == pytest.approx([6.26])
    assert "of 400 points stable" in s.models("fbr-map-note")[0]["text"]
    # two cells against the dense eigenvalue verdict computed here, on the same plant
    base = replace(SCENARIOS["fig5"].settings(), controller="pi", Ts=0.5, **FAITHFUL_PLANT)
    stable = [i for i, v in enumerate(cols["stable"]) if v == 1.0]
    unstable = [i for i, v in enumerate(cols["stable"]) if v == 0.0]
    assert stable and unstable
    for i in (stable[len(stable) // 2], unstable[len(unstable) // 2]):
        v = closed_loop_verdict_of(replace(base, Kp=cols["x"][i], Ti=cols["y"][i]))
        assert v.stable == bool(cols["stable"][i]), (cols["x"][i], cols["y"][i])
    # a click on an unstable cell takes its two values
    i = unstable[len(unstable) // 2]
    x, y = s.page.evaluate(MAP_XY, [cols["x"][i], cols["y"][i]])
    s.page.mouse.click(x, y)
    # the controls take the cell's values (to the slider's decimals), the link too, and the marker moves there
    s.page.wait_for_function("(kp) => { const q = new URLSearchParams(window.location.search);"
                             " return Math.abs(Number(q.get('Kp')) / kp - 1) < 1e-6 }", arg=cols["x"][i],
                             timeout=30000)
    assert s.value("Kp") == pytest.approx(cols["x"][i]) and s.value("Ti") == pytest.approx(cols["y"][i])
    s.page.wait_for_function("([x, y]) => { const p = Bokeh.documents[0].get_model_by_name('map_point').data;"
                             " return Math.abs(p.x[0] / x - 1) < 1e-6 && Math.abs(p.y[0] / y - 1) < 1e-6 }",
                             arg=[cols["x"][i], cols["y"][i]], timeout=30000)
    s.check_clean()


def test_the_profiles_run_in_hours_and_overlay_the_instants_of_fig6(session):
    s = session()
    s.open_tab("Profiles")
    s.page.wait_for_function(FILLED, arg="profile_overlay", timeout=30000)
    assert s.value("time") == pytest.approx(250.0)  # the player's value is the time shown, in hours
    run = _expected()
    assert s.data("profile_overlay", "t") == pytest.approx([0.0, 40.0, 250.0])
    shown = s.page.evaluate("() => Bokeh.documents[0].get_model_by_name('profile_overlay').data.S"
                            ".map(a => Array.from(a))")
    for t, S in zip((0.0, 40.0, 250.0), shown):
        k = int(np.searchsorted(run.t, t))
        assert np.allclose(S, run.flowing_profile[k, 0, :], rtol=0, atol=1e-9)
    field = s.page.locator(".fbr-overlay input")
    field.fill("0, 40, abc")
    field.press("Enter")
    s.page.wait_for_function("() => Bokeh.documents[0].get_model_by_name('profile_overlay').data.t.length === 2",
                             timeout=30000)
    assert "left out: abc" in s.models("fbr-overlay-note")[0]["text"]
    s.check_clean()


def test_the_plant_profile_is_overlaid_on_the_models_and_ends_where_the_plant_run_does(session):
    # the open loop runs to the end on the plant: its profile at the player's time (250 h) is overlaid
    s = session("?scenario=fig5&controller=open")
    s.page.wait_for_function(PLANT_DONE, timeout=120000)
    s.open_tab("Profiles")
    s.page.wait_for_function(FILLED, arg="profile_plant", timeout=30000)
    fig5 = SCENARIOS["fig5"].settings()
    assert FAITHFUL_PLANT == {"plant": "upwind2", "plant_N": 400}
    plant = run(run_key(replace(fig5, controller="open", method="upwind2", N=400)))  # the open loop of the plant
    z, S, X = (np.array(s.data("profile_plant", c)) for c in ("z", "S", "X"))
    assert z[0] == 0.0 and z[-1] == pytest.approx(plant.z_fine[-1]) and 20 <= z.size <= 41
    # at the outlet: the plant run's own outlet at 250 h; inside: fbr_core's profile of the plant at those z
    assert S[-1] == pytest.approx(plant.S_out[-1], abs=1e-9)
    k = np.searchsorted(plant.z_fine, z)
    assert np.allclose(plant.z_fine[k], z, rtol=0, atol=1e-12)
    assert np.allclose(S, plant.flowing_profile[-1, 0, k], rtol=0, atol=1e-9)
    assert np.allclose(X, plant.fixed_profile[-1, 0, k], rtol=0, atol=1e-9)
    # and it is the plant's, not the model's (they differ by 1.2 %), in the plant's outlet too
    model = run(run_key(replace(fig5, controller="open")))
    assert abs(S[-1] - model.S_out[-1]) > 1e-3
    assert np.allclose(_finite(s.data("outlet_plant", "S_out_open")), plant.S_out, rtol=0, atol=1e-9)
    assert s.models("fbr-plant-profile-note")[0]["text"] == ""
    s.check_clean()


def test_after_a_plant_run_breaks_down_its_profile_is_absent_and_the_page_says_until_when(session):
    s = session()  # the adaptive law breaks down on the plant at about 38 h; the player shows 250 h
    s.page.wait_for_function(PLANT_DONE, timeout=120000)
    s.open_tab("Profiles")
    s.page.wait_for_function("() => ([...Bokeh.documents[0]._all_models.values()].find(m => m.css_classes &&"
                             " m.css_classes.includes('fbr-plant-profile-note')) || {}).text", timeout=30000)
    end = _expected(**FAITHFUL_PLANT).t[-1]
    assert f"ends at t = {end:.4g} h" in s.models("fbr-plant-profile-note")[0]["text"]
    assert len(s.data("profile_plant", "z")) == 0
    s.check_clean()


def test_the_peclet_number_shows_beside_the_dispersion_slider_and_follows_it(session):
    s = session("?scenario=fig5&method=upwind2&Dax=0.01")
    s.open_cards()
    # F0/A = 0.002/0.02 = 0.1 m/h, H = 1 m: Pe = 0.1 / 0.01 = 10
    assert "Pe = (F0/A) H / Dax = 10 at F0" in s.models("fbr-pe-Dax")[0]["text"]
    assert "plant: Pe = (F0/A) H / Dax = 10 at F0 (auto: the Dax of the bed)" in s.models("fbr-pe-plant_Dax")[0]["text"]
    s.press("Dax")  # one step of 0.001 m^2/h: Pe = 0.1 / 0.011
    s.page.wait_for_function("() => window.location.search.includes('Dax=0.011')", timeout=30000)
    s.page.wait_for_function("() => [...Bokeh.documents[0]._all_models.values()].some(m => m.css_classes &&"
                             " m.css_classes.includes('fbr-pe-Dax') && (m.text || '').includes('9.091'))",
                             timeout=30000)
    s.wait_ready(timeout=120000)
    s.check_clean()
