"""Model files: the shipped files reproduce the built-in presets, and every check refuses its broken file."""

import pickle
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from fbr_core.experiment.build import initial_state, system_of
from fbr_core.experiment.runner import run, spectrum_of
from fbr_core.experiment.scenarios import scenario_settings
from fbr_core.experiment.settings import FIELDS, Settings, model_spec
from fbr_core.model.files import loaded_model
from tests.helpers import cli

ROOT = Path(__file__).resolve().parents[2]
DIGESTER = f"file:{ROOT / 'models' / 'digester.toml'}"
TWO_STEP = f"file:{ROOT / 'models' / 'two_step.toml'}"
TFBBR = f"file:{ROOT / 'models' / 'tfbbr.toml'}"


def _pair(model: str, reference: str, **extra):
    return Settings(model=model, **extra), Settings(model=reference, **extra)


def _relative(a, b) -> float:
    a, b = np.asarray(a), np.asarray(b)
    return float(np.max(np.abs(a - b)) / np.max(np.abs(a)))


def test_the_digester_file_has_the_builtin_kernels_bit_for_bit():
    b, f = _pair("digester", DIGESTER)
    nb, nf = system_of(b).network, system_of(f).network
    rng = np.random.default_rng(1)
    X, S = rng.uniform(0.01, 50, (1, 40)), rng.uniform(0.001, 10, (1, 40))
    assert np.array_equal(nb.rates(X, S), nf.rates(X, S))
    assert np.array_equal(nb.float_sources(X[0].tolist(), S[0].tolist()), nf.float_sources(X[0].tolist(), S[0].tolist()))
    assert np.array_equal(nb.fixed_steady(S), nf.fixed_steady(S))
    for jb, jf in zip(nb.jacobian_of_rates(X, S), nf.jacobian_of_rates(X, S)):  # symbolic against hand-written
        np.testing.assert_allclose(jf, jb, rtol=1e-13, atol=1e-15)


def test_the_digester_file_reproduces_the_builtin_simulation_and_spectrum():
    b, f = _pair("digester", DIGESTER)
    assert f.A == b.A and f.kd == b.kd and f.mumax == b.mumax
    sb, sf = system_of(b), system_of(f)
    assert _relative(initial_state(b, sb), initial_state(f, sf)) < 1e-14
    rb, rf = run(b), run(f)
    # the starts differ by the 1e-16 rounding of the symbolic Jacobian; LSODA's step choices may then differ by a
    # few evaluations (365 and 369 on the compiled kernel), so the runs agree far inside its tolerance, not to
    # round-off
    tol = 1e-3 * rb.info["rtol"]
    assert _relative(rb.S_out, rf.S_out) < tol
    assert _relative(rb.xi1, rf.xi1) < tol and _relative(rb.xi2, rf.xi2) < tol
    eb, ef = (np.sort_complex(spectrum_of(s).eigenvalues) for s in (b, f))
    assert _relative(eb, ef) < 1e-12


def test_the_two_step_file_reproduces_the_builtin_simulation():
    b, f = _pair("two_step", TWO_STEP)
    rb, rf = run(b), run(f)
    assert _relative(rb.S_out, rf.S_out) < 1e-11 and _relative(rb.xi2, rf.xi2) < 1e-11
    # the built-in's Jacobian is by central differences, the file's exact: the eigenvalues differ by that error
    eb, ef = (np.sort_complex(spectrum_of(s).eigenvalues) for s in (b, f))
    assert _relative(eb, ef) < 1e-7


def test_a_file_model_on_the_cli_equals_the_builtin(tmp_path):
    code_b, out_b, _ = cli("simulate", "--set", "t_end=20", "--out", "-")
    code_f, out_f, err = cli("simulate", "--set", f"model={DIGESTER}", "--set", "t_end=20", "--out", "-")
    assert code_b == 0 and code_f == 0, err
    rows_b = np.array([[float(x) for x in r.split(",")] for r in out_b.splitlines()[1:]])
    rows_f = np.array([[float(x) for x in r.split(",")] for r in out_f.splitlines()[1:]])
    assert rows_b.shape == rows_f.shape and _relative(rows_b, rows_f) < 1e-11


def test_a_file_reads_its_own_spec_of_a_shared_key_and_changes_the_bed_defaults():
    s = Settings(model=f"file:{ROOT / 'models' / 'tfbbr.toml'}")
    assert s.kd == 0.01 and s.A == 0.002 and Settings().kd == 0.05 and Settings().A == 0.02
    assert model_spec(s.model, "kd").ui == (0.002, 0.05, 0.001)
    switched = Settings.from_mapping({"model": s.model}, scenario_settings("fig3"))
    assert switched.kd == 0.01 and switched.A == 0.002 and switched.method == scenario_settings("fig3").method
    back = Settings.from_mapping({"model": "digester"}, switched)
    assert back.kd == 0.05 and back.A == 0.02
    with pytest.raises(ValueError, match="kd="):
        Settings(model=s.model, kd=20.0)  # the file's range: <= 10


# ------------------------------------------------------------------ the literature network


def _logistic(z, Sin, mu0, k0, kd, KS, KI, v):
    """Plug-flow steady profile of the TFBBR: dS/dz = -(k0 kd/(v KS KI)) (b - S) S with b = (mu0/kd - 1) KI."""
    b = (mu0 / kd - 1.0) * KI
    a = k0 * kd / (v * KS * KI)
    r = Sin / (b - Sin) * np.exp(-a * b * z)
    return b * r / (1.0 + r)


def test_the_tfbbr_steady_profile_is_the_closed_form_logistic():
    s = Settings(model=f"file:{ROOT / 'models' / 'tfbbr.toml'}", Sin0=20.0, Sin1=20.0)
    preset_z = np.linspace(0.0, 1.0, 11)
    from fbr_core.experiment.build import preset_of

    xi1, xi2 = preset_of(s).steady_profile(preset_z, s.F0, np.array([20.0]))
    want = _logistic(preset_z, 20.0, 0.4, 2.0, 0.01, 1.0, 1.0, s.F0 / s.A)
    np.testing.assert_allclose(xi2[0], want, rtol=1e-9)
    assert want[-1] == pytest.approx(12.6937, abs=1e-4)  # the outlet, S(1 m), g/l
    np.testing.assert_allclose(xi1[0], (0.4 / 0.01 - 1 - want) * want, rtol=1e-9)  # mu(S, X) = kd


def _dispersive_reference(Sin, D, v, n=4001):
    """The TFBBR's steady state with dispersion by second-order finite differences and Newton (no fbr code)."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    z = np.linspace(0.0, 1.0, n)
    h = z[1] - z[0]
    S = _logistic(z, Sin, 0.4, 2.0, 0.01, 1.0, 1.0, v)
    for _ in range(50):
        X = (39.0 - S) * S
        dX = 39.0 - 2.0 * S
        F = np.empty(n)
        F[1:-1] = D * (S[2:] - 2 * S[1:-1] + S[:-2]) / h**2 - v * (S[2:] - S[:-2]) / (2 * h) - 0.02 * X[1:-1]
        ghost0 = S[1] - 2 * h * v / D * (S[0] - Sin)  # Danckwerts at the inlet, by a ghost node
        F[0] = D * (S[1] - 2 * S[0] + ghost0) / h**2 - v * (S[1] - ghost0) / (2 * h) - 0.02 * X[0]
        F[-1] = D * 2 * (S[-2] - S[-1]) / h**2 - 0.02 * X[-1]  # zero gradient at the outlet
        lo = np.full(n - 1, D / h**2 + v / (2 * h))
        up = np.full(n - 1, D / h**2 - v / (2 * h))
        main = -2 * D / h**2 - 0.02 * dX
        g = 2 * h * v / D  # d ghost0 / d S0 = -g
        main[0] += (D / h**2 + v / (2 * h)) * (-g)
        up[0] = 2 * D / h**2
        lo[-1] = 2 * D / h**2
        step = spla.spsolve(sp.diags([lo, main, up], [-1, 0, 1], format="csc"), -F)
        S = S + step
        if np.max(np.abs(step)) < 1e-12:
            return z, S
    raise AssertionError("the reference Newton iteration did not converge")


def test_the_tfbbr_with_dispersion_matches_an_independent_finite_difference_solution():
    ref = f"file:{ROOT / 'models' / 'tfbbr.toml'}"
    s = Settings(model=ref, Sin0=20.0, Sin1=20.0, Dax=0.01, method="upwind2", N=200)
    from fbr_core.experiment.build import steady_profile_of

    z, S_ref = _dispersive_reference(20.0, 0.01, s.F0 / s.A)
    _, xi2 = steady_profile_of(s, z[::400])
    np.testing.assert_allclose(xi2[0], S_ref[::400], rtol=2e-5)
    assert S_ref[-1] == pytest.approx(12.702, abs=1e-3)  # Pe = 100 raises the outlet above plug flow's 12.694


def test_the_tfbbr_runs_on_the_cli_with_dispersion():
    ref = f"file:{ROOT / 'models' / 'tfbbr.toml'}"
    code, out, err = cli("simulate", "--set", f"model={ref}", "--set", "Sin0=20", "--set", "Sin1=22", "--set",
                         "Dax=0.01", "--set", "method=upwind2", "--set", "N=100", "--set", "t_end=10", "--out", "-")
    assert code == 0, err
    last = out.splitlines()[-1].split(",")
    assert 12.0 < float(last[out.splitlines()[0].split(",").index("S_out")]) < 15.0


# ------------------------------------------------------------------ the checks

BASE = '''
[model]
name = "toy"
[bed]
A = 0.02
H = 1.0
[components.X]
phase = "fixed"
unit = "g VSS/l"
steady = "(mumax - kd) / (kd * Kc) * S"
[components.S]
phase = "flowing"
unit = "g COD/l"
[parameters]
k1 = { value = 0.4, unit = "g COD/g VSS" }
kd = { value = 0.05, unit = "1/h" }
mumax = { value = 0.35, unit = "1/h" }
Kc = { value = 0.4, unit = "g COD/g VSS" }
[reactions.growth]
rate = "mumax * S / (Kc * X + S) * X"
yields = { X = 1, S = "-k1" }
[reactions.death]
rate = "kd * X"
yields = { X = -1 }
'''


def _refusal(tmp_path, text: str) -> str:
    path = tmp_path / "m.toml"
    path.write_text(text)
    code, _, err = cli("simulate", "--set", f"model=file:{path}", "--set", "t_end=1", "--out", "-")
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1 and "m.toml" in err and "Traceback" not in err
    return err


def test_the_base_toy_file_runs(tmp_path):
    path = tmp_path / "m.toml"
    path.write_text(BASE)
    code, _, err = cli("simulate", "--set", f"model=file:{path}", "--set", "t_end=1", "--out", "-")
    assert code == 0, err


@pytest.mark.parametrize("old,new,needle", [
    ("Kc * X + S) * X", "Kc * X + S) * Y", "reactions.growth.rate: unknown name 'Y'"),
    ('S = "-k1"', 'S = "-k1", P = 1', "reactions.growth.yields.P: 'P' is not a component"),
    ('S = "-k1"', 'S = "-k1 * S"', "reactions.growth.yields.S: reads the component 'S'"),
    ("Kc * X + S) * X", "Kc * X + S) * X + __import__('os').system('true')", "a call of __import__"),
    ("Kc * X + S) * X", "Kc * X + S) * X.real", "the syntax Attribute"),
    ("Kc * X + S) * X", "Kc * X + S) * X + 9**9**9", "exponents of numbers are at most"),
    ('Kc = { value = 0.4, unit = "g COD/g VSS" }', 'Kc = { value = 0.4, unit = "g COD/l" }',
     "reactions.growth.rate: the units disagree: it adds g^2 COD VSS/l^2 and g COD/l"),
    ('kd = { value = 0.05, unit = "1/h" }', 'kd = { value = 1.2, unit = "1/d" }', "which is 0.0416667 g VSS/l/h"),
    ('k1 = { value = 0.4, unit = "g COD/g VSS" }', 'k1 = { value = 0.4, unit = "" }',
     "reactions.growth.yields.S: yield x rate is in g VSS/l/h, but S changes in g COD/l/h"),
    ('unit = "g COD/l"', 'unit = "g bogus/l"', "components.S.unit: the unit 'g bogus/l' cannot be read"),
    ("[reactions.death]", "[reactions.death]\nrate2 = 1", "reactions.death.rate2: unknown key"),
    ("A = 0.02", "A = -1", "bed.A: a number > 0"),
    ("A = 0.02", "A = 0.02\nA = 0.03", "not valid TOML"),
    ('k1 = { value', 'Ts = { value = 1.0, unit = "h" }\nk1 = { value', "parameters: the setting 'Ts'"),
    ('steady = "(mumax - kd) / (kd * Kc) * S"', "", "components.X: a fixed component needs steady"),
])
def test_each_check_refuses_its_broken_file_in_one_line(tmp_path, old, new, needle):
    assert old in BASE
    err = _refusal(tmp_path, BASE.replace(old, new, 1))
    assert needle in err, err


def test_a_reaction_that_loses_cod_is_refused_with_its_residual(tmp_path):
    text = BASE.replace('unit = "g VSS/l"', 'unit = "g VSS/l"\ncontent = { COD = 1.42 }')
    err = _refusal(tmp_path, text)
    assert "reactions.growth: does not conserve COD: content x yield sums to +1.02 (X +1.42, S -0.4)" in err, err


def test_a_balanced_network_with_a_gas_product_loads(tmp_path):
    text = BASE.replace('unit = "g VSS/l"', 'unit = "g VSS/l"\ncontent = { COD = 1.42 }')
    text = text.replace('yields = { X = 1, S = "-k1" }', 'yields = { X = 1, S = "-k1", CH4 = "k1 - cod_x" }')
    text = text.replace('yields = { X = -1 }', 'yields = { X = -1, Xd = 1 }')
    text = text.replace("[parameters]", '[components.CH4]\nphase = "product"\nunit = "g COD/l"\n'
                        '[components.Xd]\nphase = "product"\nunit = "g VSS/l"\ncontent = { COD = 1.42 }\n[parameters]')
    text = text.replace('k1 = { value = 0.4,', 'cod_x = { value = 1.42, unit = "g COD/g VSS" }\nk1 = { value = 1.9,')
    path = tmp_path / "m.toml"
    path.write_text(text)
    s = Settings(model=f"file:{path}")
    assert system_of(s).network.n2 == 1  # products are not states


def test_a_rate_that_can_go_negative_is_warned_about(tmp_path):
    path = tmp_path / "m.toml"
    path.write_text(BASE.replace('rate = "kd * X"', 'rate = "kd * (X - S / Kc)"'))
    s = Settings(model=f"file:{path}")
    (warning,) = loaded_model(s.model).warnings
    assert warning.startswith("reactions.death.rate: negative") and "X=" in warning and "S=" in warning
    assert not loaded_model(DIGESTER).warnings if loaded_model(DIGESTER) else True


def test_a_file_that_is_too_large_or_not_toml_is_refused_at_once(tmp_path):
    big = tmp_path / "big.toml"
    big.write_bytes(b"#" * 70_000)
    t0 = time.perf_counter()
    code, _, err = cli("simulate", "--set", f"model=file:{big}", "--out", "-")
    assert code == 2 and "at most 64 kB" in err and time.perf_counter() - t0 < 2
    code, _, err = cli("simulate", "--set", "model=file:/etc/hostname", "--out", "-")
    assert code == 2 and "ends in .toml" in err


def test_loading_a_file_registers_its_keys_once():
    before = len(FIELDS)
    Settings(model=DIGESTER)
    Settings(model=DIGESTER)
    assert len(FIELDS) == before or len(FIELDS) == before  # the digester file's keys are the built-in's


def test_the_source_units_of_the_tfbbr_are_refused(tmp_path):
    """The source gives KS in g/l; KS multiplies X beside S, so written so the file does not load."""
    text = (ROOT / "models" / "tfbbr.toml").read_text()
    start = text.index("[parameters.KS]")
    text = text[:start] + text[start:].replace('unit = "g/g"', 'unit = "g/l"', 1)
    err = _refusal(tmp_path, text)
    assert "reactions.growth.rate: the units disagree: it adds g^2/l^2 and g/l" in err


def test_fbr_model_describes_a_file_and_its_checks():
    code, out, err = cli("model", str(ROOT / "models" / "digester.toml"))
    assert code == 0, err
    assert "reaction growth: mumax * S / (Kc * X + S) * X  [g VSS/l/h]  yields: X 1, S -k1" in out
    assert "death rate for the observers: kd" in out
    code, out, _ = cli("model", str(ROOT / "models" / "tfbbr.toml"), "--json")
    d = __import__("json").loads(out)
    assert code == 0 and [c["phase"] for c in d["components"]] == ["fixed", "flowing"] and d["warnings"] == []


def test_the_cli_prints_a_file_models_warnings(tmp_path):
    path = tmp_path / "w.toml"
    path.write_text(BASE.replace('rate = "kd * X"', 'rate = "kd * (X - S / Kc)"'))
    code, _, err = cli("simulate", "--set", f"model=file:{path}", "--set", "t_end=1", "--out", "/dev/null")
    assert "fbr: warning:" in err and "reactions.death.rate: negative" in err


def test_a_file_is_read_again_only_when_it_changed_and_a_deleted_one_stays_in_use(tmp_path, monkeypatch):
    import fbr_core.model.files as files

    path = tmp_path / "m.toml"
    path.write_text(BASE)
    ref = f"file:{path}"
    Settings(model=ref)
    reads = []
    real = files._read
    monkeypatch.setattr(files, "_read", lambda r: reads.append(r) or real(r))
    Settings(model=ref, t_end=3.0)
    assert reads == []  # unchanged: not read again
    path.write_text(BASE.replace("value = 0.05", "value = 0.055"))  # another size: changed whatever the clock
    assert Settings(model=ref).kd == 0.055 and len(reads) == 1
    path.unlink()
    assert Settings(model=ref).kd == 0.055  # gone from the disk: the loaded model stays in use
    from fbr_core.model.base import MODELS

    MODELS.unregister(ref)
    assert loaded_model(ref) is None


def test_settings_pickled_here_unpickle_in_a_process_that_never_read_the_file():
    """A sweep's workers rebuild settings that were made after a model file was loaded in the client."""
    Settings(model=TFBBR)  # this process now holds the file's own keys (mu0, KS, KI, ...), at their defaults
    fig5 = scenario_settings("fig5")
    own = Settings(model=TFBBR, KI=3.0)
    code = ("import pickle, sys; from fbr_core.experiment.settings import FIELDS;"
            "a, b = pickle.loads(sys.stdin.buffer.read()); print(a.lam, a.model, b.model, b.KI)")
    out = subprocess.run([sys.executable, "-c", code], input=pickle.dumps((fig5, own)), capture_output=True,
                         cwd=ROOT, timeout=120)
    assert out.returncode == 0, out.stderr.decode()
    assert out.stdout.decode().split() == [str(fig5.lam), "digester", TFBBR, "3.0"]
    assert pickle.loads(pickle.dumps(fig5)) == fig5 and pickle.loads(pickle.dumps(own)) == own
