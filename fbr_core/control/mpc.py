"""Linear offset-free model-predictive control of the outlet substrate with the flow.

A sampled controller (Ts > 0, zero-order hold on F) built on the sample
update of the controller contract (``update``), like :mod:`fbr_core.control.gmv`.

The prediction model
--------------------
The controller's own discretisation of the model preset: ``mpc_method``
(a finite-difference scheme, default upwind2, which carries the front) on
``mpc_N`` cells (default 40), with the kinetics of the preset and the
controller's death rate ``kd_ctrl`` (auto: the preset's).  It is linearised
at its steady state where the outlet equals the setpoint and the inlet the
measured one *at the start* (``initial_state(m0, r0)``: inlet ``m0[0]``,
outlet ``r0``; the verdict's controller starts at the operating point) and
discretised over Ts by zero-order hold (the exact exponential of the
augmented matrix)::

    x_{k+1} = Ad x_k + bF (F_k - F_lin) + bS (S_in,k - S_in,lin),   d_{k+1} = d_k,   y_k = c x_k + d_k

x the deviations of the n model states (g/l), F the manipulated flow
(m^3/h), S_in the measured inlet (g/l: feedforward), y the outlet deviation
(g/l) and d an integrated output disturbance (g/l), which makes the loop
offset-free.  (An input disturbance, d added to F, was measured unstable on
upwind2 N = 100 at Ts = 0.5 h, move_penalty = 1e5: +0.039 1/h.)

Estimator and target
--------------------
A steady-state Kalman filter (:func:`scipy.linalg.solve_discrete_are`) on
[x, d]: no process noise on x, a random walk on d of variance
``mpc_drift`` Ts per sample, measurement variance ``noise``^2 (the loop's
setting; ``QUIET_NOISE``^2 when it is 0).  At sample k the prior estimate is
corrected with the measured outlet m[-1]; the target (x_s, F_s) is the
model's steady state with outlet S* given the disturbance estimate and the
measured inlet.  Without process noise on x the gain corrects d alone: x^
is the model run open loop on the applied F and the measured inlet, and its
error decays at the model's own rates (the slowest, about -0.042 1/h on
Fig. 5, is the slowest closed-loop eigenvalue for every tuning).

The cost and its minimiser
--------------------------
Over Np = round(horizon / Ts) samples, with the inlet and d held,

    J = sum_{j=1}^{Np} (y_{k+j} - S*)^2 + move_penalty sum_i (dF_i)^2     ((g/l)^2; the penalty in
                                                                         (g/l)^2 per (m^3/h)^2)

over at most ``MAX_MOVES`` flow values (blocks of equal length, the last
held to the end), dF the moves from the flow applied at the previous sample.
Only the ratio of the two weights matters, so there is no output weight.
J is a linear least-squares problem ``|M v - b|^2`` in the flows v
(relative to F_lin), b affine in the corrected estimate, the target and the
previous flow.  Precomputed at the design: Ad, bF, bS, the filter gain, the
target's gains, M and its pseudo-inverse.  The unconstrained minimiser
``pinv(M) b`` is exact and affine (so the linearised verdict by central
differences is exact); only when it leaves [Fmin, Fmax] somewhere on the
horizon is the box-constrained problem solved, by
:func:`scipy.optimize.lsq_linear` with ``method="bvls"``: an active-set
method that ends at the exact optimum (its KKT conditions hold to rounding),
where OSQP's ADMM stops at a tolerance.  F_k is the first flow.

The controller's states are the prior estimate [x, d, w] and F_{k-1}, all
updated at samples (derivative 0).  The loop's analyser ``delay``, rounded
to ``lag`` whole samples, is modelled in the estimator: w_1..w_lag hold the
model's outlet of the last samples and the sample at t_k measures
w_lag + d (the prediction starts from the current estimate x).
The law is called once per sample by the sampled loop; it also accepts
states and measurements of shape (nc, nt), (nm, nt) (column by column).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from scipy.optimize import lsq_linear

from fbr_core.analysis.operating import operating_point
from fbr_core.control.base import CONTROLLERS, ControllerBase, ControllerSpec
from fbr_core.errors import InputError
from fbr_core.fields import choice, integer, number
from fbr_core.inputs import Constant
from fbr_core.spatial.base import SCHEMES
from fbr_core.system import DiscreteSystem

__all__ = ["LinearModel", "MPCController", "prediction_model", "DesignSize", "design_size", "check_design_size",
           "horizon_samples", "prediction_scheme", "MAX_HORIZON_FLOATS", "MAX_FILTER_WORK"]

#: most flow values over the horizon (the horizon is cut into this many blocks at most)
MAX_MOVES = 30
#: default variance of the output disturbance's random walk per hour, (g/l)^2 / h (key ``mpc_drift``): how far
#: the filter trusts one noisy sample (its measurement: benchmarks/results/design_notes.md, DIST_VARIANCE)
DIST_VARIANCE = 1e-7
#: standard deviation of the measurement the filter assumes when the loop has no noise, g/l
QUIET_NOISE = 1e-4
#: most floats the horizon's matrices may hold, Np^2 + Np n (the pulse responses G, Np x Np, and the free
#: response Phi, Np x n): 1.6e7 floats, 128 MB (Np = 4000 on the default 80-state model: 0.8 s to fill;
#: horizon = 10000 h at Ts = 0.5 h, Np = 20000, needed 3.3 GB)
MAX_HORIZON_FLOATS = 1.6e7
#: most (n + 1 + lag)^3 of the filter's Riccati equation (SciPy's QZ of twice that order): 601^3 = 2.17e8, the
#: filter of mpc_N = 300 cells of two components, about 17 s of one core (measured: 0.5 s at 201 filter states,
#: 6.6 s at 401, 17 s at 601, 57-70 s at 801: mpc_N = 400 made a 100-s run)
MAX_FILTER_WORK = 601**3


@dataclass(frozen=True)
class LinearModel:
    """The prediction model linearised at (x_lin, F_lin, S_in,lin) and discretised over Ts (ZOH).

    Attributes
    ----------
    Ad : ndarray (n, n)
        State transition over Ts (dimensionless).
    bF : ndarray (n,)
        Effect of the held flow deviation, g/l per m^3/h.
    bS : ndarray (n,)
        Effect of the held inlet deviation (dimensionless).
    c : ndarray (n,)
        The outlet row (selects S at the last node).
    F_lin, Sin_lin, S_lin : float
        The design point: flow (m^3/h), inlet and outlet (g/l).
    """

    Ad: np.ndarray
    bF: np.ndarray
    bS: np.ndarray
    c: np.ndarray
    F_lin: float
    Sin_lin: float
    S_lin: float

    @property
    def n(self) -> int:
        return self.c.size

    def dc_gain(self, b: np.ndarray) -> float:
        """Steady outlet change per unit of a held input entering through ``b``."""
        return float(self.c @ np.linalg.solve(np.eye(self.n) - self.Ad, b))


def prediction_model(system: DiscreteSystem, S_out: float, Sin: float, inlet, F_guess: float, Ts: float) -> LinearModel:
    """``system`` linearised where its outlet is ``S_out`` (g/l) with inlet ``inlet`` (n2,), discretised over Ts (h).

    ``Sin`` is the inlet's first component (g/l), ``F_guess`` the start of the search for the flow (m^3/h).
    """
    xin = np.asarray(inlet, float)
    F, x = operating_point(system, S_out, xin, F_guess)
    n = system.n
    J = system.jacobian(x, F)
    J = J.toarray() if hasattr(J, "toarray") else np.asarray(J, float)
    e0 = np.zeros_like(xin)
    e0[0] = 1.0
    # the right-hand side is affine in the inlet: the central difference is exact
    bS = (system.rhs(0.0, x, F, xin + e0) - system.rhs(0.0, x, F, xin - e0)) / 2.0
    aug = np.zeros((n + 2, n + 2))
    aug[:n, :n], aug[:n, n], aug[:n, n + 1] = J, system.flow_derivative(x, xin), bS
    E = _EXPM.get((aug.shape, aug.tobytes(), float(Ts)), lambda: sla.expm(aug * Ts))
    c = np.zeros(n)
    c[system.outlet_index(0)] = 1.0
    return LinearModel(E[:n, :n], E[:n, n].copy(), E[:n, n + 1].copy(), c, float(F), float(Sin), float(S_out))


@dataclass(frozen=True)
class _Design:
    """What the law and the update read, all precomputed (see the module docstring).

    ``Aa, bFa, bSa, ca`` the augmented model on [x, d]; ``L`` the filter gain;
    ``t_r, t_s, t_d`` F_s = t_r (S* - S_lin) + t_s (S_in - S_in,lin) + t_d d;
    ``X_u, X_s`` x_s = X_u (F_s - F_lin) + X_s (S_in - S_in,lin); ``Phi`` (Np, n) the outlet's
    free response, ``g1`` (Np,) its response to a unit held flow, ``P`` (nv, Np + nv)
    pinv(M), ``M`` the least-squares matrix, ``scale`` the flow unit of v (m^3/h).
    """

    model: LinearModel
    Aa: np.ndarray
    bFa: np.ndarray
    bSa: np.ndarray
    ca: np.ndarray
    L: np.ndarray
    t_r: float
    t_s: float
    t_d: float
    X_u: np.ndarray
    X_s: np.ndarray
    Phi: np.ndarray
    g1: np.ndarray
    M: np.ndarray
    P: np.ndarray
    root_q: float
    scale: float


def _augmented(lm: LinearModel, lag: int):
    """(Aa, bFa, bSa, ca) of [x, d, w_1..w_lag]: d the output disturbance, w_j the outlet j samples ago.

    With ``lag`` > 0 samples of analyser delay the sample at t_k measures w_lag + d.
    """
    n = lm.n
    Aa = np.eye(n + 1 + lag)
    Aa[:n, :n] = lm.Ad
    ca = np.zeros(n + 1 + lag)
    ca[n] = 1.0
    if lag:
        Aa[n + 1 :, n + 1 :] = np.eye(lag, k=-1)
        Aa[n + 1, :n] = lm.c
        ca[-1] = 1.0
    else:
        ca[:n] = lm.c
    pad = np.zeros(1 + lag)
    return Aa, np.concatenate([lm.bF, pad]), np.concatenate([lm.bS, pad]), ca


class _Kept:
    """The last ``size`` results of an expensive pure computation on arrays, by the bytes of its inputs (copies
    out, so that no caller changes what another gets)."""

    def __init__(self, size: int):
        self.size, self.items = size, {}

    def get(self, key, compute) -> np.ndarray:
        if key not in self.items:
            if len(self.items) >= self.size:
                self.items.pop(next(iter(self.items)))
            self.items[key] = compute()
        return self.items[key].copy()


#: the filter gains and the discretised models solved lately: the Riccati equation and the matrix exponential
#: are most of a design's cost, and neither reads the move penalty or the horizon (a press of either reuses them)
_GAINS = _Kept(16)
_EXPM = _Kept(16)


def _filter_gain(Aa: np.ndarray, ca: np.ndarray, n: int, Ts: float, noise: float,
                 drift: float = DIST_VARIANCE) -> np.ndarray:
    """The steady Kalman gain of the posterior x+ = x- + L (y - ca x-), the disturbance d at index ``n``."""
    def solve():
        Q = np.zeros_like(Aa)
        Q[n, n] = drift * Ts
        R = np.array([[max(noise, QUIET_NOISE) ** 2]])
        Pm = sla.solve_discrete_are(Aa.T, ca[:, None], Q, R)
        return (Pm @ ca) / (ca @ Pm @ ca + R[0, 0])

    return _GAINS.get((Aa.shape, Aa.tobytes(), ca.tobytes(), n, float(Ts), float(noise), float(drift)), solve)


def _target_gains(lm: LinearModel):
    """(t_r, t_s, t_d, X_u, X_s): the steady state with outlet S* (c x_s + d = S* - S_lin) as affine maps."""
    inv = np.linalg.inv(np.eye(lm.n) - lm.Ad)
    X_u, X_s = inv @ lm.bF, inv @ lm.bS
    gF, gS = lm.c @ X_u, lm.c @ X_s
    if abs(gF) < 1e-12:
        raise InputError("mpc_N", lm.n, "a prediction model whose steady outlet responds to the flow")
    return 1.0 / gF, -gS / gF, -1.0 / gF, X_u, X_s


def _horizon_matrices(lm: LinearModel, Np: int, q: float, scale: float):
    """(Phi, g1, M, pinv(M)) of the cost over Np samples with at most MAX_MOVES blocked flows."""
    n, Ad = lm.n, lm.Ad
    Phi = np.empty((Np, n))
    row = lm.c.copy()
    h = np.empty(Np)
    for j in range(Np):  # h[j] = c Ad^j bF (the flow's pulse response), Phi[j] = c Ad^(j+1)
        h[j] = row @ lm.bF
        row = row @ Ad
        Phi[j] = row
    G = np.zeros((Np, Np))
    for j in range(Np):
        G[j, : j + 1] = h[j::-1]
    nv = min(Np, MAX_MOVES)
    length = -(-Np // nv)
    nv = -(-Np // length)
    blocks = np.zeros((Np, nv))
    blocks[np.arange(Np), np.minimum(np.arange(Np) // length, nv - 1)] = 1.0
    D = np.eye(nv) - np.eye(nv, k=-1)
    M = np.vstack([G @ blocks, np.sqrt(q) * D]) * scale
    return Phi, G.sum(axis=1), M, np.linalg.pinv(M)


def horizon_samples(horizon: float, Ts: float) -> int:
    """Np, the samples of the prediction horizon: ``horizon / Ts`` (both h) rounded, at least one."""
    return max(1, round(horizon / Ts))


def design(lm: LinearModel, Ts: float, horizon: float, move_penalty: float, noise: float, lag: int = 0,
           drift: float = DIST_VARIANCE) -> _Design:
    """Everything the MPC law precomputes for the linear model ``lm`` (see the module docstring).

    ``lag``: the analyser delay in samples, modelled in the estimator; ``drift``: the output disturbance's
    random-walk variance, (g/l)^2 / h.
    """
    Np = horizon_samples(horizon, Ts)
    Aa, bFa, bSa, ca = _augmented(lm, lag)
    L = _filter_gain(Aa, ca, lm.n, Ts, noise, drift)
    t_r, t_s, t_d, X_u, X_s = _target_gains(lm)
    scale = abs(lm.F_lin) if lm.F_lin != 0 else 1.0
    Phi, g1, M, P = _horizon_matrices(lm, Np, move_penalty, scale)
    return _Design(lm, Aa, bFa, bSa, ca, L, t_r, t_s, t_d, X_u, X_s, Phi, g1, M, P, float(np.sqrt(move_penalty)),
                   scale)


class MPCController(ControllerBase):
    """The linear offset-free MPC of the module docstring; without a new reading it predicts with its model.

    Parameters
    ----------
    system : DiscreteSystem
        The prediction model before linearisation (its kinetics with the controller's kd).
    inlet : callable
        ``inlet(Sin) -> ndarray (n2,)``: every inlet concentration (g/l) for the measured first one.
    F0 : float
        Flow from which the design point's flow is searched, m^3/h.
    Ts : float
        Sampling period, h (> 0).
    horizon : float
        Prediction horizon, h (> 0).
    move_penalty : float
        Weight of the flow's moves, (g/l)^2 per (m^3/h)^2 (>= 0).
    Fmin, Fmax : float
        Flow bounds of the QP, m^3/h.
    noise : float
        Measurement standard deviation the filter assumes, g/l (0: ``QUIET_NOISE``).
    delay : float
        Analyser delay, h, modelled in the estimator rounded to whole samples.
    drift : float
        Variance of the output disturbance's random walk the filter assumes, (g/l)^2 / h (> 0).
    """

    dropout = "predict"

    def __init__(self, system: DiscreteSystem, inlet, F0: float, Ts: float, horizon: float, move_penalty: float,
                 Fmin: float = 0.0, Fmax: float = np.inf, noise: float = 0.0, delay: float = 0.0,
                 drift: float = DIST_VARIANCE):
        if not (np.isfinite(Ts) and Ts > 0):
            raise ValueError(f"Ts must be a finite number > 0 h for a discrete-time law, got {Ts!r}")
        self.system, self.inlet, self.F0, self.Ts = system, inlet, float(F0), float(Ts)
        self.horizon, self.move_penalty = float(horizon), float(move_penalty)
        self.Fmin, self.Fmax, self.noise, self.drift = float(Fmin), float(Fmax), float(noise), float(drift)
        self.lag = round(delay / self.Ts)
        self.n_states = system.n + 2 + self.lag
        self.state_names = (tuple(f"x_hat{i}" for i in range(system.n)) + ("d_hat",)
                            + tuple(f"S_out_lag{j}" for j in range(1, self.lag + 1)) + ("F_prev",))
        self.plan: _Design | None = None
        self.point: tuple | None = None
        self.qp_solves = 0

    @property
    def label(self) -> str:
        return (f"MPC {self.system.scheme.label}, horizon={self.horizon:g} h, "
                f"move_penalty={self.move_penalty:g}")

    def design_at(self, Sin: float, S_out: float) -> _Design:
        """Design (or reuse the design) at the model's steady state with inlet ``Sin`` and outlet ``S_out`` (g/l)."""
        point = (float(Sin), float(S_out))
        if self.point != point:
            lm = prediction_model(self.system, point[1], point[0], self.inlet(point[0]), self.F0, self.Ts)
            self.plan = design(lm, self.Ts, self.horizon, self.move_penalty, self.noise, self.lag, self.drift)
            self.point = point
        return self.plan

    def _designed(self) -> _Design:
        if self.plan is None:
            raise RuntimeError(f"{self.label}: call initial_state (or design_at) before the law")
        return self.plan

    def initial_state(self, m0, r0) -> np.ndarray:
        """Design at (m0[0], r0); the estimate starts at the design point, F_{-1} at its flow."""
        plan = self.design_at(float(m0[0]), float(r0))
        return np.concatenate([np.zeros(self.n_states - 1), [plan.model.F_lin]])

    def equilibrium(self, F: float) -> np.ndarray:
        """The states at rest at the design point's outlet and inlet with the flow F (m^3/h) held."""
        plan = self._designed()
        n = plan.model.n
        K = np.eye(self.n_states - 1) - plan.Aa
        K[n] = plan.ca  # the outlet estimate equals the outlet measured at the design point
        rhs = plan.bFa * (F - plan.model.F_lin)
        return np.append(np.linalg.solve(K, rhs), F)

    def corrected(self, xc, m):
        """The posterior estimate [x, d] (n + 1, nt) at a sample from the prior ``xc`` and the measured outlet."""
        plan = self._designed()
        xa = xc[:-1]
        e = (m[-1] - plan.model.S_lin) - plan.ca @ xa
        return xa + np.multiply.outer(plan.L, e)

    def targets(self, xa, m, r):
        """(F_s - F_lin, x_s): the target flow (m^3/h) and state for setpoint r and the measured inlet."""
        plan, lm = self._designed(), self._designed().model
        ds, d = m[0] - lm.Sin_lin, xa[lm.n]
        u_s = plan.t_r * (r - lm.S_lin) + plan.t_s * ds + plan.t_d * d
        x_s = np.multiply.outer(plan.X_u, u_s) + np.multiply.outer(plan.X_s, ds)
        return u_s, x_s

    def problem(self, xc, m, r):
        """b (Np + nv, nt) of |M v - b|^2, v the flows over the horizon relative to F_lin in units of ``scale``."""
        plan = self._designed()
        xa = self.corrected(xc, m)
        u_s, x_s = self.targets(xa, m, r)
        top = np.multiply.outer(plan.g1, u_s) - plan.Phi @ (xa[: plan.model.n] - x_s)
        bottom = np.zeros((plan.M.shape[1],) + np.shape(u_s))
        bottom[0] = plan.root_q * (xc[-1] - plan.model.F_lin)
        return np.concatenate([top, bottom])

    def flows(self, xc, m, r):
        """The optimal flows over the horizon's blocks, m^3/h (nv, nt): closed form, or BVLS on a bound."""
        plan = self._designed()
        b = self.problem(np.asarray(xc, float), np.asarray(m, float), r)
        v = plan.P @ b
        lo, hi = (self.Fmin - plan.model.F_lin) / plan.scale, (self.Fmax - plan.model.F_lin) / plan.scale
        v2 = v.reshape(v.shape[0], -1)
        for j in np.nonzero(np.any((v2 < lo) | (v2 > hi), axis=0))[0]:
            v2[:, j] = self.box_solution(b.reshape(b.shape[0], -1)[:, j], lo, hi)
        return plan.model.F_lin + plan.scale * v2.reshape(v.shape)

    def box_solution(self, b: np.ndarray, lo: float, hi: float) -> np.ndarray:
        """argmin |M v - b|^2 with lo <= v <= hi (exact active set, BVLS)."""
        self.qp_solves += 1
        sol = lsq_linear(self._designed().M, b, bounds=(lo, hi), method="bvls", tol=1e-14)
        return sol.x

    def law(self, t, xc, m, r):
        return self.flows(xc, m, r)[0]

    def derivative(self, t, xc, m, r, F, F_law):
        return np.zeros_like(np.asarray(xc, float))

    def update(self, t, xc, m, r, F):
        """The prior estimate of sample k + 1 from the corrected one with the applied flow F (m^3/h); F_{k-1} := F."""
        plan = self._designed()
        lm = plan.model
        xa = self.corrected(np.asarray(xc, float), np.asarray(m, float))
        prior = plan.Aa @ xa + plan.bFa * (F - lm.F_lin) + plan.bSa * (m[0] - lm.Sin_lin)
        return np.append(prior, F)

    def predicted_measurement(self, t, xc, m_last):
        """The reading at sample t (h) as the model predicts it (g/l): ``m_last`` with the outlet replaced by the
        prior estimate of what the analyser shows (its delay and the disturbance estimate included); the
        correction of the sample is then zero and the estimate runs open loop on the model."""
        plan = self._designed()
        m = np.array(m_last, float)
        m[-1] = plan.model.S_lin + plan.ca @ np.asarray(xc, float)[:-1]
        return m

    def signals(self, xc, m, r) -> dict:
        """``d_hat`` (the disturbance estimate, g/l) and ``S_out_hat`` (g/l, the prior estimate of the outlet now)."""
        plan = self._designed()
        xa, n = np.asarray(xc, float), plan.model.n
        return {"d_hat": xa[n], "S_out_hat": plan.model.S_lin + plan.model.c @ xa[:n] + xa[n]}


def _preset_with_death_rate(preset, kd):
    """``preset`` with its outlet death rate set to ``kd`` (1/h; None: the preset itself)."""
    if kd is None:
        return preset
    probe = 2.0 * preset.outlet_death_rate + 1.0
    for f in dataclasses.fields(preset) if dataclasses.is_dataclass(preset) else ():
        if dataclasses.replace(preset, **{f.name: probe}).outlet_death_rate == probe:
            return dataclasses.replace(preset, **{f.name: kd})
    raise InputError("kd_ctrl", kd, "auto for this model: its preset has no parameter setting the outlet death rate")


def _sampling(ctx) -> float:
    if not ctx.Ts > 0:
        raise InputError("Ts", ctx.Ts, "> 0 h (at most t_end) for controller=mpc: a discrete-time law chooses F "
                         "at each sample t_k = k Ts, e.g. Ts = 0.5")
    return ctx.Ts


def prediction_scheme(v, N: int | None = None) -> tuple:
    """(scheme spec, its field values) of the prediction model: ``mpc_method`` on ``mpc_N`` cells (or ``N``).

    ``v`` holds the controller's field values (``mpc_method``, ``mpc_N``).
    """
    spec = SCHEMES[v["mpc_method"]]
    return spec, {f.key: f.default for f in spec.fields} | {"N": v["mpc_N"] if N is None else N}


def _prediction_system(ctx) -> DiscreteSystem:
    """The controller's prediction model: ``mpc_method`` on ``mpc_N`` cells, the preset with ``kd_ctrl``."""
    v = ctx.params
    network = _preset_with_death_rate(ctx.preset, v["kd_ctrl"]).network()
    Dax = getattr(ctx.model.network, "Dax", 0.0)
    if Dax:
        network = dataclasses.replace(network, Dax=Dax)
    spec, params = prediction_scheme(v)
    return DiscreteSystem(network, spec.build(params, network.H))


@dataclass(frozen=True)
class DesignSize:
    """What the design of an MPC allocates and solves, counted from its settings (counts, not seconds).

    Attributes
    ----------
    samples : int
        Np, the samples of the prediction horizon (horizon / Ts).
    states : int
        n, the states of the prediction model.
    estimator : int
        n + 1 + lag, the states of the filter (the model's, the disturbance and the analyser delay's samples).
    components : int
        Components per node of the prediction model (states = components x its nodes).
    """

    samples: int
    states: int
    estimator: int
    components: int

    @property
    def horizon_floats(self) -> int:
        """Floats of the horizon's matrices: G (Np x Np) and Phi (Np x n)."""
        return self.samples * (self.samples + self.states)

    @property
    def filter_work(self) -> int:
        """(n + 1 + lag)^3, the order of the operations of the filter's Riccati equation."""
        return self.estimator**3

    @property
    def sample_floats(self) -> int:
        """Floats the law and the update read at one sample: Phi (Np x n) and the filter's transition matrix."""
        return self.samples * self.states + self.estimator**2


def design_size(v, Ts: float, delay: float, components: int) -> DesignSize:
    """The :class:`DesignSize` of an MPC with field values ``v`` sampled every ``Ts`` h (> 0), analyser ``delay`` h.

    ``components`` is the number of components per node of the model (its n1 + n2).
    """
    spec, params = prediction_scheme(v)
    n = components * int(spec.nodes(params))
    return DesignSize(horizon_samples(v["horizon"], Ts), n, n + 1 + round(delay / Ts), components)


def _down(x: float) -> float:
    """``x`` > 0 rounded down to four significant digits (a value shown as fitting must fit)."""
    scale = 10.0 ** (math.floor(math.log10(x)) - 3)
    return math.floor(x / scale * (1 + 1e-12)) * scale


def _up(x: float) -> float:
    """``x`` > 0 rounded up to four significant digits."""
    scale = 10.0 ** (math.floor(math.log10(x)) - 3)
    return math.ceil(x / scale * (1 - 1e-12)) * scale


def _horizon_refusal(size: DesignSize, v, Ts: float, max_floats: float) -> InputError:
    """The refusal of a horizon whose matrices exceed ``max_floats``: ``horizon`` when it is longer than its
    default (else ``Ts``), with the longest horizon and the shortest Ts that fit."""
    n = size.states
    fits = max(1, int((math.sqrt(n * n + 4.0 * max_floats) - n) // 2))
    while fits > 1 and fits * (fits + n) > max_floats:
        fits -= 1
    horizon, Ts_fit = _down(fits * Ts), _up(v["horizon"] / fits)
    what = (f"gives Np = {size.samples} prediction samples (horizon / Ts) of the {n}-state model, whose matrices "
            f"hold {size.horizon_floats:.3g} floats ({size.horizon_floats * 8 / 1e9:.4g} GB; at most "
            f"{max_floats:.3g}, {max_floats * 8 / 1e6:.0f} MB, Np <= {fits})")
    if v["horizon"] > HORIZON_DEFAULT:
        return InputError("horizon", v["horizon"], f"{what}: horizon <= {horizon:g} h at Ts = {Ts:g} h, or "
                          f"Ts >= {Ts_fit:g} h")
    return InputError("Ts", Ts, f"{what}: Ts >= {Ts_fit:g} h at horizon = {v['horizon']:g} h, or "
                      f"horizon <= {horizon:g} h")


def _filter_refusal(size: DesignSize, v, Ts: float, delay: float, max_work: float) -> InputError:
    """The refusal of a filter whose Riccati equation exceeds ``max_work``: ``mpc_N`` (``delay`` when the
    analyser's delay holds more of the filter's states than the model), with the largest value that fits."""
    top = round(max_work ** (1 / 3))
    while top**3 > max_work:
        top -= 1
    lag = size.estimator - size.states - 1
    delayed = f", {lag} of the analyser's delay" if lag else ""
    what = (f"gives the MPC's filter {size.estimator} states ({size.states} of its model{delayed}, one of the "
            f"disturbance), whose Riccati equation takes about {size.filter_work:.3g} operations (their cube; at "
            f"most {max_work:.3g}, {top} states)")
    if lag > size.states and top - 1 - size.states >= 0:
        return InputError("delay", delay, f"{what}: delay <= {(top - 1 - size.states) * Ts:g} h at Ts = {Ts:g} "
                          "h, or raise Ts")
    spec, _ = prediction_scheme(v)
    fits = next((N for N in range(v["mpc_N"] - 1, 0, -1)
                 if size.components * int(spec.nodes(prediction_scheme(v, N)[1])) + 1 + lag <= top), None)
    hint = f"mpc_N <= {fits}" if fits else "lower delay or raise Ts"
    return InputError("mpc_N", v["mpc_N"], f"{what}: {hint}")


def check_design_size(v, Ts: float, delay: float, components: int, max_floats: float = MAX_HORIZON_FLOATS,
                      max_work: float = MAX_FILTER_WORK) -> DesignSize:
    """The :class:`DesignSize` of the MPC (:func:`design_size`'s arguments), refused before anything is allocated.

    Raises :class:`InputError` naming ``horizon`` (or ``Ts``) when the horizon's matrices would hold more than
    ``max_floats`` floats, ``mpc_N`` (or ``delay``) when the filter's Riccati equation would take more than
    ``max_work`` operations (the cube of its states); the message gives a value that fits.
    """
    size = design_size(v, Ts, delay, components)
    if size.horizon_floats > max_floats:
        raise _horizon_refusal(size, v, Ts, max_floats)
    if size.filter_work > max_work:
        raise _filter_refusal(size, v, Ts, delay, max_work)
    return size


def _build(ctx) -> MPCController:
    v, digital = ctx.params, ctx.digital
    preset = ctx.preset

    def inlet(Sin):
        return np.array([float(u(0.0)) for u in preset.inlet(Constant(Sin))])

    Ts, delay = _sampling(ctx), 0.0 if digital is None else digital.delay
    system = _prediction_system(ctx)
    check_design_size(v, Ts, delay, system.network.n1 + system.network.n2)
    bounds = (0.0, np.inf) if digital is None else (digital.Fmin, digital.Fmax)
    return MPCController(system, inlet, ctx.F0, Ts, v["horizon"], v["move_penalty"],
                         *bounds, noise=0.0 if digital is None else digital.noise,
                         delay=delay, drift=v["mpc_drift"])


def _linearised(ctx, m_op, F_op):
    """The MPC designed at the operating point (its inlet and outlet) and at rest there with the flow F_op."""
    ctrl = _build(ctx)
    ctrl.design_at(float(m_op[0]), float(m_op[-1]))
    return ctrl, ctrl.equilibrium(F_op)


def _finite_difference_schemes() -> tuple:
    return SCHEMES.names(lambda s: s.family == "finite differences" and s.ode and "N" in s.keys)


#: the default prediction horizon, h
HORIZON_DEFAULT = 30.0
#: the default weight of the flow's moves, (g COD/l)^2 per (m^3/h)^2 (its measurement:
#: benchmarks/results/design_notes.md, MOVE_PENALTY_DEFAULT)
MOVE_PENALTY_DEFAULT = 3e4
_G = "MPC"

CONTROLLERS.register(ControllerSpec(
    name="mpc", label="MPC (linear, offset-free)", color="#17becf",
    doc="linear offset-free model-predictive control: F_k minimises sum (S - S*)^2 + move_penalty sum dF^2 "
        "over the horizon on a finite-difference model with feedforward of the measured inlet (needs Ts > 0)",
    fields=(
        number("horizon", HORIZON_DEFAULT, "h", "MPC prediction horizon", 0, 1e4, lo_open=True, group=_G,
               ui=(1.0, 100.0, 1.0)),
        number("move_penalty", MOVE_PENALTY_DEFAULT, "(g COD/l)^2/(m^3/h)^2",
               "MPC weight of the flow's moves against the squared outlet error", 0, 1e14, group=_G,
               ui=(0.0, 1e7, 1e4)),
        integer("mpc_N", 40, "", "cells of the MPC's prediction model", 4, 400, group=_G, ui=(10, 200, 10)),
        choice("mpc_method", "upwind2", _finite_difference_schemes(), "scheme of the MPC's prediction model",
               group=_G),
        number("mpc_drift", DIST_VARIANCE, "(g COD/l)^2/h", "variance rate of the output disturbance the MPC's "
               "filter assumes (smaller: a noisy analyser moves the estimate less)", 0, 1.0, lo_open=True, group=_G,
               ui=(1e-8, 1e-5, 1e-8)),
        next(f for f in CONTROLLERS["adaptive"].fields if f.key == "kd_ctrl"),
    ),
    build=_build,
    linearised=_linearised,
    verdict_label=lambda v: f"MPC linearised (horizon = {v['horizon']:g} h, move_penalty = {v['move_penalty']:g})",
    slower=lambda v, Ts: "a larger move_penalty",
    tuned=("move_penalty", "horizon"),
))
