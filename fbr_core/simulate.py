"""Integrate a discretised system in time (open loop).

The integration is split at every breakpoint of the inputs (steps, ramp
corners) so that no discontinuity is stepped over.  Tolerances default to
``rtol = 1e-6``, ``atol = 1e-9`` g/l; collocation systems (a few dozen
states, non-stiff for the paper's values) use the explicit DOP853 method,
finite-difference systems (stiff: eigenvalues down to about -v/dz) use BDF
with the analytical sparse Jacobian.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from .discretise import DiscreteSystem
from .inputs import as_input
from .results import SimulationResult

__all__ = ["Inputs", "simulate", "SimulationError", "output_times", "DEFAULT_RTOL", "DEFAULT_ATOL"]

DEFAULT_RTOL = 1e-6
DEFAULT_ATOL = 1e-9


class SimulationError(RuntimeError):
    """The integration failed or produced a non-finite state; the message says what to change."""


@dataclass(frozen=True)
class Inputs:
    """The process inputs as functions of time (h).

    Parameters
    ----------
    F : callable or float
        Flow rate, m^3/h.
    inlet : sequence of callables or floats
        Inlet concentration of each flowing component, g/l.
    """

    F: object
    inlet: tuple

    def __post_init__(self):
        object.__setattr__(self, "F", as_input(self.F))
        object.__setattr__(self, "inlet", tuple(as_input(u) for u in self.inlet))

    def inlet_at(self, t):
        """Inlet concentrations at t: (n2,) for scalar t, (nt, n2) for an array."""
        vals = [np.asarray(u(t), float) for u in self.inlet]
        return np.stack(vals, axis=-1)

    def breakpoints(self, t_end: float):
        pts = set()
        for u in (self.F, *self.inlet):
            pts.update(getattr(u, "breakpoints", ()))
        return sorted(b for b in pts if 0.0 < b < t_end)


def output_times(t_end: float, dt_out: float) -> np.ndarray:
    """Uniform output grid 0, dt_out, ..., t_end (t_end always included), h."""
    n = int(np.floor(t_end / dt_out + 1e-9))
    t = np.arange(n + 1) * dt_out
    if t_end - t[-1] > 1e-9 * max(1.0, t_end):
        t = np.append(t, t_end)
    return t


def _choose_method(system: DiscreteSystem, method: str) -> str:
    if method != "auto":
        return method
    return "BDF" if system.scheme.sparse else "DOP853"


def simulate(system: DiscreteSystem, inputs: Inputs, x0: np.ndarray, t_end: float, dt_out: float, *,
             rtol: float = DEFAULT_RTOL, atol: float = DEFAULT_ATOL, method: str = "auto", nz: int = 101,
             signals: dict | None = None) -> SimulationResult:
    """Open-loop simulation.

    Parameters
    ----------
    system : DiscreteSystem
    inputs : Inputs
    x0 : ndarray (n,)
        Initial state.
    t_end : float
        Horizon, h.
    dt_out : float
        Output interval, h.
    rtol, atol : float
        Integrator tolerances (relative; absolute in g/l).
    method : str
        "auto" or any :func:`scipy.integrate.solve_ivp` method.
    nz : int
        Number of points of the fine grid for the continuous profiles.
    signals : dict, optional
        Extra time series callables ``f(t) -> values`` to evaluate on the output grid.

    Returns
    -------
    SimulationResult
    """
    t_out = output_times(t_end, dt_out)
    meth = _choose_method(system, method)
    x0 = np.asarray(x0, float)
    if x0.shape != (system.n,):
        raise ValueError(f"x0 must have {system.n} entries for {system.label}, got shape {x0.shape}")
    edges = [0.0, *inputs.breakpoints(t_end), t_end]
    X = np.empty((t_out.size, system.n))
    X[0] = x0
    filled = np.zeros(t_out.size, bool)
    filled[0] = True
    x = x0
    stats = {"nfev": 0, "njev": 0, "nlu": 0}
    start = time.perf_counter()
    for a, b in zip(edges[:-1], edges[1:]):
        if b <= a:
            continue
        Fseg, inseg = inputs.F, inputs
        sel = (t_out > a) & (t_out <= b) & ~filled

        def fun(t, y):
            return system.rhs(t, y, float(Fseg(t)), inseg.inlet_at(t))

        kwargs = {}
        if meth in ("BDF", "Radau"):
            kwargs["jac"] = lambda t, y: system.jacobian(y, float(Fseg(t)))
        elif meth == "LSODA":
            kwargs["jac"] = lambda t, y: _dense(system.jacobian(y, float(Fseg(t))))
        t_eval = t_out[sel]
        if t_eval.size == 0 or t_eval[-1] < b:
            t_eval = np.append(t_eval, b)
        sol = solve_ivp(fun, (a, b), x, method=meth, t_eval=t_eval, rtol=rtol, atol=atol, **kwargs)
        stats["nfev"] += sol.nfev
        stats["njev"] += sol.njev
        stats["nlu"] += sol.nlu
        if sol.status != 0 or sol.y.shape[1] != t_eval.size:
            raise SimulationError(
                f"{system.label}: the integrator ({meth}) gave up between t = {a:g} h and {b:g} h: {sol.message}; "
                "loosen the tolerances, shorten the horizon or choose another discretisation"
            )
        X[sel] = sol.y[:, : int(sel.sum())].T
        filled |= sel
        x = sol.y[:, -1]
        if not np.all(np.isfinite(x)):
            raise SimulationError(f"{system.label}: the solution became non-finite before t = {b:g} h")
    wall = time.perf_counter() - start
    if not np.all(np.isfinite(X)):
        raise SimulationError(f"{system.label}: the solution is not finite; the discretisation may be unstable")
    return build_result(system, inputs, t_out, X, nz=nz, signals=signals,
                        info={"wall_time": wall, "method": meth, "rtol": rtol, "atol": atol, **stats})


def _dense(J):
    return J.toarray() if hasattr(J, "toarray") else J


def build_result(system: DiscreteSystem, inputs: Inputs, t_out: np.ndarray, X: np.ndarray, *, nz: int = 101,
                 signals: dict | None = None, info: dict | None = None, F_values: np.ndarray | None = None,
                 extra: dict | None = None) -> SimulationResult:
    """Package a trajectory ``X`` (nt, n) into a :class:`SimulationResult`."""
    net = system.network
    nt = t_out.size
    xi1, xi2 = system.unpack(X.T)  # (n1, M, nt), (n2, M, nt)
    xi1 = np.moveaxis(xi1, -1, 0)
    xi2 = np.moveaxis(xi2, -1, 0)
    inlet = inputs.inlet_at(t_out).reshape(nt, net.n2)
    F = np.asarray(inputs.F(t_out), float) * np.ones(nt) if F_values is None else np.asarray(F_values, float)
    z_fine = np.linspace(0.0, net.H, nz)
    fixed_profile = system.profile(xi1, None, z_fine)
    flowing_profile = system.profile(xi2, inlet, z_fine)
    sig = {}
    for key, f in (signals or {}).items():
        sig[key] = np.asarray(f(t_out) if callable(f) else f, float) * np.ones(nt)
    if extra:
        sig.update(extra)
    return SimulationResult(
        t=t_out, xi1=xi1, xi2=xi2, inlet=inlet, F=F, nodes=np.asarray(system.scheme.nodes, float),
        z_fine=z_fine, fixed_profile=fixed_profile, flowing_profile=flowing_profile,
        fixed_names=net.fixed, flowing_names=net.flowing, label=system.label, signals=sig, info=info or {},
    )
