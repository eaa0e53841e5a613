"""The scalar fast path of piecewise-linear inputs agrees with the array path everywhere."""

import numpy as np
import pytest

from fbr_core.inputs import PiecewiseLinear, Ramp, Step


@pytest.mark.parametrize("u", [Step(5.0, 6.0, 5.0), Ramp(5.0, 6.0, 99.0, 100.0),
                               PiecewiseLinear((1.0, 2.0, 2.0, 4.0), (0.0, 1.0, 3.0, 2.0)),
                               PiecewiseLinear((3.0,), (7.0,))])
def test_scalar_call_matches_array_call(u):
    rng = np.random.default_rng(1)
    ts = np.concatenate([rng.uniform(-5.0, 120.0, 500), np.asarray(u.times), np.nextafter(np.asarray(u.times), -1e9)])
    scalar = np.array([u(float(t)) for t in ts])
    np.testing.assert_array_equal(scalar, u(ts))


def test_step_takes_the_new_value_at_the_jump():
    u = Step(5.0, 6.0, 5.0)
    assert u(4.999999) == 5.0 and u(5.0) == 6.0
    assert Ramp(5.0, 6.0, 99.0, 100.0)(99.5) == pytest.approx(5.5, abs=1e-12)
