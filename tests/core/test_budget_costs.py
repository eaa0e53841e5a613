"""Runs whose cost the settings give away are refused at once (exit 2, the key that drives the cost and a value
that fits), before a dense Jacobian, a long implicit integration or an MPC's horizon matrices are allocated."""

import re
import time

import pytest

from fbr_core.errors import InputError
from fbr_core.experiment.budget import check_budget, check_spectrum_budget
from fbr_core.experiment.scenarios import scenario_settings
from fbr_core.experiment.settings import Settings
from tests.helpers import cli

#: seconds a refusal may take (it is a count, made in milliseconds; generous for a loaded machine)
REFUSAL_SECONDS = 5.0


def _refused(*argv) -> str:
    """The one line of ``fbr argv``, asserted to be a refusal (exit 2) within REFUSAL_SECONDS."""
    t0 = time.perf_counter()
    code, _, err = cli(*argv)
    elapsed = time.perf_counter() - t0
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1 and "internal error" not in err
    assert elapsed < REFUSAL_SECONDS, f"refused after {elapsed:.1f} s"
    return err.strip()


def _fit(err: str, key: str) -> float:
    """The value ``key <= value`` (or ``>=``) the message offers."""
    return float(re.search(rf"\b{key} [<>]= ([0-9.e+-]+)", err).group(1))


def test_the_spectrum_of_a_huge_element_collocation_is_refused_naming_elements():
    # 4000 elements x 5 nodes x 2 components: a 40000 x 40000 dense Jacobian, 12.8 GB
    err = _refused("spectrum", "--scenario", "fig3", "--set", "elements=4000")
    assert err.startswith("fbr: elements=4000 ") and "dense" in err
    fits = int(_fit(err, "elements"))
    assert fits == 330
    check_spectrum_budget(scenario_settings("fig3", {"elements": fits}))  # the value offered fits
    with pytest.raises(InputError):
        check_spectrum_budget(scenario_settings("fig3", {"elements": fits + 1}))


@pytest.mark.parametrize("scenario,elements,fits", [
    ("fig3", 500, 330),  # the open loop's stability check: a dense 5000-state spectrum, then the search for a p
    ("fig5", 200, 100),  # the continuous adaptive loop on 2000 states for 250 h
])
def test_a_long_implicit_run_on_many_elements_is_refused_naming_elements(scenario, elements, fits):
    err = _refused("simulate", "--scenario", scenario, "--set", f"elements={elements}", "--out", "-")
    assert err.startswith(f"fbr: elements={elements} ")
    assert int(_fit(err, "elements")) == fits
    check_budget(scenario_settings(scenario, {"elements": fits}))


@pytest.mark.parametrize("sets,key", [
    (("Ts=0.0125", "horizon=10000"), "horizon"),  # Np = 800000: a 4.66 TiB pulse-response matrix
    (("Ts=0.5", "horizon=10000"), "horizon"),  # Np = 20000: 3.2 GB
    (("Ts=0.5", "horizon=10000", "mpc_N=400"), "horizon"),
    (("Ts=0.05", "horizon=100", "mpc_N=400"), "mpc_N"),  # Np = 2000 fits; the 801-state filter's Riccati does not
])
def test_an_mpc_beyond_its_budget_is_refused_naming_the_key_that_drives_it(sets, key):
    argv = [a for kv in ("controller=mpc", *sets) for a in ("--set", kv)]
    err = _refused("simulate", *argv, "--out", "-")
    assert err.startswith(f"fbr: {key}=")
    overrides = dict(kv.split("=") for kv in ("controller=mpc", *sets))
    s = Settings.from_mapping({**overrides, key: _fit(err, key)})
    try:
        check_budget(s)
    except InputError as exc:  # the value offered fits; another key may still be too large (mpc_N=400)
        assert exc.key != key, exc


def test_the_paper_scenarios_and_a_default_mpc_are_still_admitted_and_run():
    for name in ("fig3", "fig4", "fig5", "fig8", "fig9", "reference"):
        check_budget(scenario_settings(name))
    check_spectrum_budget(scenario_settings("fig3"))
    code, out, err = cli("simulate", "--scenario", "fig5", "--out", "-")
    assert code == 0, err
    assert out.splitlines()[-1].startswith("250,")
    code, out, err = cli("simulate", "--set", "controller=mpc", "--set", "Ts=0.5", "--out", "-")
    assert code == 0, err
    assert out.splitlines()[-1].startswith("80,")


def test_a_result_that_would_take_more_than_a_gigabyte_is_refused_naming_dt_out():
    # fig4 on upwind1, N = 20000: 1602 rows of 40000 states, 513 MB of result and 1.2 GB at the run's peak (55 s)
    err = _refused("simulate", "--scenario", "fig4", "--set", "method=upwind1", "--set", "N=20000")
    assert err.startswith("fbr: dt_out=0.05 ") and "513 MB" in err and "at most 360 MB" in err
    # N = 15000 (4.8e7 floats, 0.96 GB at its peak and 32 s when it was admitted) is over too; 14000 fits
    with pytest.raises(InputError):
        check_budget(scenario_settings("fig4", {"method": "upwind1", "N": 15000}))
    check_budget(scenario_settings("fig4", {"method": "upwind1", "N": 14000}))
