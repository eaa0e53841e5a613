"""The reference for a dispersive bed (Dax > 0): upwind2 on doubled grids, Richardson-extrapolated.

Checked against what it is not made of: the closed-form steady outlet and
profile of the digester (Wehner & Wilhelm, :mod:`fbr_core.model.dispersion`),
the observed order of upwind2 on the Figs 3-4 experiment, and collocation
at high order (another scheme, with its own error estimate).  Its users:
``fbr bench --set Dax=...`` and the comparison view.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from fbr_core.cli import main
from fbr_core.errors import InputError, SimulationError
from fbr_core.experiment.build import initial_state, inputs_of, system_of
from fbr_core.experiment.scenarios import scenario_settings
from fbr_core.model.dispersion import first_order_outlet, first_order_profile
from fbr_core.solvers.open_loop import simulate
from fbr_core.studies import bench as B
from fbr_core.studies.compare import compare, reference_run, reference_settings
from fbr_core.studies.dispersive_reference import N_START, TARGET, dispersive_reference, reference_key

SIN, V, H = 5.0, 0.1, 1.0  # g/l, m/h (F0 / A = 0.002 / 0.02), m
K_DIGESTER = 0.3  # 1/h: k1 kd (mumax - kd) / (kd Kc) at the living steady state
#: the exact steady outlets (g/l) at Pe = 2, 10, 50 (as tests/schemes/test_collocation_dispersion.py)
EXACT = {2.0: 0.7686169741, 10.0: 0.4294003432, 50.0: 0.2916284946}


def _fig3(Pe: float, **changes):
    return replace(scenario_settings("fig3"), Dax=V * H / Pe, **changes)


def _rel_rms(a, b) -> float:
    return float(np.sqrt(np.mean((np.asarray(a) - b) ** 2)) / np.mean(b))


@pytest.mark.parametrize("Pe", sorted(EXACT))
def test_steady_outlet_and_profile_match_the_closed_form(Pe):
    # 4 h of the Fig. 3 experiment: before its step the bed is at rest, so the reference is its steady state
    ref = dispersive_reference(_fig3(Pe, t_end=4.0, dt_out=1.0))
    assert SIN * first_order_outlet(Pe, K_DIGESTER * H / V) == pytest.approx(EXACT[Pe], abs=1e-10)
    # measured: |S_out - exact| = 6.5e-10 (Pe 2), 8.2e-9 (Pe 10), 2.0e-8 (Pe 50, grids up to 3200) g/l; the
    # finest upwind2 grid alone is off by about 1e-6 (N = 1600, Pe = 10)
    assert np.max(np.abs(ref.result.S_out - EXACT[Pe])) < 5e-8
    exact = first_order_profile(ref.result.z_fine, K_DIGESTER, V, V * H / Pe, H, SIN)
    # the whole profile, the bed side of Danckwerts' jump at z = 0+ included (the largest error, measured 2.5e-9,
    # 4.8e-8, 5.2e-8 g/l)
    assert np.max(np.abs(ref.result.flowing_profile[-1, 0] - exact)) < 1e-7
    assert ref.error < TARGET


def test_upwind2_is_second_order_on_the_fig3_experiment_and_the_estimate_is_below_1e6():
    ref = dispersive_reference(_fig3(10.0))  # 80 h, Sin 5 -> 6 at 5 h; about 3 s
    assert ref.grids == (400, 800, 1600)
    # measured: differences 1.92e-5 (400/800) and 4.90e-6 (800/1600) relative RMS, order 1.97
    assert ref.order == pytest.approx(2.0, abs=0.1)
    assert ref.differences[0] / ref.differences[1] == pytest.approx(4.0, rel=0.05)
    assert ref.error < TARGET and ref.error == pytest.approx(1.3e-7, rel=0.2)
    assert ref.result.label == "upwind2 Richardson N=800/1600" and ref.result.info["wall_time"] == ref.seconds
    assert ref.result.xi2.shape == (1601, 1, N_START) and ref.result.S_out[-1] == ref.result.xi2[-1, 0, -1]
    # the extrapolation is far closer to the finest grid's limit than the finest grid is
    fine = replace(_fig3(10.0), method="upwind2", N=1600)
    system = system_of(fine)
    S = simulate(system, inputs_of(fine), initial_state(fine, system), fine.t_end, fine.dt_out).S_out
    assert _rel_rms(S, ref.result.S_out) == pytest.approx(1.6e-6, rel=0.2)


def test_the_reference_agrees_with_collocation_on_elements_within_its_own_error():
    s = _fig3(10.0)
    ref = dispersive_reference(s)
    # Radau (1, 0) p = 4 on elements, an independent scheme, with tolerances far below its space error
    out = {}
    for E in (16, 64):
        c = replace(s, method="collocation", p=4, alpha=1.0, beta=0.0, elements=E)
        system = system_of(c)
        out[E] = simulate(system, inputs_of(c), initial_state(c, system), c.t_end, c.dt_out,
                          rtol=1e-11, atol=1e-14).S_out
    # E = 16 is off by its own error (measured 4.68e-7 from the reference, 4.5e-7 from E = 64) ...
    assert _rel_rms(out[16], ref.result.S_out) == pytest.approx(_rel_rms(out[16], out[64]), rel=0.1)
    # ... and E = 64 (3e-8 from E = 32, 2e-9 from E = 128) meets the reference at 1.7e-8: the reference's true
    # error is about 2e-8, its estimate (1.3e-7, the change of the extrapolation) is conservative
    assert _rel_rms(out[64], ref.result.S_out) < 5e-8 < ref.error


def test_refused_for_plug_flow_and_when_the_target_is_out_of_reach():
    with pytest.raises(InputError, match="Dax"):
        dispersive_reference(scenario_settings("fig3"))
    with pytest.raises(SimulationError, match=r"Dax = 0.001 m\^2/h \(Pe = 100\).*above 1e-12"):
        dispersive_reference(_fig3(100.0, t_end=6.0, dt_out=1.0), target=1e-12)


def test_the_key_ignores_what_the_open_loop_does_not_read():
    s = _fig3(10.0, t_end=4.0, dt_out=1.0)
    other = replace(s, method="collocation", p=7, controller="pi", Kp=0.3, N=50, init="exact")
    assert reference_key(other) == reference_key(s)
    assert dispersive_reference(other) is dispersive_reference(s)
    assert reference_key(replace(s, Dax=0.02)) != reference_key(s)


def test_the_comparison_uses_the_dispersive_reference():
    s = _fig3(10.0, t_end=20.0)
    key = reference_settings(s)
    assert key == reference_key(s)
    cmp_ = compare(replace(s, p=8, alpha=1.0, beta=1.0), "upwind2")
    assert cmp_.reference.label.startswith("upwind2 Richardson N=800/1600 (estimated error")
    assert reference_run(key).label == cmp_.reference.label
    # the collocation and upwind2 N = 200 against it (g/l): both finite, and upwind2 N = 200's outlet error is
    # its second-order error, about 4 x that of N = 400
    assert 0 < cmp_.collocation.outlet_rms_error < 1e-3 and 0 < cmp_.fd.outlet_rms_error < 1e-3
    again = compare(replace(s, N=400), "upwind2", reference=cmp_.reference)
    assert cmp_.fd.outlet_rms_error / again.fd.outlet_rms_error == pytest.approx(4.0, rel=0.1)


def test_cli_bench_measures_against_the_dispersive_reference(capsys):
    assert main(["bench", "--quick", "--repeats", "1", "--method", "upwind2", "--quiet", "--set", "Dax=0.01"]) == 0
    out = capsys.readouterr().out
    assert "upwind2 Richardson N=800/1600, Dax = 0.01 m^2/h, Pe = 10 (own error ~1.3e-07, upwind2 order 1.97)" in out
    rows = [line.split() for line in out.splitlines()[1:-1]]
    errors = [float(r[-3]) for r in rows]
    assert len(rows) == 3 and errors[0] > errors[1] > errors[2] > 0


@pytest.mark.parametrize("value, word", [("Dax=-1", "Dax"), ("controller=pi", "controller"), ("nokey=1", "nokey")])
def test_cli_bench_bad_settings_exit_2_with_one_line(value, word, capsys):
    assert main(["bench", "--quick", "--repeats", "1", "--quiet", "--set", value]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and word in err


def test_bench_note_and_title_name_the_reference():
    base = _fig3(10.0, t_end=4.0, dt_out=1.0)
    assert "upwind2 Richardson" in B.reference_note(base) and "Pe = 10" in B.reference_note(base)
    assert B.title_of(base).endswith("Pe = 10 (Dax = 0.01 m^2/h)")
    assert "characteristics" in B.reference_note(B.base_settings())
