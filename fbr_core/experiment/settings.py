"""One flat set of run settings, and the one validation layer for them.

The same keys are used by ``fbr simulate --set KEY=VALUE``, by the JSON
settings files, by the dashboard's controls (CSS class ``fbr-<key>``) and
by the Python API.  The keys are not listed here: the bed, the inputs, the
run and the digital loop declare theirs below, and every registered part
(model preset, spatial scheme, controller) declares its own
(:mod:`fbr_core.model.base`, :mod:`fbr_core.spatial.base`,
:mod:`fbr_core.control.base`); each method-of-lines scheme's fields also
get a ``plant_`` twin for the plant.  :data:`FIELDS` is that table, kept
up to date when a part is registered.

Every value is checked for type, finiteness and range; a bad one raises
:class:`~fbr_core.errors.InputError`, whose message names the key, the
value and what is allowed.
"""

from __future__ import annotations

import dataclasses
import json
from typing import Any, Iterator

import fbr_core.control  # noqa: F401  (registers the built-in controllers)
import fbr_core.model  # noqa: F401  (registers the built-in model presets)
import fbr_core.solvers  # noqa: F401  (registers the built-in schemes and the reference solver)
from fbr_core.control.base import CONTROLLERS
from fbr_core.compiled import KERNELS
from fbr_core.errors import InputError
from fbr_core.fields import FieldSpec, choice, integer, number, optional_number
from fbr_core.model.base import MODELS
from fbr_core.model.files import is_file_reference, load_model
from fbr_core.spatial.base import SCHEMES, dispersion_operator

__all__ = ["InputError", "Settings", "FIELDS", "FieldSpec", "spec_of", "parse_assignment", "settings_from_json",
           "PLANT_PREFIX", "GROUP_ORDER", "model_spec", "check_read_keys", "INPUT_FIELDS", "LOOP_FIELDS", "MAX_SAMPLES"]

#: the prefix of the plant's twin of a scheme field (``plant_N`` for ``N``)
PLANT_PREFIX = "plant_"

#: dashboard groups (card titles) in display order
GROUP_ORDER = ("Discretisation", "Controller", "PI regulator", "Digital implementation and flow bounds", "Plant",
               "Setpoint and Sin disturbance", "Model", "Run")

_BED = (
    number("A", 0.02, "m^2", "cross-section of the bed", 1e-6, 100, group="Model"),
    number("H", 1.0, "m", "height of the bed", 1e-3, 100, group="Model"),
    number("Dax", 0.0, "m^2/h", "axial dispersion coefficient of the flowing components (0: plug flow, as in the "
           "paper; needs a scheme with a dispersion operator)", 0, 10, group="Model", ui=(0.0, 0.5, 0.001)),
)
#: the plant's twin of the bed's Dax (the plant is the real bed; the controller's model may neglect dispersion)
_PLANT_DAX = optional_number("plant_Dax", None, "m^2/h", "plant: axial dispersion coefficient (auto: Dax)", 0, 10,
                             group="Plant", ui=(0.0, 0.5, 0.001))
_INIT = choice("init", "discrete", ("exact", "discrete"),
               "initial state: the exact steady profile at the nodes, or the scheme's own discrete steady state",
               group="Discretisation")
_G_IN = "Setpoint and Sin disturbance"
_INPUTS = (
    number("F0", 0.002, "m^3/h", "flow rate (open loop) / nominal flow", 0, 10, lo_open=True, group=_G_IN,
           ui=(0.0005, 0.006, 0.0001)),
    number("Sin0", 5.0, "g COD/l", "inlet substrate before the disturbance", 0, 1000, group=_G_IN, ui=(1.0, 10.0, 0.1)),
    number("Sin1", 6.0, "g COD/l", "inlet substrate after the disturbance", 0, 1000, group=_G_IN, ui=(1.0, 10.0, 0.1)),
    number("Sin_t0", 5.0, "h", "start of the Sin ramp", 0, 1e6, group=_G_IN, ui=(0.0, 300.0, 0.5)),
    number("Sin_t1", 5.0, "h", "end of the Sin ramp (equal to Sin_t0: a step)", 0, 1e6, group=_G_IN,
           ui=(0.0, 300.0, 0.5)),
    optional_number("S_star0", None, "g COD/l", "setpoint before S_star_t (auto: the initial outlet concentration)",
                    0, 1000, lo_open=True, group=_G_IN),
    optional_number("S_star1", None, "g COD/l", "setpoint from S_star_t on (auto: S_star0)", 0, 1000, lo_open=True,
                    group=_G_IN, ui=(0.05, 2.0, 0.01)),
    number("S_star_t", 0.0, "h", "time of the setpoint change", 0, 1e6, group=_G_IN, ui=(0.0, 300.0, 1.0)),
)
_RUN = (
    number("t_end", 80.0, "h", "horizon", 0, 1e5, lo_open=True, group="Run", ui=(10.0, 400.0, 5.0)),
    number("dt_out", 0.05, "h", "output interval", 0, 1e5, lo_open=True, group="Run"),
    choice("kernel", "compiled", KERNELS, "how a run is computed: compiled kernels where they apply (banded "
           "plants), or the Python objects everywhere (the independent check)", group="Run"),
)
#: the inputs of time and the run's horizon: read by every run
INPUT_FIELDS = _INPUTS + _RUN

_G_LOOP = "Digital implementation and flow bounds"
#: the digital loop and the actuator: read by every closed loop
LOOP_FIELDS = (
    number("Fmin", 0.0, "m^3/h", "lower bound of the flow rate", 0, 10, group=_G_LOOP, ui=(0.0, 0.002, 0.0001)),
    number("Fmax", 0.01, "m^3/h", "upper bound of the flow rate", 0, 10, lo_open=True, group=_G_LOOP,
           ui=(0.002, 0.02, 0.0005)),
    number("Ts", 0.0, "h", "sampling period of the controller (0: continuous)", 0, 1e4, group=_G_LOOP,
           ui=(0.0, 2.0, 0.05)),
    number("noise", 0.0, "g COD/l", "standard deviation of the measurement noise (needs Ts > 0)", 0, 100,
           group=_G_LOOP, ui=(0.0, 0.05, 0.001)),
    number("delay", 0.0, "h", "analyser delay of the measurements (needs Ts > 0)", 0, 1e4, group=_G_LOOP,
           ui=(0.0, 2.0, 0.05)),
    integer("seed", 0, "", "seed of the measurement noise", 0, 2**31 - 1, group=_G_LOOP, ui=(0, 100, 1)),
)


def _merge(out: dict, specs) -> None:
    """Add ``specs`` to ``out``; a key declared twice must be declared the same way."""
    for f in specs:
        if f.key in out and out[f.key] != f:
            raise ValueError(f"the setting {f.key!r} is declared twice with different specs: {out[f.key]} and {f}")
        out[f.key] = f


def _merge_model_fields(out: dict) -> None:
    """Add every model's parameters; two models may declare one key differently (each reads its own spec)."""
    taken = set(out)
    for spec in MODELS.values():
        for f in spec.fields:
            if f.key in taken and out[f.key] != f:
                raise ValueError(f"the setting {f.key!r} is declared twice with different specs: {out[f.key]} and {f}")
            out.setdefault(f.key, f)


def model_spec(model: str, key: str) -> FieldSpec:
    """The field ``key`` as model ``model`` reads it (its own parameter spec, or the common one)."""
    for f in MODELS[model].fields:
        if f.key == key:
            return f
    spec = FIELDS.spec(key)
    default = MODELS[model].defaults.get(key)
    return spec if default is None else dataclasses.replace(spec, default=default)


def _scheme_fields(plant: bool) -> list:
    out: dict = {}
    for spec in SCHEMES.values():
        if plant and not spec.ode:
            continue
        fs = spec.fields
        if plant:
            fs = tuple(f.renamed(PLANT_PREFIX + f.key, group="Plant", doc="plant: " + f.doc,
                                 **spec.plant_changes.get(f.key, {})) for f in fs)
        else:
            fs = tuple(dataclasses.replace(f, group=f.group or "Discretisation") for f in fs)
        _merge(out, fs)
    return list(out.values())


def _compose() -> tuple[FieldSpec, ...]:
    """Every setting, in display order, from the core fields and the registries."""
    out: dict = {}
    _merge(out, [choice("model", "digester", MODELS.names(), "reaction network: a preset, or file:PATH of a model "
                        "file", group="Model"), *_BED])
    _merge_model_fields(out)
    _merge(out, [choice("method", "collocation", SCHEMES.names(), "spatial discretisation", group="Discretisation")])
    _merge(out, _scheme_fields(plant=False))
    _merge(out, [_INIT, *_INPUTS, *_RUN])
    _merge(out, [choice("controller", "open", CONTROLLERS.names(),
                        "controller: " + ", ".join(f"{c.name} ({c.label})" for c in CONTROLLERS.values()),
                        group="Controller")])
    for spec in CONTROLLERS.values():
        _merge(out, spec.fields)
    _merge(out, LOOP_FIELDS)
    _merge(out, [choice("plant", "same", ("same",) + SCHEMES.names(lambda s: s.ode),
                        "discretisation simulating the plant (same: the controller's model)", group="Plant")])
    _merge(out, _scheme_fields(plant=True))
    _merge(out, [_PLANT_DAX])
    return tuple(out.values())


class _FieldTable:
    """The live table of settings: iterates like a tuple of :class:`FieldSpec`, follows the registries."""

    def __init__(self):
        self._table: tuple[tuple[FieldSpec, ...], dict[str, FieldSpec]] = ((), {})
        self.generation = 0

    def rebuild(self) -> None:
        fields = _compose()
        self._table = (fields, {f.key: f for f in fields})  # one assignment: a reader sees one table or the other
        self.generation += 1

    def __iter__(self) -> Iterator[FieldSpec]:
        return iter(self._table[0])

    def __len__(self) -> int:
        return len(self._table[0])

    def __getitem__(self, i):
        return self._table[0][i]

    def __contains__(self, spec) -> bool:
        return spec in self._table[0]

    def keys(self) -> tuple[str, ...]:
        return tuple(self._table[1])

    def spec(self, key: str) -> FieldSpec:
        return self._table[1][key]

    def has(self, key: str) -> bool:
        return key in self._table[1]


#: every setting, in display order (follows the registries)
FIELDS = _FieldTable()


def spec_of(key: str) -> FieldSpec:
    """The :class:`FieldSpec` of setting ``key`` (KeyError if there is none)."""
    return FIELDS.spec(key)


def _dataclass_fields() -> dict:
    """``dataclasses.Field`` objects for :data:`FIELDS`, so that ``dataclasses.fields`` and ``replace`` work.

    The fields are those of a dataclass made for the purpose (one field of
    type ``object`` per key, so that they are marked as fields the way
    ``dataclasses.fields`` selects them), renamed to the keys and given the
    keys' defaults afterwards (any default, any key: ``make_dataclass``
    itself would refuse a mutable default or a keyword).
    """
    specs = list(FIELDS)
    holder = dataclasses.make_dataclass("SettingsFields", [(f"field{i}", object) for i in range(len(specs))],
                                        init=False, repr=False, eq=False)
    out = {}
    for f, fld in zip(specs, dataclasses.fields(holder)):
        fld.name, fld.default = f.key, f.default
        out[f.key] = fld
    return out


class Settings:
    """All settings of one run: a frozen record of every key in :data:`FIELDS` (see it for units and ranges).

    ``Settings(p=6, method="collocation")`` parses and checks every value
    and the rules across them; missing keys take their defaults.  It
    behaves as a frozen dataclass: ``dataclasses.replace(s, p=5)``,
    ``dataclasses.fields(Settings)``, equality and hashing by value.
    """

    __dataclass_fields__: dict = {}

    def __init__(self, **values):
        model = _resolve_model(values.get("model", FIELDS.spec("model").default))
        unknown = [k for k in values if not FIELDS.has(k)]
        if unknown:
            raise InputError(str(unknown[0]), values[unknown[0]], "unknown key; the keys are "
                             + " ".join(sorted(FIELDS.keys(), key=str.lower)))
        d = self.__dict__
        own = _own_specs(model)
        for f in FIELDS:
            spec = own.get(f.key, f)
            d[f.key] = spec.coerce(values[f.key]) if f.key in values else spec.default
        _check_rules(self)

    def __getattr__(self, key: str) -> Any:
        # only reached for a key missing from the instance: a part registered after this object was made
        if not key.startswith("_") and FIELDS.has(key):
            return FIELDS.spec(key).default
        raise AttributeError(f"Settings has no key {key!r}")

    def __setattr__(self, key, value):
        raise dataclasses.FrozenInstanceError(f"cannot assign to field {key!r}")

    def __delattr__(self, key):
        raise dataclasses.FrozenInstanceError(f"cannot delete field {key!r}")

    def _items(self) -> tuple:
        return tuple((f.key, getattr(self, f.key)) for f in FIELDS)

    def __eq__(self, other) -> bool:
        return isinstance(other, Settings) and (self is other or self._items() == other._items())

    def __hash__(self) -> int:
        d = self.__dict__
        cached = d.get("_hash")
        if cached is None or cached[0] != FIELDS.generation:  # the table changes when a part registers
            cached = d["_hash"] = (FIELDS.generation, hash(self._items()))
        return cached[1]

    def __repr__(self) -> str:
        return "Settings(" + ", ".join(f"{k}={v!r}" for k, v in self._items()) + ")"

    def __reduce__(self):
        return (_from_dict, (self._changed(),))

    def _changed(self) -> dict:
        """The keys whose values differ from their defaults (as this model reads them), and the model.

        A pickle carries only these, so that a process that has not loaded some other model file (whose
        parameter keys this table holds, at their defaults) can rebuild the settings all the same.
        """
        own = _own_specs(self.model)
        out = {"model": self.model}
        for key, value in self._items():
            default = own.get(key, FIELDS.spec(key)).default
            if not (value == default and type(value) is type(default)):
                out[key] = value
        return out

    @classmethod
    def from_mapping(cls, values: dict, base: "Settings | None" = None) -> "Settings":
        """Settings from a mapping of key -> value (strings are parsed); unknown keys are refused.

        When ``values`` change the model, the keys ``base`` left at its model's defaults take the new
        model's defaults (a model file's parameters and bed).
        """
        base = base or cls()
        merged = base.to_dict()
        if "model" in values:
            new_model = _resolve_model(values["model"])
            if new_model != base.model:
                old = _own_specs(base.model)
                for key in {*old, *_own_specs(new_model)} - set(values):
                    if key in merged and merged[key] == old.get(key, FIELDS.spec(key)).default:
                        del merged[key]
        for key in values:
            if not FIELDS.has(key):
                raise InputError(str(key), values[key], "unknown key; the keys are "
                                 + " ".join(sorted(FIELDS.keys(), key=str.lower)))
        merged.update(values)
        return cls(**merged)

    def to_dict(self) -> dict:
        """Plain JSON-able dict of every key."""
        return dict(self._items())

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=1)


def check_read_keys(s: Settings, keys) -> None:
    """Refuse keys given for ``s`` that only another model reads (``--set model=digester --set Ki2=3``)."""
    own = set(MODELS[s.model].keys)
    for key in keys:
        readers = [m for m in MODELS.names() if key in MODELS[m].keys]
        if readers and key not in own:
            theirs = " and ".join(f"model {m}" for m in readers)
            raise InputError(key, getattr(s, key), f"a key of {theirs}; model {s.model} does not read it (its keys: "
                             f"{', '.join(MODELS[s.model].keys) or 'none'})")


def _resolve_model(value):
    """The ``model`` value, a model file loaded and registered first (``file:PATH``); other values as given."""
    if is_file_reference(value):
        load_model(value)
    return value


def _own_specs(model) -> dict:
    """key -> spec of the fields model ``model`` reads its own way: its parameters and its changed defaults."""
    spec = MODELS.get(model) if isinstance(model, str) else None
    if spec is None:
        return {}
    own = {f.key: f for f in spec.fields}
    for key, value in spec.defaults.items():
        own.setdefault(key, dataclasses.replace(FIELDS.spec(key), default=value))
    return own


def _from_dict(values: dict) -> Settings:
    return Settings(**values)


def _rebuild() -> None:
    FIELDS.rebuild()
    Settings.__dataclass_fields__ = _dataclass_fields()


for _registry in (MODELS, SCHEMES, CONTROLLERS):
    _registry.subscribe(_rebuild)
_rebuild()


def _check_rules(s: Settings) -> None:
    """The rules across fields: the model's own, the inputs and the run, and those of a closed loop."""
    model = MODELS[s.model]
    if model.rules is not None:
        model.rules(model.params(s))
    _check_scheme_rules(s)
    _check_dispersion(s)
    if s.Sin_t1 < s.Sin_t0:
        raise InputError("Sin_t1", s.Sin_t1, f"must be >= Sin_t0 = {s.Sin_t0:g} h")
    if s.dt_out > s.t_end:
        raise InputError("dt_out", s.dt_out, f"must be > 0 and <= t_end = {s.t_end:g} h")
    if s.t_end / s.dt_out > 2_000_000:
        raise InputError("dt_out", s.dt_out, f"gives more than 2e6 output rows for t_end = {s.t_end:g} h")
    if s.Fmin >= s.Fmax:
        raise InputError("Fmin", s.Fmin, f"must be >= 0 and < Fmax = {s.Fmax:g} m^3/h")
    if CONTROLLERS[s.controller].closed_loop:
        _check_closed_loop(s)


def _check_scheme_rules(s: Settings) -> None:
    """The rules across the fields of ``method`` and of ``plant`` (on its ``plant_`` twins)."""
    for name, prefix in ((s.method, ""), (s.plant, PLANT_PREFIX)):
        spec = SCHEMES.get(name)
        if spec is not None and spec.rules is not None and (spec.ode or not prefix):
            spec.rules(spec.params(s, prefix), prefix)


def plant_dispersion(s: Settings) -> float:
    """The plant's axial dispersion, m^2/h: ``plant_Dax``, or the model's ``Dax`` when it is auto."""
    return s.Dax if s.plant_Dax is None else s.plant_Dax


def _check_dispersion(s: Settings) -> None:
    """Dax > 0 needs a scheme with the scheme contract's dispersion operator, the plant's too."""
    if s.Dax > 0 and not SCHEMES[s.method].ode:
        raise InputError("method", s.method, f"a method-of-lines scheme for Dax = {s.Dax:g} m^2/h > 0: the "
                         f"{s.method} reference transports by exact shifts, without dispersion; as the reference "
                         "for Dax > 0 use method=upwind2 on a fine grid (e.g. N=2000)")
    pairs = [(s.method, "")] if s.Dax > 0 else []
    if CONTROLLERS[s.controller].closed_loop and s.plant != "same" and plant_dispersion(s) > 0:
        pairs.append((s.plant, PLANT_PREFIX))
    for name, prefix in pairs:
        spec = SCHEMES[name]
        try:
            dispersion_operator(spec.build(spec.params(s, prefix), s.H))
        except InputError as exc:
            key = ("plant" if exc.key == "method" else prefix + exc.key) if prefix else exc.key
            raise InputError(key, getattr(s, key), exc.allowed) from None


#: most controller samples a sampled loop may take (t_end / Ts)
MAX_SAMPLES = 20_000


def _check_closed_loop(s: Settings) -> None:
    if not s.Fmin <= s.F0 <= s.Fmax:
        raise InputError("F0", s.F0, f"must lie in [Fmin, Fmax] = [{s.Fmin:g}, {s.Fmax:g}] m^3/h for a closed-loop run")
    if not SCHEMES[s.method].ode:
        raise InputError("method", s.method, f"{', '.join(SCHEMES.names(lambda x: x.ode))} for a closed-loop run "
                         f"(the {s.method} solver needs a constant flow rate)")
    if s.Ts > s.t_end:
        raise InputError("Ts", s.Ts, f"must be >= 0 and <= t_end = {s.t_end:g} h")
    if s.Ts > 0 and s.t_end / s.Ts > MAX_SAMPLES:
        raise InputError("Ts", s.Ts, f"gives {s.t_end / s.Ts:.4g} controller samples over t_end = {s.t_end:g} h; at "
                         f"most {MAX_SAMPLES}: Ts >= {s.t_end / MAX_SAMPLES:.3g} h or a shorter t_end")
    if s.delay > 0 and s.delay >= s.t_end:
        raise InputError("delay", s.delay, f"must be shorter than the run, t_end = {s.t_end:g} h (the controller "
                         "would never receive a measurement)")
    for key in ("noise", "delay"):
        if getattr(s, key) > 0 and s.Ts == 0:
            raise InputError(key, getattr(s, key), "0 for a continuous controller (Ts = 0); a noisy or "
                             "delayed analyser samples: set Ts > 0")


def parse_assignment(text: str) -> tuple[str, str]:
    """Split ``KEY=VALUE``; an assignment without ``=`` or with an empty key raises :class:`InputError`."""
    if "=" not in text:
        raise InputError("--set", text, "KEY=VALUE, e.g. --set p=6")
    key, value = text.split("=", 1)
    key = key.strip()
    if not key:
        raise InputError("--set", text, "KEY=VALUE with a non-empty KEY")
    return key, value.strip()


class _DuplicateKey(ValueError):
    def __init__(self, key: str):
        super().__init__(key)
        self.key = key


def _unique_keys(pairs) -> dict:
    """A JSON object's pairs as a dict; a key given twice (JSON takes the last silently) raises."""
    out = {}
    for key, value in pairs:
        if key in out:
            raise _DuplicateKey(key)
        out[key] = value
    return out


def settings_from_json(text: str, base: Settings | None = None, source: str | None = None) -> Settings:
    """Settings from JSON text (an object of key -> value); malformed JSON names its line and column.

    A fit's JSON report (``fbr fit --json``: an object with ``estimates`` and ``settings``) gives its
    ``settings``, the start settings with the estimates.

    ``source`` (e.g. the file name) is what the error message quotes; by default the text's start.
    """
    shown = source if source is not None else text[:40]
    try:
        data = json.loads(text, object_pairs_hook=_unique_keys)
    except _DuplicateKey as exc:
        raise InputError("settings", shown, f"a JSON object with each key once ({exc.key!r} is given twice)") \
            from None
    except json.JSONDecodeError as exc:
        raise InputError("settings", shown, f"valid JSON (error at line {exc.lineno}, column {exc.colno}: "
                         f"{exc.msg})") from None
    except RecursionError:
        raise InputError("settings", shown, "a flat JSON object of KEY: VALUE pairs (this one is nested too deep)") \
            from None
    except ValueError as exc:  # an integer of more than 4300 digits
        raise InputError("settings", shown, f"valid JSON with numbers of sensible size ({exc})") from None
    if not isinstance(data, dict):
        raise InputError("settings", shown, f"a JSON object of KEY: VALUE pairs, not a {type(data).__name__}")
    if isinstance(data.get("settings"), dict) and "estimates" in data:  # a fit's report: its fitted settings
        data = data["settings"]
    return Settings.from_mapping(data, base)
