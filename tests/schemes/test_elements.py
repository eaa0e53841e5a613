"""Orthogonal collocation on finite elements: E = 1 is the paper's scheme to the bit, orders, wiring."""

import json

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from fbr_core.cli import main
from fbr_core.errors import ControlLawError, InputError, SimulationError
from fbr_core.experiment.budget import estimate
from fbr_core.experiment.build import initial_state, inputs_of, scheme_of, state_count, steady_profile_of, system_of
from fbr_core.experiment.runner import run, spectrum_of
from fbr_core.experiment.scenarios import scenario_settings
from fbr_core.experiment.settings import Settings
from fbr_core.solvers.open_loop import simulate
from fbr_core.spatial import collocation
from fbr_core.spatial.base import gradient_weights, make_scheme
from fbr_core.spatial.collocation import MAX_NODES, Collocation, ElementCollocation, _transfer, element_gain
from fbr_core.studies.bench import Case, base_settings, reference_outlet, run_case
from fbr_core.system import DiscreteSystem

FAMILIES = [(0.0, 4.0), (0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (2.0, 2.0)]


def _pair(p, alpha, beta, H=1.0):
    return Collocation(p=p, alpha=alpha, beta=beta, H=H), ElementCollocation(p=p, alpha=alpha, beta=beta, H=H)


# --- E = 1 is the global collocation, bit for bit ---

@pytest.mark.parametrize("p", [1, 3, 4, 9])
@pytest.mark.parametrize("alpha,beta", FAMILIES)
def test_one_element_is_the_global_collocation_bit_for_bit(p, alpha, beta):
    c, e = _pair(p, alpha, beta, H=1.7)
    zf = np.linspace(-0.05, 1.8, 41)
    assert_array_equal(e.D, c.D)
    assert_array_equal(e.d0, c.d0)
    assert_array_equal(e.nodes, c.nodes)
    assert_array_equal(e.z, c.z)
    assert_array_equal(e.B, c.B)
    assert_array_equal(e.quadrature_weights, c.quadrature_weights)
    assert_array_equal(e.interpolation_matrix(zf), c.interpolation_matrix(zf))
    assert_array_equal(e.extrapolate_inlet(np.sin(c.z)), c.extrapolate_inlet(np.sin(c.z)))
    assert_array_equal(gradient_weights(e), gradient_weights(c))
    assert e.label == c.label and e.sparse is c.sparse is False


def test_settings_with_one_element_build_todays_scheme():
    s = Settings(p=5, alpha=1.0, beta=2.0)
    assert s.elements == 1
    built = scheme_of(s)
    assert type(built) is Collocation and built == Collocation(p=5, alpha=1.0, beta=2.0, H=s.H)
    assert type(make_scheme("collocation", 1.0, elements=4)) is ElementCollocation


def test_one_element_fig3_simulation_is_todays_to_the_bit():
    s = Settings.from_mapping({"t_end": 20.0, "dt_out": 0.5, "elements": 1}, scenario_settings("fig3"))
    net = system_of(s).network
    runs = []
    for scheme in (Collocation(p=s.p, alpha=s.alpha, beta=s.beta, H=s.H),
                   ElementCollocation(p=s.p, alpha=s.alpha, beta=s.beta, H=s.H, elements=1)):
        system = DiscreteSystem(net, scheme)
        runs.append(simulate(system, inputs_of(s), initial_state(s, system), s.t_end, s.dt_out))
    via_settings = run(s)
    for res in (runs[1], via_settings):
        assert_array_equal(res.S_out, runs[0].S_out)
        assert_array_equal(res.xi2, runs[0].xi2)
        assert_array_equal(res.flowing_profile, runs[0].flowing_profile)
    assert runs[0].S_out[-1] > runs[0].S_out[0] + 0.01  # the step has reached the outlet: a real comparison


# --- the element operators ---

def test_nodes_and_block_lower_bidiagonal_derivative():
    c = ElementCollocation(p=3, alpha=0.0, beta=4.0, H=2.0, elements=5)
    k = c.p + 1
    assert c.z.size == 5 * k and c.nodes.size == 5 * k + 1
    assert np.all(np.diff(c.nodes) > 0) and c.nodes[0] == 0.0 and c.z[-1] == 2.0
    assert_allclose(c.z[k - 1::k], np.linspace(0.4, 2.0, 5), rtol=0, atol=1e-15)  # every element's right end
    assert_allclose(c.element_nodes[1], 0.4 + Collocation(p=3, alpha=0.0, beta=4.0, H=0.4).nodes, atol=1e-15)
    D = np.asarray(c.D)
    rows, cols = np.nonzero(D)
    assert np.all(cols // k <= rows // k)  # nothing downstream of the element
    assert np.all(cols >= (rows // k) * k - 1)  # the element and the upstream element's outlet only
    assert_allclose(D[k:2 * k, k - 1], c.B[:, 0], rtol=0, atol=0)  # element 2's inlet column
    assert_allclose(c.d0[:k], c.B[:, 0]) and not np.any(c.d0[k:])
    assert_allclose(D @ np.ones(c.z.size) + c.d0, 0.0, atol=1e-11)


@pytest.mark.parametrize("p", [1, 2, 3, 5])
@pytest.mark.parametrize("alpha,beta", [(0.0, 4.0), (1.0, 1.0)])
def test_derivative_exact_for_piecewise_polynomials_of_the_element_degree(p, alpha, beta):
    c = ElementCollocation(p=p, alpha=alpha, beta=beta, H=1.0, elements=4)
    cut = 0.5  # an element end: (z - cut)_+^(p+1) is a polynomial on each element
    f = lambda z: 1.0 - z + z ** (p + 1) + 2.0 * np.clip(z - cut, 0, None) ** (p + 1)  # noqa: E731
    df = lambda z: -1.0 + (p + 1) * z**p + 2.0 * (p + 1) * np.clip(z - cut, 0, None) ** p  # noqa: E731
    assert_allclose(np.asarray(c.D) @ f(c.z) + c.d0 * f(0.0), df(c.z), atol=1e-9)
    g = lambda z: z ** (p + 2)  # noqa: E731
    assert np.max(np.abs(np.asarray(c.D) @ g(c.z) - (p + 2) * c.z ** (p + 1))) > 1e-6


@pytest.mark.parametrize("p", [1, 2, 4])
def test_interpolation_is_piecewise_lagrange(p):
    c = ElementCollocation(p=p, alpha=0.0, beta=4.0, H=1.0, elements=4)
    zf = np.linspace(0.0, 1.0, 203)
    L = c.interpolation_matrix(zf)
    assert L.shape == (zf.size, c.nodes.size)
    assert_allclose(L.sum(axis=1), 1.0, atol=1e-13)
    assert_allclose(c.interpolation_matrix(c.nodes), np.eye(c.nodes.size), atol=1e-14)
    f = lambda z: np.clip(z - 0.25, 0, None) ** (p + 1) - 3 * z  # noqa: E731  piecewise degree p + 1
    assert_allclose(L @ f(c.nodes), f(zf), atol=1e-12)
    one = Collocation(p=p, alpha=0.0, beta=4.0)  # a single polynomial cannot follow the kink
    assert np.max(np.abs(one.interpolation_matrix(zf) @ f(one.nodes) - f(zf))) > 1e-4
    assert np.count_nonzero(L[100]) <= p + 2  # each point reads its element's nodes only


@pytest.mark.parametrize("p", [1, 2, 3, 6])
@pytest.mark.parametrize("alpha,beta", FAMILIES)
def test_quadrature_integrates_piecewise_polynomials_of_the_element_degree(p, alpha, beta):
    c = ElementCollocation(p=p, alpha=alpha, beta=beta, H=2.0, elements=4)
    w = c.quadrature_weights
    assert w.sum() == pytest.approx(2.0, rel=1e-14)
    for k in range(p + 2):
        assert w @ c.nodes**k == pytest.approx(2.0 ** (k + 1) / (k + 1), rel=1e-12)
    kink = np.clip(c.nodes - 1.5, 0, None) ** (p + 1)  # element ends at 0, 0.5, 1, 1.5, 2
    assert w @ kink == pytest.approx(0.5 ** (p + 2) / (p + 2), rel=1e-11)


def test_quadrature_degree_beyond_the_interpolant():
    """Interpolatory weights on Jacobi(1, 1) nodes plus the ends are Gauss-Lobatto: exact to degree 2p + 1."""
    p = 3
    lobatto = ElementCollocation(p=p, alpha=1.0, beta=1.0, H=1.0, elements=3).quadrature_weights
    skewed = ElementCollocation(p=p, alpha=0.0, beta=4.0, H=1.0, elements=3)
    z = skewed.nodes
    zl = ElementCollocation(p=p, alpha=1.0, beta=1.0, H=1.0, elements=3).nodes
    assert lobatto @ zl ** (2 * p + 1) == pytest.approx(1.0 / (2 * p + 2), rel=1e-12)
    assert abs(lobatto @ zl ** (2 * p + 2) - 1.0 / (2 * p + 3)) > 1e-9
    assert abs(skewed.quadrature_weights @ z ** (p + 2) - 1.0 / (p + 3)) > 1e-7


def test_extrapolated_inlet_uses_the_first_element():
    c = ElementCollocation(p=3, alpha=0.0, beta=4.0, H=1.0, elements=6)
    f = lambda z: 2.0 + z - 4 * z**3 + 9 * z**4  # noqa: E731  degree p + 1 = 4 > what p + 1 nodes fit
    g = lambda z: 2.0 + z - 4 * z**3 + 50.0 * np.clip(z - 1 / 6, 0, None) ** 2  # noqa: E731
    assert c.extrapolate_inlet(g(c.z)) == pytest.approx(2.0, abs=1e-12)  # downstream elements do not matter
    assert abs(c.extrapolate_inlet(f(c.z)) - 2.0) > 1e-6
    assert c.extrapolate_inlet(np.tile(g(c.z), (2, 1))).shape == (2,)


def test_large_grids_store_the_banded_derivative_sparse():
    small, large = (ElementCollocation(p=3, alpha=1.0, beta=0.0, elements=E) for E in (8, 64))
    assert not small.sparse and isinstance(small.D, np.ndarray)
    assert large.sparse and large.D.shape == (256, 256) and large.D.nnz < 256 * 6
    assert_allclose(large.D.toarray(), large._full[:, 1:], rtol=0, atol=0)
    system = DiscreteSystem(system_of(Settings()).network, large)
    assert system.band_widths == (2 * 4, 2 * 3)  # node-major: element inlet 4 nodes back, 3 ahead


def test_sparse_and_dense_storage_integrate_the_same(monkeypatch):
    s = Settings.from_mapping({"p": 3, "alpha": 1.0, "beta": 0.0, "elements": 20, "t_end": 30.0},
                              scenario_settings("fig3"))
    sparse = run(s)
    assert scheme_of(s).sparse
    monkeypatch.setattr(collocation, "DENSE_NODES", 10**6)
    assert not scheme_of(s).sparse
    dense = run(s)
    assert_allclose(sparse.S_out, dense.S_out, rtol=0, atol=1e-5)
    assert np.max(np.abs(dense.S_out - dense.S_out[0])) > 0.05  # the step went through


# --- the element's transfer function ---

@pytest.mark.parametrize("p", [1, 2, 3, 4, 6, 10])
@pytest.mark.parametrize("alpha,beta", [(0.0, 0.0), (1.0, 0.0)])
def test_gauss_and_radau_elements_never_amplify_a_wave(p, alpha, beta):
    assert element_gain(p, alpha, beta) == pytest.approx(1.0, abs=1e-9)


def test_skewed_elements_amplify_a_wave_element_after_element():
    assert element_gain(3, 0.0, 4.0) == pytest.approx(1.495, abs=2e-3)
    assert element_gain(4, 0.0, 4.0) > 40.0  # the paper's nodes: fine alone, explosive in a chain
    c = ElementCollocation(p=3, alpha=0.0, beta=4.0, elements=16)
    assert c.chain_gain == pytest.approx(element_gain(3, 0.0, 4.0) ** 16, rel=1e-12) and c.chain_gain > 500


@pytest.mark.parametrize("p,alpha,beta", [(3, 0.0, 4.0), (4, 1.0, 1.0), (5, 2.0, 2.0)])
def test_element_gain_is_the_maximum_over_the_imaginary_axis(p, alpha, beta):
    c = Collocation(p=p, alpha=alpha, beta=beta)
    y = np.linspace(0.0, 400.0, 200001)
    brute = max(np.max(_transfer(c, y[i:i + 4000])) for i in range(0, y.size, 4000))
    assert brute <= element_gain(p, alpha, beta) * (1 + 1e-9)
    assert brute >= element_gain(p, alpha, beta) * (1 - 1e-3)
    k = c.p + 1
    s = 2.5j
    R = np.linalg.solve(s * np.eye(k) + c.D, -c.d0)[-1]  # one frequency by hand
    assert _transfer(c, np.array([2.5]))[0] == pytest.approx(abs(R), rel=1e-12)


# --- convergence in E ---

def _steady_errors(p, alpha, beta, elements):
    """(max over the state nodes, at the outlet) |S_discrete - S_exact| of the digester's steady state, g/l."""
    out = []
    for E in elements:
        s = Settings(p=p, alpha=alpha, beta=beta, elements=E, init="discrete")
        system = system_of(s)
        S = system.unpack(initial_state(s, system))[1][0]
        exact = steady_profile_of(s, system.scheme.z)[1][0]
        out.append((np.max(np.abs(S - exact)), abs(S[-1] - exact[-1])))
    return np.array(out)


@pytest.mark.parametrize("p", [1, 2, 3])
def test_steady_state_converges_at_order_p_plus_1_for_the_paper_nodes(p):
    """The discrete steady state solves S' = -3 S (X = 15 S node by node) by collocation on each element.

    Each element is then a collocation Runge-Kutta step in z with the p + 1
    nodes {Jacobi(0, 4) roots, 1}; their interpolatory quadrature is exact to
    degree p only (the roots are orthogonal for z^4, not for 1), so the
    error is O(h^(p+1)) at every node, the outlet included.
    """
    e = _steady_errors(p, 0.0, 4.0, (16, 32))
    order = np.log2(e[0] / e[1])
    assert order == pytest.approx([p + 1, p + 1], abs=0.15)


@pytest.mark.parametrize("p", [1, 2, 3])
def test_steady_state_superconverges_at_the_outlet_on_radau_nodes(p):
    """Jacobi(1, 0) roots plus the element end are the Radau IIA nodes: order 2p + 1 at the element ends.

    Between the ends the collocation polynomial is only O(h^(p+2)) (its stage
    order p + 1 plus one), which caps the error over all nodes (p = 1: 3 = 2p + 1).
    """
    e = _steady_errors(p, 1.0, 0.0, (4, 8, 16))
    outlet = np.log2(e[0, 1] / e[1, 1])
    assert outlet == pytest.approx(2 * p + 1, abs=0.15)
    nodes = np.log2(e[1, 0] / e[2, 0])
    assert nodes == pytest.approx(p + 2, abs=0.3)


def test_steady_outlet_is_the_element_transfer_function_to_the_power_E():
    """At rest each element maps its inlet S to its outlet by R(-3h), the collocation's rational exponential."""
    s = Settings(p=3, elements=8, init="discrete")
    system = system_of(s)
    S = system.unpack(initial_state(s, system))[1][0]
    el = system.scheme.element
    R = np.linalg.solve(el.D + 3.0 * np.eye(el.p + 1), -el.d0)[-1]
    assert S[-1] == pytest.approx(s.Sin0 * R**8, rel=1e-9)
    assert abs(S[-1] - s.Sin0 * np.exp(-3.0)) > 1e-9  # the discrete steady state is not the exact one


# --- the Figs 3-4 inlet step against the characteristics reference ---

@pytest.fixture(scope="module")
def fig3():
    base = base_settings()
    reference_outlet(base)
    return base


@pytest.mark.parametrize("p,alpha,beta", [(2, 0.0, 4.0), (3, 0.0, 0.0), (3, 1.0, 0.0)])
def test_fig3_error_falls_as_elements_grow(fig3, p, alpha, beta):
    errors = []
    for E in (1, 2, 4, 8):
        row = run_case(Case.of("collocation", {"p": p, "alpha": alpha, "beta": beta, "elements": E}), fig3, repeats=1)
        assert row.stable and row.error is not None
        errors.append(row.error)
    assert all(b < a for a, b in zip(errors, errors[1:])), errors
    assert errors[-1] < errors[0] / 3


def test_fig3_error_grows_again_on_amplifying_elements(fig3):
    """p = 3 on the paper's Jacobi(0, 4) nodes: element_gain 1.495, so 16 elements amplify a wave 600-fold."""
    err = {E: run_case(Case.of("collocation", {"p": 3, "alpha": 0.0, "beta": 4.0, "elements": E}), fig3,
                       repeats=1).error for E in (4, 16)}
    assert err[16] > 3 * err[4]


# --- spectrum, steady state, closed loop, budget ---

def test_spectrum_with_elements_is_computed_and_stable():
    s = Settings(p=3, elements=8)
    sp_ = spectrum_of(s)
    assert sp_.eigenvalues.size == state_count(s) == 2 * 8 * 4
    assert sp_.stable and sp_.max_real < -0.04
    system = system_of(s)
    assert_allclose(system.rhs(0.0, sp_.x_steady, s.F0, [s.Sin0]), 0.0, atol=1e-9)
    assert "E=8" in sp_.label


def test_closed_loop_adaptive_runs_with_four_elements():
    s = Settings.from_mapping({"elements": 4, "p": 2}, scenario_settings("fig5"))
    res = run(s)
    assert np.all(np.isfinite(res.S_out)) and res.S_out.size == res.t.size
    assert res.S_out[-1] == pytest.approx(res.signals["S_star"][-1], abs=2e-3)
    assert res.xi2.shape[-1] == 4 * 3


def test_closed_loop_on_a_faithful_element_model_fails_as_spec_8_says():
    """Finer elements carry the transport delay: the outlet becomes non-minimum phase and the law diverges."""
    with pytest.raises(ControlLawError):
        run(Settings.from_mapping({"elements": 8, "p": 3}, scenario_settings("fig5")))


def test_a_slow_pi_holds_eight_elements_where_the_papers_pi_is_refused_by_the_integrator():
    """On a faithful bed only slow PIs hold; the paper's Kp = 0.1, Ti = 2 h drives S below zero."""
    fig8 = scenario_settings("fig8")
    slow = run(Settings.from_mapping({"elements": 8, "p": 3, "alpha": 1.0, "beta": 0.0, "Kp": 0.02, "Ti": 20.0}, fig8))
    assert np.all(np.isfinite(slow.S_out)) and slow.xi2.min() >= 0.0
    with pytest.raises(SimulationError, match="negative concentration"):
        run(Settings.from_mapping({"elements": 8, "p": 3, "alpha": 1.0, "beta": 0.0}, fig8))


def test_plant_on_elements_under_the_pi_loop():
    s = Settings.from_mapping({"plant": "collocation", "plant_elements": 4, "plant_p": 3}, scenario_settings("fig8"))
    assert state_count(s) == estimate(s).states == 2 * 4 * 4
    res = run(s)
    assert res.xi2.shape[-1] == 16 and np.all(np.isfinite(res.S_out))


def test_state_count_reads_the_elements():
    assert state_count(Settings(p=3, elements=8)) == 64
    assert state_count(Settings(p=3)) == 8
    assert estimate(Settings(p=6, elements=100)).states == 2 * 700


# --- refusals ---

@pytest.mark.parametrize("value", [0, -1, 1.5, "1.5", 10**6, "abc", True])
def test_bad_elements_refused_naming_the_key(value):
    with pytest.raises(InputError, match=r"elements=.* an integer >= 1 and <= "):
        Settings(elements=value)
    with pytest.raises(InputError, match=r"plant_elements=.* an integer >= 1 and <= "):
        Settings(plant="collocation", plant_elements=value)


def test_too_many_nodes_refused_naming_elements_and_its_range():
    with pytest.raises(InputError, match=rf"elements=5000 .*<= {MAX_NODES // 31} for p = 30"):
        Settings(p=30, elements=5000)
    with pytest.raises(InputError, match=r"plant_elements=5000 .*for p = 30"):
        Settings(plant="collocation", plant_p=30, plant_elements=5000)
    assert Settings(p=30, elements=MAX_NODES // 31).elements == MAX_NODES // 31


@pytest.mark.parametrize("value", ["0", "1.5", "1000000", "6000"])
def test_cli_refuses_bad_elements_with_exit_2(capsys, value):
    assert main(["simulate", "--set", f"elements={value}", "--set", "p=3"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("fbr: elements=") and "an integer >= 1 and <= " in err
    assert main(["collocation", "--elements", value, "--p", "3"]) == 2
    assert "elements=" in capsys.readouterr().err


# --- fbr collocation --elements ---

def test_cli_collocation_one_element_output_unchanged(capsys):
    for extra in ([], ["--json"]):
        assert main(["collocation", "--p", "3", *extra]) == 0
        before = capsys.readouterr().out
        assert main(["collocation", "--p", "3", "--elements", "1", *extra]) == 0
        assert capsys.readouterr().out == before
    assert main(["collocation", "--p", "3", "--json"]) == 0
    assert set(json.loads(capsys.readouterr().out)) == {"p", "alpha", "beta", "H", "nodes", "B"}


def test_cli_collocation_prints_the_elements(capsys):
    assert main(["collocation", "--p", "2", "--elements", "3", "--height", "2", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    c = ElementCollocation(p=2, alpha=0.0, beta=4.0, H=2.0, elements=3)
    assert data["elements"] == 3
    assert_allclose(data["nodes"], c.nodes)
    assert_allclose(data["element_nodes"], c.element_nodes)
    assert_allclose(data["B"], Collocation(p=2, alpha=0.0, beta=4.0, H=2.0 / 3).B)
    assert main(["collocation", "--p", "2", "--elements", "3"]) == 0
    text = capsys.readouterr().out.splitlines()
    assert text[0].startswith("# collocation p=2, alpha=0, beta=4, E=3")
    assert len(text) == 1 + 2 + 1 + 3 + 1 + 3


@pytest.mark.parametrize("kw", [dict(elements=0), dict(elements=2.5), dict(elements=True), dict(p=0, elements=2),
                                dict(H=-1.0, elements=2), dict(alpha=-1.0, elements=3)])
def test_bad_element_collocation_parameters_refused(kw):
    with pytest.raises(ValueError):
        ElementCollocation(**kw)
