"""Time integration: the open loop, the closed loop, and the characteristics reference.

Importing the package registers the reference solver as ``method=characteristics``.
"""

from fbr_core.solvers import characteristics  # noqa: F401  (registers the reference solver)
