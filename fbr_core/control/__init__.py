"""Controllers: the contract and the registry (:mod:`~fbr_core.control.base`), the PI, the adaptive law,
the discrete GMV law (:mod:`~fbr_core.control.gmv`), the linear MPC (:mod:`~fbr_core.control.mpc`), the sensor,
and the digital implementation (sampling, noise, delay, flow bounds).

Importing the package registers the built-in controllers.
"""

from fbr_core.control import adaptive, gmv, mpc, pi  # noqa: F401  (registers the built-in controllers)
