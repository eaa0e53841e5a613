"""The argument-principle verdict (fbr_core.loops.nyquist) against the dense eigenproblem it replaces in maps."""

import numpy as np
import pytest

from fbr_core.loops import nyquist as nq
from fbr_core.experiment import response
from fbr_core.experiment.keys import clear_caches
from fbr_core.experiment.scenarios import SCENARIOS
from fbr_core.experiment.settings import Settings
from fbr_core.experiment.verdicts import closed_loop_verdict_of
from fbr_core.studies.sweep import sweep


def _with(s, **kw):
    return Settings.from_mapping(kw, base=s)


def _dense_count(s) -> int:
    v = closed_loop_verdict_of(s)
    if v.multipliers is not None:
        return int(np.count_nonzero(np.abs(v.multipliers) >= 1 - 1e-12))
    return int(np.count_nonzero(v.eigenvalues.real >= -1e-9))


def _static(k):
    """A controller without states: F = k m."""
    return nq.ControllerPartials(F_c=np.zeros(0), F_m=np.array([k]), g_c=np.zeros((0, 0)), g_m=np.zeros((0, 1)),
                                 g_F=np.zeros(0))


# ------------------------------------------------------------------ closed forms on a first-order plant

@pytest.mark.parametrize(("k", "count"), [(0.5, 0), (0.999, 0), (1.001, 1), (3.0, 1)])
def test_a_first_order_loop_is_unstable_exactly_when_its_pole_crosses(k, count):
    # x' = -x + F, m = x, F = k m: the closed-loop pole is k - 1
    resp = nq.plant_response(np.array([[-1.0]]), np.array([1.0]), np.array([[1.0]]))
    assert nq.unstable_count(resp, _static(k)) == count


@pytest.mark.parametrize(("k", "count"), [(-0.5, 0), (-2.9, 0), (-3.1, 1), (0.9, 0), (1.1, 1)])
def test_a_sampled_first_order_loop_matches_its_multiplier(k, count):
    # held over Ts = ln 2: x+ = x/2 + F/2, F = k x: the multiplier is (1 + k)/2
    Ts = np.log(2.0)
    resp = nq.plant_response(np.array([[-1.0]]), np.array([1.0]), np.array([[1.0]]), Ts=Ts)
    assert abs(resp.eigenvalues[0] - 0.5) < 1e-12
    assert nq.unstable_count(resp, _static(k)) == count


def test_an_eigenvalue_on_the_boundary_is_unresolved_not_guessed():
    resp = nq.plant_response(np.array([[-1.0]]), np.array([1.0]), np.array([[1.0]]))
    with pytest.raises(nq.Unresolved):
        nq.unstable_count(resp, _static(1.0 - nq.MARGIN))


def test_an_unstable_plant_stabilised_by_feedback_counts_zero():
    # x' = x + F: open-loop unstable (P = 1 in the count), F = -2 x puts the pole at -1
    resp = nq.plant_response(np.array([[1.0]]), np.array([1.0]), np.array([[1.0]]))
    assert nq.unstable_count(resp, _static(-2.0)) == 0
    assert nq.unstable_count(resp, _static(-0.5)) == 1


def test_the_block_triangular_form_gives_the_schur_forms_response():
    rng = np.random.default_rng(3)
    n, nb = 12, 2
    A = np.tril(rng.normal(size=(n, n)))
    for i in range(0, n, nb):
        A[i, i + 1] = rng.normal()  # 2x2 diagonal blocks: block lower triangular, not triangular
    A -= 4 * np.eye(n)
    B, C = rng.normal(size=n), rng.normal(size=(2, n))
    perm = rng.permutation(n)  # the states stored in another order, as component-major plants are
    inv = np.argsort(perm)
    Ap, Bp, Cp = A[np.ix_(inv, inv)], B[inv], C[:, inv]
    for Ts in (0.0, 0.3):
        fast = nq.plant_response(Ap, Bp, Cp, Ts=Ts, order=perm, block=nb)
        assert fast._lower  # the block path was taken
        slow = nq.plant_response(Ap, Bp, Cp, Ts=Ts)
        assert not slow._lower
        w = np.array([0.0, 0.1, 1.0, 2.5])
        np.testing.assert_allclose(fast.evaluate(w), slow.evaluate(w), rtol=1e-9, atol=1e-12)


# ------------------------------------------------------------------ the bed: against the dense eigenproblem

BED = _with(SCENARIOS["fig5"].settings(), controller="pi", plant="upwind2", plant_N=40)
TUNINGS = [(1e-4, 1.0), (5e-4, 2.0), (1.5e-3, 6.0), (3e-3, 1.0), (0.01, 2.0), (0.05, 0.5), (0.1, 20.0), (0.002, 40.0)]


@pytest.mark.parametrize("Ts", [0.0, 0.5])
@pytest.mark.parametrize("plant", ["upwind2", "upwind1", "same"])
def test_pi_counts_equal_the_dense_eigenproblem(plant, Ts):
    clear_caches()
    base = _with(BED, plant=plant, Ts=Ts)
    counts = [(response.closed_loop_unstable_of(_with(base, Kp=kp, Ti=ti)), _dense_count(_with(base, Kp=kp, Ti=ti)))
              for kp, ti in TUNINGS]
    assert [a for a, _ in counts] == [b for _, b in counts]
    assert {a == 0 for a, _ in counts} == {True, False}  # both verdicts occur


@pytest.mark.parametrize("Ts", [0.0, 0.5])
def test_pi_verdict_is_right_on_both_sides_of_the_stability_boundary(Ts):
    clear_caches()
    base = _with(BED, Ts=Ts, Ti=4.0)
    lo, hi = 1e-4, 0.05  # stable at lo, unstable at hi (dense eigenproblem); bisect the boundary in log Kp
    assert _dense_count(_with(base, Kp=lo)) == 0 and _dense_count(_with(base, Kp=hi)) > 0
    for _ in range(14):
        mid = np.sqrt(lo * hi)
        lo, hi = (mid, hi) if _dense_count(_with(base, Kp=mid)) == 0 else (lo, mid)
    assert hi / lo < 1.002
    assert response.closed_loop_unstable_of(_with(base, Kp=lo)) == 0
    assert response.closed_loop_unstable_of(_with(base, Kp=hi)) > 0


def test_adaptive_law_counts_equal_the_dense_eigenproblem():
    clear_caches()
    base = _with(BED, controller="adaptive")
    for lam in (0.5, 2.0, 5.0):
        s = _with(base, lam=lam)
        assert response.closed_loop_unstable_of(s) == _dense_count(s)


def test_a_map_computes_the_plants_response_once(monkeypatch):
    clear_caches()
    calls = []
    real = response.plant_response

    def counted(*a, **kw):
        calls.append(1)
        return real(*a, **kw)

    monkeypatch.setattr(response, "plant_response", counted)
    table = sweep(BED, vary={"Kp": "1e-4:0.05:4:log", "Ti": "1,10"}, workers=1,
                  measures=("closed_loop_stable", "closed_loop_unstable", "closed_loop_max_real"))
    assert len(calls) == 1
    assert list(table.status) == ["ok"] * 8
    assert list(table.closed_loop_stable) == list(table.closed_loop_max_real < -1e-9)
    assert set(table.closed_loop_stable) == {True, False}


def test_a_discrete_time_controllers_update_is_part_of_the_count():
    # gmv updates its states at samples (the controller's optional ``update`` at each sample): q = 0 is unstable on the fine plant, q = 5e4 stable
    clear_caches()
    base = _with(BED, controller="gmv", Ts=0.5, plant_N=100)
    counts = [(response.closed_loop_unstable_of(_with(base, q=q)), _dense_count(_with(base, q=q)))
              for q in (0.0, 1e3, 5e4, 2e5)]
    assert [a for a, _ in counts] == [b for _, b in counts]
    assert counts[0][0] > 0 and counts[2][0] == 0
