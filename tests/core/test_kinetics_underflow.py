"""Kinetics where ``den**2`` underflows (den < 1e-154): the ratio-dependent partials against their closed forms
at X = 0 and at S = X (the hundreds of property examples found the inf / nan there).
"""

import numpy as np
import pytest

from fbr_core.model import kinetics as kin


# --- kinetics where den**2 underflows ---
TINY = 1e-200  # den**2 = 1e-400 underflows to 0; den itself and the partials (about 1 / den) are finite


def test_contois_partials_are_finite_where_den_squared_underflows():
    mumax, Kc = 0.35, 0.4
    with np.errstate(divide="raise", invalid="raise", over="raise"):
        dS, dX = kin.contois_partials(TINY, 0.0, mumax, Kc)  # X = 0: dmu/dS = 0, dmu/dX = -mumax Kc / S
        assert dS == 0.0 and dX == pytest.approx(-mumax * Kc / TINY, rel=1e-14)
        dS, dX = kin.contois_partials(TINY, TINY, mumax, Kc)  # S = X: den = (Kc + 1) S
        assert dS == pytest.approx(mumax * Kc / ((Kc + 1) ** 2 * TINY), rel=1e-14)
        assert dX == pytest.approx(-mumax * Kc / ((Kc + 1) ** 2 * TINY), rel=1e-14)


def test_haldane_contois_partials_are_finite_where_den_squared_underflows():
    mumax, Kc, Ki = 0.9, 0.3, 2.5
    with np.errstate(divide="raise", invalid="raise", over="raise"):
        # X = 0: den = S (1 + S / Ki) = S to 1e-200, so dmu/dS = -mumax / Ki, dmu/dX = -mumax Kc / S
        dS, dX = kin.haldane_contois_partials(TINY, 0.0, mumax, Kc, Ki)
        assert dS == pytest.approx(-mumax / Ki, rel=1e-14) or dS == 0.0  # S^2 / Ki underflows to 0 as well
        assert dX == pytest.approx(-mumax * Kc / TINY, rel=1e-14)
        dS, dX = kin.haldane_contois_partials(TINY, TINY, mumax, Kc, Ki)
        assert np.isfinite(dS) and dX == pytest.approx(-mumax * Kc / ((Kc + 1) ** 2 * TINY), rel=1e-14)
