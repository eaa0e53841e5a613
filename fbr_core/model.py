"""The fixed-bed reaction network and the distributed model (paper §2, eqs 1-3).

::

    d xi1/dt = K1 phi(xi1, xi2)
    d xi2/dt = -(F/A) d xi2/dz + K2 phi(xi1, xi2),   0 < z <= H
    xi2(t, 0) = xi2_in(t)

xi1 (n1 fixed components) stays in the bed, xi2 (n2 flowing components)
moves with the superficial velocity F/A.  A network knows nothing of grids:
discretisations (:mod:`fbr_core.discretise`) turn it into ODEs.

The kinetics contract: ``rates(xi1, xi2)`` takes arrays of shape (n1, M)
and (n2, M) (M points along the bed) and returns the m rates, shape (m, M),
in g/l/h.  An optional ``rates_jacobian(xi1, xi2)`` returns
``(dphi/dxi1, dphi/dxi2)`` of shapes (m, n1, M) and (m, n2, M); without it a
central-difference Jacobian is used.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from . import kinetics

__all__ = ["ReactionNetwork", "Digester", "TwoStepDigester", "PRESETS"]


@dataclass(frozen=True, eq=False)
class ReactionNetwork:
    """A fixed-bed reaction network.

    Parameters
    ----------
    fixed : tuple of str
        Names of the n1 fixed components (e.g. biomass), concentrations in g/l.
    flowing : tuple of str
        Names of the n2 flowing components (substrates, products), g/l.
    K1 : array_like, shape (n1, m)
        Yield matrix of the fixed components (dimensionless).
    K2 : array_like, shape (n2, m)
        Yield matrix of the flowing components (dimensionless).
    rates : callable
        ``rates(xi1, xi2) -> phi`` (see the module docstring), g/l/h.
    A : float
        Cross-section, m^2.
    H : float
        Bed height, m.
    rates_jacobian : callable, optional
        Analytical partial derivatives of ``rates``.
    fixed_steady : callable, optional
        ``fixed_steady(xi2) -> xi1`` solving ``K1 phi(xi1, xi2) = 0`` for the
        non-trivial (living) root; without it a Newton iteration from
        ``fixed_guess`` is used.
    fixed_guess : callable, optional
        ``fixed_guess(xi2) -> xi1`` initial guess for that Newton iteration.
    sources : callable, optional
        ``sources(xi1, xi2) -> (K1 phi, K2 phi)``, shapes (n1, M) and (n2, M),
        g/l/h: the same numbers as :meth:`source_terms` computes from ``rates``,
        fused into fewer array operations for speed (the right-hand side is
        the inner loop of every simulation).
    float_sources : callable, optional
        ``float_sources(x1, x2) -> (s1, s2)``: the same numbers as
        :meth:`source_terms` for plain lists of floats, ``x1`` (n1 M values)
        and ``x2`` (n2 M values) laid out component-major like the state
        vector, returning two lists in that layout, g/l/h.  Used by the
        fused right-hand side of the continuous closed loop
        (:mod:`fbr_core.fused`), where a handful of nodes makes plain-float
        arithmetic cheaper than NumPy calls.
    name : str
        Short label.
    """

    fixed: tuple
    flowing: tuple
    K1: np.ndarray
    K2: np.ndarray
    rates: Callable
    A: float = 0.02
    H: float = 1.0
    rates_jacobian: Callable | None = None
    fixed_steady: Callable | None = None
    fixed_guess: Callable | None = None
    sources: Callable | None = None
    float_sources: Callable | None = None
    name: str = "network"

    def __post_init__(self):
        K1 = np.atleast_2d(np.asarray(self.K1, dtype=float))
        K2 = np.atleast_2d(np.asarray(self.K2, dtype=float))
        object.__setattr__(self, "K1", K1)
        object.__setattr__(self, "K2", K2)
        object.__setattr__(self, "fixed", tuple(self.fixed))
        object.__setattr__(self, "flowing", tuple(self.flowing))
        if K1.shape[0] != len(self.fixed):
            raise ValueError(f"K1 has {K1.shape[0]} rows but there are {len(self.fixed)} fixed components")
        if K2.shape[0] != len(self.flowing):
            raise ValueError(f"K2 has {K2.shape[0]} rows but there are {len(self.flowing)} flowing components")
        if K1.shape[1] != K2.shape[1]:
            raise ValueError(f"K1 has {K1.shape[1]} reactions (columns) but K2 has {K2.shape[1]}")
        if len(self.flowing) < 1:
            raise ValueError("a fixed-bed network needs at least one flowing component")
        for key in ("A", "H"):
            v = getattr(self, key)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{key} must be a finite number > 0, got {v!r}")

    @property
    def n1(self) -> int:
        return len(self.fixed)

    @property
    def n2(self) -> int:
        return len(self.flowing)

    @property
    def m(self) -> int:
        return self.K1.shape[1]

    def source_terms(self, xi1: np.ndarray, xi2: np.ndarray):
        """``(K1 phi, K2 phi)``, shapes (n1, M) and (n2, M), g/l/h."""
        if self.sources is not None:
            return self.sources(xi1, xi2)
        r = self.rates(xi1, xi2)
        return self.K1 @ r, self.K2 @ r

    def jacobian_of_rates(self, xi1: np.ndarray, xi2: np.ndarray):
        """``(dphi/dxi1 (m, n1, M), dphi/dxi2 (m, n2, M))``, analytical or by central differences."""
        if self.rates_jacobian is not None:
            return self.rates_jacobian(xi1, xi2)
        return _fd_rates_jacobian(self.rates, xi1, xi2)


def _fd_rates_jacobian(rates, xi1, xi2):
    xi1 = np.asarray(xi1, dtype=float)
    xi2 = np.asarray(xi2, dtype=float)
    cols = []
    for arr, other, first in ((xi1, xi2, True), (xi2, xi1, False)):
        J = []
        for k in range(arr.shape[0]):
            h = 1e-7 * np.maximum(1.0, np.abs(arr[k]))
            up = arr.copy()
            dn = arr.copy()
            up[k] += h
            dn[k] = np.maximum(dn[k] - h, 0.0)
            step = up[k] - dn[k]
            if first:
                d = (rates(up, other) - rates(dn, other)) / step
            else:
                d = (rates(other, up) - rates(other, dn)) / step
            J.append(d)
        cols.append(np.stack(J, axis=1) if J else np.zeros((0,)))
    return cols[0], cols[1]


@dataclass(frozen=True)
class Digester:
    """The paper's anaerobic digester: growth S -> X (Contois) and death X -> Xd.

    Dochain, Babary & Tali-Maamar (1992), §2 and §5.  xi1 = X (g VSS/l),
    xi2 = S (g COD/l), phi = [mu X, kd X], K1 = [1, -1], K2 = [-k1, 0].
    The dead biomass Xd leaves the bed and influences nothing, so it is not
    carried as a state (the paper carries it in its p = 2 example only).

    Parameters
    ----------
    A : float
        Cross-section, m^2 (paper: 0.02).
    H : float
        Bed height, m (paper: 1).
    k1 : float
        Yield coefficient, g COD consumed per g VSS grown (paper: 0.4).
    kd : float
        Death rate, 1/h (paper: 0.05).
    mumax : float
        Maximal specific growth rate, 1/h (paper: 0.35).
    Kc : float
        Contois constant, g COD/g VSS (paper: 0.4).
    """

    A: float = 0.02
    H: float = 1.0
    k1: float = 0.4
    kd: float = 0.05
    mumax: float = 0.35
    Kc: float = 0.4

    def network(self) -> ReactionNetwork:
        """The :class:`ReactionNetwork` with analytical kinetics and Jacobian."""
        mumax, Kc, kd, k1 = self.mumax, self.Kc, self.kd, self.k1

        def rates(xi1, xi2):
            X, S = xi1[0], xi2[0]
            out = np.empty((2,) + np.shape(X))
            np.multiply(kinetics.contois(S, X, mumax, Kc), X, out=out[0])
            np.multiply(kd, X, out=out[1])
            return out

        def rates_jacobian(xi1, xi2):
            X, S = xi1[0], xi2[0]
            mu = kinetics.contois(S, X, mumax, Kc)
            dS, dX = kinetics.contois_partials(S, X, mumax, Kc)
            J1 = np.stack([mu + dX * X, np.full_like(X, kd)])[:, None, :]
            J2 = np.stack([dS * X, np.zeros_like(X)])[:, None, :]
            return J1, J2

        def sources(xi1, xi2):
            X = xi1[0]
            muX = kinetics.contois(xi2[0], X, mumax, Kc) * X
            return (muX - kd * X)[None], (-k1 * muX)[None]

        mk1, inf = -k1, float("inf")

        def float_sources(x1, x2):
            # kinetics.contois node by node (negative concentrations clipped to zero), times the raw X
            s1, s2 = [], []
            for X, S in zip(x1, x2):
                Sp = 0.0 if S < 0.0 else S
                Xp = 0.0 if X < 0.0 else X
                den = Kc * Xp + Sp
                muX = mumax * Sp / (den if den > 0.0 else inf) * X
                s1.append(muX - kd * X)
                s2.append(mk1 * muX)
            return s1, s2

        ratio = self.biomass_to_substrate

        return ReactionNetwork(
            fixed=("X",),
            flowing=("S",),
            K1=[[1.0, -1.0]],
            K2=[[-k1, 0.0]],
            rates=rates,
            rates_jacobian=rates_jacobian,
            sources=sources,
            float_sources=float_sources,
            fixed_steady=lambda xi2: ratio * np.maximum(xi2[:1], 0.0),
            A=self.A,
            H=self.H,
            name="digester",
        )

    @property
    def biomass_to_substrate(self) -> float:
        """Steady-state X/S = (mumax - kd) / (kd Kc) (15 for the paper's values)."""
        return (self.mumax - self.kd) / (self.kd * self.Kc)

    def exact_steady_state(self, z, F: float, Sin: float):
        """Closed-form steady profile: ``S = Sin exp(-k1 kd r z A / F)``, ``X = r S``.

        Parameters
        ----------
        z : array_like
            Positions, m.
        F : float
            Flow rate, m^3/h.
        Sin : float
            Inlet substrate, g COD/l.

        Returns
        -------
        X, S : ndarray
            g VSS/l and g COD/l at z (for the paper: X = 15 S, S = Sin exp(-3 z)).
        """
        r = self.biomass_to_substrate
        v = F / self.A
        S = Sin * np.exp(-self.k1 * self.kd * r * np.asarray(z, dtype=float) / v)
        return r * S, S


@dataclass(frozen=True)
class TwoStepDigester:
    """Two-step digestion (acidogenesis then methanogenesis) in a fixed bed.

    A second, different network proving the general form: two fixed
    biomasses X1, X2; two flowing substrates S1 (organic matter) and S2
    (volatile fatty acids, produced by step 1 and consumed by step 2); four
    reactions ``phi = [mu1 X1, mu2 X2, kd1 X1, kd2 X2]``::

        K1 = [[1, 0, -1, 0],          K2 = [[-k1,   0, 0, 0],
              [0, 1, 0, -1]]                [ k2, -k3, 0, 0]]

    mu1 is Contois in (S1, X1); mu2 is Contois with Haldane inhibition in
    (S2, X2).  The structure follows the AM2 model (Bernard et al., 2001,
    Biotechnol. Bioeng. 75:424) with ratio-dependent kinetics so that a
    fixed bed has a smooth steady profile; the values are illustrative, all
    concentrations in g COD/l.
    """

    A: float = 0.02
    H: float = 1.0
    k1: float = 0.4
    k2: float = 0.3
    k3: float = 0.5
    mu1max: float = 0.35
    Kc1: float = 0.4
    kd1: float = 0.05
    mu2max: float = 0.25
    Kc2: float = 0.3
    Ki2: float = 4.0
    kd2: float = 0.03

    def network(self) -> ReactionNetwork:
        """The :class:`ReactionNetwork`; Jacobian by central differences, living roots by Newton."""
        p = self

        def rates(xi1, xi2):
            X1, X2 = xi1[0], xi1[1]
            S1, S2 = xi2[0], xi2[1]
            mu1 = kinetics.contois(S1, X1, p.mu1max, p.Kc1)
            mu2 = kinetics.haldane_contois(S2, X2, p.mu2max, p.Kc2, p.Ki2)
            return np.stack([mu1 * X1, mu2 * X2, p.kd1 * X1, p.kd2 * X2])

        def fixed_guess(xi2):
            S = np.maximum(xi2, 1e-3)
            return np.stack([(p.mu1max / p.kd1 - 1) * S[0] / p.Kc1, (p.mu2max / p.kd2 - 1) * S[1] / p.Kc2])

        return ReactionNetwork(
            fixed=("X1", "X2"),
            flowing=("S1", "S2"),
            K1=[[1.0, 0.0, -1.0, 0.0], [0.0, 1.0, 0.0, -1.0]],
            K2=[[-p.k1, 0.0, 0.0, 0.0], [p.k2, -p.k3, 0.0, 0.0]],
            rates=rates,
            fixed_guess=fixed_guess,
            A=p.A,
            H=p.H,
            name="two-step",
        )


PRESETS = {
    "digester": Digester,
    "two-step": TwoStepDigester,
}
