"""Hypothesis profiles of the suite.

* ``ci`` (the default): hundreds of examples per property (``max_examples = 500``; the
  properties that run a simulation take a fraction, see ``tests/core/test_properties.py``).
* ``dev``: a quick pass while editing (``max_examples = 40``).

Pick one with ``pytest --hypothesis-profile=dev`` or ``HYPOTHESIS_PROFILE=dev``.
"""

import os

from hypothesis import HealthCheck, settings

settings.register_profile("ci", max_examples=500, deadline=None, print_blob=True,
                          suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("dev", max_examples=40, deadline=None, print_blob=True,
                          suppress_health_check=[HealthCheck.too_slow])
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


import pytest  # noqa: E402


@pytest.fixture(scope="session", autouse=True)
def compiled_kernels():
    """The compiled kernels of the built-in networks, compiled (or loaded from their cache) before any test runs.

    The compile (about 15 s a network on a fresh machine) then happens here, once, and not inside the first
    test that runs a banded plant, whose stderr and timing it would otherwise change.  (A model file's network
    is compiled where a test first runs it on a banded plant: loading one here would register its keys.)
    """
    from fbr_core.compiled.plant import warmed_module
    from fbr_core.experiment.build import network_of
    from fbr_core.experiment.settings import Settings

    for model in ("digester", "two_step"):
        warmed_module(network_of(Settings(model=model)).expressions)
