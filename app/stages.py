"""The computations behind the page, each a pure function of the settings and a :class:`~app.runtime.job.Job`.

1. :func:`compute_main`: the run of the settings themselves (and the spectrum of its discretisation);
2. :func:`compute_companions`, :func:`compute_verdicts`, :func:`compute_performance`: the same settings under the
   other controllers, the verdicts that say whether to trust a design, and the performance indices;
3. :func:`compute_plant`: every design on the faithful plant (:func:`plant_settings`).

A view's own stage (the comparison, the map) lives with its view in :mod:`app.views`.  Failures become messages
(:func:`app.messages.describe_failure`); a withdrawn computation raises :class:`~fbr_core.errors.Cancelled`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from fbr_core.analysis.performance import performance
from fbr_core.analysis.stability import Spectrum
from fbr_core.cancel import checkpoint
from fbr_core.control.base import CONTROLLERS
from fbr_core.errors import Cancelled, InputError, SimulationError, SteadyStateError
from fbr_core.experiment import build
from fbr_core.experiment import verdicts as core_verdicts
from fbr_core.experiment.settings import PLANT_PREFIX, Settings, plant_dispersion
from fbr_core.model.dispersion import peclet
from fbr_core.results import SimulationResult
from fbr_core.spatial.base import SCHEMES

from .fields import controllers
from .messages import describe_failure
from .runtime.budget import OverBudget, grid_key, model_states, state_count, thinning_note
from .runtime.cache import ResultCache
from .runtime.children import POOL, OverLimit
from .runtime.fits import fitting_value, fitting_words
from .runtime.job import Job
from .runtime.runs import cached_run, plant_run, run_spectrum

__all__ = ["COMPANION_MAX_STATES", "FAITHFUL_PLANT", "RUN_FAILURES", "VERDICT_MAX_STATES", "MainOutcome",
           "compute_companions", "compute_main", "compute_performance", "compute_plant", "compute_verdicts",
           "peclet_note", "plant_label", "plant_settings", "plant_verdicts", "verdicts_refusal"]

#: what a run may fail with and still be shown as a message (a bug is not among them)
RUN_FAILURES = (InputError, SimulationError, SteadyStateError, np.linalg.LinAlgError, ValueError)

@dataclass
class MainOutcome:
    """Stage 1: the run of the settings and the verdicts that go with it."""

    settings: Settings
    result: SimulationResult | None
    spectrum: Spectrum | None
    error: str = ""
    warnings: tuple = ()
    elapsed: float = 0.0
    failure: str = ""  # a closed loop that broke down part way (the result holds it up to there)
    extras: dict = field(default_factory=dict)


def bound_warnings(s: Settings, res: SimulationResult) -> tuple:
    """Warn when F sits on a bound (the controller asks for more than the pump gives).

    The hint how to make the loop gentler is the controller's own (``ControllerSpec.slower``).
    """
    spec = CONTROLLERS[s.controller]
    if not spec.closed_loop:
        return ()
    dt = np.diff(res.t, prepend=res.t[0])
    slower = spec.slower(spec.params(s), s.Ts)
    lower_hint = (f"lower Fmin or try {slower}" if s.Fmin > 0 else f"the loop asks for a negative flow: try {slower}")
    out = []
    for key, word, hint in (("Fmax", "upper", f"raise Fmax or try {slower}"), ("Fmin", "lower", lower_hint)):
        bound = getattr(s, key)
        on = np.abs(res.F - bound) <= 1e-9 + 1e-6 * abs(bound)
        if np.any(on):
            hours = float(np.sum(dt[on]))
            out.append(f"F sat on its {word} bound {key} = {bound:g} m^3/h for {hours:.3g} h "
                       f"(first at t = {res.t[on][0]:.4g} h): {hint}.")
    return tuple(out)



def compute_main(s: Settings, job: Job = Job()) -> MainOutcome:
    """Stage 1: ``run(s)`` and the spectrum of its discretisation; failures become a message."""
    start = time.perf_counter()
    spec = None
    try:
        if SCHEMES[s.method].ode:  # a reference solver has no discretised system to take a spectrum of
            spec = run_spectrum(s, job)
        res = cached_run(s, job)
        if not res.is_finite():
            raise SimulationError(f"{res.label}: the solution is not finite; choose a stable discretisation")
    except RUN_FAILURES as exc:
        return MainOutcome(s, None, spec, error=describe_failure(exc), elapsed=time.perf_counter() - start)
    failure = res.info.get("failure", "")
    if failure:
        failure = (f"The closed loop broke down at t = {res.t[-1]:.4g} h: {failure}. The plots show the run up to "
                   "the failure: this is not a working design.")
    notes = tuple(n for n in (thinning_note(s),) if n)
    return MainOutcome(s, res, spec, error="", warnings=notes + bound_warnings(s, res),
                       elapsed=time.perf_counter() - start,
                       failure=failure)


#: largest ODE state count for which the other controllers' runs are simulated beside the main one
COMPANION_MAX_STATES = 1000


def compute_companions(s: Settings, job: Job = Job(), max_states: int = COMPANION_MAX_STATES) -> dict:
    """Stage 2: the settings under every other controller, ``{controller: result or message}``.

    A closed loop that would integrate more than ``max_states`` states
    (:func:`state_count`) is not simulated beside the main run.
    """
    out = {}
    for c in controllers():
        if c == s.controller:
            continue
        try:
            sc = replace(s, controller=c)  # refused (InputError) where a closed loop cannot run, e.g. characteristics
            n = state_count(sc)
        except Cancelled:
            raise
        except VERDICT_FAILURES as exc:
            out[c] = describe_failure(exc)
            continue
        if n > max_states and CONTROLLERS[c].closed_loop:
            out[c] = (f"not simulated beside the main run: {n} states (more than {max_states}) would take "
                      f"minutes; choose controller={c} to run it")
            continue
        out.update(companion(sc, c, cached_run, job))
    return out


def companion(sc: Settings, c: str, get, job: Job) -> dict:
    """``{c: result or message}`` (and ``{c}_failure`` when the loop broke down) for one companion run, computed by
    ``get(sc, job)`` (:func:`~app.runtime.runs.cached_run` or :func:`~app.runtime.runs.plant_run`)."""
    try:
        res = get(sc, job)
    except RUN_FAILURES as exc:
        return {c: describe_failure(exc)}
    if res.info.get("failure"):
        return {c: res, f"{c}_failure": f"broke down at t = {res.t[-1]:.4g} h: {res.info['failure']}"}
    return {c: res if res.is_finite() else "the solution is not finite"}



#: the faithful plant every design is also shown on when the settings run the loop on the controller's own model
#: (upwind2 on 400 cells puts the PI stability boundary within 0.02 % of 800 cells:
#: benchmarks/results/faithful_plant.txt)
FAITHFUL_PLANT = {"plant": "upwind2", "plant_N": 400}


def plant_settings(s: Settings) -> Settings:
    """The settings of the plant view: ``s`` on :data:`FAITHFUL_PLANT`, or ``s`` itself when it names a plant."""
    return s if s.plant != "same" else replace(s, **FAITHFUL_PLANT)


def peclet_note(s: Settings, key: str = "Dax") -> str:
    """The Péclet number ``Pe = (F0/A) H / Dax`` of the bed (``key="Dax"``) or of the plant (``"plant_Dax"``), at
    the nominal flow F0, as the text shown beside that slider."""
    plant = key == PLANT_PREFIX + "Dax"
    Dax = plant_dispersion(s) if plant else s.Dax
    whose = "plant: " if plant else ""
    auto = " (auto: the Dax of the bed)" if plant and s.plant_Dax is None else ""
    if Dax == 0:
        return f"{whose}Pe = inf: plug flow, as in the paper{auto}"
    return f"{whose}Pe = (F0/A) H / Dax = {peclet(s.F0, s.A, s.H, Dax):.4g} at F0{auto}"


def plant_label(s: Settings) -> str:
    """The plant of :func:`plant_settings`, e.g. "upwind2 N=400"."""
    sp = plant_settings(s)
    return build.scheme_of(sp, sp.plant, prefix=PLANT_PREFIX).label


def compute_plant(s: Settings, job: Job = Job(), on_run=None) -> dict:
    """Stage 2b: every controller on the plant of :func:`plant_settings`, the settings' own first.

    Returns ``{controller: result or message}`` (and ``{c}_failure`` where
    a loop broke down), as :func:`compute_companions` does; ``on_run(runs)``
    is called with the runs so far after each one (the view shows them as
    they come).  Each run goes through the cache and, when heavy, a child
    process; a newer setting cancels it.
    """
    sp = plant_settings(s)
    order = [s.controller, *(c for c in controllers() if c != s.controller)]
    out = {}
    for c in order:
        try:
            sc = replace(sp, controller=c)
            if not CONTROLLERS[c].closed_loop:  # the open loop runs the model: here, the plant's
                sc = build.plant_as_model(sc)
        except Cancelled:
            raise
        except VERDICT_FAILURES as exc:
            out[c] = describe_failure(exc)
            continue
        out.update(companion(sc, c, plant_run, job))
        checkpoint()
        if on_run is not None:
            on_run(dict(out))
    return out


#: the verdicts of the plant view's 32 most recent settings (a press back to a value seen before costs nothing;
#: each is about a second of dense eigenproblems on 800 states)
PLANT_VERDICTS = ResultCache(max_bytes=1e6, max_items=32)


def plant_verdicts(sp: Settings, job: Job = Job()) -> dict:
    """:func:`compute_verdicts` of the plant view's settings ``sp``, through :data:`PLANT_VERDICTS`."""
    return PLANT_VERDICTS.get(sp, lambda: compute_verdicts(sp, job))


#: largest state count for which the dense zero-dynamics and closed-loop eigenproblems are solved
VERDICT_MAX_STATES = 1000

VERDICT_FAILURES = core_verdicts.VERDICT_FAILURES


def compute_verdicts(s: Settings, job: Job = Job(), max_states: int = VERDICT_MAX_STATES) -> dict:
    """Stage 2 (with the companions): the verdicts that say whether to trust a design.

    :func:`fbr_core.experiment.verdicts.assess` (the one assembler the CLI
    uses too), as a dict: ``zero_dynamics``
    (:class:`~fbr_core.analysis.zero_dynamics.ZeroDynamics` of the
    controller's model at the operating point, or a message string),
    ``zero_dynamics_eigenvalues`` (or None), ``closed_loop`` (controller ->
    :class:`~fbr_core.loops.loop_spectrum.ClosedLoopSpectrum` or a
    message) for every registered controller with a verdict on the
    settings' plant, and ``closed_loop_after`` (controller -> (settings,
    verdict)) at the operating point after the Sin disturbance and the
    setpoint change.
    """
    n = max(state_count(s), model_states(s))
    seconds = 2.5e-9 * n**3 if n <= max_states else 0.0  # dense eigenproblems of the model's size
    try:
        v = POOL.compute(seconds, job, assessed, s, max_states)
    except Cancelled:
        raise
    except OverLimit as exc:
        v = core_verdicts.Verdicts(zero_dynamics=describe_failure(verdicts_refusal(s, n, exc)))
    except VERDICT_FAILURES as exc:
        v = core_verdicts.Verdicts(zero_dynamics=describe_failure(exc))
    checkpoint()  # assess turns the failures of a verdict into messages, a withdrawal included
    zd = v.zero_dynamics
    return {"zero_dynamics": zd, "zero_dynamics_eigenvalues": None if isinstance(zd, str) else zd.eigenvalues,
            "closed_loop": dict(v.closed_loop), "closed_loop_after": dict(v.closed_loop_after)}


def verdicts_refusal(s: Settings, n: int, exc: OverLimit) -> OverBudget:
    """The verdicts of ``s`` (dense eigenproblems of ``n`` states) stopped at a child's limit ``exc``: the grid key of
    the larger system (the plant's or the model's), at a value of half their cube."""
    on = s if state_count(s) >= model_states(s) else replace(s, plant="same")
    key = grid_key(on) or "method"
    most = n * 0.5 ** (1 / 3)
    fit = fitting_value(s, key, lambda x: max(state_count(x), model_states(x)) <= most) if key != "method" else None
    amount = f"{exc.limit:g} s of computing" if exc.what == "cpu" else f"{exc.limit / 2**30:g} GB of memory"
    return OverBudget(key, getattr(s, key), f"makes the verdicts' dense eigenproblems ({n} states) need more than "
                      f"{amount}, the dashboard's limit: {fitting_words(key, fit) if fit else 'a coarser grid'}")


def assessed(s: Settings, max_states: int):
    """:func:`fbr_core.experiment.verdicts.assess` with the dashboard's messages (a plain function: a child runs it)."""
    return core_verdicts.assess(s, max_states=max_states, describe=describe_failure)


def compute_performance(s: Settings, runs: dict) -> dict:
    """Indices per controller: ``{controller: (whole run, after the Sin disturbance)}`` or a message.

    ``runs`` maps a controller to its result; both windows come from
    :mod:`fbr_core.performance` (the second through ``fbr_core.control.performance_of``,
    t >= Sin_t0).  A loop that broke down gets the reason instead.
    """
    out = {}
    for c, r in runs.items():
        if not isinstance(r, SimulationResult):
            continue
        if r.info.get("failure"):
            out[c] = f"broke down at t = {r.t[-1]:.4g} h"
            continue
        try:
            out[c] = (performance(r, t_from=0.0), core_verdicts.performance_of(replace(s, controller=c), r))
        except Cancelled:
            raise
        except VERDICT_FAILURES as exc:
            out[c] = describe_failure(exc)
    return out

