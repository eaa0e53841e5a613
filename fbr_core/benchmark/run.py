"""One run of the benchmark (a controller, a scenario, a plant) and many, here or on local processes or Dask.

:func:`run_case` builds the loop of the protocol from the shipped scenario
table (the inlet COD, the setpoint, the plant's death rate by time through
a :class:`~fbr_core.solvers.plant_schedule.PlantSchedule`, the analyser's
drift and dropouts through :class:`~fbr_core.control.faults.AnalyserFaults`)
and simulates it with :func:`~fbr_core.solvers.closed_loop.simulate_closed_loop`;
the open loop is the same sampled loop with the flow held at F0.  A run
whose loop fails (the law undefined, the integrator giving up, a negative
concentration) is a result with ``status = "failed"`` and its message.
:func:`run_cases` runs many, in the order given, so that the numbers do not
depend on where they ran.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass

import numpy as np
from threadpoolctl import threadpool_limits

from fbr_core.benchmark import protocol as P
from fbr_core.benchmark.scenarios import SCENARIOS, Table, load, scenario
from fbr_core.benchmark.scores import SCORE_NAMES, scores
from fbr_core.cancel import exit_with_parent
from fbr_core.compiled import kernel_mode
from fbr_core.control.base import CONTROLLERS
from fbr_core.control.digital import Digital
from fbr_core.control.faults import AnalyserFaults
from fbr_core.control.held import HeldFlow
from fbr_core.control.sensor import Sensor
from fbr_core.errors import InputError, SimulationError
from fbr_core.experiment.build import controller_of, initial_state, plant_of, preset_of, system_of
from fbr_core.experiment.runner import check_non_negative
from fbr_core.experiment.settings import Settings
from fbr_core.inputs import Inputs, PiecewiseLinear
from fbr_core.solvers.closed_loop import simulate_closed_loop
from fbr_core.solvers.plant_schedule import PlantSchedule

__all__ = ["Entry", "Case", "entries", "cases", "case_settings", "run_case", "run_cases", "SERIES_DT"]

#: the interval of the series a result keeps for the report's charts, h
SERIES_DT = 0.5


@dataclass(frozen=True)
class Entry:
    """A controller as the benchmark runs it: a registered controller and its field values.

    Attributes
    ----------
    name : str
        Its name in the tables ("mpc", "pi_reference").
    controller : str
        The registered controller (``open`` for the open loop).
    params : tuple of (str, value)
        Settings overrides of its fields (empty: its defaults).
    """

    name: str
    controller: str
    params: tuple = ()


@dataclass(frozen=True)
class Case:
    """One run: an entry on a scenario and a plant (``quick``: the coarse, shortened smoke test)."""

    entry: Entry
    scenario: str
    plant: str
    quick: bool = False


def entries(controllers: Sequence[str] | None = None) -> list[Entry]:
    """The open loop, the reference PI and every named (default: every registered) closed-loop controller.

    An unknown name raises :class:`InputError`.
    """
    known = CONTROLLERS.names(lambda c: c.closed_loop)
    names = list(known) if controllers is None else list(controllers)
    for name in names:
        if name not in known and name != "open":
            raise InputError("--controllers", name, "registered controllers: " + ", ".join(known))
    out = [Entry("open", "open"), Entry("pi_reference", "pi", tuple(sorted(P.REFERENCE_PI.items())))]
    return out + [Entry(name, name) for name in dict.fromkeys(names) if name != "open"]


def cases(entry_list: Sequence[Entry], quick: bool = False, scenarios: Sequence[str] | None = None) -> list[Case]:
    """Every (entry, scenario, plant) of the protocol, entries outermost."""
    names = [s.name for s in SCENARIOS] if scenarios is None else list(scenarios)
    return [Case(e, sc, pl.name, quick) for e in entry_list for sc in names for pl in P.PLANTS]


def _plant(name: str) -> P.Plant:
    return next(p for p in P.PLANTS if p.name == name)


def _hours(case: Case) -> float:
    hours = scenario(case.scenario).hours
    return min(hours, P.WARMUP + P.QUICK_HOURS) if case.quick else hours


def case_settings(case: Case) -> Settings:
    """The settings of the case's loop (its controller, the protocol's loop, the plant's dispersion)."""
    base = Settings.from_mapping({})
    over = P.loop_settings(_plant(case.plant), _hours(case), base.A, base.H, case.quick)
    # the open loop runs as HeldFlow inside the sampled loop: its settings are a closed loop's (checked as one)
    ctrl = "pi" if case.entry.controller == "open" else case.entry.controller
    return Settings.from_mapping({**over, "controller": ctrl, **dict(case.entry.params)})


def _plants(s: Settings, table: Table) -> PlantSchedule:
    """The plant by time: the settings' plant with kd scaled by the table's ``kd_factor`` (held per row)."""
    built: dict = {}
    starts, systems = [], []
    for t, factor in zip(table.t, table.kd_factor):
        if systems and factor == systems[-1][0]:
            continue
        if factor not in built:
            built[factor] = plant_of(dataclasses.replace(s, kd=s.kd * factor)) if factor != 1.0 else plant_of(s)
        starts.append(float(t))
        systems.append((factor, built[factor]))
    return PlantSchedule(tuple(starts), tuple(sys_ for _, sys_ in systems))


def _faults(table: Table) -> AnalyserFaults:
    """The analyser's drift and its dropouts, merged into intervals, from the table."""
    spans: list = []
    for t, d in zip(table.t, table.dropout):
        if d:
            if spans and spans[-1][1] == t:
                spans[-1][1] = t + 1.0
            else:
                spans.append([t, t + 1.0])
    return AnalyserFaults(gain=(tuple(table.t), tuple(table.gain)), dropouts=tuple(tuple(x) for x in spans))


def _simulate(case: Case, s: Settings):
    table = load(case.scenario)
    model = system_of(s)
    plants = _plants(s, table)
    plant = plants.systems[0]
    ctrl = HeldFlow(s.F0) if case.entry.controller == "open" else controller_of(s, model)
    digital = Digital(Ts=s.Ts, Fmin=s.Fmin, Fmax=s.Fmax, noise=s.noise, delay=s.delay, seed=s.seed, rate=P.RATE,
                      F_before=s.F0)
    inputs = Inputs(F=s.F0, inlet=preset_of(s).inlet(PiecewiseLinear(tuple(table.t), tuple(table.Sin))))
    setpoint = PiecewiseLinear(tuple(table.t), tuple(table.S_star))
    res = simulate_closed_loop(plant, Sensor(plant, model.scheme.z), ctrl, inputs, setpoint, initial_state(s, plant),
                               s.t_end, s.dt_out, digital, on_failure="truncate", faults=_faults(table),
                               plants=plants)
    return res, setpoint


def _failed(out: dict, message: str) -> dict:
    out.update(status="failed", message=message)
    out.update({k: None for k in SCORE_NAMES})
    return out


def run_case(case: Case) -> dict:
    """Simulate one case and score it over [WARMUP, its length]: a plain dict (JSON-ready).

    Keys: ``entry``, ``controller``, ``params``, ``scenario``, ``plant``, ``status`` (ok | failed),
    ``message``, every score of :data:`~fbr_core.benchmark.scores.SCORE_NAMES` (None when failed), and
    ``series`` (t, S_out, F every :data:`SERIES_DT` h, for the charts; empty when the loop could not be built).
    A loop that fails, or that its settings refuse (a tuning out of a field's range), is a failed run.

    The run computes with one BLAS thread: a multi-threaded matrix product sums in an order that depends on the
    thread count, and the closed loop carries the last bits to about 1e-7 relative, so that without it a run in a
    process of one thread (a Dask worker, a dashboard's child) and one of two would give different scores.
    """
    out = {"entry": case.entry.name, "controller": case.entry.controller, "params": dict(case.entry.params),
           "scenario": case.scenario, "plant": case.plant, "status": "ok", "message": ""}
    try:
        s = case_settings(case)
        with kernel_mode(s.kernel), threadpool_limits(limits=1):
            res, setpoint = _simulate(case, s)
    except (SimulationError, ValueError) as exc:  # InputError is a ValueError
        out["series"] = {"t": [], "S_out": [], "F": []}
        return _failed(out, str(exc))
    failure = res.info.get("failure", "")
    if not failure:
        try:
            check_non_negative(res)
        except SimulationError as exc:
            failure = str(exc)
    if failure:
        _failed(out, failure)
    else:
        out.update(scores(res.t, res.S_out, np.asarray(setpoint(res.t), float), res.F, res.inlet[:, 0], P.WARMUP,
                          s.t_end, s.Fmin, s.Fmax))
    step = max(int(round(SERIES_DT / s.dt_out)), 1)
    out["series"] = {"t": res.t[::step].tolist(), "S_out": res.S_out[::step].tolist(), "F": res.F[::step].tolist()}
    return out


def _local(todo: Sequence[Case], workers: int, done: Callable[[int, dict], None]) -> None:
    if workers == 1:
        for i, case in enumerate(todo):
            done(i, run_case(case))
        return
    with ProcessPoolExecutor(max_workers=workers, initializer=exit_with_parent, initargs=(os.getpid(),)) as pool:
        futures = {pool.submit(run_case, case): i for i, case in enumerate(todo)}
        for fut in as_completed(futures):
            done(futures[fut], fut.result())


def _dask(todo: Sequence[Case], client, done: Callable[[int, dict], None]) -> None:
    from distributed import as_completed as dask_completed

    futures = client.map(run_case, list(todo), pure=False)
    index = {f.key: i for i, f in enumerate(futures)}
    for fut in dask_completed(futures, loop=client.loop):
        done(index[fut.key], fut.result())


def run_cases(todo: Sequence[Case], workers: int = 1, client=None, progress: Callable[[dict], None] | None = None
              ) -> list[dict]:
    """:func:`run_case` of every case, in their order: here (``workers = 1``), on ``workers`` local processes, or
    on the workers of a Dask ``client``; ``progress(result)`` after each."""
    results: list = [None] * len(todo)

    def done(i: int, result: dict) -> None:
        results[i] = result
        if progress is not None:
            progress(result)

    if client is not None:
        _dask(todo, client, done)
    else:
        _local(todo, workers, done)
    return results
