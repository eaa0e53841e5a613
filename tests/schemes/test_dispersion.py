"""Axial dispersion: the Danckwerts boundary-value profile, the upwind schemes' dispersion operator,
its orders, the plug-flow limit, the mass balance, the spectra and the command line."""

import csv
import dataclasses
import io

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from fbr_core.analysis.balance import boundary_fluxes, flowing_balance
from fbr_core.analysis.stability import eigenvalues_at, spectrum
from fbr_core.analysis.steady import discrete_steady_state
from fbr_core.analysis.zero_dynamics import zero_dynamics
from fbr_core.errors import InputError
from fbr_core.experiment.build import network_of, steady_profile_of, system_of
from fbr_core.experiment.keys import model_keys
from fbr_core.experiment.runner import run
from fbr_core.experiment.settings import Settings, spec_of
from fbr_core.inputs import Constant, Inputs, Step
from fbr_core.model.dispersion import first_order_outlet, first_order_profile, peclet
from fbr_core.model.presets import Digester, TwoStepDigester
from fbr_core.model.profile import dispersive_steady_state
from fbr_core.solvers.characteristics import characteristics_simulate
from fbr_core.solvers.open_loop import simulate
from fbr_core.spatial.base import dispersion_operator, dispersive_methods, make_scheme
from fbr_core.system import DiscreteSystem
from tests.helpers import assert_derivatives_match_differences
from tests.helpers import fbr

F0, SIN = 0.002, 5.0  # m^3/h (v = 0.1 m/h), g COD/l
V = F0 / 0.02
K_DIGESTER = 0.4 * 0.05 * 15.0  # first-order rate of the digester at its living root: k1 kd (X/S), 1/h


def _network(Dax, preset=None):
    return dataclasses.replace((preset or Digester()).network(), Dax=Dax)


def _system(method, N, Dax, preset=None):
    return DiscreteSystem(_network(Dax, preset), make_scheme(method, 1.0, N=N))


def _order(errors, Ns):
    return np.polyfit(np.log(Ns), np.log(errors), 1)[0] * -1.0


# --- the exact dispersive steady state ---
@pytest.mark.parametrize("Pe", [2.0, 10.0, 50.0, 400.0])
def test_bvp_matches_the_wehner_wilhelm_closed_form_of_a_first_order_reaction(Pe):
    # the digester at its living root consumes S at first order, k = k1 kd r = 0.3 1/h
    Dax = V * 1.0 / Pe
    z = np.linspace(0.0, 1.0, 21)
    X, S = dispersive_steady_state(_network(Dax), F0, [SIN], z)
    outlet = SIN * first_order_outlet(Pe, K_DIGESTER * 1.0 / V)
    assert S[0, -1] == pytest.approx(outlet, abs=1e-8)
    np.testing.assert_allclose(S[0], first_order_profile(z, K_DIGESTER, V, Dax, 1.0, SIN), atol=1e-8, rtol=0)
    np.testing.assert_allclose(X[0], 15.0 * S[0], rtol=1e-12)
    assert abs(S[0, -1] - SIN * np.exp(-3.0)) > 1e-3  # dispersion changes the outlet: the test can tell
    assert S[0, 0] < SIN  # Danckwerts: a jump at the inlet


def test_the_two_closed_forms_agree_and_tend_to_plug_flow_and_to_a_stirred_tank():
    Da = 3.0
    for Pe in (0.5, 5.0, 80.0):
        Dax = V / Pe
        assert first_order_profile([1.0], Da * V, V, Dax, 1.0, 1.0)[0] == pytest.approx(first_order_outlet(Pe, Da),
                                                                                         rel=1e-12)
    assert first_order_outlet(1e5, Da) == pytest.approx(np.exp(-Da), rel=1e-4)
    assert first_order_outlet(1e-5, Da) == pytest.approx(1.0 / (1.0 + Da), rel=1e-4)


def test_bvp_is_general_two_step_network_against_the_upwind2_grid_limit():
    preset = TwoStepDigester()
    Dax = 0.02
    _, S = dispersive_steady_state(_network(Dax, preset), F0, [SIN, 0.0], [1.0])
    errs = []
    for N in (100, 200):
        sy = _system("upwind2", N, Dax, preset)
        x = discrete_steady_state(sy, F0, np.array([SIN, 0.0]))
        errs.append(np.abs(sy.unpack(x)[1][:, -1] - S[:, 0]).max())
    assert errs[1] < 1e-4
    assert 3.0 < errs[0] / errs[1] < 5.0  # second order towards the boundary-value solution


def test_peclet_number():
    assert peclet(0.002, 0.02, 1.0, 0.01) == pytest.approx(10.0)
    assert peclet(0.002, 0.02, 1.0, 0.0) == float("inf")
    with pytest.raises(ValueError):
        peclet(0.002, 0.02, 1.0, -1.0)


# --- the discretisation: orders on a manufactured solution ---
def _manufactured(method, N, F, Dax):
    """Max nodal error of the steady operator problem for u = e^{-2z} + 2 z e^{-2}, which has u'(1) = 0."""
    H, v = 1.0, F / 0.02
    u = lambda z: np.exp(-2 * z) + 2 * z * np.exp(-2 * H)
    du = lambda z: -2 * np.exp(-2 * z) + 2 * np.exp(-2 * H)
    u_in = u(0.0) - Dax * du(0.0) / v  # Danckwerts at z = 0+
    sy = _system(method, N, Dax)
    op, z = sy.transport_operator, sy.scheme.z
    f = Dax * 4 * np.exp(-2 * z) - v * du(z)  # Dax u'' - v u'
    b = f - op(np.zeros((1, N)), np.array([u_in]), F)[0]
    x = spla.spsolve(sp.csc_matrix(op.matrix(F)), b)
    return np.abs(x - u(z)).max()


@pytest.mark.parametrize("method,order", [("upwind1", 1.0), ("upwind2", 2.0)])
@pytest.mark.parametrize("F,Dax", [(0.002, 0.01), (0.004, 0.05)])
def test_order_on_a_manufactured_solution_with_both_danckwerts_conditions(method, order, F, Dax):
    Ns = np.array([50, 100, 200, 400])
    errs = [_manufactured(method, N, F, Dax) for N in Ns]
    assert abs(_order(errs, Ns) - order) < 0.1
    assert errs[-1] < (5e-3 if order == 1 else 5e-5)


@pytest.mark.parametrize("method", ["upwind1", "upwind2"])
def test_constants_make_the_dispersion_vanish_and_the_operator_is_flow_independent(method):
    scheme = make_scheme(method, 1.0, N=30)
    D2, d20 = dispersion_operator(scheme)
    np.testing.assert_allclose(D2 @ np.ones(30) + d20, 0.0, atol=1e-9)
    assert np.all(d20 == 0)
    sy = _system(method, 30, 0.01)
    assert [t.name for t in sy.linear_terms] == ["advection", "dispersion"]
    assert [t.flow_scaled for t in sy.linear_terms] == [True, False]


@pytest.mark.parametrize("method", ["upwind1", "upwind2"])
def test_jacobians_and_flow_derivative_with_dispersion(method):
    sy = _system(method, 12, 0.02)
    x = np.abs(np.random.default_rng(3).normal(2.0, 1.0, sy.n))
    assert_derivatives_match_differences(sy, x, 0.003, np.array([SIN]))


# --- Dax -> 0: plug flow ---
@pytest.mark.parametrize("method", ["upwind1", "upwind2"])
def test_tiny_dispersion_recovers_plug_flow(method):
    xin = np.array([SIN])
    plug, tiny = _system(method, 100, 0.0), _system(method, 100, 1e-9)
    x0, x1 = discrete_steady_state(plug, F0, xin), discrete_steady_state(tiny, F0, xin)
    np.testing.assert_allclose(x1, x0, rtol=1e-6, atol=0)
    inputs = Inputs(F=Constant(F0), inlet=(Step(SIN, 6.0, 5.0),))
    r0, r1 = simulate(plug, inputs, x0, 30.0, 0.5), simulate(tiny, inputs, x1, 30.0, 0.5)
    np.testing.assert_allclose(r1.S_out, r0.S_out, rtol=1e-6, atol=0)


def test_zero_dispersion_is_bit_identical_to_the_plug_flow_code_path():
    s = Settings(method="upwind2", N=60, t_end=20.0, Dax=0.0)
    assert network_of(s).Dax == 0 and len(system_of(s).linear_terms) == 1
    old = DiscreteSystem(Digester().network(), make_scheme("upwind2", 1.0, N=60))  # the code path before Dax
    new = system_of(s)
    x0 = discrete_steady_state(old, F0, np.array([SIN]))
    assert np.array_equal(discrete_steady_state(new, F0, np.array([SIN])), x0)
    inputs = Inputs(F=Constant(F0), inlet=(Step(SIN, 6.0, 5.0),))
    assert np.array_equal(simulate(new, inputs, x0, 20.0, 0.05).S_out, simulate(old, inputs, x0, 20.0, 0.05).S_out)
    assert np.array_equal(run(s).S_out, run(Settings(method="upwind2", N=60, t_end=20.0)).S_out)


# --- mass balance ---
@pytest.mark.parametrize("method,order", [("upwind1", 1), ("upwind2", 2)])
def test_discrete_steady_state_balances_with_the_dispersive_boundary_flux(method, order):
    xin = np.array([SIN])
    terms = []
    for N in (50, 100, 200):
        sy = _system(method, N, 0.01)
        x = discrete_steady_state(sy, F0, xin)
        through, consumed = flowing_balance(sy, x, F0, xin)
        np.testing.assert_allclose(through, consumed, rtol=1e-10)
        fluxes = boundary_fluxes(sy, x, F0, xin)
        assert set(fluxes) == {"advection", "dispersion"}
        # the advection alone does not close it: the dispersion rows' flux is needed
        assert abs(fluxes["advection"][0] - consumed[0]) > 1e3 * abs(through[0] - consumed[0])
        terms.append(abs(fluxes["dispersion"][0]))
    # in the continuum it vanishes (Danckwerts: the total flux entering is v Sin): it is the scheme's boundary error
    assert terms[1] / terms[2] > 2 ** (order - 0.3)


# --- spectra and zero dynamics ---
@pytest.mark.parametrize("method", ["upwind1", "upwind2"])
def test_spectrum_with_dispersion_is_the_dense_one_not_the_triangular_shortcut(method):
    sy, plug = _system(method, 40, 0.01), _system(method, 40, 0.0)
    assert plug.transport_operator.lower_triangular and not sy.transport_operator.lower_triangular
    x = discrete_steady_state(sy, F0, np.array([SIN]))
    ev = eigenvalues_at(sy, x, F0)
    dense = np.linalg.eigvals(sy.jacobian(x, F0).toarray())
    np.testing.assert_allclose(np.sort_complex(ev), np.sort_complex(dense), rtol=1e-10, atol=1e-10)
    # what the triangular shortcut would give (the diagonal blocks) differs: the test tells the paths apart
    assert np.abs(np.sort(ev.real) - np.sort(eigenvalues_at(plug, x, F0).real)).max() > 1e-3
    sp_ = spectrum(sy, F0, np.array([SIN]))
    assert sp_.stable and sp_.max_real == pytest.approx(dense.real.max(), abs=1e-10)


def test_the_outlet_flow_derivative_vanishes_with_the_danckwerts_outlet():
    # S'(H) = 0: d(dS_out/dt)/dF = -(1/A) S'(H) -> 0 with the grid, so the outlet's relative degree is not one
    # (the paper's linearizing law divides by that gradient); in plug flow it stays at -(1/A) S'(H) = 37.3
    xin = np.array([SIN])
    b = []
    for N in (100, 200):
        sy = _system("upwind2", N, 0.01)
        b.append(sy.flow_derivative(discrete_steady_state(sy, F0, xin), xin)[-1])
    assert abs(b[1]) < 0.1 and 3.5 < b[0] / b[1] < 4.5
    plug = _system("upwind2", 200, 0.0)
    assert plug.flow_derivative(discrete_steady_state(plug, F0, xin), xin)[-1] == pytest.approx(37.3, abs=0.1)


def test_zero_dynamics_and_open_loop_with_dispersion():
    s = Settings(method="upwind2", N=100, Dax=0.01, Sin1=6.0, t_end=300.0, dt_out=1.0)
    sy = system_of(s)
    zd = zero_dynamics(sy, F0, np.array([SIN]))
    assert np.all(np.isfinite(zd.eigenvalues)) and zd.eigenvalues.size == sy.n - 1
    res = run(s)
    _, S6 = dispersive_steady_state(network_of(s), F0, [6.0], [1.0])
    assert res.S_out[-1] == pytest.approx(S6[0, 0], abs=5e-4)  # the run settles at the new dispersive steady state


# --- settings and refusals ---
def test_dax_is_a_model_key_with_a_slider():
    f = spec_of("Dax")
    assert f.default == 0.0 and f.unit == "m^2/h" and f.group == "Model" and f.ui[0] == 0.0
    assert "Dax" in model_keys(Settings())
    assert {"upwind1", "upwind2", "collocation"} <= set(dispersive_methods())
    assert "characteristics" not in dispersive_methods()
    a = run(Settings(method="upwind1", N=50, Dax=0.01, t_end=10.0)).S_out[0]
    b = run(Settings(method="upwind1", N=50, Dax=0.02, t_end=10.0)).S_out[0]
    assert abs(a - b) > 1e-3  # caches key on Dax


@pytest.mark.parametrize("values,key", [
    (dict(Dax=-0.1), "Dax"),
    (dict(Dax=1e6), "Dax"),
    (dict(Dax=0.01, method="characteristics"), "method"),
    (dict(Dax=0.01, method="upwind1", N=3), "N"),
    (dict(Dax=0.01, method="upwind2", controller="pi", plant="upwind1", plant_N=3), "plant_N"),
])
def test_settings_refuse_what_cannot_disperse(values, key):
    with pytest.raises(InputError) as exc:
        Settings(**values)
    assert exc.value.key == key


def test_the_reference_solver_refuses_a_dispersive_network():
    net = _network(0.01)
    with pytest.raises(InputError, match="upwind2"):
        characteristics_simulate(net, Inputs(F=Constant(F0), inlet=(Constant(SIN),)), np.ones((1, 11)),
                                 np.ones((1, 11)), 1.0, 0.5, N=10)


def test_cli_simulate_starts_at_the_exact_dispersive_steady_state():
    code, out, err = fbr("simulate", "--set", "Dax=0.01", "--set", "init=exact", "--set", "method=upwind2",
                         "--set", "N=200", "--set", "t_end=10", "--out", "-")
    assert code == 0, err
    rows = list(csv.DictReader(io.StringIO(out)))
    s = Settings(Dax=0.01, method="upwind2", N=200)
    _, S = steady_profile_of(s, [1.0])
    assert float(rows[0]["S_out"]) == pytest.approx(S[0, 0], abs=1e-9)
    assert float(rows[0]["S_out"]) == pytest.approx(SIN * first_order_outlet(10.0, 3.0), abs=1e-9)


@pytest.mark.parametrize("assignment,key", [
    (["Dax=-0.01"], "Dax"),
    (["Dax=1e6"], "Dax"),
    (["Dax=0.01", "method=characteristics"], "method"),
    (["Dax=0.01", "method=upwind1", "N=3"], "N"),
])
def test_cli_refusals_exit_2_with_one_line_naming_the_key(assignment, key):
    args = [a for kv in assignment for a in ("--set", kv)]
    code, _, err = fbr("simulate", *args, "--out", "-")
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and f"{key}=" in lines[0]
    if key == "method":
        assert "upwind2" in lines[0]


# --- the plant's own dispersion ---
def test_plant_dax_twin_defaults_to_the_model_and_can_differ():
    from fbr_core.experiment.build import plant_of

    base = dict(controller="pi", method="upwind1", N=40, plant="upwind2", plant_N=60)
    assert spec_of("plant_Dax").default is None and spec_of("plant_Dax").group == "Plant"
    assert plant_of(Settings(**base, Dax=0.01)).network.Dax == 0.01  # auto: the model's
    s = Settings(**{**base, "method": "collocation"}, plant_Dax=0.02)  # a plug-flow model on a dispersive plant
    assert system_of(s).network.Dax == 0 and plant_of(s).network.Dax == 0.02
    assert plant_of(Settings(**base, Dax=0.01, plant_Dax=0.0)).network.Dax == 0
    with pytest.raises(InputError) as exc:
        Settings(**{**base, "plant": "upwind1", "plant_N": 3}, plant_Dax=0.01)
    assert exc.value.key == "plant_N"


def test_closed_loop_on_a_dispersive_plant_starts_at_its_dispersive_steady_state():
    s = Settings(controller="pi", method="collocation", plant="upwind2", plant_N=100, plant_Dax=0.01, init="exact",
                 t_end=5.0, Kp=0.15, Ti=0.8)
    res = run(s)
    _, S = steady_profile_of(s, [1.0], Dax=0.01)
    assert res.S_out[0] == pytest.approx(S[0, 0], abs=1e-12)
    assert res.S_out[0] == pytest.approx(SIN * first_order_outlet(10.0, 3.0), abs=1e-8)
    assert np.all(np.isfinite(res.S_out))


def test_beyond_the_bvp_range_discrete_init_starts_newton_from_plug_flow():
    from fbr_core.errors import SteadyStateError

    s = Settings(method="upwind2", N=50, Dax=1e-8, t_end=5.0)  # Pe = 1e7: the outlet layer is 1e-7 m thin
    with pytest.raises(SteadyStateError, match="init=discrete"):
        steady_profile_of(s, [1.0])
    plug = run(Settings(method="upwind2", N=50, t_end=5.0))
    assert run(s).S_out[0] == pytest.approx(plug.S_out[0], rel=1e-5)
