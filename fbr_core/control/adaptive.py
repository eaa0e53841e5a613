"""Adaptive linearizing control of the outlet concentration (paper eqs 14-18, 21-24).

The controlled output is Y = S at the outlet, the input the flow rate F.
With the outlet gradient of the controller's model

    G = b_{p+1,0} S_in + sum_i b_{p+1,i} S_i            (g/l/m, negative)

(for any scheme: ``G = d0[-1] S_in + D[-1, :] S``) the output obeys

    dY/dt = -(F/A) G + D + theta^T phi                  (eq 15)

with D the F-independent linear terms of the model's outlet row (axial
dispersion, SPEC section 10: ``D = Dax (d20[-1] S_in + D2[-1, :] S)``, from
:attr:`~fbr_core.system.DiscreteSystem.fixed_outlet_weights`; D = 0 in the
paper's plug flow), unknown parameters theta and a regressor phi built from measured and
estimated quantities.  The paper's case study has one parameter: writing
mu_out = rho S_out and Z = S_out + k1 X_out, theta = [rho] and
phi = [-Y (Z - Y)] (eq 22).  Z is reconstructed by the asymptotic observer

    dZ^/dt = -(F/A) G + D - kd (Z^ - Y)                 (eq 24)

which needs no kinetics (its error decays like exp(-kd t)); theta by least
squares with forgetting on the filtered output equation (eq 18a-d):

    dPsi/dt   = -omega Psi + phi
    dPsi0/dt  = -omega Psi0 + omega Y - (F/A) G + D
    dtheta/dt = Gamma Psi (Y - Psi0 - Psi^T theta)
    dGamma/dt = -Gamma Psi Psi^T Gamma + gamma Gamma,   Gamma(0) = Gamma0 I

(``Y - Psi0 - Psi^T theta`` decays like exp(-omega t) for the true theta,
and is exactly zero from the start with Psi(0) = 0, Psi0(0) = Y(0), the
initial values used here).  The control law makes dY/dt = lam (S* - Y):

    F = A [lam (S* - Y) - theta^^T phi - D] / (-G)      (eq 23)

so that on its own model (plug flow or dispersive) the outlet error obeys
d(S* - Y)/dt = -lam (S* - Y) between setpoint changes.  It is undefined when G >= 0 (the measured profile no longer decreases
towards the outlet); the closed loop stops with :class:`ControlLawError`
once -G falls below ``G_MIN``.  With dispersion that is where a fine scheme
goes: Danckwerts' outlet condition S'(H) = 0 takes the flow's direct action
on the outlet away as the grid resolves it (G -> 0), so the law is defined
on coarse dispersive models only.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from fbr_core.control.base import CONTROLLERS, ControllerBase, ControllerSpec
from fbr_core.control.kernel import ScalarKernel
from fbr_core.errors import ControlLawError
from fbr_core.fields import number, optional_number
from fbr_core.spatial.base import gradient_weights

__all__ = ["ControlLawError", "LeastSquaresEstimator", "ZObserver", "AdaptiveLinearizingController",
           "paper_regressor", "observer_equilibrium"]




class LeastSquaresEstimator:
    """Least squares with forgetting for ``dY/dt = u + theta^T phi`` (paper eq 18a-d).

    Parameters
    ----------
    n_theta : int
        Number of unknown parameters.
    omega : float
        Filter constant, 1/h (> 0).
    gamma : float
        Forgetting rate, 1/h (>= 0); at steady excitation the adaptation rate
        ``Gamma |Psi|^2`` tends to gamma.
    Gamma0 : float
        Initial gain, Gamma(0) = Gamma0 I (> 0); for the paper's rho (l/(g h)),
        whose filtered regressor Psi is in (g/l)^2 h, the unit is (l/g)^4 / h^3.
    theta0 : array_like, shape (n_theta,)
        Initial estimate.

    Notes
    -----
    State layout: ``[Psi (n), Psi0, theta (n), Gamma (n*n, row-major)]``.
    """

    def __init__(self, n_theta: int, omega: float, gamma: float, Gamma0: float, theta0):
        if int(n_theta) != n_theta or n_theta < 1:
            raise ValueError(f"n_theta must be an integer >= 1, got {n_theta!r}")
        if not omega > 0:
            raise ValueError(f"omega must be > 0 1/h, got {omega!r}")
        if not gamma >= 0:
            raise ValueError(f"gamma must be >= 0 1/h, got {gamma!r}")
        if not Gamma0 > 0:
            raise ValueError(f"Gamma0 must be > 0, got {Gamma0!r}")
        self.n = int(n_theta)
        self.omega, self.gamma, self.Gamma0 = float(omega), float(gamma), float(Gamma0)
        self.theta0 = np.asarray(theta0, float).reshape(self.n)

    @property
    def n_states(self) -> int:
        return 2 * self.n + 1 + self.n * self.n

    @property
    def state_names(self) -> tuple:
        n = self.n
        return (tuple(f"Psi{i}" for i in range(n)) + ("Psi0",) + tuple(f"theta{i}" for i in range(n))
                + tuple(f"Gamma{i}{j}" for i in range(n) for j in range(n)))

    def initial_state(self, Y0: float) -> np.ndarray:
        n = self.n
        return np.concatenate([np.zeros(n), [float(Y0)], self.theta0, (self.Gamma0 * np.eye(n)).ravel()])

    def theta(self, w: np.ndarray) -> np.ndarray:
        """Estimates theta^ from states ``w`` (n_states[, nt]) -> (n[, nt])."""
        return w[self.n + 1 : 2 * self.n + 1]

    def gain(self, w: np.ndarray) -> np.ndarray:
        """Gain matrix Gamma from states ``w`` (n_states[, nt]) -> (n, n[, nt])."""
        n = self.n
        return w[2 * n + 1 :].reshape((n, n) + w.shape[1:])

    def derivative(self, w: np.ndarray, Y: float, u: float, phi: np.ndarray) -> np.ndarray:
        """d w/dt for output Y (g/l), known input term u = -(F/A) G (g/l/h) and regressor phi."""
        n, om, ga = self.n, self.omega, self.gamma
        if n == 1:
            psi, psi0, th, g = w[0], w[1], w[2], w[3]
            ph = phi[0]
            err = Y - psi0 - psi * th
            return np.array([-om * psi + ph, -om * psi0 + om * Y + u, g * psi * err, -g * psi * psi * g + ga * g])
        psi = w[:n]
        psi0 = w[n]
        th = w[n + 1 : 2 * n + 1]
        G = w[2 * n + 1 :].reshape(n, n)
        err = Y - psi0 - psi @ th
        Gp = G @ psi
        dG = -np.outer(Gp, Gp) + ga * G
        return np.concatenate([-om * psi + phi, [-om * psi0 + om * Y + u], Gp * err, dG.ravel()])


class ZObserver:
    """Asymptotic observer of Z = S_out + k1 X_out (paper eq 24): needs no kinetics.

    Parameters
    ----------
    kd : float
        Death rate known to the controller, 1/h; the error decays like exp(-kd t).
    A : float
        Cross-section, m^2.
    """

    def __init__(self, kd: float, A: float):
        self.kd, self.A = float(kd), float(A)

    def derivative(self, Z_hat, Y, G, F, D=0.0):
        """dZ^/dt (g/l/h) for output Y (g/l), outlet gradient G (g/l/m), applied flow F (m^3/h) and the
        F-independent outlet terms D (g/l/h, 0 in plug flow)."""
        return -(F / self.A) * G + D - self.kd * (Z_hat - Y)


def paper_regressor(Y, Z_hat, m):
    """phi = [-Y (Z^ - Y)] of the paper's case study (theta = [rho], mu_out = rho S_out)."""
    return (-Y * (Z_hat - Y))[None, ...] if np.ndim(Y) else np.array([-Y * (Z_hat - Y)])


class AdaptiveLinearizingController(ControllerBase):
    """The adaptive linearizing controller (paper eqs 18, 23, 24), general vector form.

    Parameters
    ----------
    gradient_weights : array_like, shape (nm,)
        w with G = w @ m over the measurement vector m = [S_in, S_1..S_M]: the
        last row of the controller's model's derivative, 1/m.
    A : float
        Cross-section, m^2.
    lam : float
        Rate of the reference model dY/dt = lam (S* - Y), 1/h.
    kd : float
        Death rate used in the observer, 1/h.
    Z0 : float
        Initial estimate of Z, g/l.
    estimator : LeastSquaresEstimator or None
        The parameter estimator; None for the non-adaptive law with fixed
        ``theta``.
    theta : array_like, optional
        Fixed parameters when ``estimator`` is None (e.g. [rho], l/(g h)).
    regressor : callable
        ``regressor(Y, Z_hat, m) -> phi`` with shape (n_theta[, nt]); default
        the paper's :func:`paper_regressor`.
    dispersion_weights : array_like, shape (nm,), optional
        wd with D = wd @ m: the F-independent terms of the outlet row of the
        controller's model (axial dispersion), 1/h; None (plug flow) for D = 0.
    """

    def __init__(self, gradient_weights, A: float, lam: float, kd: float, Z0: float,
                 estimator: LeastSquaresEstimator | None = None, theta=None,
                 regressor: Callable = paper_regressor, dispersion_weights=None):
        if not lam > 0:
            raise ValueError(f"lam must be > 0 1/h, got {lam!r}")
        if estimator is None and theta is None:
            raise ValueError("give an estimator (adaptive law) or fixed theta (non-adaptive law)")
        self.w = np.asarray(gradient_weights, float)
        self.wd = None if dispersion_weights is None else np.asarray(dispersion_weights, float)
        if self.wd is not None and self.wd.shape != self.w.shape:
            raise ValueError(f"dispersion_weights must have the gradient weights' shape {self.w.shape}, "
                             f"got {self.wd.shape}")
        self.A, self.lam = float(A), float(lam)
        self.observer = ZObserver(kd, A)
        self.Z0 = float(Z0)
        self.estimator = estimator
        self.theta_fixed = None if theta is None else np.asarray(theta, float).ravel()
        self.regressor = regressor

    @property
    def adaptive(self) -> bool:
        return self.estimator is not None

    @property
    def n_states(self) -> int:
        return 1 + (self.estimator.n_states if self.adaptive else 0)

    @property
    def state_names(self) -> tuple:
        return ("Z_hat",) + (self.estimator.state_names if self.adaptive else ())

    @property
    def label(self) -> str:
        return f"{'adaptive ' if self.adaptive else ''}linearizing law, lam={self.lam:g}"

    def initial_state(self, m0, r0) -> np.ndarray:
        head = np.array([self.Z0])
        if not self.adaptive:
            return head
        return np.concatenate([head, self.estimator.initial_state(float(np.asarray(m0)[-1]))])

    def theta(self, xc):
        """Current theta^ (n_theta[, nt])."""
        if self.adaptive:
            return self.estimator.theta(xc[1:])
        tail = np.shape(xc)[1:]
        return self.theta_fixed.reshape((-1,) + (1,) * len(tail)) * np.ones(tail)

    def gradient(self, m):
        """Outlet gradient G = w @ m (g/l/m), vectorised along the last axis of m."""
        return self.w @ m

    def dispersion(self, m):
        """The F-independent outlet terms D = wd @ m (g/l/h), vectorised along the last axis of m; 0.0 in plug flow."""
        return 0.0 if self.wd is None else self.wd @ m

    #: the law is declared undefined once -G falls below this, g/l/m
    G_MIN = 1e-4

    def guard(self, t, xc, m):
        """-G - G_MIN: must stay positive (the closed loop stops with :class:`ControlLawError` when it crosses 0)."""
        return -(self.w @ m) - self.G_MIN

    def check(self, t, xc, m):
        """Raise :class:`ControlLawError` when the outlet gradient is too close to zero or positive."""
        G = self.w @ m
        if np.any(-G < 1.001 * self.G_MIN):
            raise ControlLawError(
                f"the linearizing law is undefined at t = {float(np.max(t)):.4g} h: the outlet gradient G it "
                f"divides by has climbed to the guard -{self.G_MIN:g} g/l/m (G must stay clearly negative: the "
                "measured profile no longer decreases towards the outlet, and F = A(...)/(-G) would blow up); "
                "the loop is unstable on this plant: lower lam, use the PI controller or a minimum-phase "
                "discretisation")

    def law(self, t, xc, m, r):
        Y = m[-1]
        G = self.w @ m
        phi = self.regressor(Y, xc[0], m)
        th = self.theta(xc)
        num = self.lam * (r - Y) - np.sum(th * phi, axis=0) - self.dispersion(m)
        return self.A * num / np.maximum(-G, self.G_MIN)

    def derivative(self, t, xc, m, r, F, F_law):
        Y = m[-1]
        G = self.w @ m
        D = self.dispersion(m)
        dz = self.observer.derivative(xc[0], Y, G, F, D)
        if not self.adaptive:
            return np.array([dz])
        phi = self.regressor(Y, xc[0], m)
        dw = self.estimator.derivative(xc[1:], Y, -(F / self.A) * G + D, phi)
        return np.concatenate([[dz], dw])

    def scalar_kernel(self, nm: int) -> ScalarKernel | None:
        """The law and the observer/estimator dynamics on floats for ``nm`` measurements.

        Reads v = [Y, G] (see :mod:`fbr_core.control.kernel`), and D (the
        dispersion weights' functional) as a third when the model has one;
        available for the paper's case (one parameter, the default
        :func:`paper_regressor`), None otherwise.
        """
        if int(nm) != self.w.size:
            raise ValueError(f"the controller's gradient weights have {self.w.size} entries, the sensor gives {nm}")
        if self.regressor is not paper_regressor:
            return None
        if self.adaptive and self.estimator.n != 1:
            return None
        if not self.adaptive and self.theta_fixed.size != 1:
            return None
        last = np.zeros(self.w.size)
        last[-1] = 1.0
        plug = self.wd is None
        weights = np.vstack([last, self.w] + ([] if plug else [self.wd]))
        A, lam, kd, g_min = self.A, self.lam, self.observer.kd, self.G_MIN
        if self.adaptive:
            om, ga = self.estimator.omega, self.estimator.gamma

            def law(xc, v, r):
                Y, G, D = (v[0], v[1], 0.0) if plug else v
                return A * (lam * (r - Y) - xc[3] * (-Y * (xc[0] - Y)) - D) / max(-G, g_min)

            def derivative(xc, v, r, F, F_law):
                Y, G, D = (v[0], v[1], 0.0) if plug else v
                Zh, psi, psi0, th, g = xc
                u = -(F / A) * G + D
                err = Y - psi0 - psi * th
                return [u - kd * (Zh - Y), -om * psi + -Y * (Zh - Y), -om * psi0 + om * Y + u, g * psi * err,
                        -g * psi * psi * g + ga * g]
        else:
            th = float(self.theta_fixed[0])

            def law(xc, v, r):
                Y, G, D = (v[0], v[1], 0.0) if plug else v
                return A * (lam * (r - Y) - th * (-Y * (xc[0] - Y)) - D) / max(-G, g_min)

            def derivative(xc, v, r, F, F_law):
                Y, G, D = (v[0], v[1], 0.0) if plug else v
                return [-(F / A) * G + D - kd * (xc[0] - Y)]

        return ScalarKernel(weights, law, derivative)

    def signals(self, xc, m, r) -> dict:
        out = {"Z_hat": xc[0], "G": self.w @ m}
        th = self.theta(xc)
        if th.shape[0] == 1:
            out["rho_hat"] = th[0]
        else:
            out.update({f"theta{i}_hat": th[i] for i in range(th.shape[0])})
        if self.adaptive:
            g = self.estimator.gain(xc[1:])
            if g.shape[0] == 1:
                out["Gamma"] = g[0, 0]
            else:
                out.update({f"Gamma{i}{i}": g[i, i] for i in range(g.shape[0])})
        return out





def _death_rate(ctx) -> float:
    kd = ctx.params["kd_ctrl"]
    return ctx.preset.outlet_death_rate if kd is None else kd


def _build(ctx):
    v = ctx.params
    est = LeastSquaresEstimator(1, v["omega"], v["gamma"], v["Gamma0"], [v["rho0"]])
    return AdaptiveLinearizingController(gradient_weights(ctx.model.scheme), ctx.A, v["lam"], _death_rate(ctx),
                                         v["Z0"], estimator=est, dispersion_weights=ctx.model.fixed_outlet_weights)


def observer_equilibrium(model, A: float, kd: float, m_op, F_op: float) -> float:
    """Z^ where the observer (eq 24) rests at (m_op, F_op): Y + (F (-G) / A + D) / kd, g/l.

    With Y, G and D the model's outlet, gradient and F-independent outlet
    terms read on the measurements ``m_op`` (g/l), flow F_op (m^3/h), kd (1/h).
    """
    Y, G = float(m_op[-1]), float(gradient_weights(model.scheme) @ m_op)
    wd = model.fixed_outlet_weights
    Zh = Y + F_op * (-G) / (A * kd)
    return Zh if wd is None else Zh + float(wd @ m_op) / kd


def _linearised(ctx, m_op, F_op):
    """The non-adaptive law in equilibrium at (m_op, F_op): rho = kd / Y, Z^ of :func:`observer_equilibrium`.

    These are the values the adaptive law's observer and estimator settle
    at, so the law's linearisation is the adaptive loop's with adaptation frozen.
    """
    kd = _death_rate(ctx)
    Y = float(m_op[-1])
    Zh = observer_equilibrium(ctx.model, ctx.A, kd, m_op, F_op)
    law = AdaptiveLinearizingController(gradient_weights(ctx.model.scheme), ctx.A, ctx.params["lam"], kd, Zh,
                                        theta=[kd / Y], dispersion_weights=ctx.model.fixed_outlet_weights)
    return law, np.array([Zh])


_G = "Controller"
CONTROLLERS.register(ControllerSpec(
    name="adaptive", label="adaptive linearizing", color="#1f77b4",
    doc="adaptive linearizing controller (paper eqs 18, 23, 24)",
    fields=(
        number("lam", 2.0, "1/h", "rate of the reference model dY/dt = lam (S* - Y)", 0, 1e3, lo_open=True, group=_G,
               ui=(0.1, 10.0, 0.1)),
        number("omega", 0.5, "1/h", "filter constant of the least-squares estimator", 0, 1e3, lo_open=True,
               group=_G, ui=(0.05, 5.0, 0.05)),
        number("gamma", 0.1, "1/h", "forgetting rate of the least-squares estimator", 0, 1e3, group=_G,
               ui=(0.0, 1.0, 0.01)),
        number("Gamma0", 1.0, "(l/g COD)^4/h^3", "initial gain of the least-squares estimator", 0, 1e9,
               lo_open=True, group=_G, ui=(0.1, 100.0, 0.1)),
        number("rho0", 0.181, "l/(g COD h)", "initial estimate of rho = mu_out / S_out", 0, 1e3, group=_G,
               ui=(0.01, 1.0, 0.005)),
        number("Z0", 1.59, "g COD/l", "initial estimate of Z = S_out + k1 X_out", 0, 1e4, group=_G,
               ui=(0.1, 10.0, 0.01)),
        optional_number("kd_ctrl", None, "1/h", "death rate used inside the controller (auto: the model's)", 0, 10,
                        lo_open=True, group=_G, ui=(0.01, 0.2, 0.005)),
    ),
    build=_build,
    linearised=_linearised,
    verdict_label=lambda v: "Adaptive law linearised (adaptation frozen)",
    slower=lambda v, Ts: "a smaller lam",
    truth=lambda preset, X_out, S_out: preset.outlet_truth(X_out, S_out),
    needs_minimum_phase=True,
))
