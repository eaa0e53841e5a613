"""The benchmark's scores on series with known answers, and the overall score."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fbr_core.benchmark.scores import SCORE_NAMES, normalised, overall, scores

T = np.linspace(0.0, 10.0, 1001)  # h, step 0.01


def _scores(S_out, S_star=0.25, F=0.002, S_in=5.0, t0=0.0, t1=10.0):
    full = np.ones_like(T)
    return scores(T, np.asarray(S_out) * full, S_star * full, np.asarray(F) * full, np.asarray(S_in) * full, t0, t1,
                  0.0, 0.01)


def test_a_constant_error_gives_exact_integrals():
    sc = _scores(0.27)  # e = 0.02 g/l for 10 h
    assert set(sc) == set(SCORE_NAMES)
    assert sc["iae"] == pytest.approx(0.2)
    assert sc["ise"] == pytest.approx(0.004)
    assert sc["max_abs"] == pytest.approx(0.02)
    assert sc["outside"] == pytest.approx(1.0)  # 0.02 > 0.05 * 0.25
    assert sc["volume"] == pytest.approx(0.02)  # 0.002 m^3/h for 10 h
    assert sc["cod_removed"] == pytest.approx(0.002 * (5.0 - 0.27) * 10.0)  # kg
    assert sc["tv_F"] == 0.0 and sc["on_bound"] == 0.0


def test_a_linear_error_and_a_window():
    sc = _scores(0.25 + 0.001 * T)  # e = 0.001 t
    assert sc["iae"] == pytest.approx(0.05)  # int_0^10 0.001 t dt
    assert sc["ise"] == pytest.approx(1e-6 * 1000 / 3, rel=1e-4)
    # outside the band |e| > 0.0125 g/l from t = 12.5 h: never within 10 h; in the window [4, 10] the IAE
    assert sc["outside"] == 0.0
    assert _scores(0.25 + 0.001 * T, t0=4.0)["iae"] == pytest.approx(0.001 * (100 - 16) / 2)
    half = _scores(np.where(T < 4.0, 0.25, 0.3))
    assert half["outside"] == pytest.approx(0.6, abs=0.002)


def test_flow_scores():
    F = np.where(T < 3.0, 0.002, np.where(T < 5.0, 0.01, 0.004))
    sc = _scores(0.25, F=F)
    assert sc["tv_F"] == pytest.approx(0.008 + 0.006)
    assert sc["on_bound"] == pytest.approx(2.0, abs=0.011)
    assert sc["volume"] == pytest.approx(0.002 * 3 + 0.01 * 2 + 0.004 * 5, rel=1e-3)


def test_the_overall_score_is_the_geometric_mean_of_the_ratios_to_the_open_loop():
    r = normalised({"a": 1.0, "b": 0.5}, {"a": 2.0, "b": 2.0})
    assert r == {"a": 0.5, "b": 0.25}
    assert overall(r) == pytest.approx(math.sqrt(0.5 * 0.25))
    assert normalised({"a": math.nan}, {"a": 1.0})["a"] == math.inf
    assert overall({"a": 0.5, "b": math.inf}) == math.inf
    with pytest.raises(ValueError):
        _scores(0.25, t0=20.0, t1=30.0)
