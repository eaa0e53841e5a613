"""The controller's view of the plant, and its digital implementation.

:class:`Sensor` reads the plant's substrate profile at the controller's own
node positions (and at the inlet) through the plant scheme's interpolant:
the controller of a 4-point collocation model measures S at its 4 interior
nodes and at the outlet whatever the plant's discretisation is.

:class:`Digital` describes how the controller runs: continuously (Ts = 0) or
sampled every Ts hours with a zero-order hold on F, measurement noise
(Gaussian, standard deviation ``noise`` g/l, seeded and reproducible), an
analyser delay (each sample shows the plant ``delay`` hours earlier), and the
actuator bounds Fmin <= F <= Fmax that are never violated.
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

    The measurement vector is ``m = [S_in, S(z_1), ..., S(z_M)]``, g/l.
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
        self._slice = slice(start, start + Mp)
        pts = np.concatenate([[0.0], z])
        same = pts.size == plant.scheme.nodes.size and np.allclose(pts, plant.scheme.nodes, rtol=0, atol=1e-12 * H)
        self.identity = bool(same)
        L = plant.scheme.interpolation_matrix(pts)
        L = L.toarray() if sp.issparse(L) else np.asarray(L, float)
        L[np.abs(L) < 1e-14] = 0.0
        self.L = L
        self.n = pts.size

    def measure(self, x_plant: np.ndarray, s_in):
        """m for plant state(s) ``x_plant`` (n,) or (n, nt) and inlet ``s_in`` (scalar or (nt,))."""
        S = x_plant[self._slice]
        full = np.concatenate([np.atleast_1d(np.asarray(s_in, float))[None, ...].reshape((1,) + S.shape[1:]), S])
        if self.identity:
            return full
        return self.L @ full

    def state_columns(self) -> np.ndarray:
        """Indices in the plant state of the substrate nodes the measurement depends on."""
        used = np.nonzero(np.any(self.L[:, 1:] != 0, axis=0))[0]
        return used + self._slice.start
