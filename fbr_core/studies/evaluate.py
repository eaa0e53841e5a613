"""One engine for every study: named measures of one set of settings, and a study mapping it over many.

The work-precision study, ``fbr reproduce``, the dashboard's companion
runs and parameter sweeps all ask the same questions of a
:class:`~fbr_core.experiment.settings.Settings`: is its discretisation
stable, is its model minimum phase, how does it run (open or closed loop),
how long does that take, how far is it from a reference.  Each question is
a :class:`Measure` in :data:`MEASURES`; :func:`evaluate` computes the named
ones for one point and returns a plain dict, and :class:`Study` (or
:func:`evaluate_many`) maps that over a list of points.

* A point is a :class:`Settings` or a mapping of settings overrides (applied
  to the study's ``base``): both pickle, so a study can be sent to worker
  processes.
* The row of a point is a plain dict: ``status`` ("ok", "refused" or
  "failed"), ``message`` (why, empty when ok), ``point`` (the point as
  given), then one entry per measure, in the order asked.  A point whose
  settings are invalid, or whose discretisation is unstable and would be
  refused by :func:`~fbr_core.experiment.runner.run`, is "refused"; a
  computation that fails is "failed".  The measures computed before the
  refusal or failure are kept; the rest are absent.
* Parts are shared inside a point: one spectrum, one operating point (the
  keyed caches of :mod:`fbr_core.experiment`), one integration for
  ``result``, ``seconds``, ``error`` and ``performance``.  A measure that
  needs no time integration (spectra, zero dynamics, closed-loop verdicts)
  never runs one.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from fbr_core.control.base import CONTROLLERS
from fbr_core.errors import InputError, UnstableDiscretisation
from fbr_core.experiment.build import initial_state, inputs_of, setpoint_of, system_of
from fbr_core.experiment.response import closed_loop_unstable_of
from fbr_core.experiment.runner import (
    check_non_negative,
    check_stability,
    run_closed_loop,
    run_open_loop,
    spectrum_of,
)
from fbr_core.experiment.settings import Settings
from fbr_core.experiment.verdicts import (
    DENSE_LIMIT,
    VERDICT_FAILURES,
    assess,
    closed_loop_verdict_of,
    performance_of,
    zero_dynamics_of,
)
from fbr_core.registry import Registry
from fbr_core.results import SimulationResult
from fbr_core.compiled import kernel_mode
from fbr_core.solvers.open_loop import simulate
from fbr_core.spatial.base import SCHEMES

__all__ = ["Measure", "MEASURES", "Study", "evaluate", "evaluate_many", "relative_rms", "FAILURES", "STATUSES"]

#: the failures that make a row "failed" (or "refused") instead of an exception
FAILURES = VERDICT_FAILURES + (FloatingPointError, OverflowError)

#: the values of a row's ``status``
STATUSES = ("ok", "refused", "failed")


@dataclass(frozen=True)
class Measure:
    """A named quantity of one point.

    Attributes
    ----------
    name : str
        Its key in the row.
    doc : str
        What it is, with units.
    compute : callable
        ``compute(point) -> value``; ``point`` is the :class:`_Point` of the
        evaluation (its ``s``, its shared ``spectrum()``, ``result()``, ...).
    integrates : bool
        True when computing it runs a time integration.
    """

    name: str
    doc: str
    compute: Callable[[_Point], Any]
    integrates: bool = False


#: every measure, by name; a study may register its own
MEASURES: Registry[Measure] = Registry("measure")


def relative_rms(S: np.ndarray, S_ref: np.ndarray) -> float:
    """``sqrt(mean((S - S_ref)^2)) / mean(S_ref)`` (dimensionless)."""
    S, S_ref = np.asarray(S, float), np.asarray(S_ref, float)
    return float(np.sqrt(np.mean((S - S_ref) ** 2)) / np.mean(S_ref))


def _median_time(fn: Callable[[], Any], repeats: int) -> tuple[float, Any]:
    """(median wall time of ``repeats`` calls after one warm-up, s; the last call's value)."""
    out = fn()  # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), out


@dataclass(frozen=True)
class Study:
    """Measures and options shared by every point of a study (picklable: it can be sent to a worker).

    Attributes
    ----------
    measures : tuple of str
        Names in :data:`MEASURES`, computed in this order.
    base : Settings or None
        What a mapping point overrides (default: the default settings).
    on_failure : {"truncate", "raise"}
        A closed loop that breaks down: returned up to the failure (its
        ``failure`` measure says why) or a "failed" row.
    check : bool
        Refuse an unstable discretisation (and a negative concentration of
        an open loop) as :func:`~fbr_core.experiment.runner.run` does.
    repeats : int
        Timed integrations after one warm-up when ``seconds`` is asked (else one).
    max_states : int
        The dense-eigenproblem limit of the ``verdicts`` measure.
    reference : tuple or None
        ``(t (h), S_out (g/l))`` the ``error`` measure compares against, on the run's output grid.
    runner : callable or None
        ``runner(s) -> SimulationResult`` instead of the built-in integration
        (a cache, for instance); ``seconds`` then times it.
    describe : callable or None
        ``describe(exc) -> str`` words a refusal or failure for the row's
        ``message`` (default: the exception's text).
    """

    measures: tuple[str, ...] = ("result",)
    base: Settings | None = None
    on_failure: str = "truncate"
    check: bool = True
    repeats: int = 1
    max_states: int = DENSE_LIMIT
    reference: tuple | None = None
    runner: Callable[[Settings], SimulationResult] | None = None
    describe: Callable[[BaseException], str] | None = None

    def __post_init__(self):
        object.__setattr__(self, "measures", tuple(self.measures))
        unknown = [m for m in self.measures if m not in MEASURES]
        if unknown:
            raise ValueError(f"unknown measure {unknown[0]!r}; the measures are {', '.join(MEASURES)}")
        if self.on_failure not in ("truncate", "raise"):
            raise ValueError(f"on_failure must be 'truncate' or 'raise', got {self.on_failure!r}")

    @property
    def integrates(self) -> bool:
        """True when one of the measures runs a time integration."""
        return any(MEASURES[m].integrates for m in self.measures)

    def settings_of(self, point) -> Settings:
        """The settings of ``point`` (a Settings, or overrides of ``base``); InputError when invalid."""
        if isinstance(point, Settings):
            return point
        if not isinstance(point, Mapping):
            raise InputError("point", point, "a Settings or a mapping of settings keys to values")
        return Settings.from_mapping(dict(point), self.base or Settings())

    def evaluate(self, point, strict: bool = False) -> dict:
        """The row of one point; with ``strict`` a refusal or failure is raised instead."""
        row = {"status": "ok", "message": "", "point": point}
        try:
            p = _Point(self.settings_of(point), self)
            for name in self.measures:
                row[name] = MEASURES[name].compute(p)
        except FAILURES as exc:
            if strict:
                raise
            refused = isinstance(exc, (InputError, UnstableDiscretisation))
            message = self.describe(exc) if self.describe is not None else str(exc) or type(exc).__name__
            row.update(status="refused" if refused else "failed", message=message)
        return row

    def run(self, points, progress: Callable[[dict], None] | None = None) -> list[dict]:
        """The rows of ``points``, in order; never raises for a point (an unexpected error is a "failed" row)."""
        rows = []
        for point in points:
            try:
                row = self.evaluate(point)
            except Exception as exc:  # one bad point must not end a sweep
                row = {"status": "failed", "point": point,
                       "message": f"internal error ({type(exc).__name__}): {exc}"}
            rows.append(row)
            if progress is not None:
                progress(row)
        return rows


def evaluate(s, measures=("result",), *, strict: bool = False, **options) -> dict:
    """The named ``measures`` of one point (a Settings or a mapping of overrides); see :class:`Study` for ``options``.

    Returns the row: ``status``, ``message``, ``point`` and one entry per
    measure.  With ``strict`` a refusal or failure is raised as the
    exception the computation gave (for callers that report it themselves).
    """
    return Study(tuple(measures), **options).evaluate(s, strict=strict)


def evaluate_many(points, measures=("result",), progress=None, **options) -> list[dict]:
    """One row per point (see :func:`evaluate`), in order; a refused or failed point is a row, never an exception."""
    return Study(tuple(measures), **options).run(points, progress)


class _Point:
    """One evaluation: the settings, the study's options and the parts its measures share."""

    def __init__(self, s: Settings, study: Study):
        self.s, self.study = s, study
        self._memo: dict = {}
        self.seconds: float | None = None

    def _shared(self, key: str, fn: Callable[[], Any]):
        if key not in self._memo:
            self._memo[key] = fn()
        return self._memo[key]

    def spectrum(self):
        """Spectrum of the settings' discretisation at its discrete steady state (cached by its keys)."""
        return self._shared("spectrum", lambda: spectrum_of(self.s))

    def result(self) -> SimulationResult:
        """The run (one integration, timed when ``seconds`` is asked)."""
        return self._shared("result", self._integrate)

    def _integrate(self) -> SimulationResult:
        with kernel_mode(self.s.kernel):
            integrate, finish = self._integrator()
            if "seconds" in self.study.measures:
                self.seconds, res = _median_time(integrate, self.study.repeats)
            else:
                res = integrate()
            return finish(res)

    def _integrator(self):
        """(integrate, finish): the timed call with its set-up done, and what follows it."""
        s, study = self.s, self.study
        if study.runner is not None:
            return (lambda: study.runner(s)), _same
        if CONTROLLERS[s.controller].closed_loop:
            return (lambda: run_closed_loop(s, check=study.check, on_failure=study.on_failure)), _same
        if not SCHEMES[s.method].ode:
            return (lambda: run_open_loop(s, check=study.check)), _same
        if study.check:
            check_stability(s)
        system = system_of(s)
        inputs, x0 = inputs_of(s), initial_state(s, system)
        return (lambda: simulate(system, inputs, x0, s.t_end, s.dt_out)), self._finish_open_loop

    def _finish_open_loop(self, res: SimulationResult) -> SimulationResult:
        # what run_open_loop adds to the integration: the setpoint signal and the positivity check
        res.signals["S_star"] = np.asarray(setpoint_of(self.s, float(res.S_out[0]))(res.t), float) * np.ones_like(res.t)
        if self.study.check:
            check_non_negative(res)
        return res


def _same(res):
    return res


def _error(p: _Point) -> float:
    if p.study.reference is None:
        raise ValueError("the error measure needs a reference (t, S_out)")
    t_ref, S_ref = p.study.reference
    res = p.result()
    if res.t.shape != np.shape(t_ref) or not np.allclose(res.t, t_ref):
        raise ValueError("the run's output grid differs from the reference's (same t_end and dt_out)")
    return relative_rms(res.S_out, S_ref)


def _seconds(p: _Point) -> float:
    p.result()
    return p.seconds


def _closed_loop(p: _Point):
    return p._shared("closed_loop", lambda: closed_loop_verdict_of(p.s))


def _unstable(p: _Point) -> int:
    return p._shared("closed_loop_unstable", lambda: closed_loop_unstable_of(p.s))


def _zero_dynamics(p: _Point):
    return p._shared("zero_dynamics", lambda: zero_dynamics_of(p.s))


for _m in (
    Measure("spectrum", "Spectrum of the discretisation at its discrete steady state (F0, Sin0)",
            lambda p: p.spectrum()),
    Measure("stable", "the discretisation is stable at its steady state (bool)", lambda p: bool(p.spectrum().stable)),
    Measure("max_real", "largest real part of its eigenvalues, 1/h", lambda p: float(p.spectrum().max_real)),
    Measure("zero_dynamics", "ZeroDynamics of the controller's model at the operating point", _zero_dynamics),
    Measure("zero_dynamics_max_real", "largest real part of the zero dynamics, 1/h",
            lambda p: float(_zero_dynamics(p).max_real)),
    Measure("minimum_phase", "the model is minimum phase at the operating point (bool)",
            lambda p: bool(_zero_dynamics(p).minimum_phase)),
    Measure("closed_loop", "ClosedLoopSpectrum of the settings' controller on the plant at the operating point",
            _closed_loop),
    Measure("closed_loop_max_real", "largest real part of the linearised closed loop, 1/h",
            lambda p: float(_closed_loop(p).max_real)),
    Measure("closed_loop_unstable", "unstable eigenvalues of the linearised closed loop (count; from the plant's "
            "frequency response, computed once per plant: experiment.response)", _unstable),
    Measure("closed_loop_stable", "the linearised closed loop is stable (bool; as closed_loop_unstable == 0)",
            lambda p: _unstable(p) == 0),
    Measure("verdicts", "Verdicts of experiment.verdicts.assess (every controller, before and after the disturbance)",
            lambda p: assess(p.s, max_states=p.study.max_states)),
    Measure("result", "the SimulationResult of the run (a broken-down loop up to its failure)",
            lambda p: p.result(), integrates=True),
    Measure("seconds", "median wall time of the integration, s (set-up of an open loop not included)", _seconds,
            integrates=True),
    Measure("error", "relative RMS of S_out against the study's reference (dimensionless)", _error, integrates=True),
    Measure("failure", "why a closed loop broke down (empty when it ran to the end)",
            lambda p: str(p.result().info.get("failure", "")), integrates=True),
    Measure("performance", "performance indices after the disturbance (dict, see analysis.performance)",
            lambda p: performance_of(p.s, p.result()).to_dict(), integrates=True),
):
    MEASURES.register(_m)
del _m
