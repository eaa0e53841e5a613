"""Plant + controller: closed-loop simulation and the linearised stability verdict.

The loop reads as the three lines of any control textbook::

    m = sensor.measure(x_plant, S_in)        # the controller's view of the plant
    F = digital.clip(controller.law(m))      # the flow asked for, within [Fmin, Fmax]
    x_plant' = plant.rhs(x_plant, F, S_in)   # the plant, any discretisation

The plant (a :class:`~fbr_core.discretise.DiscreteSystem`) is not the
controller's model: the sensor interpolates the plant's profile at the
controller's own nodes (see :class:`~fbr_core.controllers.digital.Sensor`).

* Continuous controller (Ts = 0): one ODE for the joint state
  ``[x_plant, x_controller]``, integrated by DOP853 for a collocation plant
  (a few dozen non-stiff states) or by BDF with the joint sparsity pattern
  for a finite-difference plant (stiff), split at every breakpoint of the
  inlet and the setpoint.
* Sampled controller (Ts > 0): at each t_k = k Ts the sensor is read (with
  noise and delay), F_k is computed, clipped and held; over [t_k, t_k+1) the
  plant and the controller's own states are integrated together with the
  measurements held (the controller's ODEs are thus discretised exactly for
  held inputs, and the loop tends to the continuous one as Ts -> 0).

:func:`closed_loop_spectrum` linearises plant + controller at an operating
point: the eigenvalues of the joint Jacobian for Ts = 0, the multipliers of
the one-period map (zero-order hold, exact matrix exponential) for Ts > 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from fbr_core.analysis.operating import flow_derivative
from fbr_core.control.sensor import Sensor
from fbr_core.system import DiscreteSystem

__all__ = ["ClosedLoopSpectrum", "closed_loop_spectrum"]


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


def _fd(fun, v, h_rel=1e-6):
    v = np.asarray(v, float)
    f0 = np.atleast_1d(np.asarray(fun(v), float))
    J = np.empty((f0.size, v.size))
    for j in range(v.size):
        h = h_rel * max(1.0, abs(v[j]))
        vp, vm = v.copy(), v.copy()
        vp[j] += h
        vm[j] -= h
        J[:, j] = (np.atleast_1d(fun(vp)) - np.atleast_1d(fun(vm))) / (2 * h)
    return J


def closed_loop_spectrum(plant: DiscreteSystem, sensor: Sensor, controller, x_op: np.ndarray, xc_op: np.ndarray,
                         F_op: float, r: float, xi2_in, Ts: float = 0.0, max_states: int = 4000) -> ClosedLoopSpectrum:
    """Linearised closed loop at the operating point (x_op, xc_op, F_op) with setpoint r (g/l).

    The flow bounds are not active at an operating point; the analyser delay
    and the noise are not part of the linear verdict.
    """
    n, nc = plant.n, controller.n_states
    if n + nc > max_states:
        raise ValueError(f"the closed-loop verdict needs a dense {n + nc}-state eigenproblem; "
                         f"use a plant with fewer than {max_states} states")
    xin = np.asarray(xi2_in, float).reshape(-1)
    comp = sensor.component
    A = plant.jacobian(x_op, F_op)
    A = A.toarray() if sp.issparse(A) else np.array(A, float)
    B = flow_derivative(plant, x_op, xin)
    mx = np.zeros((sensor.n, n))
    sl = sensor._slice
    mx[:, sl] = sensor.L[:, 1:] if not sensor.identity else np.eye(sensor.n)[:, 1:]
    m_op = sensor.measure(x_op, xin[comp])
    xc_op = np.asarray(xc_op, float)
    nm = m_op.size
    F_c = _fd(lambda v: controller.law(0.0, v, m_op, r), xc_op)[0]
    F_m = _fd(lambda v: controller.law(0.0, xc_op, v, r), m_op)[0]
    g_c = _fd(lambda v: controller.derivative(0.0, v, m_op, r, F_op, F_op), xc_op)
    g_m = _fd(lambda v: controller.derivative(0.0, xc_op, v, r, F_op, F_op), m_op)
    g_F = _fd(lambda v: controller.derivative(0.0, xc_op, m_op, r, v[0], v[0]), np.array([F_op]))[:, 0]
    if Ts == 0:
        J = np.block([[A + np.outer(B, F_m @ mx), np.outer(B, F_c)],
                      [np.outer(g_F, F_m @ mx) + g_m @ mx, g_c + np.outer(g_F, F_c)]])
        ev = np.linalg.eigvals(J)
        mr = float(np.max(ev.real))
        return ClosedLoopSpectrum(ev, None, mr, bool(mr < -1e-9), 0.0, float(F_op))
    N = n + nc + 1 + nm
    Mx = np.zeros((N, N))
    Mx[:n, :n] = A
    Mx[:n, n + nc] = B
    Mx[n : n + nc, n : n + nc] = g_c
    Mx[n : n + nc, n + nc] = g_F
    Mx[n : n + nc, n + nc + 1 :] = g_m
    Phi = sla.expm(Mx * Ts)
    Kf = np.zeros((1 + nm, n + nc))
    Kf[0, :n] = F_m @ mx
    Kf[0, n:] = F_c
    Kf[1:, :n] = mx
    Map = Phi[: n + nc, : n + nc] + Phi[: n + nc, n + nc :] @ Kf
    mu = np.linalg.eigvals(Map)
    with np.errstate(divide="ignore"):
        ev = np.log(mu.astype(complex)) / Ts
    ev = np.where(np.abs(mu) == 0, -np.inf + 0j, ev)
    mr = float(np.max(ev.real))
    return ClosedLoopSpectrum(ev, mu, mr, bool(np.max(np.abs(mu)) < 1 - 1e-12), float(Ts), float(F_op))
