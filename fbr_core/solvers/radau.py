"""Radau IIA (order 5) for a banded stiff system, restarted at every sample without losing its step size.

A sampled loop holds the flow F over each sampling period and changes it at
the next sample: the plant's right-hand side jumps there, so a multistep
method (BDF, LSODA) must start again at order 1 with a tiny step, about 25
steps per 0.5-h sample on a 400-cell grid whatever the accuracy needs.  A
one-step method needs no history: :meth:`BandedRadau.restart` takes the new
right-hand side at the sample and keeps the step size (and the step-size
controller's memory), so a smooth stretch costs one or two steps per sample.

The algorithm is SciPy's :class:`scipy.integrate.Radau` (Hairer & Wanner,
*Solving ODEs II*, §IV.8: the simplified Newton iteration in the
eigen-basis of the Butcher matrix, the embedded error estimate, the
predictive step-size controller), with its constants, with two changes:

* the two linear systems per Newton iteration, ``(mu/h) I - J`` real and
  complex, are factored in LAPACK band storage (``?gbtrf``/``?gbtrs``), where
  SciPy builds and factors a sparse matrix each time the step size changes;
* the Newton start is zero after a restart (the previous step's collocation
  polynomial belongs to the old right-hand side).

``tests/test_radau.py`` checks it against :class:`scipy.integrate.Radau` on
the same steps, its order, and the restart against one integration of a
smooth problem.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.linalg.lapack import dgbtrf, dgbtrs, zgbtrf, zgbtrs

from fbr_core.errors import SimulationError

__all__ = ["BandedRadau"]

S6 = 6 ** 0.5
C = np.array([(4 - S6) / 10, (4 + S6) / 10, 1.0])
E = np.array([-13 - 7 * S6, -13 + 7 * S6, -1]) / 3
MU_REAL = 3 + 3 ** (2 / 3) - 3 ** (1 / 3)
MU_COMPLEX = 3 + 0.5 * (3 ** (1 / 3) - 3 ** (2 / 3)) - 0.5j * (3 ** (5 / 6) + 3 ** (7 / 6))
T = np.array([[0.09443876248897524, -0.14125529502095421, 0.03002919410514742],
              [0.25021312296533332, 0.20412935229379994, -0.38294211275726192],
              [1.0, 1.0, 0.0]])
TI = np.array([[4.17871859155190428, 0.32768282076106237, 0.52337644549944951],
               [-4.17871859155190428, -0.32768282076106237, 0.47662355450055044],
               [0.50287263494578682, -2.57192694985560522, 0.59603920482822492]])
TI_REAL = TI[0]
TI_COMPLEX = TI[1] + 1j * TI[2]
P = np.array([[13 / 3 + 7 * S6 / 3, -23 / 3 - 22 * S6 / 3, 10 / 3 + 5 * S6],
              [13 / 3 - 7 * S6 / 3, -23 / 3 + 22 * S6 / 3, 10 / 3 - 5 * S6],
              [1 / 3, -8 / 3, 10 / 3]])
NEWTON_MAXITER = 6
MIN_FACTOR = 0.2
MAX_FACTOR = 10.0
EPS = np.finfo(float).eps


def _norm(x: np.ndarray) -> float:
    return float(np.linalg.norm(x) / x.size ** 0.5)


def _predict_factor(h_abs, h_abs_old, error_norm, error_norm_old) -> float:
    if error_norm_old is None or h_abs_old is None or error_norm == 0:
        multiplier = 1.0
    else:
        multiplier = h_abs / h_abs_old * (error_norm_old / error_norm) ** 0.25
    with np.errstate(divide="ignore"):
        return min(1.0, multiplier) * error_norm ** -0.25


class _BandLU:
    """LU factors of ``c I - J`` for J in band storage ``J[mu + i - j, j]``, shape (ml + mu + 1, n)."""

    def __init__(self, c: complex, J: np.ndarray, ml: int, mu: int):
        complex_ = isinstance(c, complex)
        ab = np.zeros((2 * ml + mu + 1, J.shape[1]), complex if complex_ else float)
        ab[ml:] = -J
        ab[ml + mu] += c
        lu, self.piv, info = (zgbtrf if complex_ else dgbtrf)(ab, ml, mu, overwrite_ab=True)
        if info != 0:
            raise np.linalg.LinAlgError(f"singular Newton matrix (?gbtrf info {info})")
        self.lu, self.ml, self.mu, self.trs = lu, ml, mu, zgbtrs if complex_ else dgbtrs

    def solve(self, b: np.ndarray) -> np.ndarray:
        x, info = self.trs(self.lu, self.ml, self.mu, b, self.piv)
        return x


class BandedRadau:
    """Radau IIA of order 5 for ``y' = fun(t, y)`` whose Jacobian has bandwidths (ml, mu).

    Parameters
    ----------
    ml, mu : int
        Lower and upper bandwidths of the Jacobian.
    rtol, atol : float
        Tolerances, as for :func:`scipy.integrate.solve_ivp` (``atol`` in the
        units of the states).
    first_step : float, optional
        The first step, in the units of t (default: 1e-3 of the first interval).

    Call :meth:`restart` with a right-hand side, its banded Jacobian and the
    interval, then :meth:`step` until :attr:`t` reaches the interval's end.
    ``nfev``, ``njev``, ``nlu`` and ``nsteps`` count over all intervals.
    """

    def __init__(self, ml: int, mu: int, rtol: float, atol: float, first_step: float | None = None):
        self.ml, self.mu = int(ml), int(mu)
        self.rtol, self.atol = float(rtol), float(atol)
        self.newton_tol = max(10 * EPS / self.rtol, min(0.03, self.rtol ** 0.5))
        self.h_abs: float | None = first_step
        self.h_abs_old: float | None = None
        self.error_norm_old: float | None = None
        self.nfev = self.njev = self.nlu = self.nsteps = 0
        self.fun = self.jac = None
        self.t = self.t_bound = 0.0
        self.y = self.f = self.J = None
        self.Q = self.y_old = None
        self.t_old = 0.0
        self.LU_real = self.LU_complex = None
        self.current_jac = False
        self.fresh = True

    def _f(self, t, y):
        self.nfev += 1
        return self.fun(t, y)

    def _J(self, t, y):
        self.njev += 1
        return self.jac(t, y)

    def _lu(self, c, J):
        self.nlu += 1
        return _BandLU(c, J, self.ml, self.mu)

    def restart(self, fun: Callable, jac: Callable, t: float, y: np.ndarray, t_bound: float) -> None:
        """Continue from (t, y) to ``t_bound`` with a new right-hand side ``fun(t, y)`` and ``jac(t, y)``.

        ``jac`` returns the Jacobian in band storage, shape (ml + mu + 1, n).
        The step size is kept from the previous interval (the first interval
        starts with a step of 1e-3 of its length).
        """
        self.fun, self.jac = fun, jac
        self.t, self.t_bound = float(t), float(t_bound)
        self.y = np.array(y, float)
        self.f = self._f(self.t, self.y)
        self.J = self._J(self.t, self.y)
        self.current_jac = True
        self.LU_real = self.LU_complex = None
        self.fresh = True
        if self.h_abs is None:
            self.h_abs = 1e-3 * (self.t_bound - self.t)

    def _newton(self, t, y, h, Z0, scale, LU_real, LU_complex):
        """SciPy's ``solve_collocation_system``: (converged, iterations, Z, rate)."""
        n = y.size
        M_real, M_complex = MU_REAL / h, MU_COMPLEX / h
        W = TI.dot(Z0)
        Z = Z0
        F = np.empty((3, n))
        ch = h * C
        dW_norm_old, rate, converged = None, None, False
        dW = np.empty_like(W)
        for k in range(NEWTON_MAXITER):
            for i in range(3):
                F[i] = self._f(t + ch[i], y + Z[i])
            if not np.all(np.isfinite(F)):
                break
            dW_real = LU_real.solve(F.T.dot(TI_REAL) - M_real * W[0])
            dW_complex = LU_complex.solve(F.T.dot(TI_COMPLEX) - M_complex * (W[1] + 1j * W[2]))
            dW[0], dW[1], dW[2] = dW_real, dW_complex.real, dW_complex.imag
            dW_norm = _norm(dW / scale)
            if dW_norm_old is not None:
                rate = dW_norm / dW_norm_old
            if rate is not None and (rate >= 1 or rate ** (NEWTON_MAXITER - k) / (1 - rate) * dW_norm > self.newton_tol):
                break
            W += dW
            Z = T.dot(W)
            if dW_norm == 0 or rate is not None and rate / (1 - rate) * dW_norm < self.newton_tol:
                converged = True
                break
            dW_norm_old = dW_norm
        return converged, k + 1, Z, rate

    def step(self) -> None:
        """One accepted step towards ``t_bound`` (the last one ends on it); raises SimulationError if it cannot."""
        t, y, f = self.t, self.y, self.f
        min_step = 10 * abs(np.nextafter(t, np.inf) - t)
        h_abs, h_abs_old, error_norm_old = self.h_abs, self.h_abs_old, self.error_norm_old
        if h_abs < min_step:
            h_abs, h_abs_old, error_norm_old = min_step, None, None
        J, LU_real, LU_complex, current_jac = self.J, self.LU_real, self.LU_complex, self.current_jac
        rejected = False
        while True:
            if h_abs < min_step:
                raise SimulationError(f"Radau: the step size fell below {min_step:.3g} h at t = {t:g} h")
            t_new = min(t + h_abs, self.t_bound)
            h = t_new - t
            h_abs = h
            Z0 = np.zeros((3, y.size)) if self.fresh else self._dense(t + h * C).T - y
            scale = self.atol + np.abs(y) * self.rtol
            converged = False
            while not converged:
                if LU_real is None or LU_complex is None:
                    LU_real, LU_complex = self._lu(MU_REAL / h, J), self._lu(MU_COMPLEX / h, J)
                converged, n_iter, Z, rate = self._newton(t, y, h, Z0, scale, LU_real, LU_complex)
                if not converged:
                    if current_jac:
                        break
                    J, current_jac = self._J(t, y), True
                    LU_real = LU_complex = None
            if not converged:
                h_abs *= 0.5
                LU_real = LU_complex = None
                continue
            y_new = y + Z[-1]
            ZE = Z.T.dot(E) / h
            error = LU_real.solve(f + ZE)
            scale = self.atol + np.maximum(np.abs(y), np.abs(y_new)) * self.rtol
            error_norm = _norm(error / scale)
            safety = 0.9 * (2 * NEWTON_MAXITER + 1) / (2 * NEWTON_MAXITER + n_iter)
            if rejected and error_norm > 1:
                error = LU_real.solve(self._f(t, y + error) + ZE)
                error_norm = _norm(error / scale)
            if error_norm > 1 or not np.isfinite(error_norm):
                factor = _predict_factor(h_abs, h_abs_old, error_norm, error_norm_old) if np.isfinite(error_norm) \
                    else MIN_FACTOR
                h_abs *= max(MIN_FACTOR, safety * factor)
                LU_real = LU_complex = None
                rejected = True
                continue
            break
        recompute_jac = n_iter > 2 and rate > 1e-3
        factor = min(MAX_FACTOR, safety * _predict_factor(h_abs, h_abs_old, error_norm, error_norm_old))
        if not recompute_jac and factor < 1.2:
            factor = 1.0
        else:
            LU_real = LU_complex = None
        f_new = self._f(t_new, y_new)
        if recompute_jac:
            J, current_jac = self._J(t_new, y_new), True
        else:
            current_jac = False
        self.h_abs_old, self.error_norm_old, self.h_abs = self.h_abs, error_norm, h_abs * factor
        self.y_old, self.t_old, self.t, self.y, self.f = y, t, t_new, y_new, f_new
        self.Q = Z.T.dot(P)
        self.J, self.LU_real, self.LU_complex, self.current_jac = J, LU_real, LU_complex, current_jac
        self.fresh = False
        self.nsteps += 1

    def _dense(self, t) -> np.ndarray:
        """The last step's collocation polynomial at time(s) t, shape (n,) or (n, nt)."""
        x = (np.asarray(t, float) - self.t_old) / (self.t - self.t_old)
        p = np.cumprod(np.tile(x, (3, 1)) if x.ndim else np.tile(x, 3), axis=0)
        y = self.Q.dot(p)
        return y + (self.y_old[:, None] if y.ndim == 2 else self.y_old)

    def dense(self, t) -> np.ndarray:
        """The solution at times ``t`` within the last step, shape (nt, n)."""
        t = np.atleast_1d(np.asarray(t, float))
        return self._dense(t).T
