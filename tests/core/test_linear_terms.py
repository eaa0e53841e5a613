"""A flow-independent linear term (a toy axial dispersion) added in one place, DiscreteSystem.linear_terms,
reaches every path: rhs, Jacobians, sparsity, flow derivative, node-major and banded forms, kernels, stability."""

from functools import cached_property

import numpy as np
import pytest
import scipy.sparse as sp

from fbr_core.analysis.stability import eigenvalues_at
from fbr_core.analysis.steady import discrete_steady_state
from fbr_core.control.digital import Digital
from fbr_core.control.pi import PIController
from fbr_core.control.sensor import Sensor
from fbr_core.inputs import Constant, Inputs
from fbr_core.model.presets import Digester
from fbr_core.solvers.kernels import fused_rhs, open_loop_rhs
from fbr_core.solvers.open_loop import simulate
from fbr_core.spatial.base import make_scheme
from fbr_core.system import DiscreteSystem, LinearTerm

DAX = 0.01  # m^2/h


def second_derivative(scheme):
    if scheme.sparse:
        N, h = scheme.N, scheme.dz
        full = sp.lil_matrix((N, N + 1))
        for r in range(N):
            i = r + 1
            if i < N:
                full[r, i - 1], full[r, i], full[r, i + 1] = 1 / h**2, -2 / h**2, 1 / h**2
            else:  # zero flux at the outlet: u_{N+1} = u_{N-1}
                full[r, i - 1], full[r, i] = 2 / h**2, -2 / h**2
        full = full.tocsr()
        return full[:, 1:], np.asarray(full[:, 0].toarray()).ravel()
    B = scheme.full_matrix @ scheme.full_matrix
    return B[1:, 1:], B[1:, 0]


class Dispersive(DiscreteSystem):
    @cached_property
    def linear_terms(self):
        D2, d20 = second_derivative(self.scheme)
        return super().linear_terms + (LinearTerm("dispersion", DAX * D2, DAX * d20, flow_scaled=False),)




SCHEMES_ = [("collocation", dict(p=5, alpha=1.0, beta=1.0)), ("upwind1", dict(N=30)), ("upwind2", dict(N=30))]


def _state(sy):
    return np.abs(np.random.default_rng(1).normal(2.0, 1.0, sy.n))


@pytest.mark.parametrize("method,params", SCHEMES_)
def test_a_flow_independent_term_in_linear_terms_reaches_rhs_jacobian_and_flow_derivative(method, params):
    net = Digester().network()
    scheme = make_scheme(method, net.H, **params)
    sy, base = Dispersive(net, scheme), DiscreteSystem(net, scheme)
    x, F, xin = _state(sy), 0.002, np.array([5.0])
    D2, d20 = second_derivative(scheme)
    xi1, xi2 = sy.unpack(x)
    want = base.rhs(0, x, F, xin)
    want[net.n1 * sy.M:] += DAX * (np.asarray(D2 @ xi2[0]).ravel() + d20 * xin[0])
    got = sy.rhs(0, x, F, xin)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    J = sy.jacobian(x, F)
    J = J.toarray() if sp.issparse(J) else J
    eps = 1e-6
    Jfd = np.column_stack([(sy.rhs(0, x + eps * e, F, xin) - sy.rhs(0, x - eps * e, F, xin)) / (2 * eps)
                           for e in np.eye(sy.n)])
    np.testing.assert_allclose(J, Jfd, rtol=1e-5, atol=1e-5 * np.abs(J).max())
    assert np.all((sy.jac_sparsity.toarray() != 0) | (J == 0))
    dF = sy.flow_derivative(x, xin)
    np.testing.assert_allclose(dF, (sy.rhs(0, x, F + 1e-7, xin) - sy.rhs(0, x, F - 1e-7, xin)) / 2e-7,
                               rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("method,params", SCHEMES_)
def test_the_stability_shortcut_falls_back_when_a_term_breaks_triangularity(method, params):
    net = Digester().network()
    sy = Dispersive(net, make_scheme(method, net.H, **params))
    x, F = _state(sy), 0.002
    assert not sy.transport_operator.lower_triangular
    J = sy.jacobian(x, F)
    J = J.toarray() if sp.issparse(J) else J
    np.testing.assert_allclose(np.sort_complex(eigenvalues_at(sy, x, F)), np.sort_complex(np.linalg.eigvals(J)),
                               rtol=1e-8, atol=1e-8)


@pytest.mark.parametrize("method,params", SCHEMES_[1:])
def test_node_major_and_banded_paths_carry_the_term(method, params):
    net = Digester().network()
    sy = Dispersive(net, make_scheme(method, net.H, **params))
    x, F, xin = _state(sy), 0.002, np.array([5.0])
    J = sy.jacobian(x, F).toarray()
    perm = sy.node_order
    y = x[perm]
    np.testing.assert_allclose(sy.rhs_node_major(y, F, xin), sy.rhs(0, x, F, xin)[perm], rtol=1e-12, atol=1e-12)
    ml, mu = sy.band_widths
    Jb = sy.jacobian_banded(y, F)
    Jp = J[np.ix_(perm, perm)]
    dense = np.zeros_like(Jp)
    for j in range(sy.n):
        for i in range(max(0, j - mu), min(sy.n, j + ml + 1)):
            dense[i, j] = Jb[i - j + mu, j]
    np.testing.assert_allclose(dense, Jp, rtol=1e-12, atol=1e-12)


def test_the_plain_float_kernels_carry_the_term():
    net = Digester().network()
    sy = Dispersive(net, make_scheme("collocation", net.H, p=5, alpha=1.0, beta=1.0))
    x, F, xin = _state(sy), 0.002, np.array([5.0])
    got = sy.rhs(0, x, F, xin)
    f = open_loop_rhs(sy)(lambda t: F, [lambda t: 5.0])
    np.testing.assert_allclose(f(0.0, x), got, rtol=1e-12, atol=1e-12)
    ctrl, dig = PIController(F, 0.1, 2.0), Digital(Fmin=0.0, Fmax=0.004)
    sensor = Sensor(sy, sy.scheme.z)
    fun = fused_rhs(sy, sensor, ctrl, dig)([lambda t: 5.0], lambda t: 0.3)
    y = np.concatenate([x, [0.01]])
    m = sensor.measure(x, 5.0)
    Fl = ctrl.law(0.0, y[sy.n:], m, 0.3)
    Fc = dig.clip(Fl)
    ref = np.concatenate([sy.rhs(0, x, Fc, xin), ctrl.derivative(0.0, y[sy.n:], m, 0.3, Fc, Fl)])
    np.testing.assert_allclose(fun(0.0, y), ref, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("method,params", [("collocation", dict(p=5, alpha=1.0, beta=1.0)), ("upwind1", dict(N=200))])
def test_lsoda_and_bdf_agree_with_the_term(method, params):
    net = Digester().network()
    sy = Dispersive(net, make_scheme(method, net.H, **params))
    x0 = discrete_steady_state(sy, 0.002, np.array([5.0]))
    inputs = Inputs(F=Constant(0.0025), inlet=(Constant(5.0),))
    r1 = simulate(sy, inputs, x0, 50.0, 1.0)
    r2 = simulate(sy, inputs, x0, 50.0, 1.0, method="BDF")
    assert r1.S_out[-1] == pytest.approx(r2.S_out[-1], rel=1e-4)
