"""Reference solver: method of characteristics with symmetric reaction splitting.

On the grid ``z_j = j dz`` (j = 0..N) with the time step chosen so that
``v dt = dz`` (Courant number 1), transport is an exact shift by one cell.
Each step is a Strang splitting::

    react dt/2  ->  shift the flowing components one cell downstream
                    (the inlet value enters at j = 0)  ->  react dt/2

The local reaction ODEs ``d xi/dt = [K1; K2] phi`` are advanced by one
classical RK4 step per half step, vectorised over the grid.  The scheme is
second order in dz (the tests measure it).  It needs a constant flow rate:
with v dt = dz fixed, a varying F would need a varying dt.  It is plug flow
only: a network with axial dispersion (``Dax > 0``) is refused, and the
settings refuse ``method=characteristics`` with ``Dax > 0`` (the reference
for a dispersive bed is upwind2 on doubled grids, Richardson-extrapolated:
:mod:`fbr_core.studies.dispersive_reference`).
"""

from __future__ import annotations

import time

import numpy as np

from fbr_core.cancel import checkpoint
from fbr_core.compiled.plant import compiled_network
from fbr_core.errors import InputError, SimulationError
from fbr_core.inputs import Constant, Inputs
from fbr_core.model.network import ReactionNetwork
from fbr_core.solvers.open_loop import build_result, output_times
from fbr_core.spatial.base import SCHEMES, SchemeSpec
from fbr_core.spatial.finite_differences import GRID_FIELD, FiniteDifferences
from fbr_core.system import DiscreteSystem

__all__ = ["characteristics_simulate"]


def _react(network: ReactionNetwork, xi1, xi2, h):
    f = network.source_terms  # (K1 phi, K2 phi): the network's fused sources when it has them

    k1a, k1b = f(xi1, xi2)
    k2a, k2b = f(xi1 + 0.5 * h * k1a, xi2 + 0.5 * h * k1b)
    k3a, k3b = f(xi1 + 0.5 * h * k2a, xi2 + 0.5 * h * k2b)
    k4a, k4b = f(xi1 + h * k3a, xi2 + h * k3b)
    return (xi1 + h / 6.0 * (k1a + 2 * k2a + 2 * k3a + k4a),
            xi2 + h / 6.0 * (k1b + 2 * k2b + 2 * k3b + k4b))


def characteristics_simulate(network: ReactionNetwork, inputs: Inputs, xi1_0: np.ndarray, xi2_0: np.ndarray,
                             t_end: float, dt_out: float, N: int = 400, nz: int = 101):
    """Simulate by the method of characteristics (Courant number 1).

    Parameters
    ----------
    network : ReactionNetwork
    inputs : Inputs
        ``inputs.F`` must be constant (m^3/h); the inlet may vary.
    xi1_0, xi2_0 : ndarray, shapes (n1, N+1), (n2, N+1)
        Initial state on all grid points ``z_j = j H / N`` including z = 0, g/l.
    t_end, dt_out : float
        Horizon and output interval, h.
    N : int
        Number of cells; dt = H / (N v).
    nz : int
        Points of the fine profile grid.

    Returns
    -------
    SimulationResult
        States at z_1..z_N, label "characteristics N=...".  Output times
        that fall between steps are interpolated linearly (second order).
    """
    if network.Dax > 0:
        raise InputError("Dax", network.Dax, "0 for the characteristics reference (it shifts plug flow exactly, "
                         "without dispersion); for Dax > 0 use method=upwind2 on a fine grid (e.g. N=2000)")
    if not isinstance(inputs.F, Constant):
        raise ValueError("the characteristics solver needs a constant flow rate F; use a method-of-lines scheme for a varying F")
    F = float(inputs.F.value)
    if not (F > 0):
        raise ValueError(f"F must be > 0 m^3/h, got {F!r}")
    N = int(N)
    dz = network.H / N
    dt = dz * network.A / F
    t_out = output_times(t_end, dt_out)
    grid = FiniteDifferences("upwind1", N=N, H=network.H)
    system = DiscreteSystem(network, grid)
    xi1 = np.array(xi1_0, float).reshape(network.n1, N + 1)
    xi2 = np.array(xi2_0, float).reshape(network.n2, N + 1)
    X = np.empty((t_out.size, system.n))

    def state(a, b):
        return system.pack(a[:, 1:], b[:, 1:])

    start = time.perf_counter()
    X[0] = state(xi1, xi2)
    k_out = 1
    n_steps = int(np.ceil(t_end / dt - 1e-9))
    feed = inputs.inlet_at(dt * np.arange(n_steps + 1)).reshape(n_steps + 1, network.n2)  # inlet at every step
    t = 0.0
    xi2[:, 0] = feed[0]
    kernel = compiled_network(network)
    if kernel is not None:
        _compiled_steps(kernel, np.vstack([xi1, xi2]).T.copy(), network.n1, feed, dt, n_steps, t_out, X, N)
    prev = (xi1, xi2)  # no step writes into the arrays of the step before: they stay the state at t
    for n in range(0 if kernel is not None else n_steps):
        if n % 64 == 0:
            checkpoint()
        xi1, xi2 = _react(network, xi1, xi2, 0.5 * dt)
        xi2[:, 1:] = xi2[:, :-1]
        t_new = (n + 1) * dt
        xi2[:, 0] = feed[n + 1]
        xi1, xi2 = _react(network, xi1, xi2, 0.5 * dt)
        xi2[:, 0] = feed[n + 1]  # the fluid at z = 0 is always fresh feed
        if k_out < t_out.size and t_out[k_out] <= t_new + 1e-9 * dt:
            x_prev, x_new = state(*prev), state(xi1, xi2)
            if not np.all(np.isfinite(x_new)):
                raise SimulationError(f"characteristics N={N}: the solution became non-finite by t = {t_new:g} h")
            while k_out < t_out.size and t_out[k_out] <= t_new + 1e-9 * dt:
                w = (t_out[k_out] - t) / dt
                X[k_out] = (1.0 - w) * x_prev + w * x_new
                k_out += 1
        prev, t = (xi1, xi2), t_new
    wall = time.perf_counter() - start
    res = build_result(system, inputs, t_out, X, nz=nz,
                       info={"wall_time": wall, "method": "characteristics", "steps": n_steps, "dt": dt})
    res.label = f"characteristics N={N}"
    return res


#: steps per call into the compiled kernel (a withdrawn run stops within one such chunk)
CHUNK = 256


def _compiled_steps(kernel, xi, n1, feed, dt, n_steps, t_out, X, N) -> None:
    """The steps on the compiled kernel, node-major ``xi`` (N+1, c), CHUNK at a time; output rows into X."""
    module, p, K = kernel
    prev, k_out = np.empty_like(xi), 1
    feed = np.ascontiguousarray(feed, float)
    for start in range(0, n_steps, CHUNK):
        checkpoint()
        status, k_out = module.characteristics_steps(xi, prev, n1, feed, dt, start, min(start + CHUNK, n_steps),
                                                     t_out, k_out, X, p, K)
        if status != 0:
            raise SimulationError(f"characteristics N={N}: the solution became non-finite by t = "
                                  f"{min(start + CHUNK, n_steps) * dt:g} h")


def _solve(network, inputs, xi1_0, xi2_0, t_end, dt_out, params):
    return characteristics_simulate(network, inputs, xi1_0, xi2_0, t_end, dt_out, N=params["N"])


SCHEMES.register(SchemeSpec(
    name="characteristics",
    doc="method of characteristics (Courant 1, Strang splitting): the open-loop reference, constant F only",
    family="reference",
    fields=(GRID_FIELD,),
    build=lambda v, H: FiniteDifferences("upwind1", N=v["N"], H=H),
    nodes=lambda v: v["N"],
    ode=False,
    solve=_solve,
))
