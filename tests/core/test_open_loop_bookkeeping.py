"""The open loop's parts against their definitions: the output grid, an input restricted to a segment, the
tolerances and counts a run reports, and segments that end between output times.

Found by mutation testing (benchmarks/mutation.py): the output grid could end at n dt_out rounded above
t_end (7 x 0.1 = 0.7000000000000001), a row no segment of the closed loop reached, left as uninitialised
memory (S_out = 5e241 at t = 0.7 h of a continuous PI loop with dt_out = 0.1).
"""

import numpy as np
import pytest

from fbr_core.analysis.steady import discrete_steady_state
from fbr_core.compiled import kernel_mode
from fbr_core.experiment.runner import run
from fbr_core.experiment.settings import Settings
from fbr_core.inputs import Constant, Inputs, PiecewiseLinear, Step
from fbr_core.model.presets import Digester
from fbr_core.solvers.open_loop import (
    DEFAULT_ATOL,
    DEFAULT_RTOL,
    LSODA_ATOL,
    LSODA_RTOL,
    output_times,
    segment_input,
    simulate,
)
from fbr_core.spatial.base import make_scheme
from fbr_core.system import DiscreteSystem
from tests.helpers import CountingSystem

F0, SIN = 0.002, 5.0


@pytest.mark.parametrize("t_end,dt,size", [(0.7, 0.1, 8), (0.3, 0.1, 4), (0.9, 0.3, 4), (10.0, 3.0, 5), (9.0, 3.0, 4),
                                           (250.0, 0.5, 501), (11.8, 0.25, 49)])
def test_the_output_grid_steps_by_dt_out_and_ends_exactly_at_t_end(t_end, dt, size):
    t = output_times(t_end, dt)
    assert t.size == size and t[0] == 0.0 and t[-1] == t_end
    np.testing.assert_allclose(np.diff(t)[: size - 2], dt, rtol=1e-12)
    assert 0.0 < t[-1] - t[-2] <= dt * (1 + 1e-12)


@pytest.mark.parametrize("Ts", [0.0, 0.1])
def test_a_loop_whose_grid_rounds_above_t_end_fills_its_last_row(Ts):
    res = run(Settings.from_mapping({"controller": "pi", "t_end": 0.7, "dt_out": 0.1, "Ts": Ts}))
    assert res.t[-1] == 0.7 and res.is_finite()
    assert res.S_out[-1] == pytest.approx(res.S_out[-2], rel=1e-6)  # at rest: S* is the outlet at rest


def test_a_piecewise_linear_input_on_a_segment_is_its_affine_piece():
    u = PiecewiseLinear((0.0, 1.0, 1.1, 10.0, 20.0), (2.0, 3.0, 7.0, 7.0, 17.0))
    for a, b, slope in ((1.0, 1.1, 40.0), (1.1, 10.0, 0.0), (10.0, 20.0, 1.0), (0.0, 1.0, 1.0)):
        f, constant = segment_input(u, a, b)
        t = np.linspace(a, b, 7)[1:-1]
        np.testing.assert_allclose([f(x) for x in t], u(t), rtol=1e-13, atol=1e-13)
        assert constant == (slope == 0.0)
    f, constant = segment_input(Constant(4.5), 0.0, 1.0)
    assert constant and f(0.3) == 4.5


def _system(method="upwind1", **params):
    sy = DiscreteSystem(Digester().network(), make_scheme(method, 1.0, **(params or {"N": 8})))
    return sy, discrete_steady_state(sy, F0, [SIN])


def test_a_run_reports_its_tolerances_and_every_evaluation():
    base, x = _system()
    sy = CountingSystem(base.network, base.scheme)
    inputs = Inputs(F=Constant(F0), inlet=(Step(SIN, 1.2 * SIN, 1.3),))
    CountingSystem.reset()
    res = simulate(sy, inputs, x, 4.0, 0.5, method="RK45")
    assert (res.info["rtol"], res.info["atol"]) == (DEFAULT_RTOL, DEFAULT_ATOL)
    assert res.info["nfev"] == CountingSystem.calls > 0 and res.info["njev"] == res.info["nlu"] == 0
    assert 0.0 <= res.info["wall_time"] < 60.0
    auto = simulate(sy, inputs, x, 4.0, 0.5)
    assert (auto.info["method"], auto.info["rtol"], auto.info["atol"]) == ("LSODA", LSODA_RTOL, LSODA_ATOL)


def test_a_dense_system_runs_on_the_plain_float_kernel():
    base, x = _system("collocation", p=4)
    sy = CountingSystem(base.network, base.scheme)
    CountingSystem.reset()
    res = simulate(sy, Inputs(F=Constant(F0), inlet=(Step(SIN, 1.2 * SIN, 1.3),)), x, 4.0, 0.5)
    assert res.info["nfev"] > 0 and CountingSystem.calls == 0  # the kernel, not DiscreteSystem.rhs


@pytest.mark.parametrize("method", ["auto", "BDF"])
def test_segments_that_end_between_output_times_continue_from_their_end(method):
    # a constant feed written with breakpoints at 1.3 h and 2.6 h (between outputs) is the constant feed
    sy, x = _system()
    x = x * np.linspace(0.7, 1.2, x.size)  # away from rest, so that a wrong restart shows
    split = Inputs(F=Constant(F0), inlet=(PiecewiseLinear((0.0, 1.3, 2.6), (SIN, SIN, SIN)),))
    whole = Inputs(F=Constant(F0), inlet=(Constant(SIN),))
    a = simulate(sy, split, x, 4.0, 0.5, method=method, rtol=1e-9, atol=1e-12)
    b = simulate(sy, whole, x, 4.0, 0.5, method=method, rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(a.t, b.t)
    np.testing.assert_allclose(a.xi2, b.xi2, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(a.xi1, b.xi1, rtol=1e-6, atol=1e-9)


def test_lsoda_on_a_banded_system_reports_its_evaluations_and_jacobians():
    base, x = _system(N=200)  # stiff (advection at -20 1/h): LSODA switches to BDF and its Jacobians
    sy = CountingSystem(base.network, base.scheme)
    CountingSystem.reset()
    inputs = Inputs(F=Constant(F0), inlet=(Step(SIN, 1.2 * SIN, 1.3),))
    with kernel_mode("python"):  # the Python objects' calls are what is counted
        res = simulate(sy, inputs, x, 30.0, 0.5)
    assert res.info["method"] == "LSODA"
    assert res.info["nfev"] == CountingSystem.node_major_calls > 0
    assert res.info["njev"] == res.info["nlu"] == CountingSystem.banded_jacobians > 0
    compiled = simulate(base, inputs, x, 30.0, 0.5)  # the compiled kernel: the same integration, counted alike
    assert (compiled.info["nfev"], compiled.info["njev"]) == (res.info["nfev"], res.info["njev"])


def test_the_result_holds_time_first_arrays_of_each_component():
    sy, x = _system("collocation", p=4)
    res = simulate(sy, Inputs(F=Constant(F0), inlet=(Constant(SIN),)), x, 2.0, 0.5)
    n1, n2, M = sy.network.n1, sy.network.n2, sy.M
    assert res.xi1.shape == (5, n1, M) and res.xi2.shape == (5, n2, M)
    X1, X2 = sy.unpack(x)
    np.testing.assert_array_equal(res.xi1[0], X1)
    np.testing.assert_array_equal(res.xi2[0], X2)
