"""The lesson's steps: the nodes, the interpolant against the exact steady profile, the spectrum as p grows, the
current setting on the work-precision study."""

import json
from dataclasses import replace

import numpy as np
import pytest
from numpy.testing import assert_allclose

from app.lesson import STUDY_FILE
from fbr_core.experiment.scenarios import scenario_settings
from fbr_core.spatial.collocation import differentiation_matrix, jacobi_recurrence_roots, lagrange_matrix
from fbr_core.studies import bench
from fbr_core.studies.lesson import (
    chart_step,
    interpolant_step,
    lesson,
    lesson_numbers,
    nodes_step,
    spectrum_step,
    study_rows,
)
from fbr_core.studies.lesson_plots import SOURCE_NAMES, lesson_columns

FIG3 = scenario_settings("fig3")
ROWS = study_rows(STUDY_FILE)


def test_nodes_are_the_paper_table_and_the_recurrence_roots_between_inlet_and_outlet():
    n = nodes_step(4, 0.0, 4.0)
    assert n.nodes[0] == 0.0 and n.nodes[-1] == 1.0
    assert_allclose(n.roots, [0.31213, 0.57892, 0.81289, 0.96272], atol=1e-5)
    for p, a, b in ((3, 1.0, 1.0), (7, 0.0, 0.0), (5, 2.5, 0.5)):
        assert_allclose(nodes_step(p, a, b).roots, jacobi_recurrence_roots(p, a, b), atol=1e-12)


def test_a_larger_beta_draws_the_nodes_towards_the_outlet():
    assert np.all(nodes_step(4, 0.0, 6.0).roots > nodes_step(4, 0.0, 1.0).roots)


def test_the_interpolant_passes_through_the_nodal_values_and_approaches_the_exponential_profile():
    it = interpolant_step(FIG3)
    # the Lagrange basis on the nodes, evaluated at the nodes and on the grid
    assert_allclose(lagrange_matrix(it.z_nodes, it.z_nodes) @ it.nodal, it.nodal, atol=1e-12)
    assert_allclose(lagrange_matrix(it.z_nodes, it.z) @ it.nodal, it.interpolant, atol=1e-12)
    assert_allclose(it.nodal_slope, differentiation_matrix(it.z_nodes) @ it.nodal, atol=1e-10)
    assert it.nodal[0] == FIG3.Sin0
    # the digester's exact steady profile: S = Sin0 exp(-3 z / H), dS/dz = -3 S / H
    assert_allclose(it.exact, FIG3.Sin0 * np.exp(-3 * it.z / FIG3.H), rtol=1e-8)
    assert_allclose(it.exact_slope, -3 * it.exact / FIG3.H, rtol=1e-8)
    assert it.component == "S"
    assert 0.02 < it.value_error < 0.05 and 0.3 < it.slope_error < 0.8
    fine = interpolant_step(replace(FIG3, p=10))
    assert fine.value_error < 1e-6 and fine.slope_error < 1e-4


def test_the_stability_of_each_p_matches_the_work_precision_study():
    for a, b in bench.COLLOCATION_FAMILIES:
        sp_ = spectrum_step(replace(FIG3, alpha=a, beta=b), p_max=12)
        study = {r.p: r.stable for r in ROWS if r.method == "collocation" and (r.alpha, r.beta) == (a, b)}
        assert {p: bool(sp_.stable[p - 1]) for p in study} == study, (a, b)
    sp_ = spectrum_step(FIG3)
    assert sp_.largest_stable == 7 and sp_.current_stable and sp_.eigenvalues.size == 2 * (FIG3.p + 1)
    assert sp_.max_real[7] > 0 > sp_.max_real[6]


def test_the_current_setting_is_measured_as_the_study_measured_it_and_upwind1_of_equal_error_is_near_200_points():
    chart = chart_step(FIG3, ROWS, repeats=1)
    study = next(r for r in ROWS if (r.method, r.p, r.alpha, r.beta) == ("collocation", 4, 0.0, 4.0))
    assert_allclose(chart.row.error, study.error, rtol=1e-6)
    assert chart.timed == "study" and chart.row.seconds == study.seconds
    off_study = chart_step(replace(FIG3, p=4, beta=3.0), ROWS, repeats=1)
    assert off_study.timed == "now" and off_study.row.seconds > 0
    N, seconds = chart.equal["upwind1"]
    assert 200 < N < 500 and seconds > 0
    assert chart.equal["upwind2"] is None  # even upwind2 N = 25 is more accurate
    # the interpolated grid does reach the error: upwind1 on round(N) measured now
    on_grid = bench.run_case(bench.Case("upwind1", N=round(N)), repeats=1)
    assert_allclose(on_grid.error, chart.row.error, rtol=0.02)


def test_an_unstable_p_has_no_point_and_no_grid_of_equal_error():
    chart = chart_step(replace(FIG3, p=10), ROWS, repeats=1)
    assert chart.row.stable is False and chart.row.error is None
    assert chart.equal == {"upwind1": None, "upwind2": None}


def test_every_figure_source_of_a_complete_lesson_holds_data_and_the_numbers_are_json():
    les = lesson(FIG3, ROWS, repeats=1)
    cols = lesson_columns(les, ROWS)
    assert set(cols) == set(SOURCE_NAMES)
    assert all(len(next(iter(c.values()))) > 0 for c in cols.values())
    numbers = json.loads(json.dumps(lesson_numbers(les)))
    assert numbers["largest_stable_p"] == 7 and numbers["equal_N"]["upwind2"] is None
    assert_allclose(numbers["nodes"], les.nodes.nodes)


@pytest.mark.parametrize("key", ["p", "alpha", "beta"])
def test_moving_p_alpha_or_beta_moves_the_nodes(key):
    s = replace(FIG3, **{key: getattr(FIG3, key) + 1})
    assert not np.allclose(nodes_step(s.p, s.alpha, s.beta).nodes[:6], nodes_step(4, 0.0, 4.0).nodes[:6])


def test_the_figures_draw_the_jacobi_weight_and_the_studys_measured_rows():
    les = lesson(replace(FIG3, alpha=1.0, beta=2.0), ROWS, repeats=1)
    cols = lesson_columns(les, ROWS)
    z, w = np.asarray(cols["lesson_weight"]["z"]), np.asarray(cols["lesson_weight"]["w"])
    exact = z**2 * (1 - z)
    assert_allclose(w, exact / exact.max(), atol=1e-12)
    lines = cols["lesson_study"]
    measured = [r for r in ROWS if r.error is not None and r.seconds is not None]
    assert sum(len(xs) for xs in lines["xs"]) == len(measured)
    k = lines["family"].index("collocation (1,2)") if "collocation (1,2)" in lines["family"] else None
    assert k is None  # (1, 2) is no family of the study: its point is measured now
    assert les.chart.timed == "now" and cols["lesson_current"]["error"] == [les.chart.row.error]
    up1 = lines["family"].index("upwind1")
    assert lines["ys"][up1] == [r.error for r in sorted((r for r in measured if r.method == "upwind1"),
                                                        key=lambda r: r.N)]
    assert cols["lesson_equal"]["error"] == [les.chart.row.error] * len(cols["lesson_equal"]["error"])
