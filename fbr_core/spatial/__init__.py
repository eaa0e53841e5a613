"""Spatial schemes: the contract and the registry (:mod:`~fbr_core.spatial.base`), collocation, finite differences.

Importing the package registers the built-in schemes.
"""

from fbr_core.spatial import collocation, finite_differences  # noqa: F401  (registers the built-in schemes)
