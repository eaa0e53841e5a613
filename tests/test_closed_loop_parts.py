"""The closed loop's parts, each against what it must be, not against the loop's own output.

The joint Jacobian's pattern against the nonzeros of a difference Jacobian of the loop's right-hand side;
the columns the law reads against perturbing each plant state; the held loop's Jacobian against
differences of the held right-hand side; the output buffer, the breakpoints and the choice of integrator
against their definitions.  These parts only steer SciPy's integrators (which converge with a wrong
pattern or Jacobian, only slower), so a loop's trajectory cannot see their errors: these tests can.
"""

from types import SimpleNamespace

import numpy as np
import pytest
import scipy.sparse as sp

from fbr_core.analysis.steady import discrete_steady_state
from fbr_core.control.digital import Digital
from fbr_core.control.pi import PIController
from fbr_core.control.sensor import Sensor
from fbr_core.experiment.build import controller_of, system_of
from fbr_core.experiment.scenarios import scenario_settings
from fbr_core.inputs import Constant, Inputs, Step
from fbr_core.model.presets import Digester
from fbr_core.solvers.closed_loop import ClosedLoop, SolverOptions, _breaks, _joint_sparsity, _law_columns, _Output
from fbr_core.solvers.open_loop import segment_inlet, segment_input
from fbr_core.spatial.base import make_scheme
from fbr_core.system import DiscreteSystem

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
    base = float(loop.controller.law(0.0, xc0, loop._measure(x, 0.0), r0))
    cols = []
    for j in range(x.size):
        xp = x.copy()
        xp[j] += 1e-3
        if float(loop.controller.law(0.0, xc0, loop._measure(xp, 0.0), r0)) != base:
            cols.append(j)
    return np.array(cols)


@pytest.mark.parametrize("controller", ["pi", "probed", "adaptive"])
def test_the_law_s_columns_are_the_plant_states_whose_change_moves_f(controller):
    plant, x = _plant()
    sensor = Sensor(plant, plant.scheme.z)
    ctrl = {"pi": lambda: PIController(F0, 0.004, 4.0), "probed": lambda: _Probed(F0, 0.004, 4.0),
            "adaptive": _adaptive}[controller]()
    loop = _pi_loop(plant, sensor, controller=ctrl)
    xc0 = ctrl.initial_state(loop._measure(x, 0.0), 2.0)
    cols = _law_columns(sensor, ctrl, xc0, loop._measure(x, 0.0), 2.0)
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
    m = loop._measure(x, 0.0)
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
