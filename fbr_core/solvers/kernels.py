"""Fused right-hand side of the continuous closed loop: plant, sensor and controller in one call.

:func:`fbr_core.closed_loop.simulate_closed_loop` reads as
``m = sensor.measure(x)``, ``F = clip(controller.law(m))``,
``x' = plant.rhs(x, F)``, ``xc' = controller.derivative(m, F)``: a dozen
small NumPy operations, each recomputing part of the same numbers (the
measurement vector, the outlet gradient G, the regressor).  LSODA calls it
about a thousand times per run on 13 numbers, so the interpreter's overhead
per operation is the whole cost.  :func:`fused_rhs` computes the same
numbers once per call:

* one matrix-vector product gives every linear functional of the state at
  once: the transport term ``D xi2`` of every flowing row and the
  functionals the controller reads (``weights @ L @ [S_in, S]``, composed
  with the sensor's interpolation ``L`` beforehand; the outlet Y and the
  gradient G for the linearizing law);
* the inlet terms, the kinetics (``network.float_sources``), the law, the
  flow bounds and the controller's dynamics in plain floats
  (``controller.scalar_kernel``).

It is the loop's private fast path (the public objects remain the
reference): available for a dense (collocation) plant whose network gives
``float_sources`` and a controller that gives a scalar kernel; otherwise
:func:`fused_rhs` returns None and the loop is assembled from the objects.

:func:`open_loop_rhs` is the same treatment of the open loop
(:func:`fbr_core.simulate.simulate` on a dense scheme): one product for
``D xi2``, the kinetics in floats.  On a finite-difference grid (25 to
thousands of nodes) the vectorised :meth:`DiscreteSystem.rhs` is the faster
one and no fast path is offered.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from fbr_core.system import DiscreteSystem

if TYPE_CHECKING:  # fbr_core.simulate imports this module, and the controllers import fbr_core.simulate
    from fbr_core.control.digital import Digital
    from fbr_core.control.sensor import Sensor

__all__ = ["fused_rhs", "open_loop_rhs"]


def fused_rhs(plant: DiscreteSystem, sensor: Sensor, controller, digital: Digital):
    """A builder of the closed loop's ``fun(t, y)`` per segment, or None when no fast path applies.

    Parameters
    ----------
    plant, sensor, controller, digital
        As for :func:`~fbr_core.closed_loop.simulate_closed_loop`.

    Returns
    -------
    callable or None
        ``make(inlet, setpoint) -> fun`` where ``inlet`` is a sequence of n2
        callables ``t -> float`` (g/l), ``setpoint`` a callable ``t -> float``
        (g/l), and ``fun(t, y)`` the derivative of the joint state
        ``y = [x_plant, x_controller]``, a list of n + n_states floats
        (the integrators convert it; building an ndarray per call would cost
        more).
    """
    net = plant.network
    fs = net.float_sources
    make_kernel = getattr(controller, "scalar_kernel", None)
    if fs is None or make_kernel is None or plant.scheme.sparse:
        return None
    kernel = make_kernel(sensor.n)
    if kernel is None:
        return None
    n1, n2, M, k, n, d0, A = plant._layout
    nc = controller.n_states
    L = np.eye(sensor.n) if sensor.identity else sensor.L
    fw = np.asarray(kernel.weights, float) @ L  # functionals of [S_in, S at the plant's nodes]
    nt = n2 * M
    # rows: D xi2 for every flowing component, then the controller's functionals (inlet terms added per call)
    lin = _transport_rows(plant, fw.shape[0], nc)
    lin[nt:, sensor._slice] = fw[:, 1:]
    d0l, fwin, comp = d0.tolist(), fw[:, 0].tolist(), sensor.component
    blocks = [(c, c * M, (c + 1) * M) for c in range(n2)]
    law, derivative = kernel.law, kernel.derivative
    dot = lin.dot  # ndarray.dot: a third less overhead than the @ operator on these small arrays
    functionals = _functionals(nt, fwin)
    Fmin, Fmax = float(digital.Fmin), float(digital.Fmax)

    def make(inlet, setpoint):
        inlet = tuple(inlet)
        if n2 > 1:
            def fun(t, y):
                v = y.tolist()
                a = dot(y).tolist()
                sins = [f(t) for f in inlet]
                meas = functionals(a, sins[comp])
                xc = v[n:]
                r = setpoint(t)
                Fl = law(xc, meas, r)
                F = Fmin if Fl < Fmin else (Fmax if Fl > Fmax else Fl)  # digital.clip; NaN stays NaN
                q = -(F / A)
                out, s2 = fs(v[:k], v[k:n])
                for c, lo, hi in blocks:
                    sc = sins[c]
                    out += [(g + w * sc) * q + s for g, w, s in zip(a[lo:hi], d0l, s2[lo:hi])]
                out += derivative(xc, meas, r, F, Fl)
                return out  # a list: odeint and solve_ivp convert it, cheaper than np.array here

            return fun

        inlet0 = inlet[0]

        def fun(t, y):  # one flowing component: the same without the per-component loop
            v = y.tolist()
            a = dot(y).tolist()
            sm = inlet0(t)
            meas = functionals(a, sm)
            xc = v[n:]
            r = setpoint(t)
            Fl = law(xc, meas, r)
            F = Fmin if Fl < Fmin else (Fmax if Fl > Fmax else Fl)  # digital.clip; NaN stays NaN
            q = -(F / A)
            out, s2 = fs(v[:k], v[k:n])
            out += [(g + w * sm) * q + s for g, w, s in zip(a, d0l, s2)]  # zip stops at the M transport rows
            out += derivative(xc, meas, r, F, Fl)
            return out

        return fun

    return make


def _functionals(nt: int, fwin: list):
    """``(a, s_in) -> [a[nt + i] + fwin[i] * s_in]``: the controller's functionals with their inlet terms.

    Written out for one and two functionals (the PI and the linearizing law),
    which saves a comprehension per call of the right-hand side.
    """
    if len(fwin) == 1:
        (w0,) = fwin
        return lambda a, sm: [a[nt] + w0 * sm]
    if len(fwin) == 2:
        w0, w1 = fwin
        g1 = nt + 1
        return lambda a, sm: [a[nt] + w0 * sm, a[g1] + w1 * sm]
    return lambda a, sm: [g + w * sm for g, w in zip(a[nt:], fwin)]


def open_loop_rhs(system: DiscreteSystem):
    """A builder of the open loop's ``fun(t, y)`` per segment, or None when no fast path applies.

    Parameters
    ----------
    system : DiscreteSystem
        A dense (collocation) discretisation whose network gives ``float_sources``.

    Returns
    -------
    callable or None
        ``make(flow, inlet) -> fun`` where ``flow`` is a callable ``t -> F``
        (m^3/h), ``inlet`` a sequence of n2 callables ``t -> float`` (g/l),
        and ``fun(t, y)`` equals ``system.rhs(t, y, flow(t), [f(t) for f in
        inlet])`` as a list of n floats.
    """
    fs = system.network.float_sources
    if fs is None or system.scheme.sparse:
        return None
    n1, n2, M, k, n, d0, A = system._layout
    dot, d0l = _transport_rows(system).dot, d0.tolist()
    blocks = [(c * M, (c + 1) * M) for c in range(n2)]

    def make(flow, inlet):
        inlet = tuple(inlet)
        if n2 > 1:
            def fun(t, y):
                v = y.tolist()
                a = dot(y).tolist()
                q = -(flow(t) / A)
                out, s2 = fs(v[:k], v[k:])
                for f, (lo, hi) in zip(inlet, blocks):
                    sc = f(t)
                    out += [(g + w * sc) * q + s for g, w, s in zip(a[lo:hi], d0l, s2[lo:hi])]
                return out

            return fun

        inlet0 = inlet[0]

        def fun(t, y):
            v = y.tolist()
            a = dot(y).tolist()
            sm = inlet0(t)
            q = -(flow(t) / A)
            out, s2 = fs(v[:k], v[k:])
            out += [(g + w * sm) * q + s for g, w, s in zip(a, d0l, s2)]
            return out

        return fun

    return make


def _transport_rows(system: DiscreteSystem, extra_rows: int = 0, extra_cols: int = 0) -> np.ndarray:
    """``(n2 M + extra_rows, n + extra_cols)`` matrix whose first n2 M rows give ``D xi2`` of every flowing component."""
    n1, n2, M, k, n, d0, A = system._layout
    lin = np.zeros((n2 * M + extra_rows, n + extra_cols))
    D = np.asarray(system._D, float)
    for c in range(n2):
        lin[c * M : (c + 1) * M, k + c * M : k + (c + 1) * M] = D
    return lin
