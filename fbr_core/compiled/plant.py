"""A discretised plant on the compiled kernel: its right-hand side, its banded Jacobian and held intervals by Radau.

:func:`compiled_plant` gives the :class:`CompiledPlant` of a
:class:`~fbr_core.system.DiscreteSystem` whose network has
:class:`~fbr_core.model.network.RateExpressions`, whatever its scheme: a
banded operator (finite differences) is kept as its diagonals, a dense one
(collocation, globally or on elements) as its nonzero diagonals, so that
the node-major Jacobian is in band storage in every case (full for global
collocation).  Otherwise, or when the kernel mode is "python", None, and
the callers take the Python path.
"""

from __future__ import annotations

import time
import weakref

import numpy as np

from fbr_core.compiled import mode
from fbr_core.compiled.codegen import kernel_module, report_compile
from fbr_core.errors import SimulationError
from fbr_core.system import DiscreteSystem

__all__ = ["CompiledPlant", "CompiledRadau", "compiled_network", "compiled_plant", "STATUS"]

#: what radau_segment's status codes mean
STATUS = {0: "done", 1: "more", 2: "the step size fell below its minimum", 3: "the state became non-finite",
          4: "a singular Newton matrix"}


class CompiledPlant:
    """The compiled kernel of one discretised plant (node-major state, as :meth:`DiscreteSystem.rhs_node_major`).

    Parameters
    ----------
    system : DiscreteSystem
        A plant whose network has rate expressions (any scheme).
    module
        Its network's compiled module (:func:`fbr_core.compiled.codegen.kernel_module`).
    """

    def __init__(self, system: DiscreteSystem, module):
        net, op = system.network, system.transport_operator
        n1, n2, M, _, n = system.layout
        bands = [group.bands if group.bands is not None else diagonals(group.D) for _, group in op.groups]
        ml, mu = band_widths(bands, n1 + n2)
        bk, bg, boff, data = [], [], [], []
        for g, group_bands in enumerate(bands):
            for k, d in group_bands:
                bk.append(k)
                bg.append(g)
                boff.append(sum(len(x) for x in data))
                data.append(np.asarray(d, float))
        d0 = np.array([np.asarray(group.d0, float) for _, group in op.groups])
        flow = np.array([fs for fs, _ in op.groups], np.bool_)
        K = np.ascontiguousarray(np.vstack([net.K1, net.K2]), float)
        # no reference to the system: the plants are kept in a WeakKeyDictionary by their system, which a value
        # holding its key would keep alive for ever
        self.label, self.module, self.n = system.label, module, n
        self.ml, self.mu = int(ml), int(mu)
        self.plant = (n1, n2, M, self.ml, self.mu, np.array(bk, np.int64), np.array(bg, np.int64),
                      np.array(boff, np.int64), np.concatenate(data), np.ascontiguousarray(d0), flow,
                      float(net.A), np.array(net.expressions.values, float), K)
        self._zeros = np.zeros(n2)

    def rhs(self, t: float, y: np.ndarray, F: float, xi2_in) -> np.ndarray:
        """d y/dt (node-major), g/l/h, at flow F (m^3/h) and inlet concentrations ``xi2_in`` (n2,), g/l."""
        out = np.empty(self.n)
        self.module.plant_rhs(float(t), np.ascontiguousarray(y, float), out, self.plant, float(F),
                              np.asarray(xi2_in, float), self._zeros, 0.0)
        return out

    def jacobian_banded(self, y: np.ndarray, F: float) -> np.ndarray:
        """d(rhs)/dy in LAPACK band storage, shape (ml + mu + 1, n), as :meth:`DiscreteSystem.jacobian_banded`."""
        JT = np.empty((self.n, self.ml + self.mu + 1))
        self.module.plant_jacobian(np.ascontiguousarray(y, float), JT, self.plant, float(F))
        return JT.T

    def segment(self, F: float, inlet: tuple, a: float, b: float, y: np.ndarray, hs: np.ndarray,
                counts: np.ndarray, rtol: float, atol: float, t_eval: np.ndarray, t_seen: np.ndarray):
        """Integrate over [a, b] at flow F with the inlet ``inlet = (value at a, slope)`` (g/l, g/l/h).

        ``y`` (node-major) is advanced in place; ``hs`` carries the step size
        from one interval to the next, ``counts`` accumulates [nfev, njev, nlu,
        steps].  Returns ``(status, states at t_eval, states at t_seen)``
        (node-major rows); status 0 is success, otherwise :data:`STATUS` says
        what stopped it.
        """
        out_eval = np.empty((t_eval.size, self.n))
        out_seen = np.empty((t_seen.size, self.n))
        status = self.module.radau_segment(self.plant, float(F), inlet[0], inlet[1], float(a), float(b), y, hs,
                                           counts, float(rtol), float(atol), t_eval, out_eval, t_seen, out_seen)
        return status, out_eval, out_seen


def diagonals(D: np.ndarray) -> list:
    """A dense operator (M, M) as its nonzero diagonals ``[(k, d_k)]``, ``D[i, i - k] = d_k[min(i, i - k)]``.

    The storage of :attr:`fbr_core.system.LinearTransport.groups`' banded
    operators: global collocation gives every diagonal, collocation on
    elements only those within an element and its inlet node.
    """
    D = np.asarray(D, float)
    M = D.shape[0]
    out = []
    for k in range(-(M - 1), M):
        d = np.diagonal(D, -k).copy()
        if np.any(d != 0.0):
            out.append((k, d))
    return out


def band_widths(bands, c: int) -> tuple[int, int]:
    """(lower, upper) bandwidths of the node-major Jacobian with ``c`` components per node and these diagonals.

    The rule of :attr:`fbr_core.system.DiscreteSystem.band_widths`: a lag k
    between nodes is ``k c`` rows, and the kinetics couple the ``c``
    components of a node.
    """
    ks = [k for group in bands for k, _ in group] or [0]
    lo, hi = min(min(ks), 0), max(max(ks), 0)
    return max(hi * c, c - 1), max(-lo * c, c - 1)


_PLANTS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def compiled_plant(system: DiscreteSystem) -> CompiledPlant | None:
    """The :class:`CompiledPlant` of ``system``, or None when the Python path runs it.

    None when the kernel mode is "python" (:func:`fbr_core.compiled.kernel_mode`)
    or when the network has no rate expressions (a plug-in's network written in Python).
    """
    if mode() != "compiled" or system.network.expressions is None:
        return None
    plant = _PLANTS.get(system)
    if plant is None:
        plant = _PLANTS[system] = CompiledPlant(system, warmed_module(system.network.expressions))
    return plant


_WARM: set = set()


def warmed_module(expressions):
    """The compiled module of ``expressions``, its functions compiled (or loaded from the cache) once per process."""
    module = kernel_module(expressions)
    if id(module) not in _WARM:
        started = time.perf_counter()
        _warm_up(module, expressions)
        report_compile(module, started, ", ".join(expressions.names))
        _WARM.add(id(module))
    return module


def _warm_up(module, expressions) -> None:
    """Call every kernel once on a two-node plant of the network, with the argument types of a real run."""
    c, n2 = len(expressions.names), 1
    n1 = c - n2
    M = 2
    n = c * M
    plant = (n1, n2, M, c, c, np.array([0, 1], np.int64), np.array([0, 0], np.int64), np.array([0, 2], np.int64),
             np.array([1.0, 1.0, -1.0]), np.zeros((1, M)), np.array([True]), 1.0,
             np.array(expressions.values, float), np.zeros((c, len(expressions.rates))))
    y = np.ones(n)
    module.plant_rhs(0.0, y, np.empty(n), plant, 1.0, np.zeros(n2), np.zeros(n2), 0.0)
    module.plant_jacobian(y, np.empty((n, 2 * c + 1)), plant, 1.0)
    module.radau_segment(plant, 1.0, np.zeros(n2), np.zeros(n2), 0.0, 1e-3, y, np.full(3, np.nan),
                         np.zeros(4, np.int64), 1e-6, 1e-8, np.array([1e-3]), np.empty((1, n)), np.empty(0),
                         np.empty((0, n)))
    xi = np.ones((M + 1, c))
    module.characteristics_steps(xi, np.empty_like(xi), n1, np.ones((2, n2)), 0.1, 0, 1, np.array([0.0, 0.1]), 1,
                                 np.empty((2, c * M)), plant[12], plant[13])


def compiled_network(network):
    """``(module, parameter values, [K1; K2])`` of a network's compiled kernel, or None for the Python path.

    None when the kernel mode is "python" or the network has no rate expressions.
    """
    if mode() != "compiled" or network.expressions is None:
        return None
    K = np.ascontiguousarray(np.vstack([network.K1, network.K2]), float)
    return warmed_module(network.expressions), np.array(network.expressions.values, float), K


class CompiledRadau:
    """Radau IIA on a compiled plant for the held intervals of one sampled run, its step size kept across them.

    The counterpart of :class:`fbr_core.solvers.radau.BandedRadau` with the
    same algorithm and constants, each held interval one call into machine
    code.

    Parameters
    ----------
    plant : CompiledPlant
        The plant.
    rtol, atol : float
        Tolerances (``atol`` in g/l).
    """

    def __init__(self, plant: CompiledPlant, rtol: float, atol: float):
        self.plant, self.rtol, self.atol = plant, float(rtol), float(atol)
        self.hs = np.full(3, np.nan)  # h_abs, h_abs_old, error_norm_old (NaN: none yet)
        self.counts = np.zeros(4, np.int64)  # nfev, njev, nlu, steps

    nfev = property(lambda self: int(self.counts[0]))
    njev = property(lambda self: int(self.counts[1]))
    nlu = property(lambda self: int(self.counts[2]))
    nsteps = property(lambda self: int(self.counts[3]))

    def hold(self, F: float, inlet: tuple, a: float, b: float, y: np.ndarray, t_eval: np.ndarray,
             t_seen: np.ndarray):
        """Integrate the node-major state ``y`` over [a, b] at flow F (m^3/h), the inlet ``(value at a, slope)``.

        Returns
        -------
        (ndarray, ndarray, ndarray)
            The states at ``t_eval`` and at ``t_seen`` (node-major rows) and the state at b.

        Raises
        ------
        SimulationError
            When the integrator stops before b (the message says why).
        """
        y = np.array(y, float)
        status, at_eval, at_seen = self.plant.segment(F, inlet, a, b, y, self.hs, self.counts, self.rtol, self.atol,
                                                      np.ascontiguousarray(t_eval, float),
                                                      np.ascontiguousarray(t_seen, float))
        if status != 0:
            raise SimulationError(f"{self.plant.label}: Radau stopped between t = {a:g} h and {b:g} h: "
                                  f"{STATUS[status]}")
        return at_eval, at_seen, y
