"""Performance indices against numbers computed by hand and closed-form integrals.

The tracking errors are neither 0 nor 1 and the setpoint is not 1, so ISE and
IAE differ, max |e| differs from max e, and a settling band relative to |S*|
differs from an absolute one.
"""

import numpy as np
import pytest

from fbr_core.analysis.performance import indices

# non-uniform times (h), setpoint S* = 2 g/l, errors e = y - S* of both signs
T = np.array([0.0, 0.5, 2.0, 3.0, 4.0, 5.0])
S_STAR = 2.0
E = np.array([0.5, -0.6, 0.015, 0.005, 0.015, 0.004])
F = np.array([1.0, 3.0, 2.0, 2.5, 2.5, 1.0])


def test_iae_ise_and_max_deviation_by_hand():
    p = indices(T, S_STAR + E, S_STAR, F)
    # trapezoids of |e| on dt = 0.5, 1.5, 1, 1, 1
    iae = 0.25 * (0.5 + 0.6) + 0.75 * (0.6 + 0.015) + 0.5 * (0.015 + 0.005) + 0.5 * (0.005 + 0.015) \
        + 0.5 * (0.015 + 0.004)
    ise = 0.25 * (0.25 + 0.36) + 0.75 * (0.36 + 0.000225) + 0.5 * (0.000225 + 0.000025) \
        + 0.5 * (0.000025 + 0.000225) + 0.5 * (0.000225 + 0.000016)
    assert p.IAE == pytest.approx(iae, rel=1e-12)
    assert p.ISE == pytest.approx(ise, rel=1e-12)
    assert p.max_deviation == pytest.approx(0.6, rel=1e-12)  # the negative error is the largest
    assert p.total_variation_F == pytest.approx(2.0 + 1.0 + 0.5 + 0.0 + 1.5, rel=1e-12)


def test_settling_band_is_relative_to_the_setpoint():
    # band 1 % of |S*| = 0.02 g/l: the last error outside is the one at t = 0.5 h
    p = indices(T, S_STAR + E, S_STAR, F, band=0.01)
    assert p.settled and p.settling_time == pytest.approx(2.0)
    # an absolute band of 0.01 g/l would leave t = 2 and t = 4 outside (settled at 5 h, not 2 h):
    # with S* = 0.5 the relative band is 0.005 g/l and exactly that happens
    q = indices(T, 0.5 + E, 0.5, F, band=0.01)
    assert q.settled and q.settling_time == pytest.approx(5.0)
    # and the band reads |S*|: a negative setpoint of the same size settles the same way
    r = indices(T, -S_STAR + E, -S_STAR, F, band=0.01)
    assert r.settled and r.settling_time == pytest.approx(2.0)


def test_settling_time_counts_from_the_window_start():
    p = indices(T, S_STAR + E, S_STAR, F, t_from=0.5, band=0.01)
    # window t = 0.5..5: last outside at 0.5 h, settled at 2 h, i.e. 1.5 h after t_from
    assert p.settled and p.settling_time == pytest.approx(1.5)
    assert p.IAE == pytest.approx(0.75 * 0.615 + 0.5 * 0.02 + 0.5 * 0.02 + 0.5 * 0.019, rel=1e-12)
    assert p.total_variation_F == pytest.approx(1.0 + 0.5 + 1.5, rel=1e-12)


def test_never_settling_run_reports_the_horizon():
    e = np.array([0.5, -0.6, 0.015, 0.005, 0.015, 0.03])
    p = indices(T, S_STAR + e, S_STAR, F, band=0.01)
    assert not p.settled and p.settling_time == pytest.approx(5.0)


@pytest.mark.parametrize("a", [0.3, 2.5])
def test_integrals_against_closed_forms(a):
    # e = a sin(t) on [0, 2 pi]: IAE = 4 a, ISE = pi a^2; trapezoid error O(dt^2) ~ 1e-7 here
    t = np.linspace(0.0, 2 * np.pi, 20001)
    p = indices(t, 3.0 + a * np.sin(t), 3.0, np.zeros_like(t))
    assert p.IAE == pytest.approx(4 * a, rel=1e-6)
    assert p.ISE == pytest.approx(np.pi * a * a, rel=1e-6)
    assert p.max_deviation == pytest.approx(a, rel=1e-6)


def test_a_run_always_inside_the_band_settles_at_once():
    p = indices(T, S_STAR + 0.01 * np.sign(E), S_STAR, F, band=0.01)  # |e| = 0.01 < 0.02
    assert p.settled and p.settling_time == 0.0 and p.max_deviation == pytest.approx(0.01)
