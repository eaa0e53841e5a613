"""Properties over random valid inputs (hypothesis): finish, stay finite and non-negative, balance mass.

The number of examples comes from the hypothesis profile (tests/conftest.py: ``ci`` by default, hundreds
of examples; ``dev`` for a quick pass); the properties that integrate take a fraction of it
(:func:`examples`).  Only the documented exceptions of :mod:`fbr_core.errors` are accepted, and the CLI's
exit code is pinned per kind of failure: 2 exactly when the validation layer refuses the input, 3 (with
"numerical failure") for a valid input that could not be computed, never an internal error.
"""


import numpy as np
import pytest
from hypothesis import event, given
from hypothesis import settings as hsettings
from hypothesis import strategies as st

from fbr_core import Collocation, FiniteDifferences, Settings, SimulationError, UnstableDiscretisation, run
from fbr_core.analysis.balance import balance_weights, flowing_balance
from fbr_core.analysis.steady import discrete_steady_state
from fbr_core.errors import InputError, SteadyStateError
from fbr_core.experiment.budget import check_budget
from fbr_core.experiment.build import system_of
from fbr_core.experiment.settings import parse_assignment
from tests.helpers import cli

model = st.fixed_dictionaries({
    "k1": st.floats(0.05, 2.0),
    "kd": st.floats(0.01, 0.2),
    "mu_excess": st.floats(0.05, 1.0),
    "Kc": st.floats(0.05, 3.0),
    "F0": st.floats(0.0005, 0.01),
    "Sin0": st.floats(0.1, 20.0),
    "Sin1": st.floats(0.0, 20.0),
})

disc = st.one_of(
    st.fixed_dictionaries({"method": st.just("collocation"), "p": st.integers(1, 10),
                           "alpha": st.floats(-0.9, 5.0), "beta": st.floats(-0.9, 5.0)}),
    st.fixed_dictionaries({"method": st.sampled_from(["upwind1", "upwind2"]), "N": st.integers(2, 150)}),
)


def examples(fraction: float) -> int:
    """``fraction`` of the profile's ``max_examples`` (at least 10)."""
    return max(10, int(fraction * hsettings().max_examples))


def make(m, d, **more):
    m = dict(m)
    m["mumax"] = m["kd"] + m.pop("mu_excess")
    return Settings.from_mapping({**m, **d, **more})


@hsettings(max_examples=examples(0.6))
@given(m=model, d=disc)
def test_simulations_finish_finite_and_non_negative_or_say_why(m, d):
    s = make(m, d, t_end=30.0, dt_out=1.0, Sin_t0=2.0, Sin_t1=4.0)
    try:
        res = run(s)
    except UnstableDiscretisation as exc:
        event("unstable")
        assert "unstable" in str(exc) and "max Re lambda" in str(exc)
        return
    except (SimulationError, SteadyStateError) as exc:
        event(type(exc).__name__)
        assert str(exc)  # a reason, never an empty message
        return
    event("finished")
    assert res.is_finite()
    assert np.all(res.xi2 > -1e-6 * max(s.Sin0, s.Sin1, 1.0))
    assert np.all(res.xi1 > -1e-6 * res.xi1.max())


@hsettings(max_examples=examples(1.0))
@given(m=model, d=disc)
def test_discrete_steady_state_balances_substrate(m, d):
    s = make(m, d)
    sys_ = system_of(s)
    try:
        x = discrete_steady_state(sys_, s.F0, [s.Sin0])
    except SteadyStateError:
        event("no steady state")
        return
    event("balanced")
    through, consumed = flowing_balance(sys_, x, s.F0, [s.Sin0])
    scale = s.F0 / s.A * s.Sin0
    # The balance sums fluxes far larger than their net on fine, skewed nodes (|c|^T |v D| |S| reaches
    # 2e6 times the net at p = 10, beta = 5), so it can hold only to rounding of that gross flux.
    assert abs(through[0] - consumed[0]) < max(1e-9 * scale, 16 * np.finfo(float).eps * _gross_flux(sys_, x, s.F0))


def _gross_flux(system, x, F):
    """``sum_i |c_i| sum_j |v D_ij| |S_j|``, g/l * m/h: the magnitudes the flowing balance adds up."""
    _, xi2 = system.unpack(x)
    c = np.abs(balance_weights(system.scheme))
    total = 0.0
    for term in system.linear_terms:
        D = term.D.toarray() if hasattr(term.D, "toarray") else np.asarray(term.D)
        v = F / system.network.A if term.flow_scaled else 1.0
        total += abs(v) * c @ np.abs(D) @ np.abs(xi2[0])
    return total


@pytest.mark.parametrize("p,alpha,beta", [(1, 0, 0), (4, 0, 4), (7, 2, 2), (10, 1, 0)])
def test_collocation_balance_weights_are_the_state_node_quadrature(p, alpha, beta):
    c = Collocation(p=p, alpha=alpha, beta=beta, H=1.0)
    w = balance_weights(c)
    z = c.z
    for k in range(p + 1):  # exact for polynomials of degree <= p
        assert np.dot(w, z**k) == pytest.approx(1.0 / (k + 1), abs=1e-11)


def test_upwind1_balance_weights_are_right_point_rule():
    fd = FiniteDifferences("upwind1", N=40, H=2.0)
    assert np.allclose(balance_weights(fd), fd.dz)


def test_upwind2_balance_weights_integrate_constants_and_are_near_dz_inside():
    fd = FiniteDifferences("upwind2", N=40, H=1.0)
    w = balance_weights(fd)
    assert w.sum() == pytest.approx(1.0, abs=1e-12)
    assert np.allclose(w[1:-2], fd.dz, rtol=0.5)


def _assert_failure_line(code, err):
    """A failing command prints one line, no traceback, and never an internal error; 3 says why."""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert "internal error" not in err, err
    if code == 3:
        assert lines[0].startswith("fbr: numerical failure: "), err


@hsettings(max_examples=examples(0.3))
@given(m=model, d=disc)
def test_cli_valid_settings_exit_0_or_3_never_2(m, d):
    # a defect once fixed: a valid collocation p=1 setting whose steady-state solve failed inside SciPy
    # was reported as bad input (exit 2)
    s = make(m, d)
    argv = ["simulate", "--out", "-", "--set", "t_end=5", "--set", "dt_out=1"]
    for key in [k for k in (*m, *d, "mumax") if k != "mu_excess"]:
        value = getattr(s, key)
        argv += ["--set", f"{key}={value!r}" if isinstance(value, float) else f"{key}={value}"]
    code, _, err = cli(*argv)
    event(f"exit {code}")
    assert code in (0, 3), err
    if code:
        _assert_failure_line(code, err)


KEYS = ["p", "alpha", "beta", "N", "method", "init", "F0", "Sin0", "Sin1", "Sin_t0", "Sin_t1", "S_star0",
        "t_end", "dt_out", "A", "H", "k1", "kd", "mumax", "Kc", "bogus", ""]
values = st.one_of(st.integers(-5, 40).map(str), st.floats(allow_nan=True, allow_infinity=True).map(repr),
                   st.sampled_from(["collocation", "upwind1", "upwind2", "exact", "auto", "", "1e999", "x", "-0"]),
                   st.text(max_size=6))


def _refused_by_validation(assignments) -> bool:
    """Whether the one validation layer (settings, then the run budget) refuses ``--set`` assignments."""
    try:
        check_budget(Settings.from_mapping(dict(parse_assignment(a) for a in assignments)))
    except InputError:
        return True
    return False


@hsettings(max_examples=examples(2.0))
@given(pairs=st.lists(st.tuples(st.sampled_from(KEYS), values), max_size=4),
       cmd=st.sampled_from(["simulate", "spectrum"]))
def test_cli_never_raises_and_uses_documented_exit_codes(pairs, cmd):
    sets = ["t_end=2", "dt_out=0.5", "N=40"]
    # t_end and N stay fixed: no 1e5-hour runs on 20000 points
    sets += [f"{k}={v}" for k, v in pairs if k not in ("t_end", "N")]
    argv = [cmd] + [a for item in sets for a in ("--set", item)] + (["--out", "-"] if cmd == "simulate" else [])
    code, out, err = cli(*argv)
    event(f"{cmd} exit {code}")
    refused = _refused_by_validation(sets)
    assert (code == 2) == refused, (code, err)  # 2 exactly for what the validation layer refuses
    if code:
        assert code == 3 or refused, err
        _assert_failure_line(code, err)
    else:
        assert "nan" not in out.lower() or cmd == "spectrum"
