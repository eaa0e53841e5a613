"""The linearised closed loop: its spectrum at an operating point.

:func:`closed_loop_spectrum` linearises plant + sensor + controller (any
controller following the contract of :mod:`fbr_core.control.base`: its law
and its dynamics are differentiated by central finite differences) at an
operating point: the eigenvalues of the joint Jacobian for Ts = 0, the
multipliers of the one-period map (zero-order hold, exact matrix
exponential) for Ts > 0.  The loop it linearises is the one
:func:`fbr_core.solvers.closed_loop.simulate_closed_loop` integrates.

A discrete-time controller (one that updates its states at samples: the
sample update ``update`` of the contract in :mod:`fbr_core.control.base`)
has a sampled-data verdict only: with ``T`` the linearised sample (the state
at t_k to the held loop's start ``[x, xc+, F_k, m_k]``,
``xc+ = update(xc, m_k, F_k)``) and ``Phi`` the exact exponential of the
held loop over Ts (the plant's zero-order-hold discretisation and the
controller's continuous states), the one-period map is ``Phi T``; stable
when its eigenvalues lie inside the unit circle.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from fbr_core.analysis.operating import flow_derivative
from fbr_core.control.base import updates_at_samples
from fbr_core.control.sensor import Sensor
from fbr_core.loops.nyquist import controller_partials
from fbr_core.system import DiscreteSystem

__all__ = ["ClosedLoopSpectrum", "LinearLoop", "closed_loop_spectrum", "linearise_loop"]


@dataclass(frozen=True)
class ClosedLoopSpectrum:
    """Stability verdict of plant + controller linearised at an operating point.

    Attributes
    ----------
    eigenvalues : ndarray complex
        Continuous loop: eigenvalues of the joint Jacobian, 1/h.  Sampled
        loop: ``log(multiplier) / Ts``, the equivalent continuous rates, 1/h.
    multipliers : ndarray complex or None
        Sampled loop: eigenvalues of the one-period map (stable inside the unit circle).
    max_real : float
        Largest real part of ``eigenvalues``, 1/h.
    stable : bool
    Ts : float
        Sampling period, h (0: continuous).
    F : float
        Flow at the operating point, m^3/h.
    """

    eigenvalues: np.ndarray
    multipliers: np.ndarray | None
    max_real: float
    stable: bool
    Ts: float
    F: float


@dataclass(frozen=True)
class LinearLoop:
    """Plant, sensor and controller linearised at an operating point (dense arrays).

    With n plant states, nc controller states and nm measurements:

    Attributes
    ----------
    A : ndarray (n, n)
        d x_plant' / d x_plant, 1/h.
    B : ndarray (n,)
        d x_plant' / d F, g/l/h per m^3/h.
    mx : ndarray (nm, n)
        d m / d x_plant (the sensor, dimensionless).
    F_c, F_m : ndarray (nc,), (nm,)
        d F_law / d xc and d F_law / d m.
    g_c, g_m, g_F : ndarray (nc, nc), (nc, nm), (nc,)
        d xc' / d xc, d xc' / d m and d xc' / d F (the applied and the asked flow moved together).
    u_c, u_m, u_F : ndarray (nc, nc), (nc, nm), (nc,) or None
        d xc+ / d xc, d xc+ / d m and d xc+ / d F of a discrete-time
        controller's update at a sample (None: the update keeps xc).
    """

    A: np.ndarray
    B: np.ndarray
    mx: np.ndarray
    F_c: np.ndarray
    F_m: np.ndarray
    g_c: np.ndarray
    g_m: np.ndarray
    g_F: np.ndarray
    u_c: np.ndarray | None = None
    u_m: np.ndarray | None = None
    u_F: np.ndarray | None = None

    @property
    def sizes(self) -> tuple[int, int, int]:
        """(n, nc, nm)."""
        return self.A.shape[0], self.g_c.shape[0], self.mx.shape[0]


def linearise_loop(plant: DiscreteSystem, sensor: Sensor, controller, x_op: np.ndarray, xc_op: np.ndarray,
                   F_op: float, r: float, xin: np.ndarray) -> LinearLoop:
    """The loop's partial derivatives at (x_op, xc_op, F_op), setpoint ``r`` (g/l), inlet ``xin`` (n2,), g/l.

    The plant's by its Jacobian and :func:`flow_derivative`, the sensor's
    by :meth:`Sensor.state_matrix`, the controller's (``law``,
    ``derivative`` and a discrete-time controller's ``update``, at t = 0)
    by central differences.
    """
    A = plant.jacobian(x_op, F_op)
    A = A.toarray() if sp.issparse(A) else np.array(A, float)
    B = flow_derivative(plant, x_op, xin)
    m_op = sensor.measure(x_op, xin[sensor.component])
    part = controller_partials(controller, xc_op, m_op, r, F_op)
    return LinearLoop(A=A, B=B, mx=sensor.state_matrix(), **{f.name: getattr(part, f.name) for f in fields(part)})


def closed_loop_spectrum(plant: DiscreteSystem, sensor: Sensor, controller, x_op: np.ndarray, xc_op: np.ndarray,
                         F_op: float, r: float, xi2_in, Ts: float = 0.0, max_states: int = 4000) -> ClosedLoopSpectrum:
    """Linearised closed loop at the operating point (x_op, xc_op, F_op) with setpoint r (g/l).

    Parameters
    ----------
    plant, sensor, controller
        As for :func:`~fbr_core.solvers.closed_loop.simulate_closed_loop`.
    x_op : ndarray (n,)
        The plant's steady state, g/l.
    xc_op : ndarray (nc,)
        The controller's state in equilibrium there.
    F_op : float
        The flow there, m^3/h.
    r : float
        Setpoint, g/l.
    xi2_in : array_like (n2,)
        Inlet concentrations, g/l.
    Ts : float
        Sampling period, h (0: continuous).
    max_states : int
        Largest n + nc for the dense eigenproblem (a ValueError beyond).

    The flow bounds are not active at an operating point; the analyser delay
    and the noise are not part of the linear verdict.
    """
    n, nc = plant.n, controller.n_states
    if Ts == 0 and updates_at_samples(controller):
        raise ValueError(f"{controller.label} updates its states at samples: its verdict is a sampled-data one, "
                         "give Ts > 0")
    if n + nc > max_states:
        raise ValueError(f"the closed-loop verdict needs a dense {n + nc}-state eigenproblem; "
                         f"use a plant with fewer than {max_states} states")
    xin = np.asarray(xi2_in, float).reshape(-1)
    lin = linearise_loop(plant, sensor, controller, x_op, xc_op, F_op, r, xin)
    if Ts == 0:
        return _continuous_spectrum(lin, F_op)
    return _sampled_spectrum(lin, Ts, F_op)


def _continuous_spectrum(lin: LinearLoop, F_op: float) -> ClosedLoopSpectrum:
    """Eigenvalues of the joint Jacobian d[x_plant', xc']/d[x_plant, xc] with F = F_law(xc, m(x_plant))."""
    F_x = lin.F_m @ lin.mx
    J = np.block([[lin.A + np.outer(lin.B, F_x), np.outer(lin.B, lin.F_c)],
                  [np.outer(lin.g_F, F_x) + lin.g_m @ lin.mx, lin.g_c + np.outer(lin.g_F, lin.F_c)]])
    ev = np.linalg.eigvals(J)
    mr = float(np.max(ev.real))
    return ClosedLoopSpectrum(ev, None, mr, bool(mr < -1e-9), 0.0, float(F_op))


def _updated(lin: LinearLoop, Kf: np.ndarray) -> np.ndarray:
    """d xc+ / d [x_plant, xc] at a sample: the update's derivatives through m_k and F_k (rows of ``Kf``)."""
    n = lin.A.shape[0]
    T = lin.u_m @ Kf[1:] + np.outer(lin.u_F, Kf[0])
    T[:, n:] += lin.u_c
    return T


def _sampled_spectrum(lin: LinearLoop, Ts: float, F_op: float) -> ClosedLoopSpectrum:
    """Multipliers of the one-period map: F and m held over [t_k, t_k + Ts), exact exponential of the hold."""
    n, nc, nm = lin.sizes
    N = n + nc + 1 + nm
    Mx = np.zeros((N, N))  # d/dt of [x_plant, xc, F, m] with F and m held
    Mx[:n, :n] = lin.A
    Mx[:n, n + nc] = lin.B
    Mx[n : n + nc, n : n + nc] = lin.g_c
    Mx[n : n + nc, n + nc] = lin.g_F
    Mx[n : n + nc, n + nc + 1 :] = lin.g_m
    Phi = sla.expm(Mx * Ts)
    Kf = np.zeros((1 + nm, n + nc))  # [F_k, m_k] from the state at t_k
    Kf[0, :n] = lin.F_m @ lin.mx
    Kf[0, n:] = lin.F_c
    Kf[1:, :n] = lin.mx
    if lin.u_c is None:
        Map = Phi[: n + nc, : n + nc] + Phi[: n + nc, n + nc :] @ Kf
    else:
        Map = Phi[: n + nc, n : n + nc] @ _updated(lin, Kf) + Phi[: n + nc, n + nc :] @ Kf
        Map[:, :n] += Phi[: n + nc, :n]
    mu = np.linalg.eigvals(Map)
    with np.errstate(divide="ignore"):
        ev = np.log(mu.astype(complex)) / Ts
    ev = np.where(np.abs(mu) == 0, -np.inf + 0j, ev)
    mr = float(np.max(ev.real))
    return ClosedLoopSpectrum(ev, mu, mr, bool(np.max(np.abs(mu)) < 1 - 1e-12), float(Ts), float(F_op))
