"""The closed loop's parts, each against what it must be, not against golden numbers of the loop.

The joint Jacobian's pattern against the nonzeros of a difference Jacobian of the loop's right-hand side;
the columns the law reads against perturbing each plant state; the held loop's Jacobian against
differences of the held right-hand side; the output buffer, the breakpoints and the choice of integrator
against their definitions.  These parts only steer SciPy's integrators (which converge with a wrong
pattern or Jacobian, only slower), so a loop's trajectory cannot see their errors: these tests can.
The loop's bookkeeping is checked against what it must equal: a delayed sample against the run's own row
delay hours before, the reported evaluations against counted calls, the rows at a bound against F.
"""

from types import SimpleNamespace

import numpy as np
import pytest
import scipy.sparse as sp

from fbr_core.analysis.steady import discrete_steady_state
from fbr_core.compiled import kernel_mode
from fbr_core.control.digital import Digital
from fbr_core.control.pi import PIController
from fbr_core.control.sensor import Sensor
from fbr_core.experiment.build import controller_of, system_of
from fbr_core.experiment.scenarios import scenario_settings
from fbr_core.inputs import Constant, Inputs, PiecewiseLinear, Step
from fbr_core.model.presets import Digester
from fbr_core.solvers.closed_loop import ClosedLoop, SolverOptions, _breaks, _joint_sparsity, _law_columns, _Output
from fbr_core.solvers.open_loop import segment_inlet, segment_input
from fbr_core.spatial.base import make_scheme
from fbr_core.system import DiscreteSystem
from tests.helpers import CountingSystem, GuardedPI

F0, SIN = 0.002, 5.0


def _plant(method="upwind1", **params):
    plant = DiscreteSystem(Digester().network(), make_scheme(method, 1.0, **(params or {"N": 6})))
    return plant, discrete_steady_state(plant, F0, [SIN])


def _differences(fun, y, eps=1e-7):
    """d fun / d y by central differences, dense."""
    f = lambda v: np.asarray(fun(0.5, v), float)  # noqa: E731
    cols = []
    for j in range(y.size):
        h = eps * max(1.0, abs(y[j]))
        e = np.zeros(y.size)
        e[j] = h
        cols.append((f(y + e) - f(y - e)) / (2 * h))
    return np.column_stack(cols)


def _pi_loop(plant, sensor, digital=None, method="auto", controller=None):
    ctrl = PIController(F0, 0.004, 4.0) if controller is None else controller
    return ClosedLoop(plant, sensor, ctrl, Inputs(F=Constant(F0), inlet=(Constant(SIN),)), Constant(2.0),
                      digital, SolverOptions(method=method))


def _adaptive(N=6):
    """The paper's adaptive law (states of its own, coupled to one another) on upwind1 with N cells as its model."""
    s = scenario_settings("fig5", {"method": "upwind1", "N": N})
    return controller_of(s, system_of(s))


# ---------------------------------------------------------------- the joint pattern

def test_the_joint_pattern_of_a_continuous_loop_is_the_plant_s_the_controller_s_and_f_s_reach():
    plant, x = _plant()
    n, n1M = plant.n, plant.network.n1 * plant.M
    iy = plant.outlet_index()
    P = _joint_sparsity(plant, 1, np.array([iy])).toarray()
    want = np.zeros((n + 1, n + 1))
    want[:n, :n] = plant.jac_sparsity.toarray() != 0
    want[n:, n:] = 1.0
    want[n1M:, [iy, n]] = 1.0  # F reads the outlet and the integral; it acts on every flowing row and the integral
    np.testing.assert_array_equal(P, want)
    # and it holds every nonzero of the loop's Jacobian (SciPy's differences read only these entries)
    loop = _pi_loop(plant, Sensor(plant, plant.scheme.z))
    fun = loop._loop_rhs(segment_inlet(loop.inputs, 0.0, 1.0), segment_input(loop.setpoint, 0.0, 1.0)[0])
    J = _differences(fun, np.append(x * 1.05, 0.1))
    assert not np.any((np.abs(J) > 1e-12) & (P == 0))
    assert np.count_nonzero(J[n1M:n, iy]) == plant.M  # the outlet reaches every substrate row through F


def test_the_joint_pattern_of_a_sampled_loop_is_block_diagonal():
    plant, _ = _plant()
    n = plant.n
    P = _joint_sparsity(plant, 2, None)
    want = sp.block_diag([plant.jac_sparsity != 0, np.ones((2, 2))]).toarray()
    np.testing.assert_array_equal(P.toarray(), want)
    assert set(np.unique(P.data)) == {1.0} and P.shape == (n + 2, n + 2)


# ---------------------------------------------------------------- the law's columns

class _Probed(PIController):
    """The PI law without its scalar kernel: its columns are found by perturbing each measurement."""

    def scalar_kernel(self, nm):
        return None


def _columns_by_perturbing(loop, x, xc0, r0):
    base = float(loop.controller.law(0.0, xc0, loop.measure(x, 0.0), r0))
    cols = []
    for j in range(x.size):
        xp = x.copy()
        xp[j] += 1e-3
        if float(loop.controller.law(0.0, xc0, loop.measure(xp, 0.0), r0)) != base:
            cols.append(j)
    return np.array(cols)


@pytest.mark.parametrize("controller", ["pi", "probed", "adaptive"])
def test_the_law_s_columns_are_the_plant_states_whose_change_moves_f(controller):
    plant, x = _plant()
    sensor = Sensor(plant, plant.scheme.z)
    ctrl = {"pi": lambda: PIController(F0, 0.004, 4.0), "probed": lambda: _Probed(F0, 0.004, 4.0),
            "adaptive": _adaptive}[controller]()
    loop = _pi_loop(plant, sensor, controller=ctrl)
    xc0 = ctrl.initial_state(loop.measure(x, 0.0), 2.0)
    cols = _law_columns(sensor, ctrl, xc0, loop.measure(x, 0.0), 2.0)
    np.testing.assert_array_equal(cols, _columns_by_perturbing(loop, x, xc0, 2.0))
    if controller != "adaptive":
        np.testing.assert_array_equal(cols, [plant.outlet_index()])
    else:  # the gradient at the outlet: more than one substrate node
        assert cols.size > 1 and plant.outlet_index() in cols


# ---------------------------------------------------------------- the held Jacobian

def test_the_held_jacobian_is_the_held_right_hand_side_s():
    plant, x = _plant()
    ctrl = _adaptive()
    loop = _pi_loop(plant, Sensor(plant, plant.scheme.z), Digital(Ts=0.5), method="BDF", controller=ctrl)
    assert loop.radau is None
    m = loop.measure(x, 0.0)
    xc = ctrl.initial_state(m, 2.0) * np.linspace(1.1, 1.3, ctrl.n_states)
    F_law = float(ctrl.law(0.0, xc, m, 2.0))
    fun = loop._held_rhs(m, 2.0, F_law, F_law)
    y = np.append(x * 1.02, xc)
    J = fun.jac(0.5, y)
    assert sp.issparse(J)
    J = J.toarray()
    Jd = _differences(fun, y, eps=1e-6)
    np.testing.assert_allclose(J, Jd, rtol=1e-4, atol=1e-6 * np.abs(Jd).max())
    assert np.any(J[plant.n:, plant.n:] != 0)  # the controller's own block is not empty: it is compared
    assert not np.any(J[: plant.n, plant.n:]) and not np.any(J[plant.n:, : plant.n])  # held: no coupling


# ---------------------------------------------------------------- the integrator and the segments

def test_the_integrator_follows_the_plant_s_structure_unless_named():
    dense, _ = _plant("collocation", p=4)
    sparse, _ = _plant()
    assert SolverOptions().method_for(dense) == "LSODA" and SolverOptions().ivp_method_for(dense) == "DOP853"
    assert SolverOptions().method_for(sparse) == "BDF" and SolverOptions().ivp_method_for(sparse) == "BDF"
    assert SolverOptions(method="LSODA").ivp_method_for(sparse) == "BDF"
    assert SolverOptions(method="Radau").method_for(dense) == SolverOptions(method="Radau").ivp_method_for(dense)
    assert SolverOptions(method="Radau").ivp_method_for(dense) == "Radau"


def test_the_segments_break_only_inside_the_horizon():
    a, b = Step(1.0, 2.0, 3.0), SimpleNamespace(breakpoints=(0.0, 0.5, 10.0, 12.0))
    assert _breaks([a, b, Constant(1.0)], 10.0) == [0.5, 3.0]
    assert _breaks([a, a], 3.0) == []


def test_the_output_buffer_fills_pending_rows_and_keeps_the_prefix_before_a_gap():
    out = _Output(np.array([0.0, 0.5, 1.0, 1.5, 2.0]), np.zeros(2))
    idx, t = out.pending(0.0, 1.2)
    np.testing.assert_array_equal(idx, [1, 2])
    np.testing.assert_allclose(t, [0.5, 1.0, 1.2])  # the segment's end always last
    out.store(idx, np.array([[1.0, 1.0], [2.0, 2.0], [9.0, 9.0]]))
    idx, t = out.pending(0.5, 1.0)
    assert idx.size == 0 and list(t) == [1.0]
    idx, t = out.pending(1.0, 2.0)
    np.testing.assert_array_equal(idx, [3, 4])
    np.testing.assert_allclose(t, [1.5, 2.0])
    keep = out.filled.copy()
    tp, Yp = out.prefix(keep)
    np.testing.assert_allclose(tp, [0.0, 0.5, 1.0])
    np.testing.assert_allclose(Yp[:, 0], [0.0, 1.0, 2.0])
    assert out.prefix(np.zeros(5, bool))[0].size == 1  # at least the first row
    out.store(np.array([3, 4]), np.ones((2, 2)))
    assert out.prefix(out.filled)[0].size == 5


# ---------------------------------------------------------------- what the loop reads at its start and ends

class _Recording(_Probed):
    """The probed PI law, recording the (m, r) of its start and of every call at t = 0."""

    def initial_state(self, m0, r0):
        self.start = (np.array(m0, float), float(r0))
        self.at_zero = []
        return super().initial_state(m0, r0)

    def law(self, t, xc, m, r):
        if np.ndim(t) == 0 and t == 0.0:
            self.at_zero.append((np.array(m, float), float(r)))
        return super().law(t, xc, m, r)


def test_the_start_reads_the_inputs_and_the_setpoint_at_t_0():
    plant, x = _plant()
    ctrl = _Recording(F0, 0.004, 4.0)
    inputs = Inputs(F=Constant(F0), inlet=(Step(SIN, 2 * SIN, 0.5),))
    loop = ClosedLoop(plant, Sensor(plant, plant.scheme.z), ctrl, inputs, Step(2.0, 1.0, 0.5), None,
                      SolverOptions(method="BDF"))
    res = loop.run(x, 1.0, 0.5)
    m0 = Sensor(plant, plant.scheme.z).measure(x, SIN)
    np.testing.assert_array_equal(ctrl.start[0], m0)
    assert ctrl.start[1] == 2.0 and m0[0] == SIN
    assert len(ctrl.at_zero) > plant.M  # the probe of each measurement, at t = 0
    assert all(r == 2.0 for _, r in ctrl.at_zero)
    np.testing.assert_array_equal(ctrl.at_zero[0][0], m0)  # unperturbed first, then one measurement each
    probes = ctrl.at_zero[1 : 1 + m0.size]
    assert [int(np.flatnonzero(m != m0)[0]) for m, _ in probes] == list(range(m0.size))
    assert 0.0 <= res.info["wall_time"] < 60.0


@pytest.mark.parametrize("method,params", [("collocation", {"p": 4}), ("upwind1", {"N": 6})])
def test_a_guard_crossing_stops_the_continuous_loop_there(method, params):
    plant, x = _plant(method, **params)
    loop = _pi_loop(plant, Sensor(plant, plant.scheme.z), controller=GuardedPI(F0, 0.004, 4.0))
    assert loop.event.terminal
    res = loop.run(x, 6.0, 0.5, on_failure="truncate")
    assert res.info["failure"].startswith("guard crossed at t = 3.2000")
    assert res.t[-1] <= 3.2 and res.t.size == 7


def test_a_sampled_loop_with_an_inlet_change_after_its_last_sample():
    # samples at 0, 0.5, 1, 1.5 h; the inlet steps at 1.8 h, between the last sample and t_end = 2 h
    plant, x = _plant()
    loop = ClosedLoop(plant, Sensor(plant, plant.scheme.z), PIController(F0, 0.004, 4.0),
                      Inputs(F=Constant(F0), inlet=(Step(SIN, 2 * SIN, 1.8),)), Constant(2.0), Digital(Ts=0.5),
                      SolverOptions())
    res = loop.run(x, 2.0, 0.1)
    assert res.info["samples"] == 4 and loop.samples.last == 3 and res.t[-1] == pytest.approx(2.0)
    F = {round(t, 6): f for t, f in zip(res.t, res.F)}
    assert len({F[0.0], F[0.5], F[1.0], F[1.5]}) == 4  # the integral moves F at every sample
    assert np.all(res.F[res.t >= 1.5] == F[1.5])  # held from the last sample on
    np.testing.assert_array_equal(loop.samples.F, [F[0.0], F[0.5], F[1.0], F[1.5]])


def test_two_flowing_components_are_measured_at_many_times_at_once():
    from fbr_core.model.presets import TwoStepDigester

    plant = DiscreteSystem(TwoStepDigester().network(), make_scheme("upwind1", 1.0, N=5))
    X = np.random.default_rng(1).uniform(0.5, 2.0, (plant.n, 3))
    t = np.array([0.0, 1.0, 2.0])
    inputs = Inputs(F=Constant(F0), inlet=(Step(3.0, 4.0, 0.5), Step(1.0, 0.5, 1.5)))
    for comp in (0, 1):
        sensor = Sensor(plant, plant.scheme.z, component=comp)
        loop = ClosedLoop(plant, sensor, PIController(F0, 0.004, 4.0), inputs, Constant(1.0))
        both = loop.measure(X, t)
        one = np.column_stack([loop.measure(X[:, k], t[k]) for k in range(3)])
        np.testing.assert_array_equal(both, one)
        assert both[0, 2] == (4.0 if comp == 0 else 0.5)


class _Seen(PIController):
    """The PI law, recording the measurements of each sample."""

    def initial_state(self, m0, r0):
        self.seen = []
        return super().initial_state(m0, r0)

    def law(self, t, xc, m, r):
        if np.ndim(t) == 0:
            self.seen.append((float(t), np.array(m, float)))
        return super().law(t, xc, m, r)


@pytest.mark.parametrize("delay", [0.0, 0.3])
def test_a_sample_reads_the_inlet_when_the_analyser_saw_the_bed(delay):
    # the inlet steps at 0.5 h; the sample at t reads it at t - delay (the feed at 0 before the start)
    plant, x = _plant()
    ctrl = _Seen(F0, 0.004, 4.0)
    inputs = Inputs(F=Constant(F0), inlet=(Step(SIN, 2 * SIN, 0.5),))
    loop = ClosedLoop(plant, Sensor(plant, plant.scheme.z), ctrl, inputs, Constant(2.0), Digital(Ts=0.25, delay=delay),
                      SolverOptions())
    loop.run(x, 1.5, 0.25)
    inlet = {round(t, 6): m[0] for t, m in ctrl.seen}
    assert inlet == {t: (SIN if t - delay < 0.5 else 2 * SIN) for t in (0.0, 0.25, 0.5, 0.75, 1.0, 1.25)}


@pytest.mark.parametrize("kernel, radau", [("compiled", "Radau (banded, compiled)"), ("python", "Radau (banded)")])
@pytest.mark.parametrize("delay", [0.5, 1.0])
def test_a_delay_of_whole_samples_reads_the_same_states_on_both_paths(delay, kernel, radau):
    # the analyser's times t_k - delay fall on segment ends: the banded path must keep them all
    plant, x = _plant()
    runs = {}
    for method in ("auto", "BDF"):
        loop = ClosedLoop(plant, Sensor(plant, plant.scheme.z), PIController(F0, 0.004, 4.0),
                          Inputs(F=Constant(F0), inlet=(Step(SIN, 1.5 * SIN, 0.7),)), Constant(2.0),
                          Digital(Ts=0.5, delay=delay), SolverOptions(method=method, rtol=1e-9, atol=1e-11))
        with kernel_mode(kernel):
            runs[method] = loop.run(x, 4.0, 0.25)
    assert runs["auto"].info["method"] == radau and runs["BDF"].info["method"] == "BDF"
    np.testing.assert_allclose(runs["auto"].F, runs["BDF"].F, rtol=1e-7)
    np.testing.assert_allclose(runs["auto"].S_out, runs["BDF"].S_out, rtol=1e-6)


def test_the_banded_path_reports_the_integrator_s_counts():
    plant, x = _plant()
    loop = ClosedLoop(plant, Sensor(plant, plant.scheme.z), PIController(F0, 0.004, 4.0),
                      Inputs(F=Constant(F0), inlet=(Step(SIN, 1.5 * SIN, 0.7),)), Constant(2.0), Digital(Ts=0.5),
                      SolverOptions())
    # the controller's integral apart, without counts of its own: what remains is the plant's Radau
    loop._controller_held = lambda held, a, t_eval: np.broadcast_to(loop.y[loop.n:], (t_eval.size, loop.nc))
    res = loop.run(x, 3.0, 0.25)
    r = loop.radau
    assert (res.info["nfev"], res.info["njev"], res.info["nlu"]) == (r.nfev, r.njev, r.nlu)
    assert r.nfev > r.nlu >= r.njev > 0


class _CountingPI(PIController):
    calls = 0

    def derivative(self, t, xc, m, r, F, F_law):
        type(self).calls += 1
        return super().derivative(t, xc, m, r, F, F_law)


def test_the_continuous_lsoda_path_reports_every_evaluation():
    base, x = _plant("collocation", p=4)
    plant = CountingSystem(base.network, base.scheme)
    loop = ClosedLoop(plant, Sensor(plant, plant.scheme.z), _CountingPI(F0, 0.004, 4.0),
                      Inputs(F=Constant(F0), inlet=(Step(SIN, 1.5 * SIN, 0.7),)), Constant(2.0), None, SolverOptions(),
                      fused=False)
    CountingSystem.reset()
    _CountingPI.calls = 0
    res = loop.run(x, 3.0, 0.25)
    assert res.info["method"] == "LSODA"
    assert res.info["nfev"] == CountingSystem.calls == _CountingPI.calls > 0  # measured 138


def test_the_banded_path_adds_the_controller_s_own_evaluations():
    # per held segment the controller's derivative is called once to see whether it moves, then by LSODA
    plant, x = _plant()
    loop = ClosedLoop(plant, Sensor(plant, plant.scheme.z), _CountingPI(F0, 0.004, 4.0),
                      Inputs(F=Constant(F0), inlet=(Step(SIN, 1.5 * SIN, 0.7),)), Constant(2.0), Digital(Ts=0.5),
                      SolverOptions())
    _CountingPI.calls = 0
    res = loop.run(x, 3.0, 0.25)
    segments = 7  # samples at 0, 0.5, ..., 2.5 h and the inlet's step at 0.7 h
    r = loop.radau
    assert res.info["nfev"] - r.nfev == _CountingPI.calls - segments > 0  # measured 383 - 349 = 41 - 7
    assert (res.info["njev"], res.info["nlu"]) == (r.njev, r.nlu)  # the integral is not stiff: LSODA's Adams


@pytest.mark.parametrize("delay", [0.5, 0.75])
def test_a_delayed_sample_reads_the_outlet_the_run_had_delay_hours_before(delay):
    # the run's own output rows (every 0.25 h) are the bed's states: the sample at t_k must read the outlet of
    # the row at t_k - delay, the initial state before t = 0
    plant, x = _plant()
    ctrl = _Seen(F0, 0.004, 4.0)
    loop = ClosedLoop(plant, Sensor(plant, plant.scheme.z), ctrl, Inputs(F=Constant(F0), inlet=(Constant(SIN),)),
                      Constant(2.0), Digital(Ts=0.5, delay=delay), SolverOptions(rtol=1e-10, atol=1e-12))
    res = loop.run(x, 4.0, 0.25)
    row = {round(t, 6): s for t, s in zip(res.t, res.S_out)}
    for t, m in ctrl.seen:
        want = x[plant.outlet_index()] if t - delay <= 0 else row[round(t - delay, 6)]
        assert m[-1] == pytest.approx(want, rel=1e-9, abs=1e-12), t
    assert len(ctrl.seen) == 8 and np.ptp(res.S_out) > 1e-2  # the outlet moves: a stale state would show


def test_a_saturated_continuous_loop_counts_its_rows_at_a_bound():
    plant, x = _plant("collocation", p=4)
    dig = Digital(Fmin=0.0019, Fmax=0.00205)
    setpoint = PiecewiseLinear((2.0, 2.0, 3.5, 3.5), (x[plant.outlet_index()], 0.01, 0.01, 4.0))
    loop = ClosedLoop(plant, Sensor(plant, plant.scheme.z), PIController(F0, 0.004, 4.0),
                      Inputs(F=Constant(F0), inlet=(Constant(SIN),)), setpoint, dig, SolverOptions())
    res = loop.run(x, 5.0, 0.25)  # at rest until S* steps at 2 h, then at one bound, from 3.5 h at the other
    low, high = res.F == dig.Fmin, res.F == dig.Fmax
    assert res.info["samples_at_bound"] == np.sum(low | high) and res.info["samples"] == 0
    assert low.any() and high.any() and not (low | high)[res.t < 2.0].any()
