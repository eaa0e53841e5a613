"""Fitting a bed's parameters to its log: weighted least squares, intervals, identifiability.

The method:

* **Parameters.** Any numeric model keys (the preset's kinetics, the bed's
  A, H, Dax), fitted in their natural logarithms θ = ln(value), within
  bounds: the key's allowed range, at most a factor :data:`BOUND_FACTOR`
  either side of the start.
* **Residuals.** Model minus measurement at every measured value, divided
  by that column's σ (g COD/l).  A σ not given is estimated from the
  column's residuals, ``σ² = SSR / (n_c - p n_c / n)``, and the fit repeated
  with it until σ settles (by :data:`SIGMA_SETTLED`, at most
  :data:`SIGMA_PASSES` passes).
* **Sensitivities.** Differences of whole runs in θ (step
  :data:`DIFF_STEP`) at the integrator tolerances :data:`FIT_RTOL`,
  :data:`FIT_ATOL`: forward differences (one run per key) steer the
  search; central ones (two per key) give the covariance at the optimum,
  where the truncation error, about DIFF_STEP² ≈ 1e-6 relative, and the
  integrator's, about FIT_RTOL / DIFF_STEP ≈ 1e-4, are both far below what
  a 95 % interval needs (the tolerances are a plain run's own).
* **Intervals.** The Gauss–Newton covariance ``(JᵀJ)⁻¹`` of θ at the
  optimum gives the standard errors; the 95 % interval is
  ``exp(θ ± t₀.₉₇₅ s_θ)`` (t with n - p degrees of freedom), and the
  standard error of the value ``value · s_θ``.  With ``profile`` the
  profile likelihood gives a second interval: every value of one key whose
  best χ² (the others re-fitted, σ fixed) is within χ²₁(0.95) = 3.84 of the
  minimum.
* **Identifiability.** A key is not identifiable from this log when its
  relative standard error ``s_θ`` exceeds :data:`MAX_RELATIVE_STD`, or when
  its profile stays below the threshold up to a bound.  A pair whose
  correlation exceeds :data:`CORRELATED` in magnitude is named as strongly
  correlated: a warning, not a verdict.
"""

from __future__ import annotations

import math
import multiprocessing
import os
import signal
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from scipy import optimize, stats

from fbr_core.cancel import exit_with_parent
from fbr_core.data.driven import run_on_log
from fbr_core.data.log import PlantLog
from fbr_core.errors import InputError, SimulationError, SteadyStateError
from fbr_core.experiment.keys import model_keys
from fbr_core.experiment.settings import Settings, model_spec
from fbr_core.model.base import MODELS

__all__ = ["FitResult", "fit", "fit_keys", "default_fit_keys", "fit_settings", "FIT_DISCRETISATION", "parse_sigma", "BOUND_FACTOR",
           "DIFF_STEP", "FIT_RTOL", "FIT_ATOL", "MAX_RELATIVE_STD", "MAX_WORKERS", "CORRELATED", "SIGMA_PASSES",
           "PROFILE_THRESHOLD"]

#: the discretisation a fit runs on unless told otherwise: on a 240-h log with moving inputs, written by upwind2 on
#: 400 cells, its estimates of mumax, Kc and kd are within 0.2 % of the truth (the 95 % half-width at σ = 0.004
#: g COD/l is 2.6 %), where the paper's collocation (p = 4, α = 0, β = 4, one element) is off by 33 % and
#: upwind2 on 50 cells by 2 %, at a fifth of the latter's time (``benchmarks/fit_discretisation.py``)
FIT_DISCRETISATION = {"method": "collocation", "p": 4, "alpha": 1, "beta": 1, "elements": 4}
#: the fit's bounds: at most this factor below and above the start (within the key's own range)
BOUND_FACTOR = 100.0
#: step of the central differences in ln(value)
DIFF_STEP = 1e-3
#: integrator tolerances of every run of a fit (relative; g/l)
FIT_RTOL, FIT_ATOL = 1e-7, 1e-10
#: relative standard error above which a key is not identifiable from the log
MAX_RELATIVE_STD = 0.5
#: ``|correlation|`` above which a pair of keys is named as strongly correlated
CORRELATED = 0.95
#: fits repeated with re-estimated σ at most
SIGMA_PASSES = 4
#: increase of χ² that bounds the 95 % profile-likelihood interval (χ² with one degree of freedom)
PROFILE_THRESHOLD = float(stats.chi2.ppf(0.95, 1))
#: least-squares solves of the model's residuals at most (per pass)
MAX_EVALUATIONS = 60
#: the search stops when a step changes θ by less than XTOL (relative) or χ² by less than FTOL (relative): both
#: far below what the intervals resolve (a standard error of 1 % is 1e-2 in θ)
XTOL, FTOL = 1e-6, 1e-8
#: processes a fit may use
MAX_WORKERS = max(1, min(8, os.cpu_count() or 1))
#: σ counts as settled when no column's estimate moved by more than this fraction in a pass
SIGMA_SETTLED = 0.05

_FAILED = (SimulationError, SteadyStateError, np.linalg.LinAlgError, FloatingPointError, OverflowError)


def fit_keys(s: Settings) -> tuple[str, ...]:
    """The keys a fit may estimate: the numeric settings of the model (``A``, ``H``, ``Dax`` and the preset's)."""
    return tuple(k for k in model_keys(s) if model_spec(s.model, k).kind == "float")


def default_fit_keys(s: Settings) -> tuple[str, ...]:
    """The keys a fit starts with when none are named: the model preset's rate constants (unit 1/h), the
    parameters a bed's log most often corrects; the yields and the bed's geometry are usually known."""
    return tuple(k for k in MODELS[s.model].keys if model_spec(s.model, k).unit == "1/h")


def fit_settings(s: Settings, discretisation: dict | None = None) -> Settings:
    """``s`` on the discretisation a fit runs on (default :data:`FIT_DISCRETISATION`; ``{}``: ``s``'s own)."""
    return Settings.from_mapping(FIT_DISCRETISATION if discretisation is None else discretisation, s)


def parse_sigma(text: str | None, names) -> dict:
    """``S_out=0.004,S@0.5=0.01`` -> {name: σ (g COD/l)}; each name must be a measured column, each σ > 0."""
    out: dict = {}
    for item in (text or "").split(","):
        if not item.strip():
            continue
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or name not in names:
            raise InputError("--sigma", item.strip(), "NAME=VALUE with NAME a measured column: " + ", ".join(names))
        try:
            sigma = float(value)
        except ValueError:
            raise InputError("--sigma", item.strip(), "a number of g COD/l after '='") from None
        if not (math.isfinite(sigma) and sigma > 0):
            raise InputError("--sigma", item.strip(), "a finite σ > 0 g COD/l")
        out[name] = sigma
    return out


@dataclass
class FitResult:
    """What :func:`fit` found.

    Attributes
    ----------
    keys : tuple of str
    estimates, std, relative_std : dict
        Key -> the estimate, its standard error (the key's unit) and ``s_θ`` (the standard error of its logarithm,
        about std / estimate).
    ci95, profile_ci95 : dict
        Key -> [lo, hi], the Gauss–Newton interval and (with ``profile``) the profile-likelihood one; an end of
        the profile interval at a bound means the profile did not cross the threshold before it.
    correlation : ndarray (p, p)
    sigma, rmse, lag1 : dict
        Measured name -> σ used (g COD/l), the RMS residual (g COD/l) and the lag-1 autocorrelation of the residuals.
    sigma_given : tuple of str
        The names whose σ was given rather than estimated.
    n_obs : dict
        Measured name -> number of values.
    identifiable : dict
        Key -> bool.
    correlated : list of (str, str)
    settings : Settings
        The start settings with the estimates.
    runs : int
        Model runs.
    seconds : float
        Wall time, s.
    """

    keys: tuple
    estimates: dict
    std: dict
    relative_std: dict
    ci95: dict
    correlation: np.ndarray
    sigma: dict
    sigma_given: tuple
    rmse: dict
    lag1: dict
    n_obs: dict
    identifiable: dict
    correlated: list
    settings: Settings
    runs: int
    seconds: float
    chi2: float
    label: str
    profile_ci95: dict | None = None
    bounds: dict = field(default_factory=dict)
    message: str = ""

    def to_dict(self) -> dict:
        """The JSON report: the estimates, intervals, σ, verdicts and the settings with the estimates."""
        out = {
            "estimates": self.estimates, "std": self.std, "relative_std": self.relative_std, "ci95": self.ci95,
            "correlation": {"keys": list(self.keys), "matrix": _finite(self.correlation).tolist()},
            "sigma": self.sigma, "sigma_estimated": [n for n in self.sigma if n not in self.sigma_given],
            "rmse": self.rmse, "lag1_autocorrelation": self.lag1, "n_obs": self.n_obs,
            "identifiable": self.identifiable, "correlated": [list(p) for p in self.correlated],
            "bounds": self.bounds, "chi2": self.chi2, "runs": self.runs, "seconds": self.seconds,
            "discretisation": self.label, "message": self.message, "settings": self.settings.to_dict(),
        }
        if self.profile_ci95 is not None:
            out["profile_ci95"] = self.profile_ci95
        return _json_safe(out)


def _finite(a: np.ndarray) -> np.ndarray:
    return np.where(np.isfinite(a), a, np.nan)


def _json_safe(value):
    """Non-finite floats as None (JSON has no NaN or infinity)."""
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    return value


def _predicted(s: Settings, log: PlantLog, keys, interp: str, theta) -> dict:
    """The model's values at the log's measurements with ``keys`` at exp(theta), g/l."""
    values = {k: float(math.exp(t)) for k, t in zip(keys, theta)}
    try:
        trial = Settings.from_mapping(values, s)
    except InputError as exc:  # a trial the model's own rules refuse (e.g. mumax below kd)
        raise SimulationError(str(exc)) from None
    return run_on_log(trial, log, interp, rtol=FIT_RTOL, atol=FIT_ATOL, check=False).predicted


def _predicted_or_failure(job):
    """:func:`_predicted` in a worker process: the failure is returned, to be raised by the caller."""
    try:
        return _predicted(*job)
    except _FAILED as exc:
        return exc


def _quiet_worker(parent: int) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C stops the fit in the main process, which ends the pool
    exit_with_parent(parent)


class _Problem:
    """The residual function of a fit and its bookkeeping (runs, progress); ``pool`` runs batches in parallel."""

    def __init__(self, s: Settings, log: PlantLog, keys, interp: str, progress, pool=None):
        self.s, self.log, self.keys, self.interp, self.progress = s, log, tuple(keys), interp, progress
        self.names = tuple(log.measured)
        self.observed = {n: np.asarray(log.measured[n][1], float) for n in self.names}
        self.runs = 0
        self.pool = pool

    def _count(self, n: int) -> None:
        self.runs += n
        if self.progress is not None:
            self.progress(self.runs)

    def predict(self, theta: np.ndarray) -> dict:
        try:
            return _predicted(self.s, self.log, self.keys, self.interp, theta)
        finally:
            self._count(1)

    def raw(self, theta) -> dict:
        pred = self.predict(theta)
        return {n: pred[n] - self.observed[n] for n in self.names}

    def raw_many(self, thetas) -> list:
        """:meth:`raw` of several θ, on the pool when there is one; the first failure is raised."""
        if self.pool is None or len(thetas) < 2:
            return [self.raw(th) for th in thetas]
        jobs = [(self.s, self.log, self.keys, self.interp, np.asarray(th, float)) for th in thetas]
        out = []
        for pred in self.pool.map(_predicted_or_failure, jobs):
            self._count(1)
            if isinstance(pred, BaseException):
                raise pred
            out.append({n: pred[n] - self.observed[n] for n in self.names})
        return out

    def weighted(self, raw: dict, sigma: dict) -> np.ndarray:
        return np.concatenate([raw[n] / sigma[n] for n in self.names])


def _check_keys(s: Settings, log: PlantLog, keys) -> tuple:
    allowed = fit_keys(s)
    if not keys:
        raise InputError("--fit", "", "one or more keys, comma-separated, from " + ", ".join(allowed))
    for k in keys:
        if k not in allowed:
            raise InputError("--fit", k, f"a numeric key of the model {s.model!r}: " + ", ".join(allowed))
        if not getattr(s, k) > 0:
            raise InputError("--fit", k, f"a key whose start value is > 0 (the fit works in its logarithm; "
                             f"{k} = {getattr(s, k)!r}: give a start with --set {k}=...)")
    if len(set(keys)) != len(keys):
        raise InputError("--fit", ",".join(keys), "each key once")
    if not log.measured:
        raise InputError("--columns", log.columns.to_text(), "at least one measured column (S_out or S@z) to fit")
    n = log.n_obs()
    if n <= len(keys):
        raise InputError("--fit", ",".join(keys), f"fewer keys than measured values (the log has {n})")
    return tuple(keys)


def _bounds(s: Settings, keys) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = [], []
    for k in keys:
        spec, start = model_spec(s.model, k), float(getattr(s, k))
        a, b = start / BOUND_FACTOR, start * BOUND_FACTOR
        if spec.lo is not None:
            a = max(a, spec.lo * (1 + 1e-12) if spec.lo > 0 else a)
        if spec.hi is not None:
            b = min(b, spec.hi * (1 - 1e-12))
        lo.append(math.log(a))
        hi.append(math.log(b))
    return np.array(lo), np.array(hi)


def fit(s: Settings, log: PlantLog, keys, *, sigma: dict | None = None, interp: str = "linear",
        profile: bool = False, progress: Callable[[int], None] | None = None, workers: int = 1) -> FitResult:
    """Fit ``keys`` of the settings' model to the log's measured columns.

    Parameters
    ----------
    s : Settings
        The start values and the discretisation the fit runs on.
    log : PlantLog
    keys : sequence of str
        Numeric model keys (:func:`fit_keys`).
    sigma : dict, optional
        Measured name -> σ, g COD/l; the others are estimated from their residuals.
    interp : {"linear", "hold"}
        How the log's inputs go from row to row.
    profile : bool
        Also compute the profile-likelihood intervals.
    progress : callable, optional
        Called with the number of model runs after each run.
    workers : int
        Processes that run the sensitivities' runs side by side (1: all in this process, as a server's thread
        must; at most :data:`MAX_WORKERS`).

    Returns
    -------
    FitResult
    """
    if not (isinstance(workers, int) and 1 <= workers <= MAX_WORKERS):
        raise InputError("--workers", workers, f"an integer from 1 to {MAX_WORKERS}")
    keys = _check_keys(s, log, list(keys))
    if workers == 1:
        return _fit(s, log, keys, sigma, interp, profile, progress, None)
    # fork is safe (and starts at once) from a single thread; a threaded caller gets a fresh interpreter
    context = multiprocessing.get_context("fork" if threading.active_count() == 1 else "forkserver")
    with ProcessPoolExecutor(min(workers, len(keys)), mp_context=context, initializer=_quiet_worker,
                             initargs=(os.getpid(),)) as pool:
        return _fit(s, log, keys, sigma, interp, profile, progress, pool)


def _fit(s, log, keys, sigma, interp, profile, progress, pool) -> FitResult:
    start = time.perf_counter()
    problem = _Problem(s, log, keys, interp, progress, pool)
    run_on_log(s, log, interp, rtol=FIT_RTOL, atol=FIT_ATOL, check=True)  # the start must run, stably
    problem.runs += 1
    given = dict(sigma or {})
    sig = {n: given.get(n, _first_sigma(problem.observed[n])) for n in problem.names}
    lo, hi = _bounds(s, keys)
    theta = np.clip(np.log([float(getattr(s, k)) for k in keys]), lo, hi)
    message = ""
    for _ in range(SIGMA_PASSES):
        theta, message = _solve(problem, theta, sig, lo, hi)
        raw = problem.raw(theta)
        new = {n: given.get(n, _sigma_of(raw[n], problem, len(keys))) for n in problem.names}
        settled = all(abs(new[n] - sig[n]) <= SIGMA_SETTLED * sig[n] for n in problem.names)
        sig = new
        if settled:
            break
    J = _jacobian(problem, theta, sig)
    r = problem.weighted(raw, sig)
    cov = _covariance(J)
    s_theta = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    s_theta = np.where(np.isfinite(s_theta), s_theta, np.inf)
    n = r.size
    t95 = float(stats.t.ppf(0.975, max(n - len(keys), 1)))
    est = {k: float(math.exp(t)) for k, t in zip(keys, theta)}
    with np.errstate(over="ignore"):
        ci = {k: [float(np.exp(t - t95 * st)), float(np.exp(t + t95 * st))] for k, t, st in zip(keys, theta, s_theta)}
    corr = _correlation(cov)
    ident = {k: bool(st <= MAX_RELATIVE_STD) for k, st in zip(keys, s_theta)}
    prof = None
    if profile:
        chi2_min = float(r @ r)
        prof, open_sides = _profile_intervals(problem, theta, sig, lo, hi, s_theta, chi2_min)
        for k in open_sides:
            ident[k] = False
    pairs = [(keys[i], keys[j]) for i in range(len(keys)) for j in range(i + 1, len(keys))
             if not np.isfinite(corr[i, j]) or abs(corr[i, j]) > CORRELATED]
    return FitResult(
        keys=keys, estimates=est, std={k: est[k] * float(st) for k, st in zip(keys, s_theta)},
        relative_std={k: float(st) for k, st in zip(keys, s_theta)}, ci95=ci, correlation=corr, sigma=sig,
        sigma_given=tuple(n for n in problem.names if n in given),
        rmse={nm: float(np.sqrt(np.mean(raw[nm] ** 2))) for nm in problem.names},
        lag1={nm: _lag1(raw[nm]) for nm in problem.names}, n_obs={nm: int(raw[nm].size) for nm in problem.names},
        identifiable=ident, correlated=pairs, settings=Settings.from_mapping(est, s), runs=problem.runs,
        seconds=time.perf_counter() - start, chi2=float(r @ r), label=_label(s), profile_ci95=prof,
        bounds={k: [float(math.exp(a)), float(math.exp(b))] for k, a, b in zip(keys, lo, hi)}, message=message)


def _label(s: Settings) -> str:
    from fbr_core.experiment.build import system_of
    return system_of(s).label


def _first_sigma(y: np.ndarray) -> float:
    """A first σ of a column, g/l, before any residual is known: 1 % of its typical value."""
    return max(0.01 * float(np.mean(np.abs(y))), 1e-9)


def _sigma_of(res: np.ndarray, problem: _Problem, p: int) -> float:
    """σ of a column from its residuals, with the column's share of the p degrees of freedom taken off, g/l."""
    n_all = sum(v.size for v in problem.observed.values())
    dof = max(res.size - p * res.size / n_all, 1.0)
    return max(float(np.sqrt(np.sum(res ** 2) / dof)), 1e-12)


def _solve(problem: _Problem, theta0, sig, lo, hi, fixed: dict | None = None):
    """Least squares in θ from theta0 with σ fixed; ``fixed`` (index -> θ) holds some keys at a value."""
    fixed = fixed or {}
    free = [i for i in range(len(theta0)) if i not in fixed]

    def full(x):
        th = np.array(theta0, float)
        th[free] = x
        for i, v in fixed.items():
            th[i] = v
        return th

    last: dict = {}

    def fun(x):
        try:
            r = problem.weighted(problem.raw(full(x)), sig)
        except _FAILED:
            # a trial the model cannot run (unstable, negative): a cost above any the fit has seen
            if not last:
                _raise_start(full(x), problem)
            return np.full(last["r"].size, 1e3 * max(1.0, float(np.max(np.abs(last["r"])))))
        last.update(x=np.array(x), r=r)
        return r

    def jac(x):
        # least_squares asks for the Jacobian where it has just evaluated fun: forward differences from there
        here = last["r"] if "x" in last and np.array_equal(last["x"], x) else None
        return _jacobian(problem, full(x), sig, forward_from=here)[:, free]

    if not free:
        return full(np.array([])), ""
    sol = optimize.least_squares(fun, np.asarray(theta0, float)[free], jac=jac, bounds=(lo[free], hi[free]),
                                 method="trf", xtol=XTOL, ftol=FTOL, gtol=FTOL, max_nfev=MAX_EVALUATIONS)
    return full(sol.x), ("" if sol.success else str(sol.message))


def _raise_start(theta, problem):
    values = ", ".join(f"{k}={math.exp(t):.4g}" for k, t in zip(problem.keys, theta))
    raise SimulationError(f"the model cannot be run at the fit's start ({values}); choose other start values")


def _jacobian(problem: _Problem, theta, sig, forward_from: np.ndarray | None = None) -> np.ndarray:
    """d(weighted residuals)/dθ from whole runs, (n, p).

    Central differences (2 p runs, error about DIFF_STEP²) for the covariance; with ``forward_from``, the
    residuals at ``theta``, forward differences (p runs, error about DIFF_STEP), enough to steer the search.
    The runs go to the problem's pool together.
    """
    p = len(problem.keys)
    signs = (1.0,) if forward_from is not None else (1.0, -1.0)
    points = []
    for sign in signs:
        for i in range(p):
            th = np.array(theta, float)
            th[i] += sign * DIFF_STEP
            points.append(th)
    try:
        raws = problem.raw_many(points)
    except _FAILED as exc:
        near = ", ".join(f"{k} = {math.exp(t):.4g}" for k, t in zip(problem.keys, theta))
        raise SimulationError(f"the model cannot be run near {near} to find its sensitivities ({exc}); fit fewer "
                              "keys or start elsewhere") from None
    r = [problem.weighted(raw, sig) for raw in raws]
    if forward_from is not None:
        cols = [(r[i] - forward_from) / DIFF_STEP for i in range(p)]
    else:
        cols = [(r[i] - r[p + i]) / (2 * DIFF_STEP) for i in range(p)]
    return np.stack(cols, axis=1)


def _covariance(J: np.ndarray) -> np.ndarray:
    """(JᵀJ)⁻¹; a direction the data do not see gets an infinite variance."""
    U, sv, Vt = np.linalg.svd(J, full_matrices=False)
    tiny = sv <= sv[0] * 1e-10 if sv.size and sv[0] > 0 else np.ones_like(sv, bool)
    inv = np.where(tiny, 0.0, 1.0 / np.where(tiny, 1.0, sv) ** 2)
    cov = (Vt.T * inv) @ Vt
    if np.any(tiny):
        blind = np.any(np.abs(Vt[tiny]) > 1e-8, axis=0)
        cov[blind, :] = np.inf
        cov[:, blind] = np.inf
    return cov


def _correlation(cov: np.ndarray) -> np.ndarray:
    d = np.sqrt(np.diag(cov))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(d, d)
    corr[~np.isfinite(corr)] = np.nan
    np.fill_diagonal(corr, 1.0)
    return corr


def _lag1(res: np.ndarray) -> float:
    if res.size < 3:
        return math.nan
    e = res - res.mean()
    den = float(e @ e)
    return float(e[1:] @ e[:-1] / den) if den > 0 else math.nan


def _profile_intervals(problem, theta, sig, lo, hi, s_theta, chi2_min):
    """Key -> [lo, hi] where the profile χ² stays within PROFILE_THRESHOLD; the keys whose profile reaches a bound."""
    out, open_sides = {}, []
    for i, k in enumerate(problem.keys):
        ends = []
        for direction in (-1.0, 1.0):
            end, closed = _profile_side(problem, theta, sig, lo, hi, i, direction, s_theta[i], chi2_min)
            ends.append(float(math.exp(end)))
            if not closed:
                open_sides.append(k)
        out[k] = ends
    return out, sorted(set(open_sides), key=problem.keys.index)


def _profile_side(problem, theta, sig, lo, hi, i, direction, s_i, chi2_min):
    """The θ_i where the profile crosses the threshold on one side, and whether it crossed before the bound."""
    bound = lo[i] if direction < 0 else hi[i]
    nuisance = np.array(theta, float)

    def excess(v):
        nonlocal nuisance
        try:
            th, _ = _solve(problem, nuisance, sig, lo, hi, fixed={i: v})
            r = problem.weighted(problem.raw(th), sig)
        except _FAILED:  # the model cannot run there: outside any interval
            return math.inf
        nuisance = th
        return float(r @ r) - chi2_min - PROFILE_THRESHOLD

    step = min(max(2.0 * s_i, 0.02), 1.0) if np.isfinite(s_i) else 0.5
    inside = theta[i]
    while True:
        v = inside + direction * step
        if (v - bound) * direction >= 0:
            v = bound
        g = excess(v)
        if g > 0:
            break
        if v == bound:
            return bound, False
        inside, step = v, 2.0 * step
    a, b = sorted((inside, v))
    root = optimize.brentq(lambda x: min(excess(x), 1e6), a, b, xtol=1e-3) if g < math.inf else v
    return root, True
