"""The shipped scenario files are the generator's output; each does what the protocol says."""

from __future__ import annotations

import numpy as np
import pytest

from fbr_core.benchmark import protocol as P
from fbr_core.benchmark.scenarios import SCENARIOS, csv_text, generate, load, scenario, shipped_text
from fbr_core.errors import InputError


@pytest.mark.parametrize("name", [s.name for s in SCENARIOS])
def test_the_shipped_file_is_the_generators_output(name):
    assert shipped_text(name) == csv_text(generate(name))
    table = load(name)
    assert table.t[0] == 0.0 and table.t[-1] == scenario(name).hours
    assert np.all(np.diff(table.t) == 1.0)
    assert np.all(table.Sin[table.t <= P.WARMUP] == P.SIN0)  # the warm-up is at rest


def test_each_scenario_has_its_disturbance():
    w = P.WARMUP
    dry = load("dry_weather")
    assert dry.t[-1] - w == 14 * 24
    assert dry.Sin.max() / P.SIN0 == pytest.approx(1.0 + 0.15 + 0.08, abs=0.02)
    assert load("dilution").Sin.min() == pytest.approx(0.6 * P.SIN0)
    # rows 49..96 h at the bottom: with the 1-h ramps, 48 h of drop on average
    assert np.sum(load("dilution").Sin == 0.6 * P.SIN0) == 48
    over = load("overload")
    assert over.Sin.max() == pytest.approx(1.6 * P.SIN0) and np.sum(over.Sin > P.SIN0) == 12
    toxic = load("toxic_shock")
    assert np.sum(toxic.kd_factor == 2.0) == 6 and toxic.t[toxic.kd_factor == 2.0][0] == w
    faults = load("sensor_faults")
    assert faults.gain.max() == pytest.approx(1.05) and np.sum(faults.dropout) == 4
    assert faults.t[faults.dropout == 1][0] == w + 72
    sp = load("setpoint")
    assert sp.S_star.max() == pytest.approx(0.27) and sp.S_star.min() == pytest.approx(0.23)
    with pytest.raises(InputError):
        scenario("storm")
