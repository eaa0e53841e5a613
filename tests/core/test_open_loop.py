"""The open-loop step of Figs 3-4 (Sin 5 -> 6 g COD/l at t = 5 h, 80 h) against the reference solver."""

import numpy as np
import pytest

from fbr_core import Settings, run, scenario_settings


def rel_rms(a, ref):
    return float(np.sqrt(np.mean((a - ref) ** 2)) / np.mean(ref))


@pytest.fixture(scope="module")
def reference():
    # characteristics on 800 cells from the exact profile (its own error near 1e-5 in S_out, far below
    # every error asserted here)
    return run(scenario_settings("reference", {"N": 800}))


def test_reference_starts_at_exact_outlet_and_settles_at_new_steady_state(reference):
    assert reference.S_out[0] == pytest.approx(5 * np.exp(-3), rel=1e-12)
    # heading for the new steady state S = 6 exp(-3 z) (the biomass regrows slowly: not there at 80 h)
    target = 6 * np.exp(-3)
    t, S = reference.t, reference.S_out
    assert abs(S[-1] - target) < abs(S[np.searchsorted(t, 40.0)] - target)
    assert S[-1] == pytest.approx(target, rel=5e-3)


def test_reference_outlet_rises_when_the_step_reaches_the_outlet(reference):
    # v = 0.1 m/h: the Sin step needs H/v = 10 h to reach the outlet, at t = 15 h
    t, S = reference.t, reference.S_out
    before = S[(t > 5) & (t < 14.9)]
    assert np.all(np.abs(before - S[0]) < 1e-6)  # the scheme's own steady state is O(dz^2) away
    assert S[np.searchsorted(t, 15.05)] > S[0] * 1.25


@pytest.mark.parametrize("overrides,bound", [
    ({"method": "collocation", "p": 4, "alpha": 0, "beta": 4}, 0.04),
    ({"method": "collocation", "p": 4, "alpha": 0, "beta": 0}, 0.06),
    ({"method": "collocation", "p": 4, "alpha": 2, "beta": 2}, 0.06),
    ({"method": "upwind1", "N": 50}, 0.12),
    ({"method": "upwind1", "N": 500}, 0.02),
    ({"method": "upwind2", "N": 200}, 0.02),
])
def test_each_method_from_its_own_steady_state_tracks_reference(reference, overrides, bound):
    res = run(Settings.from_mapping({**scenario_settings("fig3").to_dict(), **overrides}))
    assert res.is_finite()
    assert np.allclose(res.t, reference.t)
    err = rel_rms(res.S_out, reference.S_out)
    assert err < bound, err
    # at rest before the step has crossed the bed: its own discrete steady state does not drift
    early = res.S_out[res.t < 5.0]
    assert np.ptp(early) < 1e-7


def test_upwind1_error_falls_with_N(reference):
    errs = [rel_rms(run(scenario_settings("fig4", {"N": N})).S_out, reference.S_out) for N in (50, 200, 500)]
    assert errs[0] > errs[1] > errs[2]


def test_continuous_profile_passes_through_nodes_and_inlet():
    res = run(scenario_settings("fig3", {"t_end": 20, "dt_out": 1.0}))
    zf = res.z_fine
    assert res.flowing_profile.shape == (res.t.size, 1, zf.size)
    assert np.allclose(res.flowing_profile[:, 0, 0], res.Sin)
    assert np.allclose(res.flowing_profile[:, 0, -1], res.S_out)
    # the Lagrange interpolant through the nodes, evaluated at a node, returns the node value
    from fbr_core.experiment.build import system_of

    sys_ = system_of(scenario_settings("fig3"))
    back = sys_.profile(res.xi2[:, 0, :], res.Sin, sys_.scheme.z)
    assert np.allclose(back, res.xi2[:, 0, :], atol=1e-12)
