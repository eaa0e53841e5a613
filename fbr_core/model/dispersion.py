"""Axial dispersion in the bed: the Péclet number and the closed forms of a first-order reaction.

With dispersion Dax (m^2/h) every flowing component obeys::

    d xi2/dt = Dax d^2 xi2/dz^2 - (F/A) d xi2/dz + K2 phi(xi1, xi2)
    (F/A) (xi2(0+) - xi2_in) = Dax d xi2/dz (0+),    d xi2/dz (H) = 0

(Danckwerts).  For a first-order consumption ``K2 phi = -k xi2``, which is
the paper's digester at its living steady state (``mu = kd`` wherever X > 0,
so ``-k1 mu X = -k1 kd r S`` with ``r = X/S = (mumax - kd)/(kd Kc)``,
``k = 0.3 1/h`` for the paper's values), the steady profile is known in
closed form (Danckwerts 1953; Wehner & Wilhelm 1956): the yardstick of the
boundary-value solver :func:`~fbr_core.model.profile.dispersive_steady_state`.
"""

from __future__ import annotations

import numpy as np

__all__ = ["peclet", "first_order_outlet", "first_order_profile"]


def peclet(F: float, A: float, H: float, Dax: float) -> float:
    """Péclet number of the bed, ``Pe = (F/A) H / Dax`` (dimensionless).

    Parameters
    ----------
    F : float
        Flow rate, m^3/h.
    A : float
        Cross-section, m^2.
    H : float
        Bed height, m.
    Dax : float
        Axial dispersion coefficient, m^2/h; 0 gives ``inf`` (plug flow).

    Returns
    -------
    float
        ``inf`` is the paper's plug flow, ``Pe -> 0`` a stirred tank.
    """
    if Dax < 0:
        raise ValueError(f"Dax must be >= 0 m^2/h, got {Dax!r}")
    return float("inf") if Dax == 0 else (F / A) * H / Dax


def first_order_outlet(Pe: float, Da: float) -> float:
    """Outlet over inlet, ``xi2(H) / xi2_in``, of a first-order reaction with Danckwerts conditions.

    Wehner & Wilhelm (1956): with ``a = sqrt(1 + 4 Da / Pe)``,
    ``4 a e^{Pe/2} / ((1 + a)^2 e^{a Pe/2} - (1 - a)^2 e^{-a Pe/2})``,
    evaluated here divided through by ``e^{a Pe/2}`` (no overflow at large Pe).

    Parameters
    ----------
    Pe : float
        Péclet number ``(F/A) H / Dax`` (> 0).
    Da : float
        Damköhler number ``k H / (F/A)`` (k the rate constant, 1/h).
    """
    a = np.sqrt(1.0 + 4.0 * Da / Pe)
    return float(4.0 * a * np.exp(0.5 * Pe * (1.0 - a)) / ((1.0 + a) ** 2 - (1.0 - a) ** 2 * np.exp(-a * Pe)))


def first_order_profile(z, k: float, v: float, Dax: float, H: float, u_in: float) -> np.ndarray:
    """Steady profile of ``Dax u'' - v u' - k u = 0`` with Danckwerts conditions, at positions z (m).

    ``u = c1 e^{m1 (z - H)} + c2 e^{m2 z}`` with ``m1,2 = (v +- sqrt(v^2 + 4 k Dax)) / (2 Dax)``
    (both exponentials are at most 1 on [0, H]); c1, c2 from the two conditions.

    Parameters
    ----------
    z : array_like
        Positions, m.
    k : float
        Rate constant, 1/h.
    v : float
        Velocity F/A, m/h.
    Dax : float
        Dispersion coefficient, m^2/h (> 0).
    H : float
        Bed height, m.
    u_in : float
        Inlet concentration, g/l.

    Returns
    -------
    ndarray
        u(z), g/l.
    """
    root = np.sqrt(v * v + 4.0 * k * Dax)
    m1, m2 = (v + root) / (2.0 * Dax), (v - root) / (2.0 * Dax)
    e1, e2 = np.exp(-m1 * H), np.exp(m2 * H)
    # rows: u'(H) = 0 and v u(0) - Dax u'(0) = v u_in
    M = np.array([[m1, m2 * e2], [(v - Dax * m1) * e1, v - Dax * m2]])
    c1, c2 = np.linalg.solve(M, [0.0, v * u_in])
    z = np.asarray(z, float)
    return c1 * np.exp(m1 * (z - H)) + c2 * np.exp(m2 * z)
