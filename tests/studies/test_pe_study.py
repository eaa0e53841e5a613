"""Claims of the Péclet study (benchmarks/pe_study.py, docs/explanation/findings.md), checked fast.

Pe = (F0/A) H / Dax with F0 = 0.002 m^3/h, A = 0.02 m^2, H = 1 m: Dax = 0.1 / Pe m^2/h.
"""

import dataclasses

import numpy as np
import pytest

from fbr_core.analysis.steady import discrete_steady_state
from fbr_core.analysis.zero_dynamics import zero_dynamics
from fbr_core.experiment.runner import run_closed_loop
from fbr_core.experiment.scenarios import scenario_settings
from fbr_core.model.dispersion import peclet
from fbr_core.model.presets import Digester
from fbr_core.spatial.collocation import collocation_scheme
from fbr_core.spatial.finite_differences import FiniteDifferences
from fbr_core.system import DiscreteSystem
from tests.helpers import transmission_zeros

F0, SIN, A, H = 0.002, 5.0, 0.02, 1.0


def _dax(pe):
    return 0.1 / pe


def _system(pe, scheme):
    return DiscreteSystem(dataclasses.replace(Digester().network(), Dax=_dax(pe)), scheme)


def test_pe_is_the_study_s():
    assert peclet(F0, A, H, _dax(10.0)) == pytest.approx(10.0)


def _both_ways(system):
    """(largest real part of the zero dynamics, of the transmission zeros) at the rest state F0, Sin = 5, 1/h."""
    x = discrete_steady_state(system, F0, [SIN])
    zd = zero_dynamics(system, F0, [SIN], x=x)
    zeros = transmission_zeros(system, x, F0, [SIN])
    assert zeros.size == zd.eigenvalues.size == system.n - 1
    return zd, float(np.max(zeros.real))


@pytest.mark.parametrize("pe,max_real,minimum_phase", [(50.0, -0.0307, True), (100.0, +0.0047, False)])
def test_the_faithful_plant_turns_non_minimum_phase_between_pe_50_and_100(pe, max_real, minimum_phase):
    # study, upwind2 N = 200: max Re -0.03070 at Pe = 50, +0.00470 at Pe = 100 (N = 400: -0.03089, +0.00451)
    zd, zeros = _both_ways(_system(pe, FiniteDifferences("upwind2", N=200)))
    assert zd.max_real == pytest.approx(max_real, abs=2e-4)
    assert zeros == pytest.approx(zd.max_real, abs=1e-6)
    assert zd.minimum_phase is minimum_phase


@pytest.mark.parametrize("pe,minimum_phase", [(50.0, True), (100.0, False), (500.0, True)])
def test_the_paper_s_nodes_lose_minimum_phase_around_pe_100(pe, minimum_phase):
    # study: (0, 4), p = 4 is 'sm' at Pe <= 50 and >= 500, 'sN' at Pe = 100 and 200
    zd, zeros = _both_ways(_system(pe, collocation_scheme(H=H, p=4, alpha=0.0, beta=4.0)))
    assert zeros == pytest.approx(zd.max_real, abs=1e-6)
    assert zd.minimum_phase is minimum_phase
    assert (zeros < 0) is minimum_phase


def _fig5_on_the_dispersive_plant(pe, **more):
    s = scenario_settings("fig5", {"plant": "upwind2", "plant_N": 400, "plant_Dax": _dax(pe), **more})
    return run_closed_loop(s, on_failure="truncate")


def test_the_paper_s_adaptive_design_fails_by_name_on_the_pe_10_faithful_plant():
    # study: the plug-flow 4-point model's law on upwind2 N = 400 with Pe = 10 stops at t = 27.92 h
    res = _fig5_on_the_dispersive_plant(10.0, t_end=40.0)
    assert "outlet gradient G" in res.info["failure"]
    t_fail = float(res.info["failure"].split("at t = ")[1].split(" h")[0])
    assert t_fail == pytest.approx(27.92, abs=0.1)


def test_the_paper_s_adaptive_design_holds_on_the_pe_20_faithful_plant():
    # study: Pe = 20 runs the 250 h, IAE after the ramp 0.00899 g h/l, max deviation 9.7e-4 g/l
    res = _fig5_on_the_dispersive_plant(20.0)
    assert not res.info["failure"] and res.t[-1] == pytest.approx(250.0)
    after = res.t >= 99.0
    assert np.max(np.abs(res.S_out[after] - res.signals["S_star"][after])) == pytest.approx(9.72e-4, rel=0.05)
