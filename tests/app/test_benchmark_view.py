"""The Benchmark view without a browser: the page's controller and its keys' values are the entry; its row is
the protocol's ranking of the runs of ``fbr benchmark``; a key of the controller moves the row and costs only the
entry's runs; a key outside the controller keeps the row; the open loop says why it has no row; the report is a
self-contained page."""

import math
import re

import pytest

from app.benchmark import benchmark_todo, kept, page_entry, table_columns
from app.jupyter import dashboard
from app.runtime.job import Job
from app.views.base import Request
from fbr_core.benchmark.report import ranking
from fbr_core.benchmark.run import Case, Entry, run_case


def _view(board):
    view = next(v for v in board.views if v.title == "Benchmark")
    view.open()
    return view


def _row(board, view, **values):
    if values:
        assert board.state.set_values(**values) is not None
    parts = []
    outcome = view.compute(Request(board.state.settings, board.state.fd_scheme), Job(partial=parts.append))
    view.show(outcome)
    return outcome, parts


@pytest.fixture(scope="module")
def mpc():
    board = dashboard({"scenario": "fig5", "controller": "mpc"})
    view = _view(board)
    outcome, parts = _row(board, view)
    return board, view, outcome, parts


def test_the_row_is_the_protocols_ranking_of_the_page_controller_with_its_keys_values(mpc):
    board, view, row, parts = mpc
    s = board.state.settings
    assert row.entry == Entry("mpc", "mpc", tuple(sorted({"horizon": s.horizon, "kd_ctrl": s.kd_ctrl,
                                                          "move_penalty": s.move_penalty, "mpc_N": s.mpc_N,
                                                          "mpc_drift": s.mpc_drift,
                                                          "mpc_method": s.mpc_method}.items())))
    assert [r["entry"] for r in row.results] == ["open"] * 12 + ["pi_reference"] * 12 + ["mpc"] * 12
    assert row.rows == ranking(row.results) and view.missing() == ""
    # the closed-loop claim of the benchmark: the MPC beats the reference PI, which beats the open loop
    order = [r["entry"] for r in row.rows]
    assert order == ["mpc", "pi_reference", "open"]
    assert row.row("mpc")["overall"] < 0.3 < row.row("pi_reference")["overall"] < 1.0 == row.row("open")["overall"]
    assert row.row("pi_reference")["vs_pi"] == 1.0 and row.row("mpc")["vs_pi"] < 1.0
    # parts came while the runs did: the open loop's, then the reference PI's with their ratios
    assert len(parts) == 2 and not parts[0].complete and len(parts[1].results) == 24


def test_a_run_in_the_view_is_the_run_of_fbr_benchmark(mpc):
    _, view, row, _ = mpc
    case = Case(row.entry, "setpoint", "Pe50")
    mine, opened = run_case(case), run_case(Case(Entry("open", "open"), "setpoint", "Pe50"))
    # the view's run came from a child process (one BLAS thread there, as in every benchmark run): the same bits
    assert mine["iae"] == row.results[-1]["iae"]
    cell = view.table_source.data["setpoint/Pe50"][view.table_source.data["entry"].index("mpc")]
    assert cell == f"{mine['iae'] / opened['iae']:.3g}"
    assert view.ratios.data["x"].count("setpoint/Pe50") == 2 and len(view.ratios.data["x"]) == 24


def test_a_key_of_the_controller_moves_the_row_and_costs_its_runs_only_a_key_outside_it_keeps_the_row(mpc):
    board, view, row, _ = mpc
    assert _row(board, view, Sin1=6.0)[0] == ("same",)  # the protocol fixes the disturbance
    assert board.state.set_values(move_penalty=3.0e5) is not None
    request = Request(board.state.settings, board.state.fd_scheme)
    assert view.stage_text(request).startswith("benchmark fbr-bench-1: 12 runs of mpc")
    moved, _ = _row(board, view)
    assert dict(moved.entry.params)["move_penalty"] == 3.0e5
    assert moved.row("open") == row.row("open") and moved.row("pi_reference")["ratios"] == \
        row.row("pi_reference")["ratios"]
    assert moved.row("mpc")["overall"] != row.row("mpc")["overall"]
    assert all(kept(c) is not None for c in benchmark_todo(moved.entry))


def test_the_open_loop_has_no_row_and_says_why():
    board = dashboard({"scenario": "fig3", "controller": "open"})
    view = _view(board)
    outcome, _ = _row(board, view)
    assert outcome[0] == "note" and "choose a closed-loop controller" in outcome[1]
    assert view.missing() == "no benchmark row, see its note" and view.table_source.data["entry"] == []
    assert page_entry(board.state.settings) is None


def test_a_controller_that_drives_the_plant_unstable_fails_its_runs_and_the_table_says_so(mpc):
    board, view, _, _ = mpc
    outcome, _ = _row(board, view, controller="pi", Kp=0.1, Ti=2.0)  # the paper's Fig. 8 PI
    mine = outcome.row("pi")
    assert math.isinf(mine["overall"]) and mine["failed"]
    data = table_columns(outcome)
    assert "failed" in data["dry_weather/plug"] and "failed" in data["overall"]
    assert "of its runs failed" in view.note.object


def test_the_report_is_a_self_contained_page(mpc):
    board, view, _, _ = mpc
    text = view.report().getvalue()
    assert text.startswith("<!DOCTYPE html>") and "Benchmark fbr-bench-1" in text
    # BokehJS inline: no script or stylesheet is fetched from anywhere
    assert re.findall(r"<script[^>]*\ssrc=", text) == [] and re.findall(r"<link[^>]*\shref=\"http", text) == []
    assert text.count("<script") >= 2 and "Bokeh" in text
