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
