"""Checks that kill the survivors of ``benchmarks/mutation.py`` (see benchmarks/results/mutation.md).

Each test compares with a closed form or a second measurement, never with a number the code printed:

* performance: the trapezoid on a window of exactly two output times; an error exactly on the band edge;
* kinetics: the ratio-dependent partials where ``den**2`` underflows (den < 1e-154), against their closed
  forms at X = 0 and at S = X (the hundreds of property examples found the inf / nan there);
* characteristics: the number of Courant-1 steps ``t_end F / (dz A)``, the wall time against the caller's
  clock, a run withdrawn before its first step, and the fixed component at the inlet node on a linear
  problem with a closed-form solution and a growing feed, an output time just past a step;
* zero dynamics: zeros exactly on the imaginary axis, against the transmission zeros of the pencil.
"""

import time
from types import SimpleNamespace

import numpy as np
import pytest
from linearisation import transmission_zeros
from test_independent_zero_dynamics import F0, SIN

from fbr_core.analysis.performance import indices, performance
from fbr_core.analysis.zero_dynamics import zero_dynamics
from fbr_core.cancel import CancelToken, cancellable
from fbr_core.errors import Cancelled
from fbr_core.inputs import Constant, Inputs
from fbr_core.model import kinetics as kin
from fbr_core.model.network import ReactionNetwork
from fbr_core.solvers.characteristics import characteristics_simulate
from fbr_core.spatial.finite_differences import FiniteDifferences
from fbr_core.system import DiscreteSystem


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


# --- kinetics where den**2 underflows ---
TINY = 1e-200  # den**2 = 1e-400 underflows to 0; den itself and the partials (about 1 / den) are finite


def test_contois_partials_are_finite_where_den_squared_underflows():
    mumax, Kc = 0.35, 0.4
    with np.errstate(divide="raise", invalid="raise", over="raise"):
        dS, dX = kin.contois_partials(TINY, 0.0, mumax, Kc)  # X = 0: dmu/dS = 0, dmu/dX = -mumax Kc / S
        assert dS == 0.0 and dX == pytest.approx(-mumax * Kc / TINY, rel=1e-14)
        dS, dX = kin.contois_partials(TINY, TINY, mumax, Kc)  # S = X: den = (Kc + 1) S
        assert dS == pytest.approx(mumax * Kc / ((Kc + 1) ** 2 * TINY), rel=1e-14)
        assert dX == pytest.approx(-mumax * Kc / ((Kc + 1) ** 2 * TINY), rel=1e-14)


def test_haldane_contois_partials_are_finite_where_den_squared_underflows():
    mumax, Kc, Ki = 0.9, 0.3, 2.5
    with np.errstate(divide="raise", invalid="raise", over="raise"):
        # X = 0: den = S (1 + S / Ki) = S to 1e-200, so dmu/dS = -mumax / Ki, dmu/dX = -mumax Kc / S
        dS, dX = kin.haldane_contois_partials(TINY, 0.0, mumax, Kc, Ki)
        assert dS == pytest.approx(-mumax / Ki, rel=1e-14) or dS == 0.0  # S^2 / Ki underflows to 0 as well
        assert dX == pytest.approx(-mumax * Kc / TINY, rel=1e-14)
        dS, dX = kin.haldane_contois_partials(TINY, TINY, mumax, Kc, Ki)
        assert np.isfinite(dS) and dX == pytest.approx(-mumax * Kc / ((Kc + 1) ** 2 * TINY), rel=1e-14)


# --- characteristics ---
def _decay_network(A=1.0, H=1.0):
    """Fixed X (K1 = 0) and a flowing S consumed at k X S."""
    return ReactionNetwork(fixed=("X",), flowing=("S",), K1=[[0.0]], K2=[[-1.0]],
                           rates=lambda x1, x2: 0.1 * x1[:1] * x2[:1], A=A, H=H, name="decay")


def _decay_run(N, F, t_end, dt_out, A=1.0):
    net = _decay_network(A=A)
    ones = np.ones((1, N + 1))
    return characteristics_simulate(net, Inputs(F=Constant(F), inlet=(Constant(1.0),)), ones, ones, t_end, dt_out,
                                    N=N)


@pytest.mark.parametrize("N,F,A,t_end,steps", [
    (128, 0.125, 1.0, 1.0, 16),  # dt = (1/128) / (1/8) = 1/16 h exactly
    (100, 0.002, 0.02, 25.0, 250),  # dt = 0.1 h, t_end / dt = 250.00000000000003 in floating point
])
def test_step_count_is_the_closed_form(N, F, A, t_end, steps):
    # Courant 1: dt = dz A / F, and the run takes the fewest steps reaching t_end (to round-off)
    assert _decay_run(N, F, t_end, t_end / 4, A=A).info["steps"] == steps


@pytest.mark.parametrize("N,F,k,frac,steps", [
    (128, 0.125, 16, 1.05e-9, 17),  # dt = (1/128) / (1/8) = 1/16 h; t_end = (16 + 1.05e-9) dt: a 17th step
    (16, 1.0 / 256, 4, 5e-10, 4),  # dt = (1/16) / (1/256) = 16 h; t_end = (4 + 5e-10) dt: within step 4's slack
])
def test_an_end_just_past_a_step_is_still_written(N, F, k, frac, steps):
    # the step count (ceil(t_end / dt - 1e-9)) and the output test (t <= t_step + 1e-9 dt) share one slack:
    # every output is written, within frac of a step of its time, so it equals the run ending on the step
    dt = 1.0 / N / F
    late = _decay_run(N, F, (k + frac) * dt, (k + frac) * dt)  # one output, at the end: nothing pending before
    exact = _decay_run(N, F, k * dt, k * dt)
    assert late.info["steps"] == steps and late.t.size == exact.t.size
    np.testing.assert_allclose(late.S_out, exact.S_out, rtol=1e-8)


def test_wall_time_is_within_the_callers_clock():
    start = time.perf_counter()
    res = _decay_run(64, 0.125, 2.0, 0.5)
    elapsed = time.perf_counter() - start
    assert 0.0 <= res.info["wall_time"] <= elapsed


def test_a_run_withdrawn_before_it_starts_takes_no_step():
    token = CancelToken()
    token.cancel()
    with cancellable(token), pytest.raises(Cancelled):
        _decay_run(16, 1.0, 1.0 / 16, 1.0 / 16)  # one step (dt = dz A / F = 1/16 h)


# linear growth on the substrate and consumption by the fixed component, fed exp(lam t):
#   X_t = a S,  S_t + v S_z = -b X  has the solution S = exp(lam t - kap z), X = (a / lam) S,
#   kap = (lam + a b / lam) / v
# the fixed component at the inlet node z = 0 grows with the feed: a step that reacts it with an old feed
# value is second order too, but 85 times less accurate (measured 6.1e-3 against 7.1e-5 at N = 100)
LA, LB, LAM, V, AREA = 0.2, 0.1, 0.2, 0.1, 0.02
KAP = (LAM + LA * LB / LAM) / V


def _growing(t, z):
    return np.exp(LAM * np.asarray(t) - KAP * np.asarray(z))


class _Feed:
    breakpoints = ()

    def __call__(self, t):
        return _growing(t, 0.0)


def _linear_outlet_error(N):
    net = ReactionNetwork(fixed=("X",), flowing=("S",), K1=[[LA, 0.0]], K2=[[0.0, -LB]],
                          rates=lambda x1, x2: np.concatenate([x2[:1], x1[:1]]), A=AREA, H=1.0, name="linear")
    z = np.linspace(0.0, 1.0, N + 1)
    res = characteristics_simulate(net, Inputs(F=Constant(V * AREA), inlet=(_Feed(),)),
                                   (LA / LAM * _growing(0.0, z))[None], _growing(0.0, z)[None], 20.0, 0.5, N=N)
    exact = _growing(res.t, 1.0)
    return np.max(np.abs(res.S_out - exact) / exact)


def test_inlet_node_reacts_with_the_current_feed():
    e50, e100 = _linear_outlet_error(50), _linear_outlet_error(100)
    assert np.log2(e50 / e100) == pytest.approx(2.0, abs=0.05)  # measured 2.00
    assert e100 < 1e-4  # measured 7.1e-5


# --- zero dynamics on the stability boundary ---
def test_zeros_on_the_imaginary_axis_are_not_minimum_phase():
    # an inert bed (K1 = 0): the fixed component neither grows nor decays, so the zero dynamics hold
    # eigenvalues exactly 0; the transmission zeros of (A, B, C) (pencil, QZ) say the same, and a zero with
    # Re = 0 is not in the open left half-plane: not minimum phase
    net = ReactionNetwork(fixed=("X",), flowing=("S",), K1=[[0.0]], K2=[[-1.0]],
                          rates=lambda x1, x2: 0.5 * x1[:1] * x2[:1], A=0.02, H=1.0, name="inert bed")
    system = DiscreteSystem(net, FiniteDifferences("upwind1", N=8))
    x = system.pack(np.ones((1, 8)), np.linspace(4.0, 2.0, 8)[None])
    zeros = transmission_zeros(system, x, F0, [SIN])
    assert np.sum(np.abs(zeros) < 1e-12) == 8 and np.max(zeros.real) == pytest.approx(0.0, abs=1e-12)
    zd = zero_dynamics(system, F0, [SIN], x=x)
    assert zd.max_real == pytest.approx(0.0, abs=1e-12) and not zd.minimum_phase
