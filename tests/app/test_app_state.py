"""The dashboard's state and data, without a browser or a server."""

from dataclasses import replace

import numpy as np
import pytest

from app.plotting import OUTLET_COLUMNS, heatmap_data, nodes_data, outlet_data, profile_data
from app.comparison import compute_comparison
from app.fields import CONTROLS, SPECS
from app.runtime.budget import run_key
from app.session import DashboardState
from app.stages import compute_main, compute_verdicts
from app.url import query_to_values, settings_to_query
from fbr_core.control.base import CONTROLLERS
from fbr_core.experiment.runner import run
from fbr_core.experiment.scenarios import SCENARIOS
from fbr_core.experiment.settings import FIELDS, Settings, settings_from_json
from fbr_core.studies.compare import REFERENCE_N, compare


def test_every_slider_range_lies_inside_the_range_the_settings_allow():
    for key, (start, end, step) in CONTROLS.items():
        spec = SPECS[key]
        assert start < end and step > 0, key
        for v in (start, end):
            assert spec.coerce(v) == pytest.approx(v), key


def test_every_setting_the_issue_lists_has_a_slider():
    listed = ["alpha", "beta", "p", "N", "lam", "omega", "gamma", "Gamma0", "Kp", "Ti", "Ts", "kd_ctrl", "S_star1",
              "S_star_t", "Sin1", "Sin_t0", "Sin_t1", "Fmin", "Fmax", "t_end", "plant_N"]
    keys = {f.key for f in FIELDS}
    for key in listed:
        assert key in CONTROLS and key in keys, key


def test_state_opens_on_the_paper_adaptive_run_and_matches_fbr_core():
    st = DashboardState()
    assert st.scenario == "fig5"
    assert st.settings == SCENARIOS["fig5"].settings()
    assert st.recompute()
    ref = run(SCENARIOS["fig5"].settings())
    np.testing.assert_allclose(st.result.S_out, ref.S_out, rtol=0, atol=1e-12)
    # the adaptive run reaches the setpoint 0.26 g/l set at t = 24 h well before the Sin ramp at 99 h
    k = np.searchsorted(st.result.t, 95.0)
    assert st.result.S_out[k] == pytest.approx(0.26, abs=2e-3)
    assert set(st.companions) == set(CONTROLLERS.names()) - {"adaptive"}
    for discrete in ("gmv", "mpc"):  # the discrete-time laws refuse fig5's continuous loop, with a message
        assert "Ts" in st.companions[discrete]
    assert st.checks["zero_dynamics"].minimum_phase
    assert st.checks["closed_loop"]["adaptive"].stable and st.checks["closed_loop"]["pi"].stable


def test_outlet_columns_are_complete_and_carry_the_companions():
    st = DashboardState(scenario="fig5")
    st.recompute()
    data = outlet_data(st.result, "adaptive", st.companions)
    assert set(data) == set(OUTLET_COLUMNS)
    n = st.result.t.size
    assert all(v.shape == (n,) for v in data.values())
    np.testing.assert_array_equal(data["S_out_adaptive"], data["S_out"])
    np.testing.assert_array_equal(data["S_out_pi"], st.companions["pi"].S_out)
    assert np.all(np.isfinite(data["rho_hat"])) and np.all(np.isfinite(data["Z_true"]))
    # the open-loop companion keeps F = F0
    np.testing.assert_allclose(data["F_open"], st.settings.F0)


def test_profile_and_nodes_come_from_the_run():
    st = DashboardState(scenario="fig3")
    st.recompute()
    r = st.result
    prof, nodes = profile_data(r, 10), nodes_data(r, 10)
    assert prof["z"].shape == prof["S"].shape == prof["X"].shape == (101,)
    assert nodes["z"].shape == (6,)  # inlet, 4 interior collocation nodes, outlet
    np.testing.assert_allclose(nodes["z"][1:5], [0.31213, 0.5789, 0.81289, 0.9627], atol=5e-5)
    # the Lagrange interpolant passes through the node values
    np.testing.assert_allclose(np.interp(nodes["z"], prof["z"], prof["S"])[[0, -1]], nodes["S"][[0, -1]], atol=1e-9)
    img = heatmap_data(r)["image"][0]
    assert img.shape[0] == 101 and img.shape[1] <= 400


def test_unstable_discretisation_keeps_the_last_good_run_and_says_what_to_change():
    st = DashboardState(scenario="fig3")
    st.recompute()
    good = st.result
    s = st.set_values(p=10, alpha=0.0, beta=4.0)
    assert s is not None
    assert not st.accept_main(compute_main(s))
    assert st.result is good
    assert "unstable" in st.message and "p <= 7" in st.message and "last good run" in st.message
    st.set_values(p=4)
    assert st.recompute() and st.message == ""


def test_bad_value_names_the_key_and_keeps_the_settings():
    st = DashboardState(scenario="fig3")
    before = st.settings
    assert st.set_values(Sin_t1=1.0) is None
    assert "Sin_t1" in st.message and "Sin_t0" in st.message
    assert st.settings == before


def test_url_query_round_trip_reproduces_the_settings():
    st = DashboardState(scenario="fig5")
    st.set_values(lam=3.5, p=5, Sin1=7.0)
    q = st.query()
    assert q.startswith("?scenario=fig5&")
    from urllib.parse import parse_qs

    scenario, overrides, _ = query_to_values(parse_qs(q[1:]))
    again = DashboardState(scenario=scenario, overrides=overrides)
    assert again.settings == st.settings
    assert settings_to_query(SCENARIOS["fig8"].settings(), "fig8") == "?scenario=fig8"


def test_settings_json_is_accepted_back():
    st = DashboardState(scenario="fig7")
    st.set_values(lam=1.5)
    assert settings_from_json(st.settings_json()) == st.settings


def test_run_key_ignores_only_what_the_controller_does_not_read():
    s = SCENARIOS["fig5"].settings()
    assert run_key(replace(s, Kp=0.3)) == run_key(s)
    assert run_key(replace(s, lam=3.0)) != run_key(s)
    pi = replace(s, controller="pi")
    assert run_key(replace(pi, lam=3.0)) == run_key(pi)
    assert run_key(replace(pi, Kp=0.3)) != run_key(pi)


def test_comparison_errors_against_the_reference():
    s = SCENARIOS["fig3"].settings()
    cmp_ = compute_comparison(s, "upwind1")
    assert cmp_.reference.label == f"characteristics N={REFERENCE_N}"
    c, f = cmp_.collocation, cmp_.fd
    assert c.label == "collocation p=4, alpha=0, beta=4" and f.label == "upwind1 N=200"
    # the numbers the comparison view shows for Fig. 3 (g COD/l)
    assert c.outlet_rms_error == pytest.approx(0.0074, rel=0.1)
    assert f.outlet_rms_error == pytest.approx(0.0076, rel=0.1)
    assert c.spectrum.stable and f.spectrum.stable
    # independent of the controller settings: the experiment is open loop
    again = compute_comparison(replace(s, controller="pi", Kp=0.2), "upwind1")
    assert again.collocation.outlet_rms_error == c.outlet_rms_error


def test_comparison_with_dispersion_is_against_the_richardson_reference():
    # Dax = 0.01 m^2/h (Pe = 10): the characteristics reference refuses it, the comparison uses upwind2
    # Richardson-extrapolated (fbr_core.studies.dispersive_reference) instead of refusing
    s = replace(SCENARIOS["fig3"].settings(), Dax=0.01, t_end=20.0)
    cmp_ = compute_comparison(s, "upwind2")
    assert not isinstance(cmp_, str), cmp_
    assert cmp_.reference.label.startswith("upwind2 Richardson N=800/1600 (estimated error 1.")
    assert cmp_.fd.label == "upwind2 N=200" and 0 < cmp_.fd.outlet_rms_error < 1e-3
    assert cmp_.collocation.result is not None and np.isfinite(cmp_.collocation.profile_max_error)


def test_comparison_reports_an_unstable_collocation_instead_of_failing():
    s = replace(SCENARIOS["fig3"].settings(), p=10, t_end=20.0)
    cmp_ = compare(s, "upwind2", N_ref=100)
    assert cmp_.collocation.result is None and "unstable" in cmp_.collocation.failure
    assert not cmp_.collocation.spectrum.stable
    assert cmp_.fd.result is not None and cmp_.fd.outlet_rms_error < 0.05


def test_verdicts_flag_a_non_minimum_phase_model():
    s = replace(SCENARIOS["fig5"].settings(), method="upwind1", N=100)
    checks = compute_verdicts(s)
    zd = checks["zero_dynamics"]
    assert zd.eigenvalues.size == 2 * 100 - 1
    # at the Fig. 5 setpoint the upwind model is not minimum phase (fbr_core.control.zero_dynamics_of)
    assert not zd.minimum_phase and zd.max_real == pytest.approx(0.0223, abs=2e-3)
    assert compute_verdicts(replace(s, method="collocation", p=4))["zero_dynamics"].minimum_phase
    assert not compute_verdicts(replace(s, method="collocation", p=6))["zero_dynamics"].minimum_phase
    big = compute_verdicts(replace(s, N=2000))
    assert isinstance(big["zero_dynamics"], str) and "lower N" in big["zero_dynamics"]


def test_two_states_are_independent():
    a, b = DashboardState(scenario="fig5"), DashboardState(scenario="fig5")
    a.set_values(lam=4.0)
    assert b.settings.lam == 2.0 and b.values["lam"] == 2.0
    assert a.values is not b.values


def test_default_settings_are_valid_for_every_preset():
    for name in SCENARIOS:
        st = DashboardState(scenario=name)
        assert st.message == "" and isinstance(st.settings, Settings)


def test_fig9_flags_the_flow_bound_and_the_performance_table_ranks_the_controllers():
    st = DashboardState(scenario="fig9")
    assert st.recompute()
    assert len(st.warnings) == 1 and "lower bound Fmin = 0" in st.warnings[0] and "Kp" in st.warnings[0]
    perf = st.performance
    assert set(perf) == set(CONTROLLERS.names())
    pi_whole, pi_after = perf["pi"]
    ad_whole, ad_after = perf["adaptive"]
    # the sampled PI at Kp = 0.15, Ti = 0.8 h never settles after the ramp; the adaptive law does
    assert not pi_after.settled and ad_after.settled
    assert ad_after.IAE < 0.05 * pi_after.IAE
    assert perf["open"][1].total_variation_F == 0.0


def test_result_cache_is_bounded_in_entries_and_bytes():
    from app.runtime.cache import ResultCache

    r = run(replace(SCENARIOS["fig3"].settings(), t_end=10.0))
    size = r.t.nbytes + r.xi1.nbytes + r.xi2.nbytes + r.inlet.nbytes + r.F.nbytes + r.fixed_profile.nbytes \
        + r.flowing_profile.nbytes + sum(v.nbytes for v in r.signals.values())  # profiles counted when lazy
    calls = []
    by_count = ResultCache(max_bytes=10 * size, max_items=3)
    by_bytes = ResultCache(max_bytes=4.5 * size, max_items=10)
    for k in range(6):
        assert by_count.get(k, lambda: calls.append(k) or r) is r
        by_bytes.get(k, lambda: r)
    assert len(by_count) == 3 and by_count.nbytes == 3 * size
    assert len(by_bytes) == 4 and by_bytes.nbytes == 4 * size
    by_count.get(5, lambda: calls.append("again") or r)
    assert "again" not in calls  # a hit does not recompute
    by_count.get(0, lambda: calls.append("evicted") or r)
    assert "evicted" in calls  # the oldest went first
    small = ResultCache(max_bytes=1.9 * size, max_items=10)
    small.get("big", lambda: r)
    assert len(small) == 0  # more than half the budget: returned, not kept


def test_fig9_verdict_is_given_before_and_after_the_disturbance():
    """Fig. 9's sampled PI is stable at Sin = 5 and unstable at Sin = 6: the dashboard must say both."""
    from app.verdicts import closed_loop_html

    s = SCENARIOS["fig9"].settings()
    checks = compute_verdicts(s)
    assert checks["closed_loop"]["pi"].stable
    s_after, v_after = checks["closed_loop_after"]["pi"]
    assert s_after.Sin0 == 6.0 and not v_after.stable
    assert "after the disturbance (Sin = 6 g/l" in closed_loop_html(s, None, checks, {})


def test_after_disturbance_is_none_without_a_change():
    from fbr_core.experiment.verdicts import after_disturbance

    s = SCENARIOS["fig5"].settings()
    assert after_disturbance(s).Sin0 == s.Sin1
    assert after_disturbance(replace(s, Sin1=s.Sin0, S_star_t=0.0, S_star1=None)) is None


def test_huge_runs_get_a_coarser_output_grid_and_say_so():
    from app.runtime.budget import MAX_STORED_VALUES, output_interval, state_count, thinning_note

    s = SCENARIOS["fig5"].settings()
    assert output_interval(s) == s.dt_out and thinning_note(s) == ""
    big = replace(s, plant="upwind2", plant_N=5000)
    dt = output_interval(big)
    assert dt > s.dt_out and (big.t_end / dt + 1) * state_count(big) <= MAX_STORED_VALUES * 1.01
    assert run_key(big).dt_out == dt
    assert "Output every" in thinning_note(big) and "plant_N" in thinning_note(big)


def test_the_default_views_runs_fit_their_caches():
    """A slider move must find the reference and the comparison in the cache (else each move costs ~2 s)."""
    from app.runtime.cache import REFERENCES, RUNS, SCHEME_ROWS, nbytes
    from app.runtime.runs import cached_run

    s = SCENARIOS["fig5"].settings()
    a, b = compute_comparison(s, "upwind1"), compute_comparison(s, "upwind1")
    assert a.reference is b.reference and a.collocation is b.collocation and a.fd is b.fd
    assert nbytes(a.reference) <= REFERENCES.max_bytes // 2
    assert cached_run(s) is cached_run(s)
    assert max(nbytes(a.collocation), nbytes(a.fd)) <= SCHEME_ROWS.max_bytes // 2
    assert nbytes(cached_run(s)) <= RUNS.max_bytes // 2


def test_a_move_of_p_reruns_only_the_collocation_row():
    """The reference (about 2 s for fig5) and the finite-difference run do not read p, alpha or beta."""
    s = SCENARIOS["fig5"].settings()
    a = compute_comparison(s, "upwind1")
    b = compute_comparison(replace(s, p=3, alpha=1.0, beta=1.0), "upwind1")
    assert b.reference is a.reference and b.fd is a.fd
    assert b.collocation is not a.collocation and b.collocation.label == "collocation p=3, alpha=1, beta=1"
    c = compute_comparison(replace(s, N=100), "upwind1")  # N: the finite-difference row only
    assert c.reference is a.reference and c.collocation is a.collocation and c.fd.label == "upwind1 N=100"
    d = compute_comparison(replace(s, kd=0.06), "upwind1")  # the model: everything
    assert d.reference is not a.reference and d.fd is not a.fd and d.collocation is not a.collocation


def test_run_key_ignores_what_the_method_does_not_read():
    s = SCENARIOS["fig5"].settings()  # collocation
    assert run_key(replace(s, N=50)) == run_key(s)
    assert run_key(replace(s, p=3)) != run_key(s)
    fd = replace(s, method="upwind1", N=100)
    assert run_key(replace(fd, p=3, alpha=1.0, beta=1.0)) == run_key(fd)
    assert run_key(replace(fd, N=120)) != run_key(fd)
    pl = replace(s, plant="upwind1", plant_N=100)  # the plant's keys stay, the model's unused N goes
    assert run_key(replace(pl, N=50)) == run_key(pl) and run_key(replace(pl, plant_N=120)) != run_key(pl)


def test_compacted_results_keep_outlet_and_profiles_and_thin_the_nodes():
    from fbr_core.results import compacted

    r = run(replace(SCENARIOS["fig4"].settings(), N=500, t_end=20.0))
    c = compacted(r)
    assert c.xi2.shape[2] == 101 and c.nodes.size == 102 and c.info["nodes_kept"] == "101 of 500"
    assert np.array_equal(c.S_out, r.S_out) and np.array_equal(c.F, r.F)
    assert np.array_equal(c.flowing_profile, r.flowing_profile) and np.array_equal(c.fixed_profile, r.fixed_profile)
    k = np.searchsorted(r.nodes[1:], c.nodes[1:])
    assert np.array_equal(c.xi2, r.xi2[:, :, k])
    small = run(replace(SCENARIOS["fig3"].settings(), t_end=5.0))
    assert compacted(small) is small


def test_the_plant_view_runs_on_the_faithful_plant_unless_the_settings_name_one():
    from app.stages import FAITHFUL_PLANT, plant_label, plant_settings

    s = SCENARIOS["fig5"].settings()
    assert s.plant == "same" and plant_settings(s) == replace(s, **FAITHFUL_PLANT)
    assert plant_label(s) == "upwind2 N=400"
    named = replace(s, plant="upwind1", plant_N=200)
    assert plant_settings(named) is named and plant_label(named) == "upwind1 N=200"


def test_the_peclet_number_beside_the_dispersion_sliders():
    from app.stages import peclet_note

    s = SCENARIOS["fig5"].settings()
    assert "Pe = inf: plug flow" in peclet_note(s) and "auto" in peclet_note(s, "plant_Dax")
    # F0 = 0.002 m^3/h on A = 0.02 m^2 is 0.1 m/h; H = 1 m; Dax = 0.01 m^2/h: Pe = 0.1 * 1 / 0.01 = 10
    d = replace(s, method="upwind2", Dax=0.01)
    assert "Pe = (F0/A) H / Dax = 10 at F0" in peclet_note(d)
    assert "plant: Pe = (F0/A) H / Dax = 10 at F0 (auto" in peclet_note(d, "plant_Dax")
    own = replace(d, plant="upwind2", plant_Dax=0.002)
    assert "plant: Pe = (F0/A) H / Dax = 50 at F0" in peclet_note(own, "plant_Dax")
