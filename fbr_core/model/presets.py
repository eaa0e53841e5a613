"""The model presets: the paper's digester and a two-step network, registered as ``model=digester|two_step``.

Each preset is a frozen dataclass of its parameters (units in its
docstring) that builds its :class:`~fbr_core.model.network.ReactionNetwork`
and follows the preset contract of :mod:`fbr_core.model.base` (steady
profile, inlet, the death rate and the truth signals the adaptive law is
compared with).  :data:`~fbr_core.model.base.MODELS` lists them with their
settings fields.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from dataclasses import dataclass

import numpy as np

from fbr_core.errors import InputError
from fbr_core.fields import number
from fbr_core.inputs import Constant
from fbr_core.model import kinetics
from fbr_core.model.base import MODELS, ModelSpec
from fbr_core.model.network import RateExpressions, ReactionNetwork
from fbr_core.model.profile import exact_steady_state

__all__ = ["Digester", "TwoStepDigester", "PRESETS"]


def _contois_truth(X_out, S_out, k1: float, mumax: float, Kc: float) -> dict:
    """``Z = S + k1 X`` and ``rho = mu / S`` (Contois, l/(g h)) at the outlet, NaN where S = 0."""
    X_out, S_out = np.asarray(X_out, float), np.asarray(S_out, float)
    with np.errstate(invalid="ignore", divide="ignore"):
        rho = np.where(S_out > 0, kinetics.contois(S_out, X_out, mumax, Kc) / np.where(S_out > 0, S_out, 1.0),
                       np.nan)
    return {"Z_true": S_out + k1 * X_out, "rho_true": rho}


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
            expressions=_rate_expressions(self, ("X", "S"), ("mumax * S / (Kc * X + S) * X", "kd * X")),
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

    def steady_profile(self, z, F: float, xi2_in):
        """:meth:`exact_steady_state` as ``(xi1, xi2)`` of shapes (1, nz), g/l (the preset contract)."""
        X, S = self.exact_steady_state(z, F, float(np.ravel(xi2_in)[0]))
        return X[None, :], S[None, :]

    def inlet(self, sin) -> tuple:
        """The inlet of the one flowing component S: ``sin`` itself."""
        return (sin,)

    @property
    def outlet_death_rate(self) -> float:
        """kd, 1/h."""
        return self.kd

    def outlet_truth(self, X_out, S_out) -> dict:
        """``Z_true = S_out + k1 X_out`` and ``rho_true = mu_out / S_out`` (l/(g h)) of the plant."""
        return _contois_truth(X_out, S_out, self.k1, self.mumax, self.Kc)


def _rate_expressions(preset, names: tuple, rates: tuple) -> RateExpressions:
    """The preset's rates as expressions, its parameters in the order of its fields (the order of its model file,
    so that the preset and the file share one compiled kernel)."""
    keys = tuple(f.name for f in dataclasses.fields(preset) if f.name not in ("A", "H"))
    return RateExpressions(names, keys, tuple(float(getattr(preset, k)) for k in keys), rates)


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
            expressions=_rate_expressions(
                p, ("X1", "X2", "S1", "S2"),
                ("mu1max * S1 / (Kc1 * X1 + S1) * X1", "mu2max * S2 / (Kc2 * X2 + S2 + S2 * S2 / Ki2) * X2",
                 "kd1 * X1", "kd2 * X2")),
        )

    #: inlet of the volatile fatty acids S2, g COD/l (constant)
    S2in: float = 0.0

    def steady_profile(self, z, F: float, xi2_in):
        """The steady profile by integration in z (:func:`~fbr_core.model.profile.exact_steady_state`)."""
        return exact_steady_state(self.network(), F, xi2_in, z)

    def inlet(self, sin) -> tuple:
        """S1 from ``sin``, S2 constant at ``S2in``."""
        return (sin, Constant(self.S2in))

    @property
    def outlet_death_rate(self) -> float:
        """kd1 (the acidogens grow on S1, the controlled substrate), 1/h."""
        return self.kd1

    def outlet_truth(self, X_out, S_out) -> dict:
        """``Z_true = S1_out + k1 X1_out`` and ``rho_true = mu1_out / S1_out`` (l/(g h))."""
        return _contois_truth(X_out, S_out, self.k1, self.mu1max, self.Kc1)


PRESETS = {
    "digester": Digester,
    "two_step": TwoStepDigester,
}

_G = "Model"
_K1 = number("k1", 0.4, "g COD/g VSS", "yield coefficient", 0, 100, lo_open=True, group=_G, ui=(0.1, 1.0, 0.05))


def _positive(key, default, unit, doc, ui, hi=100):
    return number(key, default, unit, doc, 0, hi, lo_open=True, group=_G, ui=ui)


def _digester_rules(v) -> None:
    if v["mumax"] <= v["kd"]:
        raise InputError("mumax", v["mumax"], f"must exceed kd = {v['kd']:g} 1/h, or the biomass dies out")
    if not math.isfinite((v["mumax"] - v["kd"]) / (v["kd"] * v["Kc"] or math.nan)):
        least = max(v["mumax"] / (v["Kc"] * sys.float_info.max), sys.float_info.min / v["Kc"])
        raise InputError("kd", v["kd"], f"a death rate whose steady ratio X/S = (mumax - kd)/(kd Kc) is a finite "
                         f"number: kd > {least:.3g} 1/h")


def _two_step_rules(v) -> None:
    for mu, kd in (("mu1max", "kd1"), ("mu2max", "kd2")):
        if v[mu] <= v[kd]:
            raise InputError(mu, v[mu], f"must exceed {kd} = {v[kd]:g} 1/h, or that biomass dies out")


MODELS.register(ModelSpec(
    name="digester",
    doc="the paper's anaerobic digester: growth S -> X (Contois) and death X -> Xd (Dochain et al. 1992, §2, §5)",
    fields=(
        _K1,
        _positive("kd", 0.05, "1/h", "death rate of the biomass", (0.01, 0.2, 0.005), hi=10),
        _positive("mumax", 0.35, "1/h", "maximal specific growth rate (must exceed kd)", (0.1, 1.0, 0.01), hi=10),
        _positive("Kc", 0.4, "g COD/g VSS", "Contois constant", (0.1, 2.0, 0.05)),
    ),
    build=lambda v, A, H: Digester(A=A, H=H, **v),
    rules=_digester_rules,
))

MODELS.register(ModelSpec(
    name="two_step",
    doc="two-step digestion, acidogenesis S1 -> X1 -> S2 then methanogenesis S2 -> X2 (AM2 structure, "
        "Bernard et al. 2001, ratio-dependent kinetics; illustrative values)",
    fields=(
        _K1,
        _positive("k2", 0.3, "g COD/g VSS", "VFA produced per acidogen grown", (0.05, 1.0, 0.05)),
        _positive("k3", 0.5, "g COD/g VSS", "VFA consumed per methanogen grown", (0.05, 2.0, 0.05)),
        _positive("mu1max", 0.35, "1/h", "maximal growth rate of the acidogens (must exceed kd1)", (0.1, 1.0, 0.01),
                  hi=10),
        _positive("Kc1", 0.4, "g COD/g VSS", "Contois constant of the acidogens", (0.1, 2.0, 0.05)),
        _positive("kd1", 0.05, "1/h", "death rate of the acidogens", (0.01, 0.2, 0.005), hi=10),
        _positive("mu2max", 0.25, "1/h", "maximal growth rate of the methanogens (must exceed kd2)",
                  (0.05, 1.0, 0.01), hi=10),
        _positive("Kc2", 0.3, "g COD/g VSS", "Contois constant of the methanogens", (0.1, 2.0, 0.05)),
        _positive("Ki2", 4.0, "g COD/l", "Haldane inhibition constant of the methanogens", (0.5, 20.0, 0.5), hi=1e3),
        _positive("kd2", 0.03, "1/h", "death rate of the methanogens", (0.005, 0.2, 0.005), hi=10),
        number("S2in", 0.0, "g COD/l", "inlet VFA concentration (constant)", 0, 1000,
               group="Setpoint and Sin disturbance",
               ui=(0.0, 5.0, 0.1)),
    ),
    build=lambda v, A, H: TwoStepDigester(A=A, H=H, **v),
    rules=_two_step_rules,
))
