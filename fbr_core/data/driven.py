"""A run driven by a plant log: the log's flow and inlet as inputs, the model's values where the log measured.

The run starts from the steady state at the first row's inputs (the
discrete one or the exact profile, as the settings' ``init`` says), ends at
the last row, and is reported on the log's own rows, so that every measured
value has its model value at the same time and depth.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from fbr_core.data.log import INTERPOLATIONS, PlantLog, log_inputs
from fbr_core.errors import InputError
from fbr_core.experiment.build import initial_state, preset_of, system_of
from fbr_core.experiment.runner import check_non_negative, check_stability
from fbr_core.experiment.settings import Settings
from fbr_core.inputs import Inputs
from fbr_core.results import SimulationResult
from fbr_core.solvers.open_loop import simulate
from fbr_core.spatial.base import SCHEMES
from fbr_core.system import DiscreteSystem

__all__ = ["LogRun", "settings_at_first_row", "inputs_of_log", "run_on_log", "measured_values", "measured_series"]


@dataclass(frozen=True)
class LogRun:
    """A run on a log.

    Attributes
    ----------
    result : SimulationResult
        The run on the log's rows (``result.t`` is ``log.t``, h).
    predicted : dict
        Measured name (``S_out``, ``S@z``) -> the model's values at that name's measured times, g COD/l.
    series : dict
        Measured name -> the model's values at every row of the log, g COD/l.
    """

    result: SimulationResult
    predicted: dict
    series: dict

    def residuals(self, log: PlantLog) -> dict:
        """Measured name -> model minus measurement at each measured time, g COD/l."""
        return {name: self.predicted[name] - values for name, (_, values) in log.measured.items()}


def settings_at_first_row(s: Settings, log: PlantLog) -> Settings:
    """``s`` at rest at the log's first row: F0 and Sin0 from that row (when the log has them), t_end the log's span."""
    changes = {"t_end": log.span, "dt_out": log.span}
    if log.F is not None:
        changes["F0"] = float(log.F[0])
    if log.Sin is not None:
        changes["Sin0"] = float(log.Sin[0])
    return Settings.from_mapping(changes, s)


def inputs_of_log(s: Settings, log: PlantLog, interp: str = "linear") -> Inputs:
    """The log's flow and inlet substrate as inputs (m^3/h, g COD/l); the settings' F0 and Sin0 where it has none."""
    return log_inputs(log, preset_of(s).inlet, s.F0, s.Sin0, interp)


def run_on_log(s: Settings, log: PlantLog, interp: str = "linear", *, rtol: float | None = None,
               atol: float | None = None, check: bool = True) -> LogRun:
    """Simulate the settings' model (``method`` and its fields) driven by the log's inputs.

    Parameters
    ----------
    s : Settings
        The bed and its discretisation; F0, Sin0 and t_end are taken from the log.
    log : PlantLog
    interp : {"linear", "hold"}
        How the inputs go from one row to the next.
    rtol, atol : float, optional
        Integrator tolerances (relative; g/l); the open loop's defaults when not given.
    check : bool
        Refuse an unstable discretisation (at the first row's inputs) before integrating.

    Returns
    -------
    LogRun
    """
    if interp not in INTERPOLATIONS:
        raise InputError("--interp", interp, " or ".join(INTERPOLATIONS))
    if not SCHEMES[s.method].ode:
        raise InputError("method", s.method, "a method-of-lines scheme for a run on a log (the reference solver "
                         "needs a constant flow): " + ", ".join(SCHEMES.names(lambda x: x.ode)))
    for name, z in log.probe_depths().items():
        if not 0.0 <= z <= s.H:
            raise InputError("--columns", name, f"a probe depth from 0 to the bed's height H = {s.H:g} m")
    s0 = settings_at_first_row(s, log)
    system = system_of(s0)
    if check:
        check_stability(s0)
    inputs = inputs_of_log(s0, log, interp)
    res = simulate(system, inputs, initial_state(s0, system), log.span, log.span, rtol=rtol, atol=atol,
                   times=log.t)
    check_non_negative(res)
    series = measured_series(system, res, log)
    predicted = {name: series[name][np.searchsorted(res.t, times)] for name, (times, _) in log.measured.items()}
    return LogRun(result=res, predicted=predicted, series=series)


def measured_values(system: DiscreteSystem, res: SimulationResult, log: PlantLog) -> dict:
    """The run's first flowing component where and when the log measured it, g/l."""
    series = measured_series(system, res, log)
    return {name: series[name][np.searchsorted(res.t, times)] for name, (times, _) in log.measured.items()}


def measured_series(system: DiscreteSystem, res: SimulationResult, log: PlantLog) -> dict:
    """The run's first flowing component at every row, where the log measures it (name -> values), g/l.

    ``S_out`` is the outlet; ``S@z`` the scheme's own interpolant at depth z
    (the same polynomial or grid the scheme integrates).
    """
    out = {}
    depths = log.probe_depths()
    for name in log.measured:
        if name == "S_out":
            out[name] = np.asarray(res.S_out, float)
            continue
        out[name] = system.profile(res.xi2[:, 0, :], res.inlet[:, 0], np.array([depths[name]]),
                                   np.asarray(res.F, float))[:, 0]
    return out
