"""The `fbr` command: round trips and bad-input exits (code 2 / 3, one line, no traceback)."""

import csv
import io
import json

import numpy as np
import pytest

from fbr_core import Collocation
from tests.helpers import fbr


def test_collocation_json_round_trip():
    code, out, err = fbr("collocation", "--p", "4", "--alpha", "0", "--beta", "4", "--json")
    assert code == 0, err
    data = json.loads(out)
    c = Collocation(p=4, alpha=0, beta=4)
    assert np.allclose(data["nodes"], c.nodes, atol=1e-15)
    assert np.array(data["B"]).shape == (5, 6)
    assert np.allclose(data["B"], c.B, atol=1e-12)


def test_collocation_height_scales_nodes():
    code, out, _ = fbr("collocation", "--p", "3", "--alpha", "1", "--beta", "1", "--height", "2", "--json")
    assert code == 0
    assert json.loads(out)["nodes"][-1] == pytest.approx(2.0)


def test_collocation_text_table_has_paper_numbers():
    code, out, _ = fbr("collocation")
    assert code == 0
    assert "0.31214" in out and "-0.42276" in out and "37.00000" in out


def test_simulate_csv_to_stdout_has_required_columns():
    code, out, err = fbr("simulate", "--scenario", "fig3", "--set", "t_end=10", "--set", "dt_out=0.5", "--out", "-")
    assert code == 0, err
    rows = list(csv.DictReader(io.StringIO(out)))
    assert {"t", "S_out", "F", "Sin", "S_star"} <= set(rows[0])
    assert len(rows) == 21
    assert float(rows[0]["S_out"]) == pytest.approx(float(rows[0]["S_star"]))
    assert float(rows[-1]["Sin"]) == 6.0


def test_simulate_json_file_matches_python_api(tmp_path):
    from fbr_core import run, scenario_settings

    out = tmp_path / "r.json"
    code, _, err = fbr("simulate", "--scenario", "fig4", "--set", "N=50", "--set", "t_end=20", "--out", str(out))
    assert code == 0, err
    data = json.loads(out.read_text())
    res = run(scenario_settings("fig4", {"N": 50, "t_end": 20}))
    assert np.allclose(data["columns"]["S_out"], res.S_out, rtol=1e-10)
    assert len(data["nodes"]) == 51


def test_simulate_repeat_reports_timing(tmp_path):
    code, _, err = fbr("simulate", "--set", "t_end=5", "--repeat", "3", "--out", str(tmp_path / "a.csv"))
    assert code == 0
    assert "3 runs, median" in err


def test_spectrum_json_verdicts():
    code, out, _ = fbr("spectrum", "--json")
    d = json.loads(out)
    assert code == 0 and d["stable"] is True and d["max_real"] < 0
    code, out, _ = fbr("spectrum", "--set", "p=10", "--json")
    d = json.loads(out)
    assert code == 0 and d["stable"] is False and d["max_real"] > 0


@pytest.mark.parametrize("args,needle", [
    (("simulate", "--set", "p=0"), "p='0'"),
    (("simulate", "--set", "p=abc"), "p='abc'"),
    (("simulate", "--set", "alpha=-1"), "alpha"),
    (("simulate", "--set", "N=1", "--set", "method=upwind1"), "N"),
    (("simulate", "--set", "F0=nan"), "F0"),
    (("simulate", "--set", "Sin0=-1"), "Sin0"),
    (("simulate", "--set", "method=spectral"), "method"),
    (("simulate", "--set", "bogus=1"), "bogus"),
    (("simulate", "--set", "p"), "KEY=VALUE"),
    (("simulate", "--set", "dt_out=100", "--set", "t_end=10"), "dt_out"),
    (("simulate", "--scenario", "fig99"), "fig99"),
    (("simulate", "--out", "x.txt"), "--out"),
    (("simulate", "--out", "/no/such/dir/x.csv"), "--out"),
    (("simulate", "--repeat", "0"), "--repeat"),
    (("collocation", "--p", "0"), "p"),
    (("collocation", "--alpha", "-2"), "alpha"),
    (("collocation", "--p", "x"), "--p"),
    (("nonsense",), "invalid choice"),
])
def test_bad_input_exits_2_with_one_line(args, needle):
    code, out, err = fbr(*args)
    assert code == 2, (code, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert needle in lines[0]
    assert "Traceback" not in err and out == ""


def test_unstable_discretisation_exits_3_and_prints_no_numbers():
    code, out, err = fbr("simulate", "--set", "p=10", "--set", "alpha=0", "--set", "beta=4")
    assert code == 3
    assert out == ""
    line = err.strip()
    assert len(line.splitlines()) == 1
    assert "unstable" in line and "p <= 7" in line and "nan" not in line.lower()


def test_settings_file_round_trip(tmp_path):
    from fbr_core import Settings

    s = Settings(p=6, alpha=1, beta=1, t_end=10, dt_out=1)
    f = tmp_path / "s.json"
    f.write_text(s.to_json())
    code, out, err = fbr("simulate", "--settings", str(f), "--out", "-")
    assert code == 0, err
    rows = list(csv.DictReader(io.StringIO(out)))
    assert len(rows) == 11
    code2, out2, _ = fbr("simulate", "--set", "p=6", "--set", "alpha=1", "--set", "beta=1", "--set", "t_end=10",
                         "--set", "dt_out=1", "--out", "-")
    assert out == out2


@pytest.mark.parametrize("content,needle", [
    ('{"p": 4,\n "alpha": }', "line 2, column"),
    ("[1, 2]", "JSON object"),
    ('{"p": -3}', "p=-3"),
    ('{"evil": "__import__(\'os\')"}', "unknown key"),
])
def test_bad_settings_file_exits_2_naming_the_problem(tmp_path, content, needle):
    f = tmp_path / "bad.json"
    f.write_text(content)
    code, out, err = fbr("simulate", "--settings", str(f))
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and needle in err


def test_spectrum_gives_fig9_verdict_before_and_after_the_disturbance():
    code, out, err = fbr("spectrum", "--scenario", "fig9", "--json")
    assert code == 0, err
    d = json.loads(out)
    assert d["closed_loop_stable"] is True and d["closed_loop_max_real"] < 0
    assert d["closed_loop_after_stable"] is False and d["closed_loop_after_max_real"] > 0.1
