"""Closed PI loops against the loop written out by hand and integrated by SciPy's DOP853 at tight tolerances
(sampled with delay, noise and bounds; continuous), the truncation of a failed run, the integrator's
evaluation count.
"""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from fbr_core.analysis.steady import discrete_steady_state
from fbr_core.compiled import kernel_mode
from fbr_core.control.digital import Digital
from fbr_core.control.pi import PIController
from fbr_core.control.sensor import Sensor
from fbr_core.errors import SimulationError
from fbr_core.inputs import Constant, Inputs, Step
from fbr_core.model.presets import Digester
from fbr_core.solvers.closed_loop import simulate_closed_loop
from fbr_core.spatial.base import make_scheme
from fbr_core.system import DiscreteSystem
from tests.helpers import CountingSystem


# --- closed loops: a PI loop written out by hand, integrated by SciPy's DOP853 at tight tolerances ---
F0, KP, TI, SIN = 0.002, 0.004, 4.0, 5.0


def _pi_plant(method, params):
    plant = DiscreteSystem(Digester().network(), make_scheme(method, 1.0, **params))
    x0 = discrete_steady_state(plant, F0, [SIN])
    return plant, x0, Step(x0[plant.outlet_index()], 0.8 * x0[plant.outlet_index()], 1.3)


def _pi(e, I, Fmin, Fmax):
    """The PI law with clipping and anti-windup (the integral frozen while saturated in the error's direction)."""
    Fl = F0 + KP * (e + I / TI)
    F = min(max(Fl, Fmin), Fmax)
    return F, (0.0 if (Fl > F and e > 0) or (Fl < F and e < 0) else e)


def _sampled_by_hand(plant, x0, sp, dig, t_end, t_out):
    """At t_k = k Ts: the outlet seen delay h ago (plus the seeded noise, clipped at 0), the PI flow held."""
    K, iy, n = int(np.ceil(t_end / dig.Ts - 1e-9)), plant.outlet_index(), plant.n
    rng, y, I, segs, Fk = np.random.default_rng(dig.seed), x0.copy(), 0.0, [], []
    for k in range(K):
        a, b = k * dig.Ts, min((k + 1) * dig.Ts, t_end)
        tau = a - dig.delay
        seen = x0 if tau <= 0 else next(s(tau)[:n] for a_, b_, s in segs if a_ <= tau <= b_)
        m = plant.scheme.z.size + 1  # the identity sensor reads S_in and every node: its noise draws m values
        Y = seen[iy] if dig.noise == 0 else max(seen[iy] + rng.normal(0.0, dig.noise, m)[-1], 0.0)
        F, dI = _pi(sp(a) - Y, I, dig.Fmin, dig.Fmax)
        Fk.append(F)
        sol = solve_ivp(lambda t, v, F=F, dI=dI: np.append(plant.rhs(t, v[:n], F, [SIN]), dI), (a, b), np.append(y, I),
                        method="DOP853", rtol=1e-11, atol=1e-12, dense_output=True)
        segs.append((a, b, sol.sol))
        y, I = sol.y[:n, -1], sol.y[n, -1]
    k = np.minimum(np.floor(t_out / dig.Ts + 1e-9).astype(int), K - 1)
    return np.array([segs[j][2](t)[iy] for j, t in zip(k, t_out)]), np.array(Fk)[k], np.array(Fk)


@pytest.mark.parametrize("method,params", [("collocation", dict(p=4)), ("upwind2", dict(N=10))])
@pytest.mark.parametrize("noise,delay", [(0.0, 0.3), (0.02, 0.0)])
def test_sampled_pi_loop_is_the_loop_written_out_by_hand(method, params, noise, delay):
    plant, x0, sp = _pi_plant(method, params)
    dig = Digital(Ts=0.5, Fmin=0.0019, Fmax=0.00205, delay=delay, noise=noise, seed=4)
    inputs = Inputs(F=Constant(F0), inlet=(Constant(SIN),))
    res = simulate_closed_loop(plant, Sensor(plant, plant.scheme.z), PIController(F0, KP, TI), inputs, sp, x0, 11.8,
                               0.25, dig, rtol=1e-10, atol=1e-12)
    S, F, Fk = _sampled_by_hand(plant, x0, sp, dig, 11.8, res.t)
    np.testing.assert_allclose(res.t, np.append(np.arange(48) * 0.25, 11.8))
    np.testing.assert_allclose(res.S_out, S, atol=1e-8)
    np.testing.assert_allclose(res.F, F, rtol=1e-9)
    assert res.info["samples"] == Fk.size == 24
    assert res.info["samples_at_bound"] == np.sum((Fk <= dig.Fmin) | (Fk >= dig.Fmax)) > 0
    assert res.info["nfev"] > 0 and res.info["wall_time"] >= 0


@pytest.mark.parametrize("method,params,fused", [("collocation", dict(p=4), True), ("collocation", dict(p=4), False),
                                                 ("upwind2", dict(N=10), False)])
def test_continuous_pi_loop_is_the_joint_ode_written_out_by_hand(method, params, fused):
    # unbounded (a smooth right-hand side): plant and integral as one ODE, restarted at the step of S* (1.3 h)
    plant, x0, sp = _pi_plant(method, params)
    n, iy = plant.n, plant.outlet_index()

    def joint(t, v):
        F, dI = _pi(sp(t) - v[iy], v[n], 0.0, np.inf)
        return np.append(plant.rhs(t, v[:n], F, [SIN]), dI)

    t_out = np.arange(0.0, 6.01, 0.5)
    kw = dict(method="DOP853", rtol=1e-11, atol=1e-12, dense_output=True)
    first = solve_ivp(joint, (0.0, 1.3), np.append(x0, 0.0), **kw)
    second = solve_ivp(joint, (1.3, 6.0), first.y[:, -1], **kw)
    want = np.array([first.sol(t) if t <= 1.3 else second.sol(t) for t in t_out])
    res = simulate_closed_loop(plant, Sensor(plant, plant.scheme.z), PIController(F0, KP, TI),
                               Inputs(F=Constant(F0), inlet=(Constant(SIN),)), sp, x0, 6.0, 0.5, rtol=1e-10,
                               atol=1e-12, fused=fused)
    np.testing.assert_allclose(res.t, t_out)
    np.testing.assert_allclose(res.S_out, want[:, iy], atol=1e-7)
    np.testing.assert_allclose(res.info["controller_states"][:, 0], want[:, n], atol=1e-7)
    np.testing.assert_allclose(res.F, [_pi(sp(t) - w[iy], w[n], 0.0, np.inf)[0] for t, w in zip(t_out, want)],
                               rtol=1e-8)
    assert res.info["samples"] == res.info["samples_at_bound"] == 0 and res.info["nfev"] > 0


class _FailingPI(PIController):
    """The PI law, undefined from 3.2 h on (as a law that divides by a vanishing estimate)."""

    def law(self, t, xc, m, r):
        if np.max(t) >= 3.2:
            raise SimulationError("the law is undefined")
        return super().law(t, xc, m, r)


def test_a_failed_sample_truncates_the_sampled_loop_before_its_output():
    # the sample at 3.5 h fails: the rows kept are those held by the samples taken (t < 3.5 h), equal to the loop
    # written out by hand; the message is kept
    plant, x0, sp = _pi_plant("collocation", dict(p=4))
    dig = Digital(Ts=0.5, Fmin=0.0019, Fmax=0.00205)
    res = simulate_closed_loop(plant, Sensor(plant, plant.scheme.z), _FailingPI(F0, KP, TI),
                               Inputs(F=Constant(F0), inlet=(Constant(SIN),)), sp, x0, 6.0, 0.25, dig, rtol=1e-10,
                               atol=1e-12, on_failure="truncate")
    np.testing.assert_allclose(res.t, np.arange(14) * 0.25)
    S, F, _ = _sampled_by_hand(plant, x0, sp, dig, 6.0, res.t)
    np.testing.assert_allclose(res.S_out, S, atol=1e-8)
    np.testing.assert_allclose(res.F, F, rtol=1e-9)
    assert "undefined" in res.info["failure"]
    with pytest.raises(SimulationError):
        simulate_closed_loop(plant, Sensor(plant, plant.scheme.z), _FailingPI(F0, KP, TI),
                             Inputs(F=Constant(F0), inlet=(Constant(SIN),)), sp, x0, 6.0, 0.25, dig)


def test_the_loop_reports_the_integrators_evaluations_it_made():
    # on the Python path a sampled loop on a dense plant is integrated segment by segment by SciPy: its nfev is
    # every call of the plant's rhs (counted here), no Jacobian, no LU
    base, x0, sp = _pi_plant("collocation", dict(p=4))
    plant = CountingSystem(base.network, base.scheme)
    CountingSystem.reset()
    with kernel_mode("python"):
        res = simulate_closed_loop(plant, Sensor(plant, plant.scheme.z), PIController(F0, KP, TI),
                                   Inputs(F=Constant(F0), inlet=(Constant(SIN),)), sp, x0, 3.0, 0.5, Digital(Ts=0.5))
    assert res.info["nfev"] == CountingSystem.calls > 0
    assert res.info["njev"] == res.info["nlu"] == 0


def test_on_the_kernel_the_loop_reports_the_compiled_radau_counts():
    base, x0, sp = _pi_plant("collocation", dict(p=4))
    res = simulate_closed_loop(base, Sensor(base, base.scheme.z), PIController(F0, KP, TI),
                               Inputs(F=Constant(F0), inlet=(Constant(SIN),)), sp, x0, 3.0, 0.5, Digital(Ts=0.5))
    assert res.info["method"] == "Radau (banded, compiled)"
    assert res.info["nfev"] > res.info["njev"] > 0 and res.info["nlu"] >= res.info["njev"]
