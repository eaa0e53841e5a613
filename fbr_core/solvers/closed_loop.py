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

import bisect
import time
import warnings

import numpy as np
import scipy.sparse as sp
from scipy.integrate import ODEintWarning, odeint, solve_ivp

from fbr_core.control.digital import Digital
from fbr_core.control.sensor import Sensor
from fbr_core.errors import SimulationError
from fbr_core.inputs import Inputs
from fbr_core.results import SimulationResult
from fbr_core.solvers.kernels import fused_rhs
from fbr_core.solvers.open_loop import (
    DEFAULT_ATOL,
    DEFAULT_RTOL,
    build_result,
    output_times,
    segment_inlet,
    segment_input,
)
from fbr_core.system import DiscreteSystem

__all__ = ["simulate_closed_loop"]


def _breaks(funcs, t_end):
    pts = set()
    for f in funcs:
        pts.update(getattr(f, "breakpoints", ()))
    return sorted(b for b in pts if 0.0 < b < t_end)


def _joint_sparsity(plant: DiscreteSystem, sensor: Sensor, nc: int):
    n = plant.n
    P = sp.csr_matrix(plant.jac_sparsity)
    rows_F = np.arange(plant.network.n1 * plant.M, n + nc)
    cols = np.concatenate([sensor.state_columns(), np.arange(n, n + nc)])
    R, C = np.meshgrid(rows_F, cols, indexing="ij")
    dense = sp.csr_matrix((np.ones(R.size), (R.ravel(), C.ravel())), shape=(n + nc, n + nc))
    return ((sp.block_diag([P, sp.csr_matrix((nc, nc))]) + dense) != 0).astype(float)


def simulate_closed_loop(plant: DiscreteSystem, sensor: Sensor, controller, inputs: Inputs, setpoint,
                         x0: np.ndarray, t_end: float, dt_out: float, digital: Digital = Digital(), *,
                         rtol: float = DEFAULT_RTOL, atol: float = DEFAULT_ATOL, method: str = "auto",
                         nz: int = 101, xc0: np.ndarray | None = None, on_failure: str = "raise",
                         fused: bool = True) -> SimulationResult:
    """Simulate the plant under ``controller``.

    Parameters
    ----------
    plant : DiscreteSystem
        The simulated plant.
    sensor : Sensor
        The controller's measurements on the plant (its node positions).
    controller : object
        A controller following the contract of :mod:`fbr_core.controllers`.
    inputs : Inputs
        The inlet concentrations (``inputs.F`` is ignored: the controller sets F).
    setpoint : callable
        S*(t), g/l, with optional ``breakpoints``.
    x0 : ndarray (n,)
        Initial plant state.
    t_end, dt_out : float
        Horizon and output interval, h.
    digital : Digital
        Sampling period, noise, delay and flow bounds.
    rtol, atol : float
        Integrator tolerances.
    method : str
        "auto" (LSODA through :func:`scipy.integrate.odeint` for a dense plant,
        BDF for a sparse one), "LSODA", or a solve_ivp method.  LSODA runs the
        continuous loop; its segments that fail, or whose output rows violate
        the controller's guard, are redone by DOP853 with the guard as a
        terminal event, so failures are reported exactly as by DOP853.  A
        sampled loop (many short hold intervals, with dense output for the
        analyser delay) is integrated by DOP853 for a dense plant.
    nz : int
        Points of the fine profile grid.
    xc0 : ndarray, optional
        Initial controller state (default ``controller.initial_state``).
    on_failure : {"raise", "truncate"}
        What to do when the loop fails (the law becomes undefined, the
        integrator gives up): raise :class:`SimulationError`, or return the run
        up to the last output time reached with the message in ``info["failure"]``.
    fused : bool
        Continuous loop: evaluate plant, sensor and controller by the fused
        right-hand side of :mod:`fbr_core.fused` when it applies (a
        collocation plant, the digester's kinetics, the linearizing law or
        the PI); False assembles every call from the objects (the reference
        the fused path is tested against).

    Returns
    -------
    SimulationResult
        The plant's trajectory; ``F`` is the applied flow; ``signals`` holds
        ``S_star`` and the controller's signals; ``info`` the solver
        statistics, the sample count and the number of samples at a bound.
    """
    if on_failure not in ("raise", "truncate"):
        raise ValueError(f"on_failure must be 'raise' or 'truncate', got {on_failure!r}")
    n, nc = plant.n, controller.n_states
    comp = sensor.component
    failure = ""
    x0 = np.asarray(x0, float)
    if x0.shape != (n,):
        raise ValueError(f"x0 must have {n} entries for {plant.label}, got shape {x0.shape}")
    t_out = output_times(t_end, dt_out)
    meth = method if method != "auto" else ("BDF" if plant.scheme.sparse else "LSODA")
    ivp_meth = ("BDF" if plant.scheme.sparse else "DOP853") if meth == "LSODA" else meth
    clip = digital.clip
    m0 = sensor.measure(x0, inputs.inlet_at(0.0)[comp])
    r0 = float(setpoint(0.0))
    xc = controller.initial_state(m0, r0) if xc0 is None else np.asarray(xc0, float)
    kwargs = {}
    if meth in ("BDF", "Radau", "LSODA") and plant.scheme.sparse:
        kwargs["jac_sparsity"] = _joint_sparsity(plant, sensor, nc)
    stats = {"nfev": 0, "njev": 0, "nlu": 0}
    Y = np.empty((t_out.size, n + nc))
    Y[0] = np.concatenate([x0, xc])
    filled = np.zeros(t_out.size, bool)
    filled[0] = True
    y = Y[0].copy()
    start = time.perf_counter()

    guard = getattr(controller, "guard", None)
    events = None
    if guard is not None:
        def event(t, yy):
            xp = yy[:n]
            return guard(t, yy[n:], sensor.measure(xp, inputs.inlet_at(t)[comp]))

        event.terminal = True
        event.direction = -1
        events = event

    def integrate_lsoda(fun, a, b, use_events):
        # the step loop in compiled code; None when the segment must be redone by solve_ivp
        sel = np.nonzero((t_out > a) & (t_out <= b) & ~filled)[0]
        t_eval = t_out[sel]
        if t_eval.size == 0 or t_eval[-1] < b:
            t_eval = np.append(t_eval, b)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ODEintWarning)
            with np.errstate(all="ignore"):
                out, info = odeint(fun, y, np.concatenate(([a], t_eval)), rtol=rtol, atol=atol, tcrit=[b],
                                   full_output=True, tfirst=True, mxstep=50000)
        out = out[1:]
        if info["message"] != "Integration successful." or not np.all(np.isfinite(out)):
            return None
        if use_events:
            sin = inputs.inlet_at(t_eval).reshape(t_eval.size, -1)[:, comp]
            if np.any(guard(t_eval, out[:, n:].T, sensor.measure(out[:, :n].T, sin)) <= 0):
                return None
        stats["nfev"] += int(info["nfe"][-1])
        stats["njev"] += int(info["nje"][-1])
        stats["nlu"] += int(info["nje"][-1])
        Y[sel] = out[: sel.size]
        filled[sel] = True
        return out[-1]

    def integrate(fun, a, b, dense=False, use_events=False):
        if meth == "LSODA" and not digital.sampled:
            yb = integrate_lsoda(fun, a, b, use_events)
            if yb is not None:
                return yb, None
        sel = (t_out > a) & (t_out <= b) & ~filled
        t_eval = t_out[sel]
        if t_eval.size == 0 or t_eval[-1] < b:
            t_eval = np.append(t_eval, b)
        sol = solve_ivp(fun, (a, b), y, method=ivp_meth, t_eval=t_eval, rtol=rtol, atol=atol,
                        dense_output=dense, events=events if use_events else None, **kwargs)
        stats["nfev"] += sol.nfev
        stats["njev"] += sol.njev
        stats["nlu"] += sol.nlu
        idx = np.nonzero(sel)[0][: sol.y.shape[1]]
        Y[idx] = sol.y[:, : idx.size].T
        filled[idx] = True
        if sol.status == 1:
            te = float(sol.t_events[0][0])
            ye = sol.y_events[0][0]
            controller.check(te, ye[n:], sensor.measure(ye[:n], inputs.inlet_at(te)[comp]))
        if sol.status != 0 or sol.y.shape[1] != t_eval.size:
            raise SimulationError(
                f"{plant.label} under {controller.label}: the integrator ({ivp_meth}) gave up between t = {a:g} h "
                f"and {b:g} h: {sol.message}; the loop may be unstable: change the controller's tuning")
        yb = sol.y[:, -1]
        if not np.all(np.isfinite(yb)):
            raise SimulationError(f"{plant.label} under {controller.label}: the closed loop became non-finite "
                                  f"before t = {b:g} h")
        return yb, sol

    if not digital.sampled:
        edges = [0.0, *_breaks([*inputs.inlet, setpoint], t_end), t_end]

        seg = {}  # the inlet and the setpoint on the current segment (affine between breakpoints)

        def loop_fun(t, yy):
            xp, xcc = yy[:n], yy[n:]
            xin = seg["inlet"](t)
            m = sensor.measure(xp, xin[comp])
            r = seg["setpoint"](t)
            Fl = controller.law(t, xcc, m, r)
            F = clip(Fl)
            return np.concatenate([plant.rhs(t, xp, F, xin), controller.derivative(t, xcc, m, r, F, Fl)])

        # the same numbers in one pass of plain floats when plant, sensor and controller allow it
        make_fused = fused_rhs(plant, sensor, controller, digital) if fused else None
        try:
            for a, b in zip(edges[:-1], edges[1:]):
                if b > a:
                    seg["setpoint"] = segment_input(setpoint, a, b)[0]
                    if make_fused is not None:
                        fun = make_fused([segment_input(u, a, b)[0] for u in inputs.inlet], seg["setpoint"])
                    else:
                        seg["inlet"], fun = segment_inlet(inputs, a, b), loop_fun
                    y, _ = integrate(fun, a, b, use_events=events is not None)
        except SimulationError as exc:
            if on_failure == "raise":
                raise
            failure = str(exc)
            t_out, Y = _truncate(t_out, Y, filled)
        Xp, Xc = Y[:, :n], Y[:, n:]
        sin_out = inputs.inlet_at(t_out).reshape(t_out.size, -1)[:, comp]
        M = sensor.measure(Xp.T, sin_out)
        R = np.asarray(setpoint(t_out), float) * np.ones(t_out.size)
        F_out = clip(controller.law(t_out, Xc.T, M, R))
        n_samples, n_bound = 0, int(np.sum((F_out <= digital.Fmin) | (F_out >= digital.Fmax)))
    else:
        Ts = digital.Ts
        K = int(np.ceil(t_end / Ts - 1e-9))
        t_samp = np.arange(K) * Ts
        edges = sorted(set(t_samp.tolist()) | set(_breaks(inputs.inlet, t_end)) | {float(t_end)})
        rng = digital.rng()
        history_a: list = []
        history_sol: list = []
        held_m = np.empty((K, sensor.n))
        held_F = np.empty(K)
        held_r = np.empty(K)
        n_bound = 0
        k = -1
        need_dense = digital.delay > 0
        done = [-1]

        def plant_at(tau):
            if tau <= 0.0:
                return x0
            j = bisect.bisect_right(history_a, tau) - 1
            return history_sol[j](tau)[:n]

        def _sampled_loop():
            nonlocal y, k, n_bound, fun
            for a, b in zip(edges[:-1], edges[1:]):
                if k + 1 < K and abs(a - t_samp[k + 1]) <= 1e-9 * max(1.0, Ts):
                    k += 1
                    tau = a - digital.delay
                    xm = y[:n] if digital.delay == 0 else plant_at(tau)
                    m = sensor.measure(xm, inputs.inlet_at(max(tau, 0.0))[comp])
                    if digital.noise > 0:
                        m = np.maximum(m + rng.normal(0.0, digital.noise, m.shape), 0.0)
                    r = float(setpoint(a))
                    if guard is not None:
                        controller.check(a, y[n:], m)
                    Fl = float(controller.law(a, y[n:], m, r))
                    F = float(clip(Fl))
                    held_m[k], held_F[k], held_r[k] = m, F, r
                    done[0] = k
                    n_bound += int(F <= digital.Fmin or F >= digital.Fmax)

                    def fun(t, yy, m=m, r=r, F=F, Fl=Fl):
                        return np.concatenate([plant.rhs(t, yy[:n], F, inputs.inlet_at(t)),
                                               controller.derivative(t, yy[n:], m, r, F, Fl)])

                if b > a:
                    if need_dense:
                        history_a.append(a)
                    y, sol = integrate(fun, a, b, dense=need_dense)
                    if need_dense:
                        history_sol.append(sol.sol)
        try:
            _sampled_loop()
        except SimulationError as exc:
            if on_failure == "raise":
                raise
            failure = str(exc)
            keep = filled & (np.floor(t_out / Ts + 1e-9).astype(int) <= done[0])
            t_out, Y = _truncate(t_out, Y, keep)
        idx = np.clip(np.floor(t_out / Ts + 1e-9).astype(int), 0, K - 1)
        Xc = Y[:, n:]
        M = held_m[idx].T
        R = held_r[idx]
        F_out = held_F[idx]
        n_samples = K
    wall = time.perf_counter() - start
    sig = {"S_star": R}
    for key, val in controller.signals(Xc.T, M, R).items():
        sig[key] = np.asarray(val, float) * np.ones(t_out.size)
    res = build_result(plant, inputs, t_out, Y[:, :n], nz=nz, F_values=F_out, extra=sig,
                       info={"wall_time": wall, "method": meth, "rtol": rtol, "atol": atol, "Ts": digital.Ts,
                             "samples": n_samples, "samples_at_bound": n_bound, "failure": failure, **stats})
    res.label = f"{plant.label} under {controller.label}" + (f", Ts={digital.Ts:g} h" if digital.sampled else "")
    res.info["controller_states"] = Xc
    return res


def _truncate(t_out, Y, keep):
    """The longest prefix of the output grid whose rows are all in ``keep``."""
    nf = int(np.argmin(keep)) if not keep.all() else keep.size
    nf = max(nf, 1)
    return t_out[:nf], Y[:nf]
