"""Performance indices at their edges: the trapezoid on a window of exactly two output times, an error exactly
on the band edge, scalar and non-float64 inputs, the reported window and band, refused windows and bands.

Each test compares with a closed form or a second measurement, never with a number the code printed.
"""

from types import SimpleNamespace
import numpy as np
import pytest

from fbr_core.analysis.performance import indices, performance


# --- performance ---
def test_window_of_exactly_two_times_is_one_trapezoid():
    # window t >= 1 h holds t = 1 and 3 h: IAE = (|e1| + |e2|) / 2 * 2 h, ISE = (e1^2 + e2^2) / 2 * 2 h
    t, e = np.array([0.0, 1.0, 3.0]), np.array([4.0, 0.25, -0.5])
    p = indices(t, 2.0 + e, 2.0, np.ones(3), t_from=1.0)
    assert p.IAE == 0.75 and p.ISE == 0.3125 and p.max_deviation == 0.5


def test_an_error_exactly_on_the_band_edge_is_within_the_band():
    # band * |S*| = 0.25 * 2 = 0.5 g/l exactly (binary fractions): |e| = 0.5 is within, so the run settles
    # at the second time (1 h), not never
    t, e = np.array([0.0, 1.0, 2.0, 3.0]), np.array([1.0, 0.5, -0.5, 0.5])
    p = indices(t, 2.0 + e, 2.0, np.ones(4), band=0.25)
    assert p.settled and p.settling_time == 1.0


def test_scalar_setpoint_and_flow_broadcast_and_other_dtypes_give_the_float64_result():
    # the inputs are array_like: a constant S* and F given as numbers, or float32 / integer arrays, are read
    # as float64 arrays (the ISE of float32 errors 0.1 would differ from the float64 one by about 1e-8)
    t = np.array([0.0, 0.5, 2.0, 3.0])
    y = np.array([2.1, 1.7, 2.05, 2.0])
    ref = indices(t, y, np.full(4, 2.0), np.full(4, 3.0))
    assert indices(t, y, 2.0, 3.0) == ref and ref.total_variation_F == 0.0
    t32 = np.array([0.0, 0.1, 0.7, 3.3], np.float32)  # their float32 differences round: 3.3 - 0.7 is not exact
    assert indices(t32, y.astype(np.float32), np.float32(2.0), 3.0) == \
        indices(t32.astype(float), y.astype(np.float32).astype(float), 2.0, 3.0)
    big = np.array([0, 1, 2], dtype=np.int64)  # an integer e of 5e9: e^2 = 2.5e19 overflows int64
    p = indices(big, 5 * 10**9 + big * 0, big * 0, big * 0)
    assert p.ISE == pytest.approx(2 * 2.5e19, rel=1e-15)


def test_the_window_and_band_are_reported_as_given():
    p = indices(np.array([0.0, 1.0, 2.0]), np.array([2.0, 2.5, 2.0]), 2.0, 1.0, t_from=1.0, band=0.25)
    assert (p.t_from, p.band) == (1.0, 0.25) and p.to_dict()["band"] == 0.25


@pytest.mark.parametrize("kwargs,message", [({"band": 0.0}, r"^band must be > 0, got 0\.0$"),
                                            ({"band": -0.01}, r"^band must be > 0, got -0\.01$"),
                                            ({"t_from": 1.5}, r"^t_from = 1\.5 h leaves fewer than two output times$")])
def test_bad_window_or_band_is_refused_with_the_reason(kwargs, message):
    with pytest.raises(ValueError, match=message):
        indices(np.array([0.0, 1.0, 2.0]), np.ones(3), 1.0, 1.0, **kwargs)


def _run_like(t, y, r, F):
    """The fields of a SimulationResult that :func:`performance` reads."""
    return SimpleNamespace(t=t, S_out=y, F=F, signals={"S_star": r})


def test_performance_of_a_run_reads_its_setpoint_flow_and_defaults():
    t = np.array([0.0, 0.5, 1.0, 2.0])
    y, r, F = np.array([3.0, 2.5, 2.0, 2.0]), np.full(4, 2.0), np.array([1.0, 2.0, 2.0, 0.5])
    p = performance(_run_like(t, y, r, F))
    # default window from t = 0 (the errors 1 and 0.5 before t = 1 h count) and band 1 %
    assert p.IAE == 0.25 * 1.5 + 0.25 * 0.5 and p.settling_time == 1.0 and p.band == 0.01
    assert p.total_variation_F == 2.5
    assert performance(_run_like(t, y, r, F), band=0.3).settling_time == 0.5  # 0.5 <= 0.3 * 2 from 0.5 h
    with pytest.raises(ValueError, match="^the result has no setpoint signal S_star$"):
        performance(SimpleNamespace(t=t, S_out=y, F=F, signals={}))
