"""The work-precision study (``fbr bench``): schema, pinned errors, unstable rows, chart.

The pinned errors are the accuracy guard of every speed optimisation: they
were measured with the time-converged semi-discrete solutions and must not
move by more than 0.5 % (they agree with ``benchmarks/results/bench_*.json``
to two significant digits).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from fbr_core.cli import main
from fbr_core.studies import bench as B


@pytest.fixture(scope="module")
def quick_rows():
    return B.bench(B.quick_cases(), repeats=1)


def _row(rows, method, p=None, alpha=None, beta=None, N=None):
    for r in rows:
        if (r.method, r.p, r.alpha, r.beta, r.N) == (method, p, alpha, beta, N):
            return r
    raise KeyError((method, p, alpha, beta, N))


# relative RMS error of S_out against the reference, as measured by the study
PINNED = [
    (("collocation", 4, 0.0, 4.0, None), 2.502e-2),
    (("collocation", 4, 0.0, 0.0, None), 2.608e-2),
    (("collocation", 4, 2.0, 2.0, None), 2.027e-2),
    (("collocation", 4, 1.0, 1.0, None), 2.120e-2),
    (("collocation", 4, 1.0, 0.0, None), 4.159e-2),
    (("collocation", 10, 0.0, 0.0, None), 1.617e-2),
    (("upwind1", None, None, None, 25), 1.8255e-1),
    (("upwind1", None, None, None, 50), 9.203e-2),
    (("upwind1", None, None, None, 100), 4.745e-2),
    (("upwind2", None, None, None, 25), 2.009e-2),
    (("upwind2", None, None, None, 50), 1.515e-2),
    (("upwind2", None, None, None, 100), 1.179e-2),
]


@pytest.mark.parametrize("key, expected", PINNED, ids=[f"{k[0]}-{k[1] or k[4]}-{k[2]}-{k[3]}" for k, _ in PINNED])
def test_pinned_bench_errors_do_not_move(quick_rows, key, expected):
    r = _row(quick_rows, *key)
    assert r.stable
    assert r.error == pytest.approx(expected, rel=5e-3)
    assert f"{r.error:.1e}" == f"{expected:.1e}"
    assert r.seconds > 0


def test_collocation_p4_is_less_accurate_than_upwind2_on_25_points(quick_rows):
    # the sharp Sin front: the global polynomial rings, second-order upwinding on 25 points does not
    colloc = _row(quick_rows, "collocation", 4, 0.0, 4.0)
    fd = _row(quick_rows, "upwind2", N=25)
    assert fd.error < colloc.error


def test_bench_json_has_the_schema_and_no_nan(capsys):
    cases = [B.Case("collocation", p=4, alpha=0.0, beta=4.0), B.Case("collocation", p=9, alpha=2.0, beta=2.0),
             B.Case("upwind1", N=25)]
    rows = B.bench(cases, repeats=1)
    text = B.rows_to_json(rows)
    assert "NaN" not in text and "Infinity" not in text
    data = json.loads(text)
    keys = ["method", "p", "alpha", "beta", "N", "error", "seconds", "stable", "elements"]
    assert [sorted(d) for d in data] == [sorted(keys)] * 3
    colloc, unstable, fd = data
    assert colloc["method"] == "collocation" and colloc["p"] == 4 and colloc["N"] is None and colloc["stable"] is True
    assert colloc["error"] == pytest.approx(2.502e-2, rel=5e-3)
    # p = 9 with alpha = beta = 2 is unstable: flagged, not dropped, no numbers
    assert unstable == {"method": "collocation", "p": 9, "alpha": 2.0, "beta": 2.0, "N": None, "error": None,
                        "seconds": None, "stable": False, "elements": None}
    assert fd["method"] == "upwind1" and fd["N"] == 25 and fd["p"] is None and fd["alpha"] is None
    assert fd["error"] == pytest.approx(0.18255, rel=5e-3)


def test_cli_bench_json_quick_prints_every_quick_row(capsys):
    assert main(["bench", "--json", "--quick", "--repeats", "1", "--method", "upwind1"]) == 0
    captured = capsys.readouterr()
    data = json.loads(captured.out)
    assert [(d["method"], d["N"]) for d in data] == [("upwind1", 25), ("upwind1", 50), ("upwind1", 100)]
    assert "fbr bench" in captured.err and "3/3" in captured.err  # the progress bar, on stderr only
    assert main(["bench", "--json", "--quick", "--repeats", "1", "--method", "upwind1", "--quiet"]) == 0
    assert capsys.readouterr().err == ""
    assert all(d["stable"] and d["error"] > 0 and d["seconds"] > 0 for d in data)


def test_cli_bench_table_and_plot(tmp_path, capsys):
    out = tmp_path / "wp.html"
    assert main(["bench", "--quick", "--repeats", "1", "--method", "upwind2", "--plot", str(out)]) == 0
    table = capsys.readouterr().out
    lines = table.splitlines()
    assert lines[0].split() == ["method", "p", "alpha", "beta", "E", "N", "error", "ms", "stable"]
    assert len(lines) == 1 + 3 + 1 and lines[1].split()[0] == "upwind2" and lines[1].split()[5] == "25"
    html = out.read_text(encoding="utf-8")
    assert "cdn.bokeh.org" not in html and "https://" not in html.split("<body>")[0]
    assert "upwind2" in html and "relative RMS error of S_out" in html


@pytest.mark.parametrize("argv, word", [
    (["bench", "--plot", "chart.png"], "--plot"),
    (["bench", "--repeats", "0"], "--repeats"),
    (["bench", "--method", "spline"], "--method"),
])
def test_cli_bench_bad_input_exits_2(argv, word, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert word in err and "Traceback" not in err


def test_reference_is_far_more_accurate_than_one_characteristics_run():
    # plain characteristics is first order after the front: N = 400 is off by ~2.8e-5, the
    # Richardson reference (800, 1600) by ~1.3e-7
    from fbr_core.experiment.runner import run
    from fbr_core.experiment.scenarios import scenario_settings

    t, S_ref = B.reference_outlet()
    plain = run(scenario_settings("reference", {"N": 400}))
    assert np.allclose(plain.t, t)
    e400 = B.relative_rms(plain.S_out, S_ref)
    assert 2.0e-5 < e400 < 3.5e-5
    assert B.REFERENCE_ERROR < 1e-3 * min(e for _, e in PINNED)


def test_relative_rms_definition():
    S_ref = np.array([1.0, 2.0, 3.0])
    S = S_ref + np.array([0.1, -0.1, 0.1])
    assert B.relative_rms(S, S_ref) == pytest.approx(0.1 / 2.0)
    assert math.isclose(B.relative_rms(S_ref, S_ref), 0.0)


def test_equivalent_upwind1_grid_of_collocation_p4_is_about_210_points():
    # the paper: collocation p = 4 matches finite differences on about 500 points; here it is ~210
    rows = B.bench([B.Case("collocation", p=4, alpha=0.0, beta=4.0), B.Case("upwind1", N=200),
                    B.Case("upwind1", N=500), B.Case("upwind2", N=25), B.Case("upwind2", N=50)], repeats=1)
    colloc = rows[0]
    N, seconds = B.equivalent_fd(rows, colloc, "upwind1")
    assert 200 < N < 225 and seconds > 0
    # no upwind2 grid of the study is as inaccurate: even N = 25 is better
    assert B.equivalent_fd(rows, colloc, "upwind2") is None
    assert _row(rows, "upwind2", N=25).error < colloc.error


@pytest.mark.parametrize("alpha, beta, p, expected_bias", [(0.0, 4.0, 4, 1.21e-2), (0.0, 0.0, 4, -3.98e-4)])
def test_collocation_steady_outlet_bias(alpha, beta, p, expected_bias):
    # the paper's (0, 4) nodes put the resting outlet 1.2 % above the exact 5 exp(-3) g/l: an error floor
    from fbr_core.experiment.build import initial_state, system_of
    from fbr_core.experiment.settings import Settings

    s = Settings.from_mapping({"method": "collocation", "p": p, "alpha": alpha, "beta": beta})
    system = system_of(s)
    S_out = initial_state(s, system)[system.outlet_index()]
    assert S_out / (5.0 * np.exp(-3.0)) - 1.0 == pytest.approx(expected_bias, rel=1e-2)


def test_element_rows_are_in_the_study_and_radau_elements_beat_their_global_row():
    cases = [c for c in B.all_cases(["collocation"]) if dict(c.extra).get("elements")]
    assert sorted({dict(c.extra)["elements"] for c in cases}) == [2, 4, 8, 16, 32]
    assert {(c.alpha, c.beta) for c in cases} == {(1.0, 0.0), (0.0, 4.0)} and {c.p for c in cases} == {2, 3, 4}
    radau = {"p": 3, "alpha": 1.0, "beta": 0.0}
    glob = B.run_case(B.Case.of("collocation", radau), repeats=1)
    elem = B.run_case(B.Case.of("collocation", {**radau, "elements": 8}), repeats=1)
    assert glob.elements is None and elem.elements == 8
    assert elem.error < 0.25 * glob.error  # 0.0092 against 0.048
    lines = B.rows_to_table([glob, elem]).splitlines()
    assert lines[0].split()[4] == "E" and lines[1].split()[4] == "1" and lines[2].split()[4] == "8"
    assert B.family_of(elem) == "collocation (1,0) p=3 on elements" and B.family_of(glob) == "collocation (1,0)"
