"""Generalized minimum variance control of the outlet concentration (the paper's conclusion, §9 of the spec).

For a bed that is not minimum phase the paper (after Babary, Tali-Maamar &
Dochain 1990, in line with Clarke 1984) replaces the linearizing law by a
discrete-time law: at each sample t_k (period Ts > 0, zero-order hold on F)
it chooses F_k to minimise

    J(F_k) = [(Y* - Y^_{k+1}) - l (Y* - Y_k)]^2 + q (F_k - F_{k-1})^2,   q >= 0

with Y^_{k+1} the outlet predicted one sample ahead by the controller's
model, F_{k-1} the flow applied over the previous sample (after the bounds
Fmin, Fmax, which the loop applies) and Y* the setpoint.  The weight l (the
paper's lambda) of the current error is the reference model dY/dt = lam (Y* - Y) of the
linearizing law sampled exactly: l = exp(-lam Ts), so the setting ``lam``
(1/h) means the same for both laws.  l = 0 (GMV proper) is the limit
lam -> infinity (lam = 1e3 1/h, the field's maximum, gives l < 1e-17 for
Ts >= 0.04 h).  q weighs the flow's moves: its unit is that of
(Y/F)^2, (g COD/l)^2 / (m^3/h)^2.

The prediction
--------------
The controller's model is the one of :mod:`fbr_core.control.adaptive`: the
outlet row of its discretisation,

    dY/dt = f(Y, F) = -(F/A) G + D + rho Y_phi,    G = w . m,    D = wd . m,    Y_phi = -Y (Z - Y),

with G the outlet gradient of the measurements m = [S_in, S_1..S_M] (its
last weight w_M = D[-1, -1] > 0 multiplies Y itself), D the F-independent
terms of the model's outlet row (axial dispersion; 0 and wd = 0 in plug
flow, the paper's case), rho estimated by the
same least squares (eq 18) and Z by the same asymptotic observer (eq 24),
both integrated between the samples with the measurements and F held, as
the sampled linearizing law does.  Over one sample the inlet, the upstream
nodes, Z^ and rho^ are held at their values at t_k and f is linearised in
Y about Y_k (its slope taken at the flow of the previous sample):

    dY/dt = f(Y_k, F_k) + a (Y - Y_k),   a = d f/d Y = -(F_{k-1}/A) w_M + wd_M - rho^ (Z^ - 2 Y_k)   (1/h).

This linear equation is integrated exactly over Ts:

    Y^_{k+1} = Y_k + tau f(Y_k, F_k),   tau = Ts phi1(a Ts),   phi1(x) = (e^x - 1)/x   (h),

which is affine in F_k: Y^_{k+1} = alpha + beta F_k with
alpha = Y_k + tau (rho^ Y_phi,k + D_k) (g/l) and beta = -tau G_k / A (g/l per m^3/h, > 0 while G < 0).
(Explicit Euler would take tau = Ts: on the paper's 4-point model the
outlet's own term relaxes at (F/A) w_M ~ 3.7 1/h, so Euler over 0.5 h would
overstate the effect of F_k on Y_{k+1} about twofold.)

The minimiser
-------------
With c = (1 - l)(Y* - Y_k) + Y_k - alpha, J = (c - beta F_k)^2 + q (F_k - F_{k-1})^2
is a quadratic in F_k with curvature 2 (beta^2 + q) >= 0, minimised at

    F_k = (beta c + q F_{k-1}) / (beta^2 + q).

* q = 0: F_k = c / beta = A [((1 - l)/tau) (Y* - Y_k) - rho^ Y_phi,k - D_k] / (-G_k): the linearizing law
  (eq 23) with lam replaced by (1 - exp(-lam Ts))/tau, which tends to lam as Ts -> 0.  It divides by
  G and is undefined where the linearizing law is (same guard).
* q > 0: defined for any G; F moves from F_{k-1} by a fraction beta^2/(beta^2 + q) of the step
  the linearizing law would take: a large q is a slow, integrating law that does not invert the
  outlet dynamics, which is what a non-minimum-phase bed allows.

The controller's states are those of the linearizing law (Z^ and the
estimator) and F_{k-1} (m^3/h), updated at each sample by the sample
update of the controller contract (``update``): it runs sampled only, so
``controller=gmv`` refuses Ts = 0.
"""

from __future__ import annotations

import numpy as np

from fbr_core.control.adaptive import (
    AdaptiveLinearizingController,
    LeastSquaresEstimator,
    observer_equilibrium,
    paper_regressor,
)
from fbr_core.control.base import CONTROLLERS, ControllerBase, ControllerSpec
from fbr_core.errors import InputError
from fbr_core.fields import number
from fbr_core.spatial.base import gradient_weights

__all__ = ["GMVController"]


def _phi1(x):
    """(e^x - 1)/x, 1 at x = 0 (vectorised)."""
    x = np.asarray(x, float)
    small = np.abs(x) < 1e-8
    return np.where(small, 1.0 + 0.5 * x, np.expm1(x) / np.where(small, 1.0, x))


class GMVController(ControllerBase):
    """The generalized minimum variance law of the module docstring, with the linearizing law's adaptation.

    Parameters
    ----------
    gradient_weights : array_like, shape (nm,)
        w with G = w @ m (1/m): the last row of the model's derivative.
    A : float
        Cross-section, m^2.
    F0 : float
        Flow before the first sample (F_{-1}), m^3/h.
    Ts : float
        Sampling period, h (> 0).
    lam : float
        Rate of the reference model, 1/h (> 0); the tracking weight is exp(-lam Ts).
    q : float
        Weight of the flow's moves, (g/l)^2 / (m^3/h)^2 (>= 0).
    kd : float
        Death rate used in the observer, 1/h.
    Z0 : float
        Initial estimate of Z = S_out + k1 X_out, g/l.
    estimator : LeastSquaresEstimator or None
        One-parameter estimator of rho (l/(g h)); None for a fixed ``theta``.
    theta : array_like, optional
        Fixed [rho] when ``estimator`` is None.
    dispersion_weights : array_like, shape (nm,), optional
        wd with D = wd @ m (1/h): the F-independent terms of the model's outlet row; None in plug flow.

    Attributes
    ----------
    inner : AdaptiveLinearizingController
        The linearizing law whose observer, estimator, guard and signals this law shares.
    tracking : float
        l = exp(-lam Ts), the weight of the current error in J (dimensionless).
    """

    def __init__(self, gradient_weights, A: float, F0: float, Ts: float, lam: float, q: float, kd: float,
                 Z0: float, estimator: LeastSquaresEstimator | None = None, theta=None, dispersion_weights=None):
        if not (np.isfinite(Ts) and Ts > 0):
            raise ValueError(f"Ts must be a finite number > 0 h for a discrete-time law, got {Ts!r}")
        if not (np.isfinite(q) and q >= 0):
            raise ValueError(f"q must be a finite number >= 0 (g/l)^2/(m^3/h)^2, got {q!r}")
        self.inner = AdaptiveLinearizingController(gradient_weights, A, lam, kd, Z0, estimator=estimator,
                                                   theta=theta, regressor=paper_regressor,
                                                   dispersion_weights=dispersion_weights)
        if self.inner.theta(np.zeros(self.inner.n_states)).shape[0] != 1:
            raise ValueError("the GMV law predicts with the paper's one-parameter model (theta = [rho])")
        self.w, self.A, self.F0 = self.inner.w, float(A), float(F0)
        self.Ts, self.lam, self.q = float(Ts), float(lam), float(q)
        self.tracking = float(np.exp(-self.lam * self.Ts))

    @property
    def n_states(self) -> int:
        return self.inner.n_states + 1

    @property
    def state_names(self) -> tuple:
        return self.inner.state_names + ("F_prev",)

    @property
    def label(self) -> str:
        kind = "adaptive GMV" if self.inner.adaptive else "GMV"
        return f"{kind}, lam={self.lam:g}, q={self.q:g}"

    @property
    def guard(self):
        """The linearizing law's guard for q = 0 (the law divides by G); None for q > 0."""
        return self.inner.guard if self.q == 0 else None

    def check(self, t, xc, m) -> None:
        if self.q == 0:
            self.inner.check(t, xc[:-1], m)

    def initial_state(self, m0, r0) -> np.ndarray:
        return np.concatenate([self.inner.initial_state(m0, r0), [self.F0]])

    def horizon(self, xc, m):
        """tau = Ts phi1(a Ts) of the one-step prediction, h (vectorised along the last axis)."""
        Y, Zh, rho = m[-1], xc[0], self.inner.theta(xc[:-1])[0]
        a = -(xc[-1] / self.A) * self.w[-1] - rho * (Zh - 2.0 * Y)
        if self.inner.wd is not None:
            a = a + self.inner.wd[-1]
        return self.Ts * _phi1(a * self.Ts)

    def prediction(self, xc, m):
        """(alpha, beta) with Y^_{k+1} = alpha + beta F_k: g/l and g/l per m^3/h."""
        Y, Zh, rho = m[-1], xc[0], self.inner.theta(xc[:-1])[0]
        tau = self.horizon(xc, m)
        return Y + tau * rho * (-Y * (Zh - Y)) + tau * self.inner.dispersion(m), -tau * (self.w @ m) / self.A

    def predict(self, xc, m, F):
        """Y^_{k+1} (g/l) for the flow F (m^3/h) held over the next sample."""
        alpha, beta = self.prediction(xc, m)
        return alpha + beta * F

    def cost(self, xc, m, r, F):
        """J(F) of the module docstring, (g/l)^2, for setpoint r (g/l) and flow F (m^3/h)."""
        Y = m[-1]
        return ((r - self.predict(xc, m, F)) - self.tracking * (r - Y)) ** 2 + self.q * (F - xc[-1]) ** 2

    def law(self, t, xc, m, r):
        alpha, beta = self.prediction(xc, m)
        c = (1.0 - self.tracking) * (r - m[-1]) + m[-1] - alpha
        if self.q == 0:
            return c / np.maximum(beta, self.beta_floor(xc, m))
        return (beta * c + self.q * xc[-1]) / (beta * beta + self.q)

    def beta_floor(self, xc, m):
        """The smallest beta the q = 0 law divides by (-G floored at the guard's G_MIN), g/l per m^3/h."""
        return self.horizon(xc, m) * self.inner.G_MIN / self.A

    def derivative(self, t, xc, m, r, F, F_law):
        return np.append(self.inner.derivative(t, xc[:-1], m, r, F, F_law), 0.0)

    def update(self, t, xc, m, r, F):
        """F_{k-1} := F_k, the flow applied (m^3/h), at sample t (h)."""
        out = np.array(xc, float)
        out[-1] = F
        return out

    def signals(self, xc, m, r) -> dict:
        return self.inner.signals(xc[:-1], m, r)


def _death_rate(ctx) -> float:
    kd = ctx.params["kd_ctrl"]
    return ctx.preset.outlet_death_rate if kd is None else kd


def _sampling(ctx) -> float:
    if not ctx.Ts > 0:
        raise InputError("Ts", ctx.Ts, "> 0 h (at most t_end) for controller=gmv: a discrete-time law chooses F "
                         "at each sample t_k = k Ts, e.g. Ts = 0.5")
    return ctx.Ts


def _build(ctx):
    v = ctx.params
    est = LeastSquaresEstimator(1, v["omega"], v["gamma"], v["Gamma0"], [v["rho0"]])
    return GMVController(gradient_weights(ctx.model.scheme), ctx.A, ctx.F0, _sampling(ctx), v["lam"], v["q"],
                         _death_rate(ctx), v["Z0"], estimator=est, dispersion_weights=ctx.model.fixed_outlet_weights)


def _linearised(ctx, m_op, F_op):
    """The non-adaptive law in equilibrium at (m_op, F_op): rho = kd / Y, Z^ of the observer's rest, F_{k-1} = F.

    As for the linearizing law (:func:`~fbr_core.control.adaptive.observer_equilibrium`): the values its
    observer and estimator settle at, adaptation frozen.
    """
    kd = _death_rate(ctx)
    Y = float(m_op[-1])
    Zh = observer_equilibrium(ctx.model, ctx.A, kd, m_op, F_op)
    law = GMVController(gradient_weights(ctx.model.scheme), ctx.A, F_op, _sampling(ctx), ctx.params["lam"],
                        ctx.params["q"], kd, Zh, theta=[kd / Y], dispersion_weights=ctx.model.fixed_outlet_weights)
    return law, np.array([Zh, F_op])


#: the default weight of the flow's moves, (g COD/l)^2 / (m^3/h)^2: the loop is stable on the 4-point model
#: and the faithful plant from about 2e4 (its measurement: benchmarks/results/design_notes.md, Q_DEFAULT)
Q_DEFAULT = 5e4

CONTROLLERS.register(ControllerSpec(
    name="gmv", label="GMV (discrete)", color="#9467bd",
    doc="generalized minimum variance: F_k minimises [(S* - S^_{k+1}) - exp(-lam Ts) (S* - S_k)]^2 "
        "+ q (F_k - F_{k-1})^2 with the adaptive model's one-step prediction (paper's conclusion; needs Ts > 0)",
    fields=(*CONTROLLERS["adaptive"].fields,
            number("q", Q_DEFAULT, "(g COD/l)^2/(m^3/h)^2",
                   "GMV weight of the flow's moves q (F_k - F_{k-1})^2 (0: the sampled linearizing law)", 0, 1e12,
                   group="GMV (discrete)", ui=(0.0, 2e5, 1000.0))),
    build=_build,
    linearised=_linearised,
    verdict_label=lambda v: f"GMV linearised (adaptation frozen, q = {v['q']:g})",
    slower=lambda v, Ts: "a larger q",
    tuned=("q", "lam"),
    truth=lambda preset, X_out, S_out: preset.outlet_truth(X_out, S_out),
    needs_minimum_phase=False,
))
