"""Integrate a discretised system in time (open loop).

The integration is split at every breakpoint of the inputs (steps, ramp
corners) so that no discontinuity is stepped over; between breakpoints a
:class:`~fbr_core.inputs.Constant` or
:class:`~fbr_core.inputs.PiecewiseLinear` input is affine, so it is
evaluated from two precomputed numbers instead of a table look-up.

The default method ("auto") is LSODA (ODEPACK, through
:func:`scipy.integrate.odeint`): its step loop runs in compiled code and
calls Python only for the right-hand side and the Jacobian, and it switches
by itself between Adams (non-stiff) and BDF (stiff) formulas.  Collocation
systems get the dense analytical Jacobian; finite-difference systems are
integrated in node-major order, where their analytical Jacobian is banded
(lower bandwidth 2 for upwind1, 4 for upwind2 with one flowing component),
so each factorisation is O(n).

LSODA's tolerances are ``rtol = 1e-7``, ``atol = 1e-10`` g/l, chosen by
measurement (``benchmarks/time_error.py``): on every stable row of the
Figs 3-4 work-precision study its time-integration error of S_out
(relative RMS against a run at ``rtol = 1e-11``) is at most 1.3e-6, median
9e-8, below that of the previous default (solve_ivp DOP853 for
collocation, BDF for finite differences, at ``rtol = 1e-6``,
``atol = 1e-9``: median 2.2e-6, up to 8.1e-5) on every row; LSODA at
1e-6 would be less accurate than the old default on 10 of the 60 rows.
The solve_ivp methods remain available (``method = "DOP853"``, ``"BDF"``,
...) with their own defaults ``rtol = 1e-6``, ``atol = 1e-9``.
"""

from __future__ import annotations

import time
import warnings

import numpy as np
from scipy.integrate import ODEintWarning, odeint, solve_ivp

from fbr_core.compiled.plant import compiled_plant
from fbr_core.cancel import checkpoint
from fbr_core.errors import SimulationError
from fbr_core.inputs import Constant, Inputs, PiecewiseLinear
from fbr_core.results import SimulationResult
from fbr_core.solvers.kernels import open_loop_rhs
from fbr_core.system import DiscreteSystem

__all__ = ["DEFAULT_RTOL", "DEFAULT_ATOL", "LSODA_RTOL", "LSODA_ATOL", "output_times", "segment_affine", "segment_input", "simulate", "segment_inlet", "build_result"]

#: tolerances of the solve_ivp methods (``method`` other than "auto"/"LSODA"), relative and g/l
DEFAULT_RTOL = 1e-6


DEFAULT_ATOL = 1e-9


#: tolerances of LSODA, the default method, relative and g/l
LSODA_RTOL = 1e-7


LSODA_ATOL = 1e-10


def output_times(t_end: float, dt_out: float) -> np.ndarray:
    """Uniform output grid 0, dt_out, ..., t_end (t_end always included, as the last time exactly), h."""
    n = int(np.floor(t_end / dt_out + 1e-9))
    t = np.arange(n + 1) * dt_out
    if t_end - t[-1] > 1e-9 * max(1.0, t_end):
        t = np.append(t, t_end)
    else:  # n dt_out may round above t_end (7 * 0.1 = 0.7000000000000001): no segment would reach that row
        t[-1] = t_end
    return t


def _checked_times(times, t_end: float) -> np.ndarray:
    t = np.asarray(times, float)
    if t.ndim != 1 or t.size < 2 or t[0] != 0.0 or abs(t[-1] - t_end) > 1e-12 * max(1.0, t_end) \
            or np.any(np.diff(t) <= 0):
        raise ValueError(f"output times must increase strictly from 0 to t_end = {t_end!r} h")
    return t


def _choose_method(system: DiscreteSystem, method: str) -> str:
    return "LSODA" if method == "auto" else method


def segment_input(u, a: float, b: float):
    """``u`` restricted to the open interval (a, b) between two breakpoints, as a fast callable.

    A :class:`Constant` becomes its value and a :class:`PiecewiseLinear` input
    (affine on (a, b), since a and b enclose no breakpoint) becomes
    ``u0 + slope (t - a)``; any other callable is returned unchanged.

    Returns
    -------
    (callable, bool)
        ``f(t) -> float`` and whether f is constant on (a, b).
    """
    affine = segment_affine(u, a, b)
    if affine is None:
        return (lambda t: float(u(t))), False
    v0, slope = affine
    if slope == 0.0:
        return (lambda t: v0), True
    return (lambda t: v0 + slope * (t - a)), False


def segment_affine(u, a: float, b: float) -> tuple[float, float] | None:
    """``(u(a), slope)`` of an input that is affine on (a, b) (a :class:`Constant` or a :class:`PiecewiseLinear`
    between two breakpoints), None for any other callable; ``u(t) = u(a) + slope (t - a)`` there (slope per h)."""
    if isinstance(u, Constant):
        return float(u.value), 0.0
    if isinstance(u, PiecewiseLinear):
        t1, t2 = a + 0.25 * (b - a), a + 0.75 * (b - a)
        v1, v2 = float(u(t1)), float(u(t2))
        slope = (v2 - v1) / (t2 - t1)
        return (v1, 0.0) if slope == 0.0 else (v1 - slope * (t1 - a), slope)
    return None


def simulate(system: DiscreteSystem, inputs: Inputs, x0: np.ndarray, t_end: float, dt_out: float, *,
             rtol: float | None = None, atol: float | None = None, method: str = "auto", nz: int = 101,
             signals: dict | None = None, times: np.ndarray | None = None) -> SimulationResult:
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
    rtol, atol : float, optional
        Integrator tolerances (relative; absolute in g/l); default
        :data:`LSODA_RTOL`, :data:`LSODA_ATOL` for LSODA and
        :data:`DEFAULT_RTOL`, :data:`DEFAULT_ATOL` for the solve_ivp methods.
    method : str
        "auto" (= "LSODA", see the module docstring) or any
        :func:`scipy.integrate.solve_ivp` method.
    nz : int
        Number of points of the fine grid for the continuous profiles.
    signals : dict, optional
        Extra time series callables ``f(t) -> values`` to evaluate on the output grid.
    times : ndarray, optional
        The output times instead of the uniform grid of ``dt_out``, h: strictly increasing, from 0 to
        ``t_end`` (a plant log's rows).

    Returns
    -------
    SimulationResult
    """
    t_out = output_times(t_end, dt_out) if times is None else _checked_times(times, t_end)
    meth = _choose_method(system, method)
    if rtol is None:
        rtol = LSODA_RTOL if meth == "LSODA" else DEFAULT_RTOL
    if atol is None:
        atol = LSODA_ATOL if meth == "LSODA" else DEFAULT_ATOL
    x0 = np.asarray(x0, float)
    if x0.shape != (system.n,):
        raise ValueError(f"x0 must have {system.n} entries for {system.label}, got shape {x0.shape}")
    edges = [0.0, *inputs.breakpoints(t_end), t_end]
    X = np.empty((t_out.size, system.n))
    X[0] = x0
    done = 1  # rows of X filled so far
    x = x0
    stats = {"nfev": 0, "njev": 0, "nlu": 0}
    start = time.perf_counter()
    # a dense system without a compiled kernel: the right-hand side in plain floats (fbr_core.solvers.kernels)
    make_fast = open_loop_rhs(system) if meth == "LSODA" and compiled_plant(system) is None else None
    for a, b in zip(edges[:-1], edges[1:]):
        if b <= a:
            continue
        checkpoint()
        stop = max(done, int(np.searchsorted(t_out, b, side="right")))
        t_eval = t_out[done:stop]
        if t_eval.size == 0 or t_eval[-1] < b:
            t_eval = np.append(t_eval, b)
        if meth == "LSODA":
            Y = _lsoda_segment(system, inputs, x, a, b, t_eval, rtol, atol, stats, make_fast)
        else:
            Y = _solve_ivp_segment(system, inputs, x, a, b, t_eval, meth, rtol, atol, stats)
        X[done:stop] = Y[: stop - done]
        done = stop
        x = Y[-1]
        if not np.all(np.isfinite(x)):
            raise SimulationError(f"{system.label}: the solution became non-finite before t = {b:g} h")
    wall = time.perf_counter() - start
    if not np.all(np.isfinite(X)):
        raise SimulationError(f"{system.label}: the solution is not finite; the discretisation may be unstable")
    return build_result(system, inputs, t_out, X, nz=nz, signals=signals,
                        info={"wall_time": wall, "method": meth, "rtol": rtol, "atol": atol, **stats})


def segment_inlet(inputs: Inputs, a: float, b: float):
    """The inlet concentrations on the open interval (a, b) between breakpoints: ``f(t) -> (n2,)`` array, g/l.

    Built from :func:`segment_input`; a constant inlet returns one
    preallocated array (callers must not modify it).
    """
    ins = [segment_input(u, a, b) for u in inputs.inlet]
    if all(c for _, c in ins):
        const = np.array([f(a) for f, _ in ins], float)
        return lambda t: const
    fs = [f for f, _ in ins]
    return lambda t: np.array([f(t) for f in fs], float)


def _gave_up(system, meth, a, b, message):
    return SimulationError(
        f"{system.label}: the integrator ({meth}) gave up between t = {a:g} h and {b:g} h: {message}; "
        "loosen the tolerances, shorten the horizon or choose another discretisation"
    )


def _lsoda_segment(system, inputs, x, a, b, t_eval, rtol, atol, stats, make_fast=None):
    """Integrate (a, b] by LSODA; returns the states at t_eval, shape (len(t_eval), n).

    ``make_fast`` is :func:`fbr_core.solvers.kernels.open_loop_rhs` of a dense system, or None; without it
    the compiled kernel (:func:`~fbr_core.compiled.plant.compiled_plant`, banded storage also for a dense
    operator) when there is one, else the system's own banded or dense right-hand side and Jacobian.
    """
    Ff, F_const = segment_input(inputs.F, a, b)
    inlet = segment_inlet(inputs, a, b)

    compiled = compiled_plant(system) if make_fast is None else None
    bands = system.band_widths if compiled is None else (compiled.ml, compiled.mu)
    if bands is not None:
        perm = system.node_order
        y0 = x[perm]
        rhs, jac = system.rhs_node_major, system.jacobian_banded
        if compiled is not None:
            rhs, jac = (lambda y, F, xin: compiled.rhs(0.0, y, F, xin)), compiled.jacobian_banded
        extra = {"ml": bands[0], "mu": bands[1]}
    else:
        perm, y0, extra = None, x, {}
        rhs = lambda y, F, xin: system.rhs(0.0, y, F, xin)  # noqa: E731
        jac = lambda y, F: _dense(system.jacobian(y, F))  # noqa: E731
    if make_fast is not None:
        fun = make_fast(Ff, [segment_input(u, a, b)[0] for u in inputs.inlet])

        def dfun(t, y):
            checkpoint()
            return jac(y, Ff(t))
    elif F_const:
        F0 = Ff(a)

        def fun(t, y):
            if perm is not None:
                checkpoint()  # a large banded system: each call costs tens of microseconds or more
            return rhs(y, F0, inlet(t))

        def dfun(t, y):
            checkpoint()  # the Jacobian is evaluated every few steps: a withdrawn run stops within a few steps
            return jac(y, F0)
    else:
        def fun(t, y):
            if perm is not None:
                checkpoint()
            return rhs(y, Ff(t), inlet(t))

        def dfun(t, y):
            checkpoint()
            return jac(y, Ff(t))

    fun, dfun = _guarded(system, fun, dfun, x, inlet(a))
    tt = np.concatenate(([a], t_eval))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ODEintWarning)
        with np.errstate(all="ignore"):
            Y, info = odeint(fun, y0, tt, Dfun=dfun, rtol=rtol, atol=atol, tcrit=[b], full_output=True,
                             mxstep=50000, tfirst=True, **extra)
    if info["message"] != "Integration successful.":
        raise _gave_up(system, "LSODA", a, b, info["message"])
    stats["nfev"] += int(info["nfe"][-1])
    stats["njev"] += int(info["nje"][-1])
    stats["nlu"] += int(info["nje"][-1])
    Y = Y[1:]
    if perm is not None:
        # node-major (nt, M, c) -> component-major (nt, c, M)
        c = system.network.n1 + system.network.n2
        Y = Y.reshape(len(Y), system.M, c).transpose(0, 2, 1).reshape(len(Y), system.n)
    return Y


#: a run is stopped when a concentration falls below minus this many times the largest initial or inlet value
RUNAWAY = 1.0


def _guarded(system, fun, dfun, x0, xin):
    """``fun`` and ``dfun`` that stop the integration when the state runs away (or is no longer finite).

    An unstable or non-positivity-preserving discretisation can grow
    without bound; LSODA then takes ever smaller steps and the run would
    not end.  The state is checked at every Jacobian and every 64th
    right-hand side: a concentration below ``-RUNAWAY`` times the largest
    initial or inlet value (g/l) raises :class:`SimulationError` at once.
    """
    floor = -RUNAWAY * max(float(np.max(np.abs(x0))), float(np.max(np.abs(xin))), 1e-12)
    calls = [0]

    def check(t, y):
        lo = float(np.min(y))
        if not lo >= floor:
            raise SimulationError(
                f"{system.label}: the solution ran away (a concentration of {lo:.3g} g/l at t = {t:.3g} h; the "
                "scheme is not stable or not positivity-preserving on this grid); refine the grid (larger N or "
                "p), choose other alpha, beta, or use upwind1")

    def guarded_fun(t, y):
        calls[0] += 1
        if calls[0] % 64 == 0:
            check(t, y)
        return fun(t, y)

    def guarded_dfun(t, y):
        check(t, y)
        return dfun(t, y)

    return guarded_fun, guarded_dfun


def _solve_ivp_segment(system, inputs, x, a, b, t_eval, meth, rtol, atol, stats):
    """Integrate (a, b] by a solve_ivp method; returns the states at t_eval, shape (len(t_eval), n)."""
    Fseg, inseg = inputs.F, inputs

    def fun(t, y):
        checkpoint()
        return system.rhs(t, y, float(Fseg(t)), inseg.inlet_at(t))

    kwargs = {}
    if meth in ("BDF", "Radau"):
        kwargs["jac"] = lambda t, y: system.jacobian(y, float(Fseg(t)))
    sol = solve_ivp(fun, (a, b), x, method=meth, t_eval=t_eval, rtol=rtol, atol=atol, **kwargs)
    stats["nfev"] += sol.nfev
    stats["njev"] += sol.njev
    stats["nlu"] += sol.nlu
    if sol.status != 0 or sol.y.shape[1] != t_eval.size:
        raise _gave_up(system, meth, a, b, sol.message)
    return sol.y.T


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

    def profiles():
        return system.profile(xi1, None, z_fine), system.profile(xi2, inlet, z_fine, F)

    sig = {}
    for key, f in (signals or {}).items():
        sig[key] = np.asarray(f(t_out) if callable(f) else f, float) * np.ones(nt)
    if extra:
        sig.update(extra)
    return SimulationResult(
        t=t_out, xi1=xi1, xi2=xi2, inlet=inlet, F=F, nodes=np.asarray(system.scheme.nodes, float),
        z_fine=z_fine, profiles=profiles,
        fixed_names=net.fixed, flowing_names=net.flowing, label=system.label, signals=sig, info=info or {},
    )
