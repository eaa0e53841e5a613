"""Properties over random valid inputs (hypothesis): finish, stay finite and non-negative, balance mass."""

import contextlib
import io

import numpy as np
import pytest
from hypothesis import HealthCheck, given
from hypothesis import settings as hsettings
from hypothesis import strategies as st

from fbr_core import Collocation, FiniteDifferences, Settings, SimulationError, UnstableDiscretisation, run
from fbr_core.analysis.balance import balance_weights, flowing_balance
from fbr_core.analysis.steady import discrete_steady_state
from fbr_core.cli import main as fbr_main
from fbr_core.errors import SteadyStateError
from fbr_core.experiment.build import system_of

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


def make(m, d, **more):
    m = dict(m)
    m["mumax"] = m["kd"] + m.pop("mu_excess")
    return Settings.from_mapping({**m, **d, **more})


@hsettings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(m=model, d=disc)
def test_simulations_finish_finite_and_non_negative_or_say_why(m, d):
    s = make(m, d, t_end=30.0, dt_out=1.0, Sin_t0=2.0, Sin_t1=4.0)
    try:
        res = run(s)
    except UnstableDiscretisation as exc:
        assert "unstable" in str(exc) and "max Re lambda" in str(exc)
        return
    except (SimulationError, SteadyStateError) as exc:
        assert str(exc)  # a reason, never an empty message
        return
    assert res.is_finite()
    assert np.all(res.xi2 > -1e-6 * max(s.Sin0, s.Sin1, 1.0))
    assert np.all(res.xi1 > -1e-6 * res.xi1.max())


@hsettings(max_examples=60, deadline=None)
@given(m=model, d=disc)
def test_discrete_steady_state_balances_substrate(m, d):
    s = make(m, d)
    sys_ = system_of(s)
    try:
        x = discrete_steady_state(sys_, s.F0, [s.Sin0])
    except SteadyStateError:
        return
    through, consumed = flowing_balance(sys_, x, s.F0, [s.Sin0])
    scale = s.F0 / s.A * s.Sin0
    assert abs(through[0] - consumed[0]) < 1e-9 * scale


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


KEYS = ["p", "alpha", "beta", "N", "method", "init", "F0", "Sin0", "Sin1", "Sin_t0", "Sin_t1", "S_star0",
        "t_end", "dt_out", "A", "H", "k1", "kd", "mumax", "Kc", "bogus", ""]
values = st.one_of(st.integers(-5, 40).map(str), st.floats(allow_nan=True, allow_infinity=True).map(repr),
                   st.sampled_from(["collocation", "upwind1", "upwind2", "exact", "auto", "", "1e999", "x", "-0"]),
                   st.text(max_size=6))


@hsettings(max_examples=80, deadline=None)
@given(pairs=st.lists(st.tuples(st.sampled_from(KEYS), values), max_size=4),
       cmd=st.sampled_from(["simulate", "spectrum"]))
def test_cli_never_raises_and_uses_documented_exit_codes(pairs, cmd):
    argv = [cmd, "--set", "t_end=2", "--set", "dt_out=0.5", "--set", "N=40"]
    for k, v in pairs:
        if k in ("t_end", "N"):  # keep each example short: no 1e5-hour runs on 20000 points
            continue
        argv += ["--set", f"{k}={v}"]
    if cmd == "simulate":
        argv += ["--out", "-"]
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = fbr_main(argv)
    assert code in (0, 2, 3)
    if code:
        assert len(err.getvalue().strip().splitlines()) == 1
        assert "Traceback" not in err.getvalue()
    else:
        assert "nan" not in out.getvalue().lower() or cmd == "spectrum"
