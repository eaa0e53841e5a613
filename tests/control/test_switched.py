"""A continuous PI whose anti-windup chatters along a flow bound: integrated mode by mode (the switched loop).

The switched integration is checked against plain BDF where BDF copes (a coarser plant), and on the case
where BDF alone gave up, it ends in a periodic limit cycle between the bounds.
"""

import io

import numpy as np
import pytest

import fbr_core.solvers.closed_loop as closed_loop
from fbr_core.cli import main
from fbr_core.control.switching import FREE, FROZEN, SLIDE, IntegralAntiWindup
from fbr_core.experiment.runner import run_closed_loop
from fbr_core.experiment.settings import Settings
from tests.helpers import GuardedPI, force_mode_by_mode

#: the issue's command: Fig. 8's PI, continuous, on a 400-cell upwind1 plant
ISSUE = dict(method="collocation", p=4, alpha=0.0, beta=4.0, init="discrete", controller="pi", F0=0.002, Sin0=5.0,
             Sin1=6.0, Sin_t0=39.0, Sin_t1=40.0, t_end=250.0, dt_out=0.5, Kp=0.1, Ti=2.0, Ts=0.0, plant="upwind1",
             plant_N=400)


def test_the_modes_of_the_anti_windup_at_the_upper_and_the_lower_bound():
    aw = IntegralAntiWindup(Kp=0.1, Ti=2.0, Fmin=0.0, Fmax=0.01)
    assert aw.mode(0.01, 0.0, 0.005).name == FREE  # inside the bounds
    assert aw.mode(0.01, 0.0, 0.012) == type(aw.mode(0, 0, 0))(FROZEN, 0.01)  # beyond, the error pushes further
    assert aw.mode(-0.01, 0.0, 0.012).name == FREE  # beyond, the error pulls back: the integral runs
    # on the bound, error pushing out: free integration would push out (de + e/Ti > 0) and freezing pulls in
    # (de < 0): the sliding motion, dI/dt = -Ti de, which keeps F_law on the bound
    slide = aw.mode(0.01, -0.004, 0.01)
    assert slide.name == SLIDE and slide.bound == 0.01 and aw.rate(slide, 0.01, -0.004) == pytest.approx(0.008)
    assert aw.flow(slide, 0.01 + 1e-12) == 0.01
    assert aw.mode(0.01, 0.001, 0.01).name == FROZEN  # even frozen the law moves out
    assert aw.mode(0.01, -0.01, 0.01).name == FREE  # even free the law moves back in (de + e/Ti < 0)
    # the lower bound is the mirror image
    assert aw.mode(-0.01, 0.004, 0.0).name == SLIDE and aw.mode(-0.01, 0.0, -0.001).name == FROZEN
    assert aw.rate(aw.mode(-0.01, 0.0, -0.001), -0.01, 0.0) == 0.0


def test_mode_by_mode_integration_agrees_with_plain_bdf_where_that_one_copes(monkeypatch):
    # a coarser plant and a low Fmax: the flow saturates 13 % of the time and BDF alone gets through
    s = Settings.from_mapping(dict(ISSUE, plant_N=100, Fmax=0.003, t_end=160.0))
    plain = run_closed_loop(s)
    assert np.mean(plain.F >= 0.003 - 1e-12) > 0.1

    force_mode_by_mode(monkeypatch)
    switched = run_closed_loop(s)
    assert np.max(np.abs(switched.S_out - plain.S_out)) < 5e-5  # measured 6.5e-6 g/l
    assert np.max(np.abs(switched.F - plain.F)) < 1e-6  # measured 8.6e-8 m^3/h


def test_the_saturating_continuous_pi_of_the_issue_ends_in_a_limit_cycle(capsys):
    argv = ["simulate"] + [a for k, v in ISSUE.items() for a in ("--set", f"{k}={v}")]
    assert main(argv) == 0  # it exited 3 ("the integrator (BDF) gave up") before
    d = np.genfromtxt(io.StringIO(capsys.readouterr().out), delimiter=",", names=True)
    t, S, F = d["t"], d["S_out"], d["F"]
    assert t[-1] == 250.0 and np.all(np.isfinite(S))
    late = t >= 120
    assert F[late].max() == pytest.approx(0.01) and F[late].min() > 0  # bang on the upper bound, never at 0
    x = S[late] - S[late].mean()
    ups = t[late][1:][(x[:-1] < 0) & (x[1:] >= 0)]
    periods = np.diff(ups)
    assert periods.size >= 8 and np.ptp(periods) <= 1.0 and 10.0 < periods.mean() < 13.0  # about 11.4 h each
    assert 0.12 < S[late].min() and S[late].max() < 0.30  # bounded: a limit cycle, not a blow-up


def test_a_genuine_failure_still_exits_3(capsys):
    # the same loop on upwind2 (not positivity-preserving) drives S negative: refused with the reason
    argv = ["simulate"] + [a for k, v in dict(ISSUE, plant="upwind2").items() for a in ("--set", f"{k}={v}")]
    assert main(argv) == 3
    err = capsys.readouterr().err
    assert "negative concentration" in err and len(err.strip().splitlines()) == 1


def test_the_error_rate_the_modes_are_chosen_by_is_the_derivative_of_the_error():
    # de of a joint state is d/dt (S*(t) - S_out) along the loop's motion with the clipped flow: against central
    # differences of e along that motion, with a sensor at several nodes (the outlet is its last) and a ramp of S*
    from fbr_core.analysis.steady import discrete_steady_state
    from fbr_core.control.digital import Digital
    from fbr_core.control.pi import PIController
    from fbr_core.control.sensor import Sensor
    from fbr_core.inputs import Constant, Inputs, PiecewiseLinear
    from fbr_core.model.presets import Digester
    from fbr_core.solvers.open_loop import segment_inlet, segment_input
    from fbr_core.solvers.switched import _point
    from fbr_core.spatial.base import make_scheme
    from fbr_core.system import DiscreteSystem

    plant = DiscreteSystem(Digester().network(), make_scheme("upwind1", 1.0, N=12))
    x = discrete_steady_state(plant, 0.002, [5.0]) * np.linspace(0.8, 1.1, plant.n)
    sensor = Sensor(plant, [0.25, 0.5, 0.75, 1.0])
    setpoint = PiecewiseLinear((0.0, 10.0), (0.3, 0.8))  # 0.05 g/l per h
    inputs = Inputs(F=Constant(0.002), inlet=(Constant(5.0),))
    ctrl = PIController(0.002, 0.004, 4.0)
    loop = closed_loop.ClosedLoop(plant, sensor, ctrl, inputs, setpoint, Digital(Fmin=0.0019, Fmax=0.00205))
    switching = ctrl.switching(0.0019, 0.00205)
    point = _point(loop, switching, segment_inlet(inputs, 0.0, 10.0), segment_input(setpoint, 0.0, 10.0)[0], 0.0, 10.0)
    t, y = 4.0, np.append(x, 0.02)
    F_law, e, de, _ = point(t, y)
    dx = plant.rhs(t, x, switching.clip(F_law), [5.0])
    h = 1e-4

    def error(s):
        return float(setpoint(t + s)) - float(sensor.measure(x + s * dx, 5.0)[-1])

    assert de == pytest.approx((error(h) - error(-h)) / (2 * h), rel=1e-6)
    assert e == pytest.approx(error(0.0), rel=1e-15)
    assert abs(de - 0.05) > 1e-3  # the outlet moves: de is not the setpoint's rate alone


def _small_loop(controller=None, setpoint=None):
    """A PI loop on a 20-cell upwind1 bed whose flow hits its bounds; S* steps at 2 h and 5 h."""
    from fbr_core.analysis.steady import discrete_steady_state
    from fbr_core.control.digital import Digital
    from fbr_core.control.pi import PIController
    from fbr_core.control.sensor import Sensor
    from fbr_core.inputs import Constant, Inputs, PiecewiseLinear
    from fbr_core.model.presets import Digester
    from fbr_core.spatial.base import make_scheme
    from fbr_core.system import DiscreteSystem

    plant = DiscreteSystem(Digester().network(), make_scheme("upwind1", 1.0, N=20))
    x = discrete_steady_state(plant, 0.002, [5.0])
    s0 = float(x[plant.outlet_index()])
    sp = setpoint or PiecewiseLinear((2.0, 2.0, 5.0, 5.0), (s0, 0.6 * s0, 0.6 * s0, 1.5 * s0))
    ctrl = controller or PIController(0.002, 0.02, 2.0)
    loop = closed_loop.ClosedLoop(plant, Sensor(plant, plant.scheme.z), ctrl,
                                  Inputs(F=Constant(0.002), inlet=(Constant(5.0),)), sp, Digital(Fmin=0.0015, Fmax=0.003),
                                  closed_loop.SolverOptions(method="BDF", rtol=1e-8, atol=1e-10))
    return loop, x


def test_mode_by_mode_segments_continue_from_where_the_last_one_ended(monkeypatch):
    # S* steps at 2 h and 5 h: three segments, each (forced mode by mode) starting from the state the one before
    # returned; against plain BDF, which copes here
    loop, x = _small_loop()
    plain = loop.run(x, 8.0, 0.25)
    assert np.any(plain.F == 0.003) and np.any(plain.F == 0.0015)

    force_mode_by_mode(monkeypatch)
    loop, x = _small_loop()
    switched = loop.run(x, 8.0, 0.25)
    np.testing.assert_allclose(switched.S_out, plain.S_out, rtol=1e-5, atol=1e-8)
    np.testing.assert_allclose(switched.F, plain.F, rtol=1e-5)


def test_a_guard_crossing_in_mode_by_mode_integration_stops_the_loop_there(monkeypatch):
    force_mode_by_mode(monkeypatch)
    loop, x = _small_loop(GuardedPI(0.002, 0.02, 2.0))
    res = loop.run(x, 8.0, 0.25, on_failure="truncate")
    assert res.info["failure"].startswith("guard crossed at t = 3.2000")
    assert res.t[-1] <= 3.2


@pytest.mark.parametrize("bound", [0.003, 0.0015])
def test_a_loop_that_starts_on_a_bound_steps_through_the_switch_it_starts_on(monkeypatch, bound):
    # the integral chosen so that the law starts exactly on a bound: the first mode's surface is zero at its
    # start, its event fires at once, and the loop is nudged 1e-7 h through it; against plain BDF from there
    import fbr_core.solvers.switched as switched

    loop, x = _small_loop()
    e0 = float(loop.setpoint(0.0)) - float(x[loop.plant.outlet_index()])
    xc0 = np.array([2.0 * ((bound - 0.002) / 0.02 - e0)])  # F0 + Kp (e0 + I0 / Ti) = bound
    plain = loop.run(x, 8.0, 0.25, xc0=xc0)
    nudges = []
    solve = switched.solve_ivp

    def counting(*args, **kwargs):  # the nudge is the one solve_ivp call without events
        if "events" not in kwargs:
            nudges.append(1)
        return solve(*args, **kwargs)

    monkeypatch.setattr(switched, "solve_ivp", counting)

    force_mode_by_mode(monkeypatch)
    loop, x = _small_loop()
    res = loop.run(x, 8.0, 0.25, xc0=xc0)
    assert len(nudges) >= 1 and res.F[0] == pytest.approx(bound, rel=1e-12)
    np.testing.assert_allclose(res.S_out, plain.S_out, rtol=1e-5, atol=1e-8)
    np.testing.assert_allclose(res.F, plain.F, rtol=1e-5)
