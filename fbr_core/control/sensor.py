"""The controller's view of the plant: its measurements on the plant's profile.

:class:`Sensor` reads the plant's substrate profile at the controller's own
node positions (and at the inlet) through the plant scheme's interpolant:
the controller of a 4-point collocation model measures S at its 4 interior
nodes and at the outlet whatever the plant's discretisation is.  The sensor
is linear in the plant state and the inlet, ``m = P @ [S_in, S(plant nodes)]``;
:meth:`Sensor.profile_matrix` gives P and :meth:`Sensor.state_matrix`
d m / d x_plant, for the linearised loop and the fused right-hand side.
On a dispersive plant whose scheme gives the value inside the bed at z = 0+
(the dispersive inlet of the contract in :mod:`fbr_core.spatial.base`: collocation) the interpolant reads
that value, F-independent, at the inlet node instead of the feed (Danckwerts'
jump); ``m[0]`` stays the feed.

How the controller runs (sampling, noise, delay, flow bounds) is
:class:`~fbr_core.control.digital.Digital`.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from fbr_core.system import DiscreteSystem

__all__ = ["Sensor"]


class Sensor:
    """Substrate measurements at the controller's nodes on the plant's profile.

    Parameters
    ----------
    plant : DiscreteSystem
        The simulated plant.
    z : array_like, shape (M,)
        The controller's state-node positions (m), the last at the outlet z = H.
    component : int
        Which flowing component is measured (0: the substrate).

    Attributes
    ----------
    plant : DiscreteSystem
    z : ndarray (M,)
        The controller's node positions, m.
    component : int
    n : int
        Size of the measurement vector ``m = [S_in, S(z_1), ..., S(z_M)]``, g/l.
    identity : bool
        True when the controller's nodes are the plant's (then ``m`` is the
        inlet and the plant's own nodal values: no interpolation).
    state_slice : slice
        The entries of the plant state holding the measured component's
        nodal values (g/l).
    L : ndarray (n, 1 + plant.M)
        The interpolation matrix (entries below 1e-14 set to 0), used when
        ``identity`` is False; prefer :meth:`profile_matrix`.
    """

    def __init__(self, plant: DiscreteSystem, z, component: int = 0):
        self.plant = plant
        z = np.asarray(z, float)
        H = plant.network.H
        if abs(z[-1] - H) > 1e-12 * H:
            raise ValueError(f"the controller's last node must be the outlet z = {H:g} m, got {z[-1]:g} m")
        self.z = z
        self.component = int(component)
        Mp = plant.M
        start = plant.network.n1 * Mp + self.component * Mp
        self.state_slice = slice(start, start + Mp)
        pts = np.concatenate([[0.0], z])
        same = pts.size == plant.scheme.nodes.size and np.allclose(pts, plant.scheme.nodes, rtol=0, atol=1e-12 * H)
        self.identity = bool(same)
        L = plant.scheme.interpolation_matrix(pts)
        L = L.toarray() if sp.issparse(L) else np.asarray(L, float)
        w = plant.inlet_side_weights
        if w is not None:  # the plant's interpolant reads the value inside the bed at 0+; m[0] stays the feed
            L[1:, 1:] += np.outer(L[1:, 0], w)
            L[1:, 0] = 0.0
        L[np.abs(L) < 1e-14] = 0.0
        self.L = L
        self.n = pts.size

    def measure(self, x_plant: np.ndarray, s_in):
        """m (g/l) for plant state(s) ``x_plant`` (n,) or (n, nt) and inlet ``s_in`` (scalar or (nt,), g/l)."""
        S = x_plant[self.state_slice]
        full = np.concatenate([np.atleast_1d(np.asarray(s_in, float))[None, ...].reshape((1,) + S.shape[1:]), S])
        if self.identity:
            return full
        return self.L @ full

    def profile_matrix(self) -> np.ndarray:
        """P, shape (n, 1 + plant.M): ``m = P @ [S_in, S at the plant's nodes]`` (a new array)."""
        return np.eye(self.n) if self.identity else self.L.copy()

    def state_matrix(self) -> np.ndarray:
        """d m / d x_plant, shape (n, plant.n), dimensionless (a new array).

        Nonzero only in the columns of :attr:`state_slice`; the inlet's
        column of :meth:`profile_matrix` is d m / d S_in.
        """
        mx = np.zeros((self.n, self.plant.n))
        mx[:, self.state_slice] = self.profile_matrix()[:, 1:]
        return mx

    def state_columns(self) -> np.ndarray:
        """Indices in the plant state of the substrate nodes the measurement depends on."""
        used = np.nonzero(np.any(self.L[:, 1:] != 0, axis=0))[0]
        return used + self.state_slice.start
