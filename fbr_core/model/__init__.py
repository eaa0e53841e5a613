"""Models: the reaction network (:mod:`~fbr_core.model.network`), rate laws (:mod:`~fbr_core.model.kinetics`),
the steady profile along the bed (:mod:`~fbr_core.model.profile`), and the presets with their registry
(:mod:`~fbr_core.model.base`, :mod:`~fbr_core.model.presets`).

Importing the package registers the built-in presets.
"""

from fbr_core.model import presets  # noqa: F401  (registers the built-in presets)
