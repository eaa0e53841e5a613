"""The second preset (model=two_step) end to end, checked against numbers that do not come from the same code."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from fbr_core.analysis.steady import discrete_steady_state
from fbr_core.experiment.build import inlet_at_rest, preset_of, steady_profile_of, system_of
from fbr_core.experiment.runner import run
from fbr_core.experiment.settings import Settings
from fbr_core.model.kinetics import contois, haldane_contois
from fbr_core.registry import Registry


def _independent_profile(p, F, z):
    """The two-step steady profile integrated here in z, biomasses from their closed-form living roots."""
    v = F / p.A

    def rhs(_z, y):
        S1, S2 = np.maximum(y, 0.0)
        X1 = (p.mu1max / p.kd1 - 1.0) * S1 / p.Kc1  # Contois: mu1 = kd1
        X2 = _haldane_root(p, S2)
        mu1, mu2 = contois(S1, X1, p.mu1max, p.Kc1), haldane_contois(S2, X2, p.mu2max, p.Kc2, p.Ki2)
        return [-p.k1 * mu1 * X1 / v, (p.k2 * mu1 * X1 - p.k3 * mu2 * X2) / v]

    sol = solve_ivp(rhs, (0.0, z[-1]), [5.0, p.S2in], t_eval=z, rtol=1e-10, atol=1e-12, method="LSODA")
    return sol.y


def _haldane_root(p, S2):
    from scipy.optimize import brentq

    if S2 <= 0:
        return 0.0
    f = lambda X: haldane_contois(S2, X, p.mu2max, p.Kc2, p.Ki2) - p.kd2  # noqa: E731
    hi = 1.0
    while f(hi) > 0:
        hi *= 2
    return brentq(f, 1e-14, hi, xtol=1e-14) if f(1e-14) > 0 else 0.0


def test_two_step_exact_profile_matches_an_independent_integration_with_no_vfa_in_the_feed():
    s = Settings(model="two_step")
    z = np.linspace(0.0, 1.0, 11)
    _, xi2 = steady_profile_of(s, z)
    ref = _independent_profile(preset_of(s), s.F0, z)
    np.testing.assert_allclose(xi2, ref, rtol=1e-5, atol=1e-7)
    assert xi2[1, -1] == pytest.approx(0.4277, abs=2e-4)  # not the washed-out branch (3.56 g/l)


def test_two_step_discrete_steady_states_converge_to_the_exact_outlet():
    s = Settings(model="two_step")
    _, xi2 = steady_profile_of(s, [1.0])
    errs = []
    for N in (100, 200, 400):
        sy = system_of(s, "upwind1", N=N)
        x = discrete_steady_state(sy, s.F0, inlet_at_rest(s))
        errs.append(abs(x[-1] - xi2[1, -1]))
    assert errs[0] / errs[1] == pytest.approx(2.0, rel=0.15) and errs[1] / errs[2] == pytest.approx(2.0, rel=0.15)


@pytest.mark.parametrize("controller", ["open", "pi", "adaptive"])
def test_two_step_runs_end_to_end(controller):
    s = Settings(model="two_step", controller=controller, t_end=40.0, dt_out=0.5, Sin_t0=10.0, Sin_t1=11.0,
                 init="exact")
    res = run(s)
    assert res.xi2.shape[1] == 2 and res.is_finite() and np.min(res.xi2) >= 0
    if controller != "open":
        assert abs(res.S_out[-1] - res.signals["S_star"][-1]) < 0.02


def test_a_registration_a_listener_refuses_leaves_no_trace():
    reg = Registry("thing")

    class Spec:
        def __init__(self, name):
            self.name = name

    def refuse():
        if "bad" in reg:
            raise ValueError("refused")

    reg.subscribe(refuse)
    reg.register(Spec("good"))
    with pytest.raises(ValueError):
        reg.register(Spec("bad"))
    assert reg.names() == ("good",)
