"""One session's state: the settings, the outcome of each stage, what the page says. No widgets.

Everything here runs without a server (the tests drive it directly).  The
views and the pipeline of a served page react to its parameters
(``param.watch``): the sidebar writes ``values`` through :meth:`set_values`,
the pipeline computes whenever ``settings`` or ``fd_scheme`` is set, and
each view redraws from the outcomes it watches.  Each method changes its
parameters in one ``param.update``, so that a watcher sees one change.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import param

from fbr_core.analysis.stability import Spectrum
from fbr_core.errors import InputError
from fbr_core.experiment.scenarios import SCENARIOS
from fbr_core.experiment.settings import Settings
from fbr_core.results import SimulationResult
from fbr_core.studies.lesson import Lesson

from .comparison import DEFAULT_FD_SCHEME, FD_SCHEMES, Comparison, compute_comparison
from .fields import SPECS, available, coerced, default_scenario
from .messages import describe_failure
from .model_files import check_reference, default_upload_dir, switch_model
from .runtime.budget import check_dashboard_budget, output_interval, run_key
from .stages import MainOutcome, compute_companions, compute_main, compute_performance, compute_verdicts
from .url import settings_to_query

__all__ = ["DashboardState", "PlantOutcome"]


@dataclass(frozen=True)
class PlantOutcome:
    """The plant view's stage: every design on the faithful plant, as far as it has come.

    Attributes
    ----------
    settings : Settings
        The settings of the main run these designs go with.
    label : str
        The plant, e.g. "upwind2 N=400".
    runs : dict
        controller -> result (thinned) or message, and ``{c}_failure`` where a loop broke down.
    checks : dict or None
        The verdicts on the plant, None while the runs are still coming.
    """

    settings: Settings
    label: str
    runs: dict
    checks: dict | None = None


class DashboardState(param.Parameterized):
    """Settings of one session and the last good outcome of each stage.

    ``values`` holds the raw control values (what the widgets show, possibly
    invalid together); ``settings`` is the last valid combination and
    ``result`` the last good run.  ``message`` says what went wrong, empty
    when all is well.  A model file (``model=file:PATH``) is taken only from
    ``model_dir`` or the repository's ``models/``
    (:func:`app.model_files.check_reference`); a change of model gives the
    keys left at the old model's defaults the new model's.
    """

    scenario = param.Selector(objects=list(SCENARIOS), default=default_scenario(), doc="the preset applied last")
    # not checked on assignment: a scheme registered after this import is a valid choice (compute_comparison checks)
    fd_scheme = param.Selector(objects=list(FD_SCHEMES), default=DEFAULT_FD_SCHEME, check_on_set=False,
                               doc="finite-difference scheme of the comparison view")
    values = param.Dict(default={}, doc="raw control values, key -> value")
    settings = param.ClassSelector(class_=Settings, doc="the last valid settings")
    result = param.ClassSelector(class_=SimulationResult, doc="the last good run of the settings")
    result_settings = param.ClassSelector(class_=Settings, doc="the settings that produced result")
    spectrum = param.ClassSelector(class_=Spectrum, doc="spectrum of the discretisation of result")
    companions = param.Dict(default={}, doc="controller -> result (or message) for the same settings")
    checks = param.Dict(default={}, doc="verdicts of compute_verdicts for result_settings")
    performance = param.Dict(default={}, doc="indices of compute_performance per controller")
    comparison = param.ClassSelector(class_=Comparison, doc="collocation vs FD vs reference")
    comparison_message = param.String(default="", doc="why the comparison is not available (empty when it is)")
    plant = param.ClassSelector(class_=PlantOutcome, doc="every design on the faithful plant (the plant stage)")
    lesson = param.ClassSelector(class_=Lesson, doc="the lesson's steps as far as they have come (the Lesson view)")
    lesson_message = param.String(default="", doc="why the lesson is not available (empty when it is)")
    message = param.String(default="", doc="what went wrong and what to change; empty when all is well")
    refused = param.String(default="", doc="what of the link was refused (kept until the next change)")
    warnings = param.List(default=[], doc="warnings about the last good run (F on a bound, ...)")
    input_message = param.String(default="", doc="what is wrong with values (empty when they are valid)")
    status = param.String(default="", doc="the status line: what is being computed, or 'ready'")
    busy = param.Boolean(default=False, doc="whether the status line shows its busy mark")
    model_dir = param.String(default=default_upload_dir(), doc="the directory uploaded model files are stored in")

    def __init__(self, scenario: str | None = None, overrides: dict | None = None, **params):
        super().__init__(**params)
        self.apply_scenario(scenario or self.scenario, overrides or {})

    # ---- changes
    def apply_url(self, scenario: str | None, overrides: dict, others: dict) -> Settings:
        """Take a link's settings (:func:`app.url.query_to_values`), all or none; returns the settings shown.

        Anything the command line would refuse (an unknown scenario or key,
        a bad value or choice, a bad ``fd_scheme``) is refused with the same
        InputError text, and so is a run too heavy for the dashboard
        (:func:`~app.runtime.budget.check_dashboard_budget`); the page then
        shows the link's scenario (the current one if it names none it knows)
        without its overrides, and the message stays until the next change.
        """
        name = scenario if scenario in SCENARIOS else self.scenario
        base = SCENARIOS[name].settings()
        fd = others.get("fd_scheme", self.fd_scheme)
        extra = {k: v for k, v in others.items() if k != "fd_scheme"}
        refused = ""
        try:
            check_reference(overrides.get("model"), self.model_dir)  # before the settings read the file it names
            if scenario is not None and scenario not in SCENARIOS:
                raise InputError("scenario", scenario, "one of " + ", ".join(SCENARIOS))
            if fd not in FD_SCHEMES:
                raise InputError("fd_scheme", fd, "one of " + ", ".join(FD_SCHEMES))
            s = Settings.from_mapping({**extra, **overrides}, base)  # unknown keys first, as the CLI's --set
            check_dashboard_budget(run_key(s))
        except InputError as exc:
            s, fd = base, self.fd_scheme
            refused = f"{describe_failure(exc)} The link was not applied: this is scenario {name}."
        self.param.update(scenario=name, fd_scheme=fd, values=s.to_dict(), settings=s, input_message="",
                          refused=refused, message=refused)
        return s

    def apply_scenario(self, name: str, overrides: dict | None = None) -> Settings | None:
        """Set every value from scenario ``name`` (then ``overrides``); returns the settings or None if invalid."""
        message = None
        if name not in SCENARIOS:
            message = describe_failure(InputError("scenario", name, "one of " + ", ".join(SCENARIOS)))
            name = self.scenario
        base = SCENARIOS[name].settings()
        values = {**base.to_dict(), **{k: coerced(k, v) for k, v in (overrides or {}).items()}}
        if "model" in (overrides or {}):
            try:
                values = switch_model({**values, "model": base.model}, values["model"], self.model_dir)
            except InputError as exc:  # the file is not read: the scenario's model stays
                message, values["model"] = describe_failure(exc), base.model
        return self._take(values, scenario=name, refused="", **({} if message is None else {"message": message}),
                          **({"settings": base} if self.settings is None else {}))

    def set_values(self, **changes) -> Settings | None:
        """Change raw values; returns the new valid settings, or None (and a message) if they are invalid."""
        unknown = [k for k in changes if not available(k)]
        if unknown:
            self.param.update(refused="", message=describe_failure(InputError(unknown[0], changes[unknown[0]],
                                                                              "a settings key")))
            return None
        values = {**self.values, **{k: coerced(k, v) for k, v in changes.items()}}
        also = {"fd_scheme": changes["method"]} if changes.get("method") in FD_SCHEMES else {}
        if "model" in changes:
            try:
                values = switch_model({**values, "model": self.values.get("model")}, values["model"], self.model_dir)
            except InputError as exc:  # a model that cannot be read is not taken into the values: they stay
                self.param.update(refused="", message=describe_failure(exc))
                return None
        try:  # as _take does, written out: a key press is the path the dashboard is fastest on
            s = Settings.from_mapping(values)
        except InputError as exc:
            text = describe_failure(exc)
            self.param.update(values=values, refused="", input_message=text, message=text, **also)
            return None
        if "model" in changes:  # a model file's parameters join the values
            values = {**s.to_dict(), **values}
        self.param.update(values=values, refused="", input_message="", settings=s, **also)
        return s

    def _take(self, values: dict, **also) -> Settings | None:
        """``values`` (and the parameters ``also``) in one update: the settings they make, or the message that says
        what to change (the settings stay as they were)."""
        try:
            s = Settings.from_mapping(values)
        except InputError as exc:
            text = describe_failure(exc)
            self.param.update(values=values, input_message=text, **{**also, "message": text})
            return None
        self.param.update(values={**s.to_dict(), **values}, input_message="", **{**also, "settings": s})
        return s

    def validate(self) -> Settings | None:
        """Settings from ``values``; on a bad value keep the old settings and say what to change."""
        return self._take(dict(self.values))

    # ---- outcomes
    def accept_main(self, out: MainOutcome, two: tuple | None = None) -> bool:
        """Take a stage-1 outcome (and stage two with it: ``(companions, checks, performance)``); a failure keeps the
        last good run.  Returns True if the run is new."""
        if out.error:
            kept = " The plots and both downloads (CSV and JSON settings) show the last good run."
            self.message = out.error + (kept if self.result is not None else "")
            return False
        more = {} if two is None else dict(zip(("companions", "checks", "performance"), two))
        self.param.update(message=self.input_message or self.refused or out.failure, warnings=list(out.warnings),
                          spectrum=out.spectrum, result_settings=out.settings, result=out.result, **more)
        return True

    def accept_companions(self, companions: dict, checks: dict | None = None, performance: dict | None = None):
        """Take stage two: the other controllers' runs, the verdicts and the performance indices."""
        self.param.update(companions=companions, checks=checks or {}, performance=performance or {})

    def accept_zero_dynamics(self, checks: dict):
        """Take the verdicts alone (the main run was refused: the comparison view still shows the zero dynamics)."""
        self.checks = checks

    def accept_comparison(self, cmp_: Comparison | str):
        """Take the comparison, or the message saying why there is none (the last comparison stays)."""
        if isinstance(cmp_, str):
            self.comparison_message = cmp_
            return
        self.param.update(comparison_message="", comparison=cmp_)

    def accept_lesson(self, les: Lesson | str):
        """Take the lesson (or its first steps), or the message saying why there is none (the last lesson stays)."""
        if isinstance(les, str):
            self.lesson_message = les
            return
        self.param.update(lesson_message="", lesson=les)

    def accept_plant(self, plant: PlantOutcome):
        """Take the plant stage as far as it has come."""
        self.plant = plant

    def say(self, text: str, busy: bool = False) -> None:
        """The status line: ``text``, with its busy mark when ``busy``."""
        self.param.update(status=text, busy=busy)

    def recompute(self) -> bool:
        """All stages, synchronously (headless use). Returns True if the main run succeeded."""
        s = self.validate()
        if s is None:
            return False
        ok = self.accept_main(compute_main(s))
        if ok:
            comp = compute_companions(s)
            self.accept_companions(comp, compute_verdicts(s),
                                   compute_performance(s, {s.controller: self.result, **comp}))
            self.accept_comparison(compute_comparison(s, self.fd_scheme))
        return ok

    # ---- exports
    def run_csv(self) -> str:
        """CSV of the last good run (``SimulationResult.to_csv``)."""
        return self.result.to_csv() if self.result is not None else ""

    def shown_settings(self) -> Settings:
        """The settings of the run on the page (``result_settings`` at the output interval the run used), or of the
        current settings while no run has come back."""
        if self.result_settings is None:
            return self.settings
        s = self.result_settings
        return replace(s, dt_out=output_interval(s))

    def settings_json(self) -> str:
        """JSON of the settings of the run the CSV holds (:meth:`shown_settings`), accepted back by ``fbr simulate``.

        After a refused change both downloads keep describing the last good run.
        """
        return self.shown_settings().to_json()

    def downloads_note(self) -> str:
        """Empty when the downloads hold the controls' settings; else which run they describe."""
        if self.result_settings is None or self.settings is None:
            return ""
        shown, now = self.result_settings, self.settings
        differ = [k for k in SPECS if getattr(shown, k) != getattr(now, k)]
        if not differ:
            return ""
        pairs = ", ".join(f"{k}={getattr(shown, k)}" for k in differ[:6]) + (", ..." if len(differ) > 6 else "")
        return f"Both downloads describe the run shown ({pairs}), not the controls' settings."

    def query(self) -> str:
        """URL query that reproduces the view (scenario + the keys that differ from it)."""
        extra = {} if self.fd_scheme == DEFAULT_FD_SCHEME else {"fd_scheme": self.fd_scheme}
        return settings_to_query(self.settings, self.scenario, extra)
