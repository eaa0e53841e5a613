"""Operating points of the plant: the flow and steady state that give a wanted outlet, and d(rhs)/dF.

:func:`operating_point` finds the flow F (m^3/h) and the discrete steady
state at which the plant's outlet concentration equals a setpoint: Newton
on the bordered system (steady state and F together,
:func:`_operating_point_newton`) first, Brent's method on F as the fallback.
:func:`flow_derivative` is the plant's sensitivity to the flow, the input
column of every linearisation (zero dynamics, closed-loop spectrum).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.optimize import brentq

from fbr_core.analysis.steady import discrete_steady_state
from fbr_core.system import DiscreteSystem

__all__ = ["flow_derivative", "operating_point"]


def operating_point(plant: DiscreteSystem, S_star: float, xi2_in, F_guess: float, component: int = 0,
                    x0: np.ndarray | None = None):
    """Flow F (m^3/h) and discrete steady state x at which the plant's outlet equals ``S_star`` (g/l).

    Newton's method on the steady state and F together (the outlet condition
    as the last equation), from the steady state at F_guess; if it does not
    converge, Brent's method on F, each evaluation a discrete steady state.
    Raises ValueError when no flow within a factor 1.25^40 of F_guess reaches S_star.
    ``x0`` is Newton's start at F_guess (default: the exact profile,
    integrated in z).
    """
    iy = plant.outlet_index(component)
    xin = np.asarray(xi2_in, float).reshape(-1)
    cache = {} if x0 is None else {"x": np.asarray(x0, float)}

    def out(F):
        x = discrete_steady_state(plant, F, xin, x0=cache.get("x"))
        cache["x"] = x
        return x[iy] - S_star

    lo, hi = F_guess, F_guess
    f0 = out(F_guess)
    if abs(f0) <= 1e-13 * max(1.0, S_star):
        return F_guess, cache["x"]
    found = _operating_point_newton(plant, S_star, xin, F_guess, cache["x"], iy)
    if found is not None:
        return found
    # the outlet rises with the flow (shorter residence time)
    for _ in range(40):
        if f0 < 0:
            hi *= 1.25
            if out(hi) > 0:
                break
        else:
            lo /= 1.25
            if out(lo) < 0:
                break
    else:
        raise ValueError(f"no flow rate near {F_guess:g} m^3/h gives an outlet concentration of {S_star:g} g/l")
    # every Newton solve starts from the previous one (the integration of the exact profile in z,
    # the default start, costs more than the Newton iterations themselves)
    F = brentq(out, lo, hi, xtol=1e-15, rtol=1e-13)
    x = discrete_steady_state(plant, F, xin, x0=cache["x"])
    return float(F), x


def _operating_point_newton(plant: DiscreteSystem, S_star: float, xin: np.ndarray, F: float, x: np.ndarray, iy: int,
                            maxiter: int = 30):
    """(F, x) with rhs(x, F) = 0 and x[iy] = S_star by Newton on the bordered system, or None if it fails.

    The root is accepted only with F within (F/20, 20 F) of the start (the
    Brent search takes the rest), every state finite and not negative beyond
    round-off, the outlet within 1e-13 of S_star and the steady-state
    residual below 1e-10 (1 + |x|).
    """
    F0, n = float(F), plant.n
    x = np.array(x, float)
    e = sp.csr_matrix(([1.0], ([0], [iy])), shape=(1, n))
    for _ in range(maxiter):
        f = plant.rhs(0.0, x, F, xin)
        g = x[iy] - S_star
        J = plant.jacobian(x, F)
        dF = flow_derivative(plant, x, xin)[:, None]
        try:
            with np.errstate(all="ignore"):
                if sp.issparse(J):
                    K = sp.bmat([[J, sp.csr_matrix(dF)], [e, None]], format="csc")
                    step = spla.spsolve(K, np.append(f, g))
                else:
                    K = np.block([[J, dF], [e.toarray(), np.zeros((1, 1))]])
                    step = sla.solve(K, np.append(f, g))
        except (np.linalg.LinAlgError, RuntimeError, ValueError):
            return None
        if not np.all(np.isfinite(step)):
            return None
        x, F = x - step[:n], F - float(step[n])
        if not (F0 / 20 < F < 20 * F0) or np.min(x) < -1e-9 * max(1.0, float(np.max(np.abs(x)))):
            return None
        if np.max(np.abs(step[:n]) / (1.0 + np.abs(x))) < 1e-13 and abs(step[n]) <= 1e-13 * abs(F):
            f = plant.rhs(0.0, x, F, xin)
            if abs(x[iy] - S_star) <= 1e-13 * max(1.0, S_star) and np.linalg.norm(f) < 1e-10 * (1.0 + np.linalg.norm(x)):
                return float(F), x
            return None
    return None


def flow_derivative(plant: DiscreteSystem, x: np.ndarray, xi2_in) -> np.ndarray:
    """d(rhs)/dF at state x, (n,), g/l/h per m^3/h: ``-(1/A)`` times the flow-scaled terms on the flowing rows
    (:meth:`~fbr_core.system.DiscreteSystem.flow_derivative`)."""
    return plant.flow_derivative(x, xi2_in)
