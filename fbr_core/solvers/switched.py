"""A continuous loop whose controller switches modes (a saturated integrator): integrated mode by mode.

Each mode is integrated by :func:`scipy.integrate.solve_ivp` with the
surfaces that end it as terminal events; at each switch the next mode is
chosen from the state (:class:`~fbr_core.control.switching.IntegralAntiWindup`),
so that a loop which chatters between freezing and integrating along a bound
follows the sliding motion instead.  A limit cycle between the bounds is
then integrated like any other trajectory, and a genuine blow-up still
fails (:class:`~fbr_core.errors.SimulationError`).
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from fbr_core.cancel import checkpoint
from fbr_core.control.switching import Mode
from fbr_core.errors import SimulationError

__all__ = ["integrate_switched", "MAX_SWITCHES"]

#: switches allowed over one segment before the loop is declared Zeno (switching without end)
MAX_SWITCHES = 20000
#: a mode that ends where it began is stepped through without events over this span, h
_NUDGE = 1e-7


def _point(loop, switching, inlet, setpoint, a: float, b: float):
    """point(t, y) -> (F_law, e, de, dy/dt in the mode), the loop's quantities at one joint state."""
    plant, sensor, ctrl, n = loop.plant, loop.sensor, loop.controller, loop.n
    comp, c_out = sensor.component, sensor.state_matrix()[-1]

    def setpoint_rate(t):
        h = 1e-6 * max(1.0, abs(t))
        lo, hi = max(a, t - h), min(b, t + h)
        return (float(setpoint(hi)) - float(setpoint(lo))) / (hi - lo) if hi > lo else 0.0

    def point(t, y, mode: Mode | None = None):
        x, xc = y[:n], y[n:]
        x_in = inlet(t)
        m = sensor.measure(x, x_in[comp])
        r = float(setpoint(t))
        F_law = float(ctrl.law(t, xc, m, r))
        e = r - float(m[-1])
        clipped = switching.clip(F_law)
        dx = plant.rhs(t, x, clipped, x_in)
        de = setpoint_rate(t) - float(c_out @ dx)
        if mode is None:
            return F_law, e, de, None
        F = switching.flow(mode, F_law)
        if F != clipped:  # sliding: the flow is the bound itself
            dx = plant.rhs(t, x, F, x_in)
        return F_law, e, de, np.concatenate([dx, [switching.rate(mode, e, de)]])

    return point


def _events(point, switching, mode: Mode, guard):
    """The terminal events of ``mode``: its surfaces (any direction) and the controller's guard."""
    k = len(switching.surfaces(mode, 0.0, 0.0, 0.0))
    out = []
    for i in range(k):
        def ev(t, y, i=i):
            F_law, e, de, _ = point(t, y)
            return switching.surfaces(mode, e, de, F_law)[i]
        ev.terminal = True
        out.append(ev)
    if guard is not None:
        out.append(guard)
    return out


def integrate_switched(loop, switching, inlet, setpoint, a: float, b: float) -> np.ndarray:
    """Integrate ``loop`` (a :class:`~fbr_core.solvers.closed_loop.ClosedLoop`) over [a, b] from ``loop.y``,
    mode by mode, filling its output rows; the joint state at ``b``.

    ``switching`` describes the controller's modes (its ``switching(Fmin, Fmax)``); ``inlet`` and ``setpoint``
    are the segment's inputs.  Raises :class:`SimulationError` when a mode's integration fails, the state
    stops being finite, or the loop switches more than :data:`MAX_SWITCHES` times.
    """
    if loop.controller.n_states != 1:
        raise ValueError("integrate_switched needs a controller with one integral state")
    point = _point(loop, switching, inlet, setpoint, a, b)
    opts, t, y = loop.options, a, loop.y.copy()
    switches = 0
    while t < b:
        checkpoint()
        F_law, e, de, _ = point(t, y)
        mode = switching.mode(e, de, F_law)
        events = _events(point, switching, mode, loop.event)
        idx, t_eval = loop.out.pending(t, b)
        sol = solve_ivp(lambda tt, yy, mode=mode: point(tt, yy, mode)[3], (t, b), y, method=loop.ivp_method,
                        t_eval=t_eval, rtol=opts.rtol, atol=opts.atol, events=events, **loop.ivp_kwargs)
        loop.add_counts(sol.nfev, sol.njev, sol.nlu)
        rows = np.asarray(sol.y, float).reshape(y.size, -1)
        loop.out.store(idx[: rows.shape[1]], rows.T)
        if sol.status == -1:
            raise SimulationError(f"{loop.label}: the integrator ({loop.ivp_method}) gave up at t = {sol.t[-1]:g} h "
                                  f"in the {mode.name} mode of the anti-windup: {sol.message}")
        if sol.status == 0:
            t, y = b, sol.y[:, -1]
        else:
            hit = next(i for i, te in enumerate(sol.t_events) if te.size)
            te, ye = float(sol.t_events[hit][0]), sol.y_events[hit][0]
            if loop.event is not None and hit == len(events) - 1:
                loop.controller.check(te, ye[loop.n:], loop.measure(ye[: loop.n], te))
            if te - t <= _NUDGE * max(1.0, t):  # no progress: step through the switch without events
                te = min(b, t + _NUDGE * max(1.0, t))
                step = solve_ivp(lambda tt, yy, mode=mode: point(tt, yy, mode)[3], (t, te), y,
                                 method=loop.ivp_method, rtol=opts.rtol, atol=opts.atol, **loop.ivp_kwargs)
                ye = step.y[:, -1]
            t, y = te, ye
            switches += 1
            if switches > MAX_SWITCHES:
                raise SimulationError(f"{loop.label}: the anti-windup switched more than {MAX_SWITCHES} times "
                                      f"between t = {a:g} h and {t:g} h (a Zeno loop)")
        if not np.all(np.isfinite(y)):
            raise SimulationError(f"{loop.label}: the closed loop became non-finite before t = {t:g} h")
    return y
