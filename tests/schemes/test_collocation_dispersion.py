"""Orthogonal collocation with axial dispersion (Danckwerts boundary conditions): global and on elements.

The operator (``fbr_core.spatial.collocation_dispersion``) keeps the outlet a
state and its dispersion operator ``(D2, d20)`` F-independent (the scheme contract of
``fbr_core.spatial.base``); these tests pin its steady outlet against the
exact Danckwerts outlet (spectral in p, order p in E), the operator itself
on a manufactured profile at several flows, the plug-flow limit, E = 1,
the mass balance, the consumers (Jacobians, banded form, profiles, sensor,
spectra, zero dynamics) and the command line, open and closed loop.
"""

import csv
import dataclasses
import io

import numpy as np
import pytest

from fbr_core.analysis.balance import balance_weights, boundary_fluxes, flowing_balance
from fbr_core.analysis.stability import eigenvalues_at, spectrum
from fbr_core.analysis.steady import discrete_steady_state
from fbr_core.analysis.zero_dynamics import zero_dynamics
from fbr_core.control.digital import Digital
from fbr_core.control.pi import PIController
from fbr_core.control.sensor import Sensor
from fbr_core.errors import ControlLawError
from fbr_core.experiment.runner import run
from fbr_core.experiment.settings import Settings
from fbr_core.inputs import Constant, Inputs, Step
from fbr_core.model.dispersion import first_order_outlet, first_order_profile
from fbr_core.model.presets import Digester
from fbr_core.model.profile import dispersive_steady_state
from fbr_core.solvers.kernels import fused_rhs, open_loop_rhs
from fbr_core.solvers.open_loop import simulate
from fbr_core.spatial.base import dispersion_operator
from fbr_core.spatial.collocation import Collocation, ElementCollocation, collocation_scheme
from fbr_core.system import DiscreteSystem
from tests.helpers import assert_derivatives_match_differences
from tests.helpers import fbr

F0, SIN, A = 0.002, 5.0, 0.02  # m^3/h (v = 0.1 m/h), g COD/l, m^2
V = F0 / A
DA = 3.0  # Damköhler number of the digester at its living root: k H / v with k = k1 kd X/S = 0.3 1/h
#: the exact steady outlet S(H), g/l, at Pe = (F0/A) H / Dax (Wehner & Wilhelm; also the BVP solver's)
EXACT = {2.0: 0.7686169741, 10.0: 0.4294003432, 50.0: 0.2916284946}


def _system(Dax, **scheme):
    return DiscreteSystem(dataclasses.replace(Digester().network(), Dax=Dax), collocation_scheme(H=1.0, **scheme))


def _outlet_error(Pe, **scheme):
    """Signed error of the discrete steady outlet against the exact dispersive one, g/l."""
    sy = _system(V / Pe, **scheme)
    return float(discrete_steady_state(sy, F0, np.array([SIN]))[-1]) - EXACT[Pe]


def test_the_known_exact_outlets_are_the_closed_form_and_the_bvp():
    for Pe, S in EXACT.items():
        assert SIN * first_order_outlet(Pe, DA) == pytest.approx(S, abs=1e-10)
        _, Sb = dispersive_steady_state(dataclasses.replace(Digester().network(), Dax=V / Pe), F0, [SIN], [1.0])
        assert Sb[0, 0] == pytest.approx(S, abs=1e-8)


# --- the steady outlet converges to the exact dispersive one ---
class TestGlobalCollocationConvergesSpectrallyInP:
    """Paper's nodes, Jacobi(0, 4): |error| (g/l) measured at p = 4, 8, 12, pinned at twice that."""

    measured = {2.0: (1.97e-3, 1.29e-6, 1.48e-10), 10.0: (2.26e-2, 9.46e-4, 6.31e-6), 50.0: (4.16e-2, 4.40e-2, 1.54e-2)}

    @pytest.mark.parametrize("Pe", sorted(EXACT))
    def test_pinned_errors(self, Pe):
        for p, e in zip((4, 8, 12), self.measured[Pe]):
            assert abs(_outlet_error(Pe, p=p)) < 2.0 * e + 1e-12

    @pytest.mark.parametrize("Pe,ps", [(2.0, (4, 6, 8, 10)), (10.0, (6, 8, 10, 12, 14, 16)),
                                       (50.0, (14, 16, 18, 20, 22, 24))])
    def test_the_reduction_per_two_nodes_grows(self, Pe, ps):
        # an algebraic rate p^-k would give factors (p / (p + 2))^-k falling towards 1; spectral ones grow
        errs = np.abs([_outlet_error(Pe, p=p) for p in ps])
        factors = errs[:-1] / errs[1:]
        assert np.all(factors > 2.5) and np.all(np.diff(factors) > 0)
        assert errs[-1] < {2.0: 3e-8, 10.0: 3e-8, 50.0: 2e-5}[Pe]


class TestElementCollocationConvergesAtOrderPInE:
    """On E elements the outlet error falls as E^-p (measured 1.96-2.08 for p = 2, 2.9-3.0 for p = 3, 3.8-4.1 for p = 4)."""

    @pytest.mark.parametrize("Pe", sorted(EXACT))
    @pytest.mark.parametrize("p,alpha,beta", [(2, 0.0, 4.0), (3, 0.0, 4.0), (4, 0.0, 4.0), (3, 1.0, 0.0)])
    def test_rate(self, Pe, p, alpha, beta):
        Es = {50.0: (32, 64, 128), 10.0: (16, 32, 64) if p == 4 else (8, 16, 32)}.get(Pe, (8, 16, 32))
        if p == 4 and Pe == 2.0:
            Es = (4, 8, 16)  # at E = 64 the error meets rounding (2e-9)
        errs = np.abs([_outlet_error(Pe, p=p, alpha=alpha, beta=beta, elements=E) for E in Es])
        rates = np.log2(errs[:-1] / errs[1:])
        assert np.all(rates > p - 0.4) and np.all(rates < p + 0.4), rates

    @pytest.mark.parametrize("Pe,E,measured", [(2.0, 8, 2.32e-5), (10.0, 8, 4.00e-4), (50.0, 8, 4.15e-3),
                                               (50.0, 32, 1.57e-4)])
    def test_pinned_errors_p3(self, Pe, E, measured):
        assert abs(_outlet_error(Pe, p=3, elements=E)) < 2.0 * measured


def test_one_element_is_global_collocation_exactly():
    g, e = Collocation(p=5), ElementCollocation(p=5, elements=1)
    assert np.array_equal(dispersion_operator(g)[0], dispersion_operator(e)[0])
    assert np.array_equal(g.dispersive_inlet_weights(), e.dispersive_inlet_weights())
    sg = DiscreteSystem(_system(0.01, p=5).network, g)
    se = DiscreteSystem(sg.network, e)
    xg, xe = (discrete_steady_state(s, F0, np.array([SIN])) for s in (sg, se))
    assert np.array_equal(xg, xe)
    inputs = Inputs(F=Constant(F0), inlet=(Step(SIN, 6.0, 5.0),))
    assert np.array_equal(simulate(sg, inputs, xg, 20.0, 0.5).S_out, simulate(se, inputs, xe, 20.0, 0.5).S_out)


# --- the operator on a manufactured profile with both Danckwerts conditions, at several flows ---
def _u(z):
    return np.exp(-2 * z) + 2 * z * np.exp(-2.0)  # u'(1) = 0


def _du(z):
    return -2 * np.exp(-2 * z) + 2 * np.exp(-2.0)


def _operator_residual(F, Dax, **scheme):
    """max |op(u) - (Dax u'' - v u')| at the state nodes, u_in from Danckwerts at this F, g/l/h."""
    sy, v = _system(Dax, **scheme), F / A
    z = sy.scheme.z
    u_in = _u(0.0) - Dax * _du(0.0) / v
    exact = Dax * 4 * np.exp(-2 * z) - v * _du(z)
    return np.abs(sy.transport_operator(_u(z)[None], np.array([u_in]), F)[0] - exact).max()


@pytest.mark.parametrize("F", [0.001, 0.002, 0.004])
@pytest.mark.parametrize("Dax", [0.01, 0.05])
def test_operator_reproduces_the_dispersive_transport_of_a_danckwerts_profile(F, Dax):
    glob = [_operator_residual(F, Dax, p=p) for p in (4, 8, 12)]
    assert glob[0] < 4e-4 and glob[1] < 5e-7 and glob[2] < 2e-10  # measured 2.3e-4, 2.2e-7, 6.3e-11 at worst
    elem = np.array([_operator_residual(F, Dax, p=3, elements=E) for E in (8, 16, 32)])
    assert elem[-1] < 2e-5  # measured 9.6e-6 at worst
    assert np.all(np.log2(elem[:-1] / elem[1:]) > 2.5)  # measured 2.7-2.9


@pytest.mark.parametrize("scheme", [dict(p=6), dict(p=3, elements=4), dict(p=3, elements=40)])
def test_the_dispersion_term_is_flow_independent_and_kills_constants(scheme):
    sy = _system(0.01, **scheme)
    assert [t.flow_scaled for t in sy.linear_terms] == [True, False]
    D2, d20 = dispersion_operator(sy.scheme)
    M = sy.M
    np.testing.assert_allclose(D2 @ np.ones(M) + d20, 0.0, atol=1e-8 * np.abs(D2).max())
    assert np.all(d20 == 0)
    x = np.random.default_rng(1).uniform(0.5, 2.0, (1, M))
    rhs = [sy.transport_operator(x, np.array([SIN]), F)[0] for F in (0.001, 0.002, 0.003)]
    np.testing.assert_allclose(rhs[0] - 2 * rhs[1] + rhs[2], 0.0, atol=1e-9 * np.abs(rhs[1]).max())  # affine in F


# --- Dax -> 0 is plug-flow collocation ---
@pytest.mark.parametrize("scheme", [dict(p=4), dict(p=3, elements=4)])
def test_tiny_dispersion_recovers_plug_flow_collocation(scheme):
    xin = np.array([SIN])
    plug, tiny = _system(0.0, **scheme), _system(1e-9, **scheme)
    x0, x1 = discrete_steady_state(plug, F0, xin), discrete_steady_state(tiny, F0, xin)
    np.testing.assert_allclose(x1, x0, rtol=1e-6, atol=0)  # measured 3.4e-7 and 3.0e-7
    inputs = Inputs(F=Constant(F0), inlet=(Step(SIN, 6.0, 5.0),))
    r0, r1 = simulate(plug, inputs, x0, 30.0, 0.5), simulate(tiny, inputs, x1, 30.0, 0.5)
    np.testing.assert_allclose(r1.S_out, r0.S_out, rtol=1e-6, atol=0)  # measured 3.2e-7 and 4.4e-7
    # first order in Dax: a thousand times the dispersion, a thousand times the difference
    x2 = discrete_steady_state(_system(1e-6, **scheme), F0, xin)
    ratio = np.abs(x2 / x0 - 1).max() / np.abs(x1 / x0 - 1).max()
    assert 900 < ratio < 1100


# --- mass balance with the boundary fluxes ---
@pytest.mark.parametrize("scheme", [dict(p=4), dict(p=8), dict(p=3, elements=4), dict(p=3, elements=40)])
def test_discrete_steady_state_balances_with_the_dispersive_boundary_flux(scheme):
    sy, xin = _system(0.01, **scheme), np.array([SIN])
    x = discrete_steady_state(sy, F0, xin)
    through, consumed = flowing_balance(sy, x, F0, xin)
    np.testing.assert_allclose(through, consumed, rtol=1e-10)
    fluxes = boundary_fluxes(sy, x, F0, xin)
    assert set(fluxes) == {"advection", "dispersion"}


def test_the_dispersive_flux_through_the_ends_is_zero_globally_and_of_order_p_on_elements():
    # in the continuum Danckwerts makes it zero; the global scheme's balance weights annihilate D2 (measured
    # 1e-14..2e-11 for p = 4..16); on elements it is the scheme's interface error, falling as E^-3 for p = 3
    xin = np.array([SIN])

    def flux(**scheme):
        sy = _system(0.01, **scheme)
        return abs(boundary_fluxes(sy, discrete_steady_state(sy, F0, xin), F0, xin)["dispersion"][0])

    assert max(flux(p=p) for p in (4, 8, 12)) < 1e-10
    for scheme in (Collocation(p=4), Collocation(p=7, alpha=1.0, beta=1.0)):  # an identity of the operator
        D2 = dispersion_operator(scheme)[0]
        assert np.abs(balance_weights(scheme) @ D2).max() < 1e-13 * np.abs(D2).max()
    f = np.array([flux(p=3, elements=E) for E in (4, 8, 16)])  # measured 7.3e-4, 8.9e-5, 1.0e-5
    assert f[0] < 1.5e-3 and np.all(np.log2(f[:-1] / f[1:]) > 2.7)


# --- the consumers ---
@pytest.mark.parametrize("scheme", [dict(p=4), dict(p=2, elements=3), dict(p=3, elements=20)])
def test_jacobians_flow_derivative_and_node_major_forms(scheme):
    sy = _system(0.02, **scheme)
    x = np.abs(np.random.default_rng(3).normal(2.0, 1.0, sy.n))
    xin, F = np.array([SIN]), 0.003
    J = assert_derivatives_match_differences(sy, x, F, xin)
    perm = sy.node_order
    P = sy.jac_sparsity.toarray() != 0
    assert not np.any((np.abs(J) > 0) & ~P)
    if sy.band_widths is not None:
        ml, mu = sy.band_widths
        Jb = sy.jacobian_banded(x[perm], F)
        Jp = J[np.ix_(perm, perm)]
        i, j = np.nonzero(Jp)
        assert np.all(i - j <= ml) and np.all(j - i <= mu)
        np.testing.assert_allclose(Jb[i - j + mu, j], Jp[i, j], rtol=1e-12)


@pytest.mark.parametrize("scheme", [dict(p=4), dict(p=3, elements=4)])
def test_the_plain_float_kernels_carry_the_operator(scheme):
    sy = _system(0.01, **scheme)
    x, F, xin = np.abs(np.random.default_rng(2).normal(2.0, 1.0, sy.n)), 0.0025, np.array([SIN])
    f = open_loop_rhs(sy)(lambda t: F, [lambda t: SIN])
    np.testing.assert_allclose(f(0.0, x), sy.rhs(0, x, F, xin), rtol=1e-12, atol=1e-12)
    ctrl, dig = PIController(F, 0.1, 2.0), Digital(Fmin=0.0, Fmax=0.004)
    sensor = Sensor(sy, sy.scheme.z)
    fun = fused_rhs(sy, sensor, ctrl, dig)([lambda t: SIN], lambda t: 0.3)
    y = np.concatenate([x, [0.01]])
    m = sensor.measure(x, SIN)
    Fl = ctrl.law(0.0, y[sy.n:], m, 0.3)
    Fc = dig.clip(Fl)
    ref = np.concatenate([sy.rhs(0, x, Fc, xin), ctrl.derivative(0.0, y[sy.n:], m, 0.3, Fc, Fl)])
    np.testing.assert_allclose(fun(0.0, y), ref, rtol=1e-12, atol=1e-12)


def test_profile_reads_the_value_inside_the_bed_past_the_danckwerts_jump():
    Dax, z = V / 2.0, np.linspace(0.0, 1.0, 41)
    exact = first_order_profile(z, 0.3, V, Dax, 1.0, SIN)
    for scheme, tol in ((dict(p=8), 1e-4), (dict(p=3, elements=4), 5e-4)):  # measured 3.6e-6, 1.6e-4
        sy = _system(Dax, **scheme)
        S = sy.unpack(discrete_steady_state(sy, F0, np.array([SIN])))[1]
        prof = sy.profile(S, np.array([SIN]), z, F0)[0]
        assert np.abs(prof - exact).max() < tol
        assert abs(prof[0] - SIN) > 2.0  # the feed 5 g/l is not the value at 0+ (2.75 g/l)
        # without F: the F-independent extrapolation of the sensor
        assert abs(sy.profile(S, np.array([SIN]), z)[0, 0] - exact[0]) < 0.1


def test_sensor_on_a_dispersive_collocation_plant_keeps_the_feed_and_reads_the_bed():
    plant = _system(V / 2.0, p=8)
    x = discrete_steady_state(plant, F0, np.array([SIN]))
    sensor = Sensor(plant, Collocation(p=4).z)
    m = sensor.measure(x, SIN)
    assert m[0] == SIN and m[-1] == pytest.approx(x[-1], abs=1e-13)
    exact = first_order_profile(Collocation(p=4).z, 0.3, V, V / 2.0, 1.0, SIN)
    assert np.abs(m[1:] - exact).max() < 1e-5  # measured 2.8e-6 (8e-3 if the interpolant read the feed at 0)
    np.testing.assert_allclose(sensor.state_matrix() @ x + sensor.profile_matrix()[:, 0] * SIN, m, atol=1e-12)


@pytest.mark.parametrize("scheme", [dict(p=4), dict(p=3, elements=4)])
def test_spectrum_and_zero_dynamics(scheme):
    sy, xin = _system(0.01, **scheme), np.array([SIN])
    assert not sy.transport_operator.lower_triangular
    x = discrete_steady_state(sy, F0, xin)
    ev = eigenvalues_at(sy, x, F0)
    J = sy.jacobian(x, F0)
    dense = np.linalg.eigvals(J.toarray() if hasattr(J, "toarray") else J)
    np.testing.assert_allclose(np.sort_complex(ev), np.sort_complex(dense), rtol=1e-9, atol=1e-9)
    sp_ = spectrum(sy, F0, xin)
    assert sp_.stable and sp_.max_real == pytest.approx(-0.0429, abs=5e-4)
    zd = zero_dynamics(sy, F0, xin)
    assert zd.eigenvalues.size == sy.n - 1 and np.all(zd.eigenvalues.real < 0)


def test_the_outlet_flow_derivative_vanishes_with_the_danckwerts_outlet():
    # d(dS_out/dt)/dF = -(1/A) (D S + d0 S_in)_out = -(1/A) S'(H) on the nodes -> 0 as the scheme resolves
    # S'(H) = 0, as with upwind2 (the linearizing law divides by that gradient; plug flow keeps 37.3)
    xin = np.array([SIN])
    b = [(lambda sy: sy.flow_derivative(discrete_steady_state(sy, F0, xin), xin)[-1])(_system(0.01, p=p))
         for p in (4, 8, 16)]
    assert 1.0 < b[0] < 2.5 and b[1] < 0.2 and 0 < b[2] < 0.02  # measured 1.70, 0.104, 0.0100


# --- runs: open loop against a fine upwind2 grid, closed loops ---
@pytest.mark.parametrize("scheme,tol", [(dict(p=4), 3.6e-2), (dict(p=8), 1.6e-3), (dict(p=3, elements=4), 2.6e-3),
                                        (dict(p=3, alpha=1.0, beta=0.0, elements=8), 7e-5)])
def test_open_loop_outlet_agrees_with_upwind2_on_400_points(scheme, tol):
    # measured max |S_out - S_out(upwind2 N=400)| from the exact dispersive state: 3.52e-2, 1.57e-3, 2.57e-3, 6.83e-5
    ref = run(Settings(method="upwind2", N=400, Dax=0.01, init="exact"))
    res = run(Settings(method="collocation", Dax=0.01, init="exact", **scheme))
    np.testing.assert_array_equal(res.t, ref.t)
    assert np.abs(res.S_out - ref.S_out).max() < tol


@pytest.mark.parametrize("controller,extra", [("adaptive", {}), ("pi", {})])
def test_closed_loop_with_a_dispersive_collocation_model_on_a_fine_upwind2_plant(controller, extra):
    s = Settings(controller=controller, method="collocation", p=4, Dax=0.01, plant="upwind2", plant_N=400,
                 t_end=40.0, **extra)
    res = run(s)
    assert np.all(np.isfinite(res.S_out)) and np.all(np.isfinite(res.F))
    assert res.S_out[-1] == pytest.approx(float(res.signals["S_star"][-1]), abs=0.02)


def test_the_adaptive_law_on_its_own_dispersive_global_collocation_bed_holds():
    # the law's outlet equation carries the dispersion term (tests/control/test_dispersive_law.py): on the p = 4 model
    # itself, from the paper's initial estimates (off for Pe = 10: F first sits at Fmin = 0), the outlet stays
    # within 0.0134 g/l of S* over 80 h (plug flow: 0.0064); without the term G reached the guard at 0.40 h
    res = run(Settings(controller="adaptive", method="collocation", Dax=0.01, t_end=80.0, p=4))
    assert not res.info["failure"]
    assert np.max(np.abs(res.signals["S_star"] - res.S_out)) < 0.015


def test_the_adaptive_law_on_its_own_dispersive_element_bed_stops_cleanly():
    # on E = 4 elements the scheme resolves S'(H) = 0 much better: the outlet gradient the law divides by is
    # -0.0023 g/l/m at rest (global p = 4: -0.034; plug flow: -37), so the paper's 10 %-off estimates ask for a
    # flow out of the bounds at once and G climbs to the guard at t = 0.0018 h (0.22 h without the term),
    # refused by name.  dt_out = 0.0005 h: a failure before a segment's first output time trips
    # fbr_core.solvers.closed_loop._integrate_ivp (solve_ivp then returns an empty list for y: an AttributeError)
    with pytest.raises(ControlLawError, match="outlet gradient G"):
        run(Settings(controller="adaptive", method="collocation", Dax=0.01, t_end=1.0, dt_out=0.0005, p=3,
                     elements=4))


@pytest.mark.parametrize("extra", [["--set", "p=4"], ["--set", "elements=4", "--set", "p=3"]])
def test_cli_simulate_with_dispersion_and_collocation(extra):
    code, out, err = fbr("simulate", "--set", "Dax=0.01", "--set", "method=collocation", *extra, "--out", "-")
    assert code == 0, err
    rows = list(csv.DictReader(io.StringIO(out)))
    assert len(rows) > 10 and all(np.isfinite(float(r["S_out"])) for r in rows)


@pytest.mark.parametrize("assignment,key", [
    (["Dax=0.01", "method=collocation", "p=0"], "p"),
    (["Dax=0.01", "method=collocation", "elements=0"], "elements"),
    (["Dax=-0.01", "method=collocation"], "Dax"),
    (["Dax=0.01", "method=collocation", "p=30", "elements=1000"], "elements"),
])
def test_cli_bad_values_exit_2_with_one_line(assignment, key):
    args = [a for kv in assignment for a in ("--set", kv)]
    code, _, err = fbr("simulate", *args, "--out", "-")
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and f"{key}=" in lines[0]
