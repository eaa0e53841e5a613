"""Bad input at the command line's edges: one line naming the problem, exit 2, before any computing."""

import json
import os
import time

import pytest

from fbr_core.errors import MAX_ECHO
from tests.helpers import cli


def _settings_file(tmp_path, raw: bytes):
    p = tmp_path / "s.json"
    p.write_bytes(raw)
    return str(p)


@pytest.mark.parametrize("raw,needle", [
    (b'{"p": ' + b"9" * 400 + b"}", "p="),
    (b"[" * 100_000 + b"]" * 100_000, "nested too deep"),
    (b'{"p": 5, "x": "\xff"}', "UTF-8"),
])
def test_malformed_settings_files_name_the_problem(tmp_path, raw, needle):
    code, _, err = cli("simulate", "--settings", _settings_file(tmp_path, raw), "--out", "-")
    assert code == 2 and needle in err and len(err.splitlines()) == 1 and "internal error" not in err


def test_a_settings_file_with_a_byte_order_mark_is_read(tmp_path):
    path = _settings_file(tmp_path, b'\xef\xbb\xbf{"p": 3, "t_end": 1}')
    code, out, err = cli("simulate", "--settings", path, "--out", "-")
    assert code == 0, err
    assert out.splitlines()[-1].startswith("1,")


def test_a_long_key_is_not_echoed_whole(tmp_path):
    path = _settings_file(tmp_path, json.dumps({"k" * 500_000: 1}).encode())
    code, _, err = cli("simulate", "--settings", path, "--out", "-")
    assert code == 2 and "500000 characters" in err and len(err) < 2 * MAX_ECHO + 1000


@pytest.mark.parametrize("make", ["directory", "dangling", "device_link"])
def test_an_unwritable_out_is_refused_before_computing(tmp_path, make):
    target = tmp_path / "out.csv"
    if make == "directory":
        target.mkdir()
    elif make == "dangling":
        os.symlink(tmp_path / "missing" / "x.csv", target)
    else:
        os.symlink("/dev/full", target)
    t0 = time.perf_counter()
    # a run of minutes if it were started: refused at once
    code, _, err = cli("simulate", "--set", "method=upwind1", "--set", "N=20000", "--set", "t_end=100",
                        "--set", "dt_out=1", "--out", str(target))
    assert code == 2 and "--out" in err and time.perf_counter() - t0 < 5


@pytest.mark.parametrize("args,key", [
    (("--scenario", "fig9", "--set", "Ts=1e-6"), "Ts"),
    (("--scenario", "fig5", "--set", "Ts=0.5", "--set", "delay=1e4"), "delay"),
    (("--set", "A=1e-300", "--set", "method=characteristics"), "A"),
    (("--set", "method=characteristics", "--set", "N=20000", "--set", "t_end=1000"), "dt_out"),
    # a run once let through: 2e6 steps of 0.05 h, about 6 min at 140 us per step although its cell-steps (8e8) fit
    (("--set", "method=characteristics", "--set", "t_end=1e5", "--set", "dt_out=100"), "t_end"),
])
def test_runs_beyond_the_budget_are_refused_naming_the_key(args, key):
    t0 = time.perf_counter()
    code, _, err = cli("simulate", *args, "--out", "-")
    assert code == 2 and err.startswith(f"fbr: {key}=") and time.perf_counter() - t0 < 5


def test_a_marginal_eigenvalue_is_not_called_unstable_and_the_hint_is_not_the_setting_in_use():
    code, _, err = cli("simulate", "--set", "kd=0.3499999999", "--set", "alpha=1", "--set", "beta=1", "--out", "-")
    assert code == 3 and "marginally stable" in err and "e.g. alpha=1, beta=1" not in err


def test_the_collocation_hint_never_recommends_the_exponents_in_use():
    from fbr_core.spatial.base import SCHEMES

    spec = SCHEMES["collocation"]
    assert "e.g. alpha=0, beta=0" in spec.hint_for({"p": 9, "alpha": 1.0, "beta": 1.0}, None)
    assert "p <= 7" in spec.hint_for({"p": 9, "alpha": 0.0, "beta": 4.0}, 7)


def test_a_valid_setting_whose_computation_fails_is_exit_3_with_a_reason():
    # a defect once fixed: a steady-state solve failing inside SciPy was reported as bad input (exit 2) naming no key
    code, _, err = cli("simulate", "--set", "k1=2", "--set", "kd=0.125", "--set", "mumax=1.125", "--set", "Kc=0.125",
                        "--set", "F0=5e-4", "--set", "Sin0=1", "--set", "Sin1=0", "--set", "method=collocation",
                        "--set", "p=1", "--set", "alpha=0", "--set", "beta=0", "--out", "-")
    # since the Contois partials stopped underflowing (den**2 for den < 1e-154, found by the property tests), the
    # discrete steady state is found; it is negative at the outlet, which collocation p = 1 does not prevent
    assert code == 3 and len(err.splitlines()) == 1 and err.startswith("fbr: numerical failure:")
    assert "negative concentration" in err and "t = 0 h" in err


def test_a_reference_solver_has_no_spectrum_named_as_bad_input():
    code, _, err = cli("spectrum", "--set", "method=characteristics")
    assert code == 2 and err.startswith("fbr: method=")


def test_a_guard_that_fires_before_the_first_output_time_is_the_controllers_named_failure():
    """The adaptive law on its own dispersive bed on 4 elements stops at 0.0018 h, before the first output row
    (dt_out 0.05 h): SciPy then returns no rows at all, and the loop must still say why (exit 3, not an internal
    error)."""
    code, _, err = cli("simulate", "--set", "controller=adaptive", "--set", "method=collocation", "--set", "Dax=0.01",
                     "--set", "p=3", "--set", "elements=4", "--set", "t_end=1", "--out", "-")
    assert code == 3
    assert "outlet gradient" in err and "internal error" not in err


def test_the_reference_step_budget_names_a_t_end_that_fits_and_that_t_end_runs():
    from fbr_core.errors import InputError
    from fbr_core.experiment.budget import CLI_BUDGET, check_budget, estimate
    from fbr_core.experiment.settings import Settings

    s = Settings.from_mapping({"method": "characteristics", "t_end": 1e5, "dt_out": 100.0})
    with pytest.raises(InputError) as err:
        check_budget(s)
    assert estimate(s).reference_steps == pytest.approx(2e6)  # t_end F0 N / (A H) = 1e5 * 0.002 * 200 / 0.02
    fits = float(err.value.allowed.split("t_end <= ")[1].split(" h")[0])
    assert fits == pytest.approx(1.25e4)
    at_limit = check_budget(Settings.from_mapping({"t_end": fits}, base=s))
    assert at_limit.reference_steps == pytest.approx(CLI_BUDGET.reference_steps)


@pytest.mark.parametrize("address", ["tcp://127.0.0.1:notaport", "tcp://", "tcp://host:0", "tcp://h:99999", "udp://h:1"])
def test_a_malformed_scheduler_address_is_refused_at_once(tmp_path, address):
    t0 = time.perf_counter()
    code, _, err = cli("sweep", "--scenario", "fig3", "--vary", "p=3,4", "--scheduler", address,
                       "--out", str(tmp_path / "r.csv"))
    assert code == 2 and "--scheduler=" in err and "PORT an integer from 1 to 65535" in err
    assert len(err.strip().splitlines()) == 1 and time.perf_counter() - t0 < 2


def test_output_paths_that_cannot_be_written_are_refused_before_computing(tmp_path):
    folder = tmp_path / "d.html"
    folder.mkdir()
    cases = [("sweep", "--scenario", "fig3", "--vary", "p=3,4", "--plot", str(folder), "--out", str(tmp_path / "r.csv")),
             ("sweep", "--scenario", "fig3", "--vary", "p=3,4", "--out", "/proc/x.csv"),
             ("bench", "--quick", "--plot", str(folder)),
             ("simulate", "--out", "/proc/x.csv")]
    for argv in cases:
        t0 = time.perf_counter()
        code, _, err = cli(*argv)
        assert code == 2 and ("--plot=" in err or "--out=" in err) and "internal error" not in err, (argv, err)
        assert time.perf_counter() - t0 < 2, argv  # refused before any run
    assert not (tmp_path / "r.csv").exists()


def test_a_key_only_another_model_reads_is_refused_naming_it():
    code, _, err = cli("simulate", "--set", "model=digester", "--set", "Ki2=3", "--out", "-")
    assert code == 2 and "Ki2=3.0 is not allowed: a key of model two_step; model digester does not read it" in err
    code, _, err = cli("simulate", "--set", "model=two_step", "--set", "Ki2=3", "--set", "t_end=1", "--out", "-")
    assert code == 0, err
