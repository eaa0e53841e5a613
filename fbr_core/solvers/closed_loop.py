"""Plant + controller: the closed-loop simulation.

The loop reads as the three lines of any control textbook::

    m = sensor.measure(x_plant, S_in)        # the controller's view of the plant
    F = digital.clip(controller.law(m))      # the flow asked for, within [Fmin, Fmax]
    x_plant' = plant.rhs(x_plant, F, S_in)   # the plant, any discretisation

The plant (a :class:`~fbr_core.system.DiscreteSystem`) is not the
controller's model: the sensor interpolates the plant's profile at the
controller's own nodes (see :class:`~fbr_core.control.sensor.Sensor`).

* Continuous controller (Ts = 0): one ODE for the joint state
  ``[x_plant, x_controller]``, integrated by LSODA for a collocation plant
  (a few dozen states; a segment that fails or crosses the controller's
  guard is redone by DOP853 with the guard as a terminal event) or by BDF
  with the joint sparsity pattern for a finite-difference plant (stiff),
  split at every breakpoint of the inlet and the setpoint.
* Sampled controller (Ts > 0): at each t_k = k Ts the sensor is read (with
  noise and delay), F_k is computed, clipped and held; over [t_k, t_k+1) the
  plant and the controller's own states are integrated together with the
  measurements held (the controller's ODEs are thus discretised exactly for
  held inputs, and the loop tends to the continuous one as Ts -> 0).  On a
  finite-difference plant (banded in node-major order) the held segments are
  integrated by :class:`~fbr_core.solvers.radau.BandedRadau`, which keeps its
  step size from one sample to the next (BDF would restart at order 1 at
  every sample: about 25 steps per 0.5-h sample on 400 cells); a segment it
  cannot do is redone by BDF.  A
  discrete-time controller (one with the contract's sample update ``update``,
  :mod:`fbr_core.control.base`) has its states updated at each sample once F_k is known
  (e.g. F_{k-1} := F_k, the flow applied); it runs sampled only.
* A sampled loop may also have a pump rate limit (``Digital.rate``), an
  analyser that drifts or drops out (:class:`~fbr_core.control.faults.AnalyserFaults`:
  without a new reading the controller holds or predicts, its ``dropout``
  item) and a plant whose parameters change during the run
  (:class:`~fbr_core.solvers.plant_schedule.PlantSchedule`), on the compiled
  and on the Python kernel alike.

:class:`ClosedLoop` is the loop as an object with named steps (one
integration segment, one sample, the result); :func:`simulate_closed_loop`
builds it and runs it.  The linearised verdict of the same loop is
:func:`fbr_core.loops.loop_spectrum.closed_loop_spectrum`.
"""

from __future__ import annotations

import bisect
import functools
import itertools
import time
import warnings
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.integrate import ODEintWarning, odeint, solve_ivp

from fbr_core.control.base import updates_at_samples
from fbr_core.control.digital import Digital
from fbr_core.control.faults import DROPOUT_BEHAVIOURS, AnalyserFaults
from fbr_core.control.sensor import Sensor
from fbr_core.errors import SimulationError
from fbr_core.inputs import Inputs
from fbr_core.results import SimulationResult
from fbr_core.cancel import checkpoint
from fbr_core.solvers.kernels import fused_rhs
from fbr_core.compiled.plant import CompiledRadau, compiled_plant
from fbr_core.solvers.radau import BandedRadau
from fbr_core.solvers.plant_schedule import PlantSchedule
from fbr_core.solvers.switched import integrate_switched
from fbr_core.solvers.open_loop import (
    DEFAULT_ATOL,
    DEFAULT_RTOL,
    build_result,
    output_times,
    segment_affine,
    segment_inlet,
    segment_input,
)
from fbr_core.system import DiscreteSystem

__all__ = ["ClosedLoop", "SolverOptions", "simulate_closed_loop"]

#: the failure modes of a run: raise SimulationError, or return the run up to the failure
ON_FAILURE = ("raise", "truncate")


@dataclass(frozen=True)
class SolverOptions:
    """How the closed loop is integrated.

    Attributes
    ----------
    rtol : float
        Relative tolerance of the integrator (dimensionless).
    atol : float
        Absolute tolerance, in the units of the states (g/l for the
        concentrations; the controller's states in their own units).
    method : str
        "auto" (LSODA through :func:`scipy.integrate.odeint` for a dense
        plant, BDF for a sparse one; a sampled loop on a banded plant: banded
        Radau with its step carried across samples), "LSODA", or a
        :func:`solve_ivp` method.
    nz : int
        Points of the fine profile grid of the result, 0 <= z <= H.
    """

    rtol: float = DEFAULT_RTOL
    atol: float = DEFAULT_ATOL
    method: str = "auto"
    nz: int = 101

    def method_for(self, plant: DiscreteSystem) -> str:
        """The method that runs the loop on ``plant`` ("auto" resolved)."""
        if self.method != "auto":
            return self.method
        return "BDF" if plant.scheme.sparse else "LSODA"

    def ivp_method_for(self, plant: DiscreteSystem) -> str:
        """The :func:`solve_ivp` method of the segments LSODA does not run (redone, sampled, or all)."""
        meth = self.method_for(plant)
        if meth != "LSODA":
            return meth
        return "BDF" if plant.scheme.sparse else "DOP853"


def _breaks(funcs, t_end):
    pts = set()
    for f in funcs:
        pts.update(getattr(f, "breakpoints", ()))
    return sorted(b for b in pts if 0.0 < b < t_end)


def _joint_sparsity(plant: DiscreteSystem, nc: int, law_columns: np.ndarray | None):
    """Sparsity of d[x_plant', x_c']/d[x_plant, x_c]: the plant's, the controller's own block, and F's reach.

    ``law_columns`` are the plant-state columns the control law reads: F
    depends on them and acts on every flowing row and on the controller.
    None for a sampled loop, whose F and measurements are held between
    samples (no coupling through F at all).
    """
    n = plant.n
    P = sp.csr_matrix(plant.jac_sparsity)
    blocks = sp.block_diag([P, sp.csr_matrix(np.ones((nc, nc)))], format="csr")
    if law_columns is None:
        return (blocks != 0).astype(float)
    rows_F = np.arange(plant.network.n1 * plant.M, n + nc)
    cols = np.concatenate([np.asarray(law_columns, int), np.arange(n, n + nc)])
    R, C = np.meshgrid(rows_F, cols, indexing="ij")
    coupled = sp.csr_matrix((np.ones(R.size), (R.ravel(), C.ravel())), shape=(n + nc, n + nc))
    return ((blocks + coupled) != 0).astype(float)


def _law_columns(sensor: Sensor, controller, xc0: np.ndarray, m0: np.ndarray, r0: float) -> np.ndarray:
    """The plant-state columns the law reads: through the sensor, the measurements its value depends on.

    Exact from the controller's scalar kernel (its functionals) when it has
    one, else probed by perturbing each measurement at the start.
    """
    kernel = controller.scalar_kernel(sensor.n)
    if kernel is not None:
        used = np.any(np.asarray(kernel.weights) != 0, axis=0)
    else:
        F0 = float(controller.law(0.0, xc0, m0, r0))
        used = np.zeros(sensor.n, bool)
        for i in range(sensor.n):
            m = np.array(m0, float)
            m[i] += 1e-6 * max(1.0, abs(m[i]))
            used[i] = float(controller.law(0.0, xc0, m, r0)) != F0
    reach = sensor.state_matrix()[used]
    return np.nonzero(np.any(reach != 0, axis=0))[0]


class _Output:
    """The output grid of a run and its rows of the joint state filled so far.

    Parameters
    ----------
    t_out : ndarray (nt,)
        Output times, h.
    y0 : ndarray (n + nc,)
        The joint state at t = 0 (the first row).
    """

    def __init__(self, t_out: np.ndarray, y0: np.ndarray):
        self.t = t_out
        self.Y = np.empty((t_out.size, y0.size))
        self.Y[0] = y0
        self.filled = np.zeros(t_out.size, bool)
        self.filled[0] = True

    def pending(self, a: float, b: float):
        """Indices of the rows still to fill in (a, b] and the times to integrate to (b always last)."""
        idx = np.nonzero((self.t > a) & (self.t <= b) & ~self.filled)[0]
        t_eval = self.t[idx]
        if t_eval.size == 0 or t_eval[-1] < b:
            t_eval = np.append(t_eval, b)
        return idx, t_eval

    def store(self, idx: np.ndarray, rows: np.ndarray) -> None:
        """Fill rows ``idx`` with ``rows`` (one per index, in order; extra rows ignored)."""
        self.Y[idx] = rows[: idx.size]
        self.filled[idx] = True

    def prefix(self, keep: np.ndarray):
        """(t, Y) up to the first row not in ``keep`` (at least the first row)."""
        nf = int(np.argmin(keep)) if not keep.all() else keep.size
        nf = max(nf, 1)
        return self.t[:nf], self.Y[:nf]


class _Samples:
    """What a sampled controller saw and did at each of its K samples."""

    def __init__(self, K: int, nm: int):
        self.m = np.empty((K, nm))
        self.F = np.empty(K)
        self.r = np.empty(K)
        self.last = -1
        self.at_bound = 0

    def record(self, k: int, m: np.ndarray, F: float, r: float, at_bound: bool) -> None:
        self.m[k], self.F[k], self.r[k] = m, F, r
        self.last = k
        self.at_bound += int(at_bound)


class ClosedLoop:
    """A plant under a controller, integrated as in :func:`simulate_closed_loop`.

    Parameters
    ----------
    plant : DiscreteSystem
        The simulated plant.
    sensor : Sensor
        The controller's measurements on the plant.
    controller : Controller
        Follows the contract of :mod:`fbr_core.control.base`.
    inputs : Inputs
        The inlet concentrations (``inputs.F`` is ignored: the controller sets F).
    setpoint : callable
        S*(t), g/l, with optional ``breakpoints``.
    digital : Digital, optional
        Sampling period, noise, delay and flow bounds (default: continuous, unbounded).
    options : SolverOptions, optional
        Integrator, tolerances and profile grid (default: ``SolverOptions()``).
    fused : bool
        Continuous loop: use :func:`~fbr_core.solvers.kernels.fused_rhs` when it applies.
    faults : AnalyserFaults, optional
        The analyser's drift and dropouts (sampled loop only; default: none).
    plants : PlantSchedule, optional
        The plant by time (sampled loop only; its first system must be ``plant``); default ``plant`` throughout.

    After :meth:`run`, ``stats`` holds the integrators' counts (``nfev``,
    ``njev``, ``nlu``) summed over the segments.
    """

    def __init__(self, plant: DiscreteSystem, sensor: Sensor, controller, inputs: Inputs, setpoint,
                 digital: Digital | None = None, options: SolverOptions | None = None, fused: bool = True,
                 faults: AnalyserFaults | None = None, plants: PlantSchedule | None = None):
        self.plant, self.sensor, self.controller = plant, sensor, controller
        self.faults = AnalyserFaults() if faults is None else faults
        self.plants = PlantSchedule.constant(plant) if plants is None else plants
        self.inputs, self.setpoint = inputs, setpoint
        self.digital = Digital() if digital is None else digital
        self.options = SolverOptions() if options is None else options
        self.fused = fused
        self.n, self.nc = plant.n, controller.n_states
        self.discrete = updates_at_samples(controller)
        self._check_sampled_only()
        if self.discrete and not self.digital.sampled:
            raise ValueError(f"{controller.label} updates its states at samples (a discrete-time controller): "
                             "it needs a sampled loop, Ts > 0")
        self.method = self.options.method_for(plant)
        self.ivp_method = self.options.ivp_method_for(plant)
        self.ivp_kwargs = {}
        self.event = self._guard_event()
        # the current run (set by run): initial plant state, output buffer, joint state reached, counts;
        # a sampled run also keeps its samples, its noise generator and its dense history (for the delay)
        self.x0: np.ndarray | None = None
        self.out: _Output | None = None
        self.y: np.ndarray | None = None
        self.stats = {"nfev": 0, "njev": 0, "nlu": 0}
        self.samples: _Samples | None = None
        self.rng: np.random.Generator | None = None
        self.history: tuple[list, list] = ([], [])
        self.seen: dict[int, np.ndarray] = {}
        self.frozen = False  # a dropout under a holding controller: its states do not move until the next reading
        self.radau = self._banded_radau()

    def _check_sampled_only(self) -> None:
        """Refuse analyser faults or a plant schedule on a continuous loop, and a schedule not starting at the plant."""
        if self.plants.systems[0] is not self.plant:
            raise ValueError("the plant schedule's first system must be the loop's plant")
        if not self.digital.sampled and (not self.faults.none or len(self.plants.systems) > 1):
            raise ValueError("analyser faults and a plant schedule act on a sampled loop: set Ts > 0")
        behaviour = getattr(self.controller, "dropout", "hold")
        if self.faults.dropouts and behaviour not in DROPOUT_BEHAVIOURS:
            raise ValueError(f"{self.controller.label}: dropout must be one of {DROPOUT_BEHAVIOURS}, got {behaviour!r}")

    @property
    def label(self) -> str:
        return f"{self.plant.label} under {self.controller.label}"

    def measure(self, x_plant, t):
        """The sensor's reading of plant state(s) ``x_plant`` at time(s) ``t``, without noise or delay.

        Parameters
        ----------
        x_plant : ndarray
            Plant state (n,) or states (n, k), g/l.
        t : float or ndarray
            Time, h (k times with k states); the inlet concentrations the sensor may read are taken there.

        Returns
        -------
        ndarray
            The measurements (nm,) or (nm, k), g/l.
        """
        s_in = self.inputs.inlet_at(t)
        if np.ndim(t):
            s_in = s_in.reshape(np.size(t), -1)
        return self.sensor.measure(x_plant, s_in[..., self.sensor.component])

    # ---- one run -----------------------------------------------------------------------------------------

    def run(self, x0: np.ndarray, t_end: float, dt_out: float, xc0: np.ndarray | None = None,
            on_failure: str = "raise") -> SimulationResult:
        """Integrate from plant state ``x0`` (controller state ``xc0``) to ``t_end`` h, output every ``dt_out`` h.

        See :func:`simulate_closed_loop` for the arguments and the result.
        """
        if on_failure not in ON_FAILURE:
            raise ValueError(f"on_failure must be 'raise' or 'truncate', got {on_failure!r}")
        self.x0 = np.asarray(x0, float)
        if self.x0.shape != (self.n,):
            raise ValueError(f"x0 must have {self.n} entries for {self.plant.label}, got shape {self.x0.shape}")
        if xc0 is None:
            xc0 = self.controller.initial_state(self.measure(self.x0, 0.0), float(self.setpoint(0.0)))
        xc0 = np.asarray(xc0, float)
        if xc0.shape != (self.nc,):
            raise ValueError(f"xc0 must have {self.nc} entries for {self.controller.label}, got shape {xc0.shape}")
        if self.method in ("BDF", "Radau", "LSODA") and self.plant.scheme.sparse:
            cols = None if self.digital.sampled else _law_columns(
                self.sensor, self.controller, xc0, self.measure(self.x0, 0.0), float(self.setpoint(0.0)))
            self.ivp_kwargs["jac_sparsity"] = _joint_sparsity(self.plant, self.nc, cols)
        self.out = _Output(output_times(t_end, dt_out), np.concatenate([self.x0, xc0]))
        self.y = self.out.Y[0].copy()
        self.stats = {"nfev": 0, "njev": 0, "nlu": 0}
        start = time.perf_counter()
        failure = ""
        try:
            if self.digital.sampled:
                self._run_sampled(t_end)
            else:
                self._run_continuous(t_end)
            t_out, Y = self.out.t, self.out.Y
        except SimulationError as exc:
            if on_failure == "raise":
                raise
            failure = str(exc)
            t_out, Y = self.out.prefix(self._reached())
        return self._result(t_out, Y, failure, time.perf_counter() - start)

    def _reached(self) -> np.ndarray:
        """The output rows a failed run keeps: those filled (sampled: and held by a sample already taken)."""
        if not self.digital.sampled:
            return self.out.filled
        k = np.floor(self.out.t / self.digital.Ts + 1e-9).astype(int)
        return self.out.filled & (k <= self.samples.last)

    # ---- the continuous loop -----------------------------------------------------------------------------

    def _run_continuous(self, t_end: float) -> None:
        """One integration per interval between the breakpoints of the inlet and the setpoint."""
        edges = [0.0, *_breaks([*self.inputs.inlet, self.setpoint], t_end), t_end]
        make_fused = fused_rhs(self.plant, self.sensor, self.controller, self.digital) if self.fused else None
        for a, b in itertools.pairwise(edges):
            if b > a:
                setpoint = segment_input(self.setpoint, a, b)[0]
                if make_fused is not None:
                    fun = make_fused([segment_input(u, a, b)[0] for u in self.inputs.inlet], setpoint)
                else:
                    fun = self._loop_rhs(segment_inlet(self.inputs, a, b), setpoint)
                y_a = self.y
                try:
                    self.y, _ = self._integrate(fun, a, b, use_events=self.event is not None)
                except SimulationError:
                    switching = self.controller.switching(self.digital.Fmin, self.digital.Fmax)
                    if switching is None:
                        raise
                    # the saturated integrator chatters along a bound: the segment again, mode by mode
                    self.y = y_a
                    self.out.filled[(self.out.t > a) & (self.out.t <= b)] = False
                    self.y = integrate_switched(self, switching, segment_inlet(self.inputs, a, b), setpoint, a, b)

    def _loop_rhs(self, inlet, setpoint):
        """fun(t, y) of the continuous loop on one segment, assembled from the objects.

        ``inlet`` and ``setpoint`` are the segment's inputs (:func:`segment_inlet`, :func:`segment_input`).
        """
        plant, sensor, controller, clip = self.plant, self.sensor, self.controller, self.digital.clip
        n, comp = self.n, sensor.component

        def fun(t, y):
            checkpoint()  # these calls cost tens of microseconds: the plant is large
            x_plant, xc = y[:n], y[n:]
            x_in = inlet(t)
            m = sensor.measure(x_plant, x_in[comp])
            r = setpoint(t)
            F_law = controller.law(t, xc, m, r)
            F = clip(F_law)
            return np.concatenate([plant.rhs(t, x_plant, F, x_in), controller.derivative(t, xc, m, r, F, F_law)])

        return fun

    def _guard_event(self):
        """The controller's guard as a terminal event of :func:`solve_ivp`, or None without a guard."""
        guard = self.controller.guard
        if guard is None:
            return None
        n, measure = self.n, self.measure

        def event(t, y):
            return guard(t, y[n:], measure(y[:n], t))

        event.terminal = True
        event.direction = -1
        return event

    # ---- the sampled loop --------------------------------------------------------------------------------

    def _run_sampled(self, t_end: float) -> None:
        """At each sample: measure, law, clip and hold; between events: integrate with F and m held."""
        Ts = self.digital.Ts
        K = int(np.ceil(t_end / Ts - 1e-9))
        t_samp = np.arange(K) * Ts
        switches = [b for b in self.plants.breakpoints if 0.0 < b < t_end]
        edges = sorted(set(t_samp.tolist()) | set(_breaks(self.inputs.inlet, t_end)) | set(switches) | {float(t_end)})
        self.samples = _Samples(K, self.sensor.n)
        self.rng = self.digital.rng()
        self.history = ([], [])  # start times and dense solutions of the segments, for the analyser delay
        self.seen = {}  # the banded path: the plant state the analyser reads at sample k (with a delay)
        self.t_seen = t_samp - self.digital.delay
        if self.radau is not None:
            self.radau = self._banded_radau()
        k, held, base = -1, None, self.plant
        self.frozen = False
        try:
            for a, b in itertools.pairwise(edges):
                if k + 1 < K and abs(a - t_samp[k + 1]) <= 1e-9 * max(1.0, Ts):
                    k += 1
                    held = self.take_sample(k, a)
                if b > a:
                    self._switch_plant(self.plants.at(a))
                    self._hold(held, a, b)
        finally:
            self._switch_plant(base)

    def _switch_plant(self, system: DiscreteSystem) -> None:
        """Make ``system`` (of the plant schedule) the plant integrated from now on; its integrator keeps its step."""
        if system is self.plant:
            return
        self.plant = system
        if isinstance(self.radau, CompiledRadau):
            compiled = compiled_plant(system)
            if compiled is None:
                self.radau = self._banded_radau()
            else:
                self.radau.plant = compiled

    def take_sample(self, k: int, a: float):
        """Sample k at t = a h: read the sensor, apply the law and the bounds; what is held: (m, r, F, F_law).

        A discrete-time controller's ``update`` is applied here; an output row at t = a keeps the states just before it.

        Parameters
        ----------
        k : int
            Index of the sample (0 at t = 0).
        a : float
            Its time, h.

        Returns
        -------
        tuple
            ``(m, r, F, F_law)``: the measurements (g/l), the setpoint (g/l), the flow held until the next sample
            and the law's flow before the bounds (m^3/h).
        """
        digital, controller, n = self.digital, self.controller, self.n
        m = self.reading(k, a)
        r = float(self.setpoint(a))
        F_prev = digital.F_before if k == 0 else float(self.samples.F[k - 1])
        self.frozen = False
        if k > 0 and self.faults.dropped(a):
            if getattr(controller, "dropout", "hold") == "hold":
                self.frozen = True
                F = float(self.samples.F[k - 1])
                m = self.samples.m[k - 1]
                self.samples.record(k, m, F, r, F <= digital.Fmin or F >= digital.Fmax)
                return m, r, F, F
            m = np.asarray(controller.predicted_measurement(a, self.y[n:], self.samples.m[k - 1]), float)
        if controller.guard is not None:
            controller.check(a, self.y[n:], m)
        F_law = float(controller.law(a, self.y[n:], m, r))
        F = digital.limit(F_law, F_prev)
        self.samples.record(k, m, F, r, F <= digital.Fmin or F >= digital.Fmax)
        if self.discrete:
            self.y = np.concatenate([self.y[:n], controller.update(a, self.y[n:], m, r, F)])
        return m, r, F, F_law

    def reading(self, k: int, a: float) -> np.ndarray:
        """The analyser's reading at sample k, t = a h (g/l): the plant ``delay`` h earlier, drifted, with noise.

        The noise is drawn at every sample, a dropout's too, so that a run's noise does not depend on its faults.
        """
        digital, n = self.digital, self.n
        tau = a - digital.delay
        x_seen = self.y[:n] if digital.delay == 0 else self._plant_at(k, tau)
        m = self.measure(x_seen, max(tau, 0.0))
        if not self.faults.none:
            m = self.faults.apply(a, m)
        if digital.noise > 0:
            m = np.maximum(m + self.rng.normal(0.0, digital.noise, m.shape), 0.0)
        return m

    def _held_rhs(self, m: np.ndarray, r: float, F: float, F_law: float):
        """fun(t, y) of plant and controller with the measurements ``m``, setpoint ``r`` and flow ``F`` held."""
        plant, controller, inlet_at, n = self.plant, self.controller, self.inputs.inlet_at, self.n

        frozen = self.frozen

        def fun(t, y):
            checkpoint()
            dxc = np.zeros(y.size - n) if frozen else controller.derivative(t, y[n:], m, r, F, F_law)
            return np.concatenate([plant.rhs(t, y[:n], F, inlet_at(t)), dxc])

        if plant.scheme.sparse:
            fun.jac = self._held_jacobian(m, r, F, F_law)
        return fun

    def _held_jacobian(self, m: np.ndarray, r: float, F: float, F_law: float):
        """jac(t, y) of the held loop on a sparse plant: the plant's analytic Jacobian beside the controller's
        own block (by differences on its few states; plant and controller are not coupled while m and F are
        held), in place of SciPy's finite differences over the whole pattern (a quarter of the run's time)."""
        plant, controller, n, nc, frozen = self.plant, self.controller, self.n, self.nc, self.frozen

        def jac(t, y):
            xc = y[n:]
            if frozen:
                return sp.block_diag([plant.jacobian(y[:n], F), sp.csr_matrix((nc, nc))], format="csc")
            d0 = controller.derivative(t, xc, m, r, F, F_law)
            Jc = np.zeros((nc, nc))
            for j in range(nc):
                h = 1e-7 * max(1.0, abs(xc[j]))
                xp = xc.copy()
                xp[j] += h
                Jc[:, j] = (controller.derivative(t, xp, m, r, F, F_law) - d0) / h
            return sp.block_diag([plant.jacobian(y[:n], F), sp.csr_matrix(Jc)], format="csc")

        return jac

    def _hold(self, held, a: float, b: float) -> None:
        """Integrate the held loop over [a, b], keeping what the analyser reads later when it has a delay.

        ``held`` is :meth:`take_sample`'s (m, r, F, F_law).  On a banded plant the
        step size is carried over from the previous sample (:meth:`_hold_banded`);
        a segment it cannot do is done again by :meth:`_integrate`.
        """
        if self.radau is not None:
            try:
                self._hold_banded(held, a, b)
                return
            except (SimulationError, np.linalg.LinAlgError):
                self.radau = self._banded_radau()
        dense = self.digital.delay > 0
        if dense:
            self.history[0].append(a)
        self.y, sol = self._integrate(self._held_rhs(*held), a, b, dense=dense)
        if dense:
            self.history[1].append(sol.sol)

    @functools.cached_property
    def inverse_order(self) -> np.ndarray:
        """The permutation from the plant's node-major order back to its component-major one."""
        return np.argsort(self.plant.node_order)

    def _banded_radau(self) -> BandedRadau | CompiledRadau | None:
        """The sampled loop's plant integrator ("auto" method), or None (then :meth:`_integrate`).

        On the compiled kernel (:mod:`fbr_core.compiled`, every scheme: a dense operator in band storage) when
        the plant has one and every inlet is affine between its breakpoints; else :class:`BandedRadau` on the
        Python objects of a banded plant.
        """
        if not self.digital.sampled or self.options.method != "auto":
            return None
        compiled = compiled_plant(self.plant)
        if compiled is not None and all(segment_affine(u, 0.0, 1.0) is not None for u in self.inputs.inlet):
            return CompiledRadau(compiled, self.options.rtol, self.options.atol)
        bands = self.plant.band_widths
        return None if bands is None else BandedRadau(bands[0], bands[1], self.options.rtol, self.options.atol)

    def _hold_banded(self, held, a: float, b: float) -> None:
        """:meth:`_hold` on a banded plant: the plant (node-major) by Radau from the last step size.

        Plant and controller do not interact while m and F are held: the
        controller's own states (if any move) are integrated apart, by LSODA.
        """
        if isinstance(self.radau, CompiledRadau):
            self._hold_compiled(held, a, b)
            return
        m, r, F, F_law = held
        plant, n, radau = self.plant, self.n, self.radau
        perm, inlet = plant.node_order, segment_inlet(self.inputs, a, b)

        def fun(t, y):
            checkpoint()
            return plant.rhs_node_major(y, F, inlet(t))

        def jac(t, y):
            return plant.jacobian_banded(y, F)

        idx, t_eval = self.out.pending(a, b)
        ks = np.nonzero((self.t_seen > a) & (self.t_seen <= b))[0] if self.digital.delay > 0 else np.array([], int)
        rows = np.empty((t_eval.size, n + self.nc))
        inv = self.inverse_order
        counts = (radau.nfev, radau.njev, radau.nlu)
        radau.restart(fun, jac, a, self.y[:n][perm], b)
        i = j = 0
        while i < t_eval.size:
            radau.step()
            if not np.all(np.isfinite(radau.y)):
                raise SimulationError(f"{self.label}: the closed loop became non-finite before t = {b:g} h")
            stop = np.searchsorted(t_eval, radau.t, side="right")
            if stop > i:
                rows[i:stop, :n] = radau.dense(t_eval[i:stop])[:, inv]
                i = stop
            stop = np.searchsorted(self.t_seen[ks], radau.t, side="right") if ks.size else 0
            if stop > j:
                for k, x in zip(ks[j:stop], radau.dense(self.t_seen[ks[j:stop]])):
                    self.seen[int(k)] = x[inv]
                j = stop
        rows[-1, :n] = radau.y[inv]
        self.add_counts(radau.nfev - counts[0], radau.njev - counts[1], radau.nlu - counts[2])
        rows[:, n:] = self._controller_held(held, a, t_eval)
        self.out.store(idx, rows)
        self.y = rows[-1]

    def _hold_compiled(self, held, a: float, b: float) -> None:
        """:meth:`_hold_banded` on the compiled kernel: the whole interval in one call."""
        checkpoint()
        F, n, radau = held[2], self.n, self.radau
        idx, t_eval = self.out.pending(a, b)
        ks = np.nonzero((self.t_seen > a) & (self.t_seen <= b))[0] if self.digital.delay > 0 else np.array([], int)
        affine = [segment_affine(u, a, b) for u in self.inputs.inlet]
        inlet = (np.array([v for v, _ in affine]), np.array([s for _, s in affine]))
        counts = (radau.nfev, radau.njev, radau.nlu)
        at_eval, at_seen, y_end = radau.hold(F, inlet, a, b, self.y[:n][self.plant.node_order], t_eval,
                                             self.t_seen[ks])
        inv = self.inverse_order
        rows = np.empty((t_eval.size, n + self.nc))
        rows[:, :n] = at_eval[:, inv]
        rows[-1, :n] = y_end[inv]
        for k, x in zip(ks, at_seen):
            self.seen[int(k)] = x[inv]
        self.add_counts(radau.nfev - counts[0], radau.njev - counts[1], radau.nlu - counts[2])
        rows[:, n:] = self._controller_held(held, a, t_eval)
        self.out.store(idx, rows)
        self.y = rows[-1]

    def _controller_held(self, held, a: float, t_eval: np.ndarray) -> np.ndarray:
        """The controller's states at ``t_eval`` under the held (m, r, F, F_law), from ``self.y`` at t = a."""
        m, r, F, F_law = held
        controller, xc = self.controller, self.y[self.n:]
        if self.nc == 0:
            return np.empty((t_eval.size, 0))
        if self.frozen:
            return np.broadcast_to(xc, (t_eval.size, self.nc))
        if not np.any(controller.derivative(a, xc, m, r, F, F_law)) and self.discrete:
            return np.broadcast_to(xc, (t_eval.size, self.nc))  # a discrete-time law's states move at samples only
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ODEintWarning)
            rows, info = odeint(lambda t, x: controller.derivative(t, x, m, r, F, F_law), xc,
                                np.concatenate(([a], t_eval)), rtol=self.options.rtol, atol=self.options.atol,
                                full_output=True, tfirst=True, mxstep=50000)
        if info["message"] != "Integration successful." or not np.all(np.isfinite(rows)):
            raise SimulationError(f"{self.label}: the controller's states could not be integrated after t = {a:g} h")
        self.add_counts(int(info["nfe"][-1]), int(info["nje"][-1]), int(info["nje"][-1]))
        return rows[1:]

    def _plant_at(self, k: int, tau: float) -> np.ndarray:
        """The plant state the analyser reads at sample k, at time ``tau`` h (the initial state before t = 0)."""
        if tau <= 0.0:
            return self.x0
        if k in self.seen:
            return self.seen.pop(k)
        starts, sols = self.history
        j = bisect.bisect_right(starts, tau) - 1
        return sols[j](tau)[: self.n]

    # ---- one segment -------------------------------------------------------------------------------------

    def _integrate(self, fun, a: float, b: float, dense: bool = False, use_events: bool = False):
        """Integrate ``fun`` over [a, b] from ``self.y``, filling the output rows; (y(b), solution or None)."""
        checkpoint()
        if self.method == "LSODA" and not self.digital.sampled:
            yb = self._integrate_lsoda(fun, a, b, use_events)
            if yb is not None:
                return yb, None
        return self._integrate_ivp(fun, a, b, dense, use_events)

    def _integrate_lsoda(self, fun, a: float, b: float, use_events: bool):
        """LSODA's step loop in compiled code; None when the segment must be redone by :meth:`_integrate_ivp`.

        It is redone when LSODA fails, when a row is not finite, or (``use_events``)
        when an output row violates the controller's guard.
        """
        opts = self.options
        idx, t_eval = self.out.pending(a, b)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ODEintWarning)
            with np.errstate(all="ignore"):
                rows, info = odeint(fun, self.y, np.concatenate(([a], t_eval)), rtol=opts.rtol, atol=opts.atol,
                                    tcrit=[b], full_output=True, tfirst=True, mxstep=50000)
        rows = rows[1:]
        if info["message"] != "Integration successful." or not np.all(np.isfinite(rows)):
            return None
        if use_events and self._guard_crossed(t_eval, rows):
            return None
        self.add_counts(int(info["nfe"][-1]), int(info["nje"][-1]), int(info["nje"][-1]))
        self.out.store(idx, rows)
        return rows[-1]

    def _guard_crossed(self, t: np.ndarray, rows: np.ndarray) -> bool:
        """Whether the controller's guard is <= 0 at any of the joint states ``rows`` (nt, n + nc) at times ``t``."""
        n = self.n
        return bool(np.any(self.controller.guard(t, rows[:, n:].T, self.measure(rows[:, :n].T, t)) <= 0))

    def _integrate_ivp(self, fun, a: float, b: float, dense: bool, use_events: bool):
        """:func:`solve_ivp` over [a, b]; raises :class:`SimulationError` where the loop fails."""
        opts, n = self.options, self.n
        idx, t_eval = self.out.pending(a, b)
        kwargs = self.ivp_kwargs
        if getattr(fun, "jac", None) is not None and self.ivp_method in ("BDF", "Radau"):
            kwargs = {**kwargs, "jac": fun.jac}
        sol = solve_ivp(fun, (a, b), self.y, method=self.ivp_method, t_eval=t_eval, rtol=opts.rtol, atol=opts.atol,
                        dense_output=dense, events=self.event if use_events else None, **kwargs)
        self.add_counts(sol.nfev, sol.njev, sol.nlu)
        ys = np.reshape(np.asarray(sol.y, float), (self.y.size, -1))  # SciPy gives [] when no t_eval was reached
        self.out.store(idx[: ys.shape[1]], ys.T)
        if sol.status == 1:  # the guard's event: the controller raises its own error
            te, ye = float(sol.t_events[0][0]), sol.y_events[0][0]
            self.controller.check(te, ye[n:], self.measure(ye[:n], te))
        if sol.status != 0 or ys.shape[1] != t_eval.size:
            raise SimulationError(
                f"{self.label}: the integrator ({self.ivp_method}) gave up between t = {a:g} h "
                f"and {b:g} h: {sol.message}; the loop may be unstable: change the controller's tuning")
        yb = ys[:, -1]
        if not np.all(np.isfinite(yb)):
            raise SimulationError(f"{self.label}: the closed loop became non-finite before t = {b:g} h")
        return yb, sol

    def add_counts(self, nfev: int, njev: int, nlu: int) -> None:
        """Add one integration's counts to ``stats``: right-hand-side and Jacobian evaluations, LU factorisations."""
        self.stats["nfev"] += nfev
        self.stats["njev"] += njev
        self.stats["nlu"] += nlu

    # ---- the result --------------------------------------------------------------------------------------

    def _controls(self, t_out: np.ndarray, Y: np.ndarray):
        """(m, r, F, samples, samples at a bound) at the output times: recomputed (Ts = 0) or held (Ts > 0)."""
        digital = self.digital
        if digital.sampled:
            held = self.samples
            idx = np.clip(np.floor(t_out / digital.Ts + 1e-9).astype(int), 0, held.F.size - 1)
            return held.m[idx].T, held.r[idx], held.F[idx], held.F.size, held.at_bound
        M = self.measure(Y[:, : self.n].T, t_out)
        R = np.asarray(self.setpoint(t_out), float) * np.ones(t_out.size)
        F = digital.clip(self.controller.law(t_out, Y[:, self.n :].T, M, R))
        return M, R, F, 0, int(np.sum((F <= digital.Fmin) | (F >= digital.Fmax)))

    def _result(self, t_out: np.ndarray, Y: np.ndarray, failure: str, wall: float) -> SimulationResult:
        """The run as a :class:`SimulationResult` (see :func:`simulate_closed_loop`)."""
        opts, Xc = self.options, Y[:, self.n :]
        M, R, F_out, n_samples, n_bound = self._controls(t_out, Y)
        sig = {"S_star": R}
        for key, val in self.controller.signals(Xc.T, M, R).items():
            sig[key] = np.asarray(val, float) * np.ones(t_out.size)
        method = {BandedRadau: "Radau (banded)", CompiledRadau: "Radau (banded, compiled)"}.get(type(self.radau),
                                                                                             self.method)
        info = {"wall_time": wall, "method": method, "rtol": opts.rtol, "atol": opts.atol, "Ts": self.digital.Ts,
                "samples": n_samples, "samples_at_bound": n_bound, "failure": failure, **self.stats}
        res = build_result(self.plant, self.inputs, t_out, Y[:, : self.n], nz=opts.nz, F_values=F_out, extra=sig,
                           info=info)
        res.label = self.label + (f", Ts={self.digital.Ts:g} h" if self.digital.sampled else "")
        res.info["controller_states"] = Xc
        return res


def simulate_closed_loop(plant: DiscreteSystem, sensor: Sensor, controller, inputs: Inputs, setpoint,
                         x0: np.ndarray, t_end: float, dt_out: float, digital: Digital = Digital(), *,  # noqa: B008 (frozen)
                         rtol: float = DEFAULT_RTOL, atol: float = DEFAULT_ATOL, method: str = "auto",
                         nz: int = 101, xc0: np.ndarray | None = None, on_failure: str = "raise",
                         fused: bool = True, faults: AnalyserFaults | None = None,
                         plants: PlantSchedule | None = None) -> SimulationResult:
    """Simulate the plant under ``controller``.

    Parameters
    ----------
    plant : DiscreteSystem
        The simulated plant.
    sensor : Sensor
        The controller's measurements on the plant (its node positions).
    controller : Controller
        A controller following the contract of :mod:`fbr_core.control.base`.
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
        Integrator tolerances (see :class:`SolverOptions`).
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
        right-hand side of :mod:`fbr_core.solvers.kernels` when it applies (a
        collocation plant, the digester's kinetics, a controller with a
        scalar kernel); False assembles every call from the objects (the
        reference the fused path is tested against).
    faults : AnalyserFaults, optional
        Sampled loop: the analyser's gain drift and dropouts (default: none).
    plants : PlantSchedule, optional
        Sampled loop: the plant by time, its first system ``plant`` (a
        parameter disturbance the controller does not see); default ``plant``.

    Returns
    -------
    SimulationResult
        The plant's trajectory; ``F`` is the applied flow; ``signals`` holds
        ``S_star`` and the controller's signals; ``info`` the solver
        statistics, the sample count and the number of samples at a bound.
    """
    loop = ClosedLoop(plant, sensor, controller, inputs, setpoint, digital,
                      SolverOptions(rtol=rtol, atol=atol, method=method, nz=nz), fused=fused, faults=faults,
                      plants=plants)
    return loop.run(x0, t_end, dt_out, xc0=xc0, on_failure=on_failure)
