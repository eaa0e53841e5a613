"""Specific growth-rate laws, as plain vectorised functions.

Every law takes concentrations as NumPy arrays (any shape, broadcast
together) and returns the specific growth rate in 1/h with the same shape.
Each comes with ``*_partials`` returning the partial derivatives needed by
analytical Jacobians.  Concentrations below zero are clipped to zero so that
a rate never becomes negative through round-off.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "contois",
    "contois_partials",
    "monod",
    "monod_partials",
    "haldane",
    "haldane_partials",
    "haldane_contois",
    "haldane_contois_partials",
]


def _pos(a):
    return np.maximum(a, 0.0)


def contois(S, X, mumax, Kc):
    """Contois law ``mu = mumax S / (Kc X + S)``.

    Parameters
    ----------
    S : array_like
        Substrate concentration, g COD/l.
    X : array_like
        Biomass concentration, g VSS/l.
    mumax : float
        Maximal specific growth rate, 1/h.
    Kc : float
        Contois saturation constant, g COD/g VSS.

    Returns
    -------
    ndarray
        Specific growth rate, 1/h (0 where S = X = 0).
    """
    S = _pos(np.asarray(S, dtype=float))
    X = _pos(np.asarray(X, dtype=float))
    den = Kc * X + S
    # den = 0 only where S = X = 0: dividing by inf there gives mu = 0 without a warning
    return mumax * S / np.where(den > 0, den, np.inf)


def contois_partials(S, X, mumax, Kc):
    """Partial derivatives ``(dmu/dS, dmu/dX)`` of :func:`contois`, 1/h per g/l."""
    S = _pos(np.asarray(S, dtype=float))
    X = _pos(np.asarray(X, dtype=float))
    den = Kc * X + S
    safe = np.where(den > 0, den, 1.0)
    # divided twice, not by den**2: den**2 underflows to 0 for den < 1e-154 (a washed-out bed), which gave
    # inf, or nan = 0/0 where X = 0, for partials that are finite
    dS = np.where(den > 0, mumax * Kc * X / safe / safe, 0.0)
    dX = np.where(den > 0, -mumax * Kc * S / safe / safe, 0.0)
    return dS, dX


def monod(S, mumax, Ks):
    """Monod law ``mu = mumax S / (Ks + S)``.

    Parameters
    ----------
    S : array_like
        Substrate concentration, g/l.
    mumax : float
        Maximal specific growth rate, 1/h.
    Ks : float
        Half-saturation constant, g/l.
    """
    S = _pos(np.asarray(S, dtype=float))
    return mumax * S / (Ks + S)


def monod_partials(S, mumax, Ks):
    """Derivative ``dmu/dS`` of :func:`monod`, 1/h per g/l."""
    S = _pos(np.asarray(S, dtype=float))
    return mumax * Ks / (Ks + S) ** 2


def haldane(S, mumax, Ks, Ki):
    """Haldane (substrate-inhibited) law ``mu = mumax S / (Ks + S + S^2/Ki)``.

    Parameters
    ----------
    S : array_like
        Substrate concentration, g/l.
    mumax : float
        Rate parameter, 1/h.
    Ks : float
        Half-saturation constant, g/l.
    Ki : float
        Inhibition constant, g/l.
    """
    S = _pos(np.asarray(S, dtype=float))
    return mumax * S / (Ks + S + S * S / Ki)


def haldane_partials(S, mumax, Ks, Ki):
    """Derivative ``dmu/dS`` of :func:`haldane`, 1/h per g/l."""
    S = _pos(np.asarray(S, dtype=float))
    den = Ks + S + S * S / Ki
    return mumax * (Ks - S * S / Ki) / den**2


def haldane_contois(S, X, mumax, Kc, Ki):
    """Contois law with Haldane inhibition ``mu = mumax S / (Kc X + S + S^2/Ki)``.

    A ratio-dependent law with substrate inhibition: like Contois it gives a
    smooth steady profile in a fixed bed (``mu = kd`` defines X as a function
    of S), like Haldane it falls off at high substrate.

    Parameters
    ----------
    S : array_like
        Substrate concentration, g/l.
    X : array_like
        Biomass concentration, g/l.
    mumax : float
        Rate parameter, 1/h.
    Kc : float
        Contois constant, g substrate / g biomass.
    Ki : float
        Inhibition constant, g/l.
    """
    S = _pos(np.asarray(S, dtype=float))
    X = _pos(np.asarray(X, dtype=float))
    den = Kc * X + S + S * S / Ki
    safe = np.where(den > 0, den, 1.0)
    return np.where(den > 0, mumax * S / safe, 0.0)


def haldane_contois_partials(S, X, mumax, Kc, Ki):
    """Partial derivatives ``(dmu/dS, dmu/dX)`` of :func:`haldane_contois`."""
    S = _pos(np.asarray(S, dtype=float))
    X = _pos(np.asarray(X, dtype=float))
    den = Kc * X + S + S * S / Ki
    safe = np.where(den > 0, den, 1.0)
    # divided twice, not by den**2 (which underflows for den < 1e-154): see contois_partials
    dS = np.where(den > 0, mumax * (Kc * X - S * S / Ki) / safe / safe, 0.0)
    dX = np.where(den > 0, -mumax * Kc * S / safe / safe, 0.0)
    return dS, dX
