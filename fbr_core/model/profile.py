"""The steady profile of the distributed model along the bed (no discretisation).

At steady state with constant flow F the PDE becomes a differential-algebraic
system in z::

    0            = K1 phi(xi1, xi2)                  (the biomass is at rest)
    (F/A) dxi2/dz = K2 phi(xi1, xi2),   xi2(0) = xi2_in

:func:`exact_steady_state` integrates it in z (the algebraic part solved at
every z for the living root by :func:`living_fixed_root`), which for the
paper's digester gives X = 15 S, S = Sin exp(-3 z).

With axial dispersion Dax > 0 (m^2/h) the flowing part is a two-point
boundary-value problem with Danckwerts conditions::

    Dax xi2'' - (F/A) xi2' + K2 phi(xi1, xi2) = 0,   0 = K1 phi(xi1, xi2)
    (F/A) (xi2(0+) - xi2_in) = Dax xi2'(0+),         xi2'(H) = 0

solved by :func:`dispersive_steady_state` (``scipy.integrate.solve_bvp``).
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_bvp, solve_ivp

from fbr_core.cancel import checkpoint
from fbr_core.errors import SteadyStateError
from fbr_core.model.network import ReactionNetwork

__all__ = ["exact_steady_state", "living_fixed_root", "dispersive_steady_state"]


def living_fixed_root(network: ReactionNetwork, xi2: np.ndarray, guess: np.ndarray | None = None) -> np.ndarray:
    """Solve ``K1 phi(xi1, xi2) = 0`` for xi1 (n1, M) at given xi2 (n2, M).

    Uses ``network.fixed_steady`` when the network provides it, otherwise
    Newton's method node by node from ``guess`` (or ``network.fixed_guess``).
    """
    xi2 = np.atleast_2d(np.asarray(xi2, float))
    if network.fixed_steady is not None:
        return np.asarray(network.fixed_steady(xi2), float).reshape(network.n1, -1)
    if guess is None:
        if network.fixed_guess is None:
            raise SteadyStateError(
                f"network {network.name!r} gives neither fixed_steady nor fixed_guess: "
                "cannot find the living root of K1 phi = 0"
            )
        guess = network.fixed_guess(xi2)
    x1 = np.array(guess, float).reshape(network.n1, -1)
    if network.fixed_guess is not None:
        # a washed-out component of the guess (zero where its substrate was absent, e.g. upstream at the
        # inlet) would keep Newton on the washed-out branch: restart it from the network's own guess
        fresh = np.asarray(network.fixed_guess(xi2), float).reshape(network.n1, -1)
        x1 = np.where(x1 > 1e-9 * np.abs(fresh), x1, fresh)
    # Deflated Newton (Farrell, Birkisson & Funke 2015): the washed-out root xi1 = 0 also solves
    # K1 phi = 0 when growth is autocatalytic; G = g (1/|xi1|^2 + 1) removes it from the iteration.
    for _ in range(200):
        r = network.rates(x1, xi2)
        g = network.K1 @ r  # (n1, M)
        J1, _ = network.jacobian_of_rates(x1, xi2)
        Jg = np.einsum("ar,rbj->jab", network.K1, J1)  # (M, n1, n1)
        nrm2 = np.maximum(np.sum(x1 * x1, axis=0), 1e-300)  # (M,)
        mfac = 1.0 / nrm2 + 1.0
        grad_m = -2.0 * x1 / nrm2**2  # (n1, M)
        JG = mfac[:, None, None] * Jg + np.einsum("aj,bj->jab", g, grad_m)
        try:
            step = np.linalg.solve(JG, (mfac * g).T[..., None])[..., 0].T
        except np.linalg.LinAlgError as exc:
            raise SteadyStateError(f"singular biomass balance while solving K1 phi = 0: {exc}") from exc
        x_new = x1 - step
        x1 = np.where(x_new > 0, x_new, 0.5 * x1)
        if np.all(np.abs(step) <= 1e-13 * (1.0 + np.abs(x1))):
            break
    else:
        raise SteadyStateError("Newton's method for K1 phi(xi1, xi2) = 0 did not converge in 200 iterations")
    return x1


def exact_steady_state(network: ReactionNetwork, F: float, xi2_in, z, rtol: float = 1e-11, atol: float = 1e-13):
    """Steady profile of the distributed model at positions ``z``.

    Parameters
    ----------
    network : ReactionNetwork
    F : float
        Constant flow rate, m^3/h (> 0).
    xi2_in : array_like, shape (n2,)
        Inlet concentrations, g/l.
    z : array_like, shape (nz,)
        Positions in [0, H], m.
    rtol, atol : float
        Tolerances of the z-integration (DOP853).

    Returns
    -------
    xi1, xi2 : ndarray, shapes (n1, nz) and (n2, nz)
        g/l.
    """
    z = np.atleast_1d(np.asarray(z, float))
    xin = np.asarray(xi2_in, float).reshape(-1)
    if F <= 0:
        raise ValueError(f"F must be > 0 m^3/h for a steady profile, got {F!r}")
    v = F / network.A
    cache = {"x1": None}

    def fixed(xi2col):
        x1 = living_fixed_root(network, xi2col[:, None], cache["x1"])
        cache["x1"] = x1
        return x1

    def rhs(_z, y):
        y = np.maximum(y, 0.0)
        x1 = fixed(y)
        return (network.K2 @ network.rates(x1, y[:, None]))[:, 0] / v

    order = np.argsort(z)
    zs = z[order]
    if zs[0] < 0 or zs[-1] > network.H * (1 + 1e-12):
        raise ValueError(f"z must lie in [0, H = {network.H:g}] m")
    if zs[-1] > 0:
        sol = solve_ivp(rhs, (0.0, zs[-1]), xin, method="DOP853", t_eval=zs, rtol=rtol, atol=atol)
        if not sol.success:
            raise SteadyStateError(f"integration of the steady profile failed: {sol.message}")
        xi2 = np.empty((network.n2, z.size))
        xi2[:, order] = sol.y
    else:
        xi2 = np.repeat(xin[:, None], z.size, axis=1)
    cache["x1"] = None
    xi1 = np.column_stack([fixed(xi2[:, k]) [:, 0] for k in range(z.size)])
    return xi1, xi2


def _bvp_mesh(H: float, v: float, Dax: float) -> np.ndarray:
    """Initial mesh on [0, H] (m): uniform, plus points graded into the outlet layer of width Dax/v."""
    layer = Dax / v * np.geomspace(0.01, 30.0, 60)
    z = np.unique(np.concatenate([np.linspace(0.0, H, 201), H - layer[layer < H]]))
    apart = np.diff(z) > 1e-9 * H  # near-duplicates would give solve_bvp zero-length intervals
    return np.concatenate([z[:-1][apart], [H]])


def dispersive_steady_state(network: ReactionNetwork, F: float, xi2_in, z, tol: float = 1e-8):
    """Steady profile of the dispersive bed (Danckwerts conditions) at positions ``z``, any network.

    The unknowns are ``(xi2, xi2')`` on [0, H]; at every point the biomass is
    the living root of ``K1 phi = 0`` (:func:`living_fixed_root`), so the
    flowing components obey ``xi2'' = ((F/A) xi2' - K2 phi) / Dax``.  The first
    guess is the plug-flow profile (:func:`exact_steady_state`) with its slope
    bent to zero in the outlet layer of width Dax/(F/A).  For the digester
    (first order at its living root) the result matches the closed form
    (:mod:`fbr_core.model.dispersion`) to about 1e-11 g/l from Pe = 0.01 to
    1e5; above about 1e6 the outlet layer is too thin for the mesh and the
    solver gives up (the bed is then plug flow to within 1/Pe).

    Parameters
    ----------
    network : ReactionNetwork
        With ``network.Dax > 0`` (m^2/h).
    F : float
        Constant flow rate, m^3/h (> 0).
    xi2_in : array_like, shape (n2,)
        Inlet (feed) concentrations, g/l.
    z : array_like, shape (nz,)
        Positions in [0, H], m (z = 0 gives ``xi2(0+)``, not the feed).
    tol : float
        Relative residual tolerance of ``solve_bvp`` (and of its boundary
        conditions); the profile's own error is far smaller (see above).

    Returns
    -------
    xi1, xi2 : ndarray, shapes (n1, nz) and (n2, nz)
        g/l.
    """
    Dax, H, n2 = float(network.Dax), network.H, network.n2
    if not Dax > 0:
        raise ValueError(f"Dax must be > 0 m^2/h for the dispersive profile, got {Dax!r}")
    if F <= 0:
        raise ValueError(f"F must be > 0 m^3/h for a steady profile, got {F!r}")
    z = np.atleast_1d(np.asarray(z, float))
    if z.min() < 0 or z.max() > H * (1 + 1e-12):
        raise ValueError(f"z must lie in [0, H = {H:g}] m")
    xin, v = np.asarray(xi2_in, float).reshape(-1), F / network.A

    def rhs(_z, y):
        checkpoint()
        xi2 = np.maximum(y[:n2], 0.0)
        react = network.K2 @ network.rates(living_fixed_root(network, xi2), xi2)
        return np.vstack([y[n2:], (v * y[n2:] - react) / Dax])

    def bc(ya, yb):
        return np.concatenate([v * (ya[:n2] - xin) - Dax * ya[n2:], yb[n2:]])

    mesh = _bvp_mesh(H, v, Dax)
    _, guess = exact_steady_state(network, F, xin, mesh, rtol=1e-8, atol=1e-11)
    slope = np.gradient(guess, mesh, axis=1) * -np.expm1((mesh - H) * v / Dax)
    y0 = np.vstack([guess, slope])
    sol = solve_bvp(rhs, bc, mesh, y0, tol=tol, bc_tol=tol, max_nodes=20_000)
    if not sol.success:
        raise SteadyStateError(f"the dispersive steady profile (Dax = {Dax:g} m^2/h, Pe = {v * H / Dax:.3g}) was not "
                               f"found: {sol.message} (for Pe above about 1e5 use init=discrete, or Dax = 0)")
    xi2 = sol.sol(z)[:n2]
    return living_fixed_root(network, np.maximum(xi2, 0.0)), xi2
