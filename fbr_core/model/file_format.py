"""The model file: a fixed-bed reaction network in TOML, read into plain records (no checks of meaning yet).

::

    [model]
    name = "tfbbr"                       # a word
    description = "one line"
    source = "the publication the values come from"

    [bed]
    A = 0.002                            # cross-section, m^2
    H = 1.0                              # height, m

    [components.X]
    phase = "fixed"                      # fixed | flowing | product (counted in the balances only)
    unit = "g VSS/l"
    content = { COD = 1.42 }             # of a conserved quantity, per unit of the component (optional)
    steady = "(mu0/kd - 1 - S/KI) * S / KS"   # the living root of K1 phi = 0 (optional), or
    guess = "..."                        # a start for Newton on it (optional)

    [components.S]
    phase = "flowing"                    # the first flowing component takes Sin0/Sin1 and is measured
    unit = "g COD/l"

    [parameters.mu0]
    value = 0.4
    unit = "1/h"
    min = 0.0                            # the range a value is checked against (default: >= 0)
    max = 10.0
    slider = [0.05, 1.0, 0.01]           # the dashboard's start, end, step (optional)
    description = "maximal specific growth rate"

    [reactions.growth]
    rate = "mu0 * S / (KS * X + S + S**2 / KI) * X"
    yields = { X = 1, S = "-k0" }        # numbers or expressions in parameters

    [control]
    death_rate = "kd"                    # the parameter the adaptive law's observer reads (optional)

The other flowing components take ``inlet = <number or parameter>`` (g/l,
constant).  Every table and key is read here with the key path that names
it in a message (``reactions.growth.yields.S``); what the expressions and
units mean is checked by :mod:`fbr_core.model.file_checks`.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field

__all__ = ["FileProblem", "Component", "Parameter", "Reaction", "ModelText", "read_model_text", "PHASES",
           "MAX_MODEL_BYTES"]

#: largest model file read, bytes
MAX_MODEL_BYTES = 64_000

#: the phases a component may have
PHASES = ("fixed", "flowing", "product")


class FileProblem(ValueError):
    """What is wrong with a model file, and where: ``where`` is a key path such as ``reactions.growth.rate``."""

    def __init__(self, where: str, what: str):
        super().__init__(f"{where}: {what}" if where else what)
        self.where, self.what = where, what


@dataclass(frozen=True)
class Component:
    """One component: its name, phase (fixed, flowing, product), unit text and the optional entries."""

    name: str
    phase: str
    unit: str
    content: dict = field(default_factory=dict)
    steady: str | None = None
    guess: str | None = None
    inlet: object = 0.0


@dataclass(frozen=True)
class Parameter:
    """One parameter: value, unit text, the checked range, the slider and a description."""

    name: str
    value: float
    unit: str
    lo: float
    hi: float | None
    slider: tuple | None
    description: str
    lo_open: bool = False


@dataclass(frozen=True)
class Reaction:
    """One reaction: its rate expression and the yield (number or expression text) of each component."""

    name: str
    rate: str
    yields: dict


@dataclass(frozen=True)
class ModelText:
    """A model file read into records, in the order the file gives them."""

    name: str
    description: str
    source: str
    A: float
    H: float
    components: tuple
    parameters: tuple
    reactions: tuple
    death_rate: str | None


_TOP = {"model", "bed", "components", "parameters", "reactions", "control"}
_COMPONENT_KEYS = {"phase", "unit", "content", "steady", "guess", "inlet"}
_PARAMETER_KEYS = {"value", "unit", "min", "max", "slider", "description", "min_open"}


def read_model_text(text: str) -> ModelText:
    """Parse TOML ``text`` into a :class:`ModelText`; :class:`FileProblem` names the first thing wrong."""
    if len(text.encode("utf-8", "surrogatepass")) > MAX_MODEL_BYTES:
        raise FileProblem("", f"a model file of at most {MAX_MODEL_BYTES // 1000} kB")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise FileProblem("", f"not valid TOML ({exc})") from None
    _only(data, _TOP, "")
    model = _table(data, "model")
    _only(model, {"name", "description", "source"}, "model")
    name = _text(model, "name", "model")
    if not name.isidentifier():
        raise FileProblem("model.name", f"a word of letters, digits and _ (not {name!r})")
    bed = _table(data, "bed")
    _only(bed, {"A", "H"}, "bed")
    components = tuple(_component(k, v) for k, v in _table(data, "components").items())
    parameters = tuple(_parameter(k, v) for k, v in _table(data, "parameters", required=False).items())
    reactions = tuple(_reaction(k, v) for k, v in _table(data, "reactions").items())
    control = _table(data, "control", required=False)
    _only(control, {"death_rate"}, "control")
    death = control.get("death_rate")
    if death is not None and not isinstance(death, str):
        raise FileProblem("control.death_rate", "the name of a parameter, in quotes")
    return ModelText(name, str(model.get("description", "")), str(model.get("source", "")),
                     _positive(bed, "A", "bed", "m^2"), _positive(bed, "H", "bed", "m"), components, parameters,
                     reactions, death)


def _only(table: dict, allowed: set, where: str) -> None:
    for key in table:
        if key not in allowed:
            at = f"{where}.{key}" if where else key
            raise FileProblem(at, f"unknown key; the keys here are {', '.join(sorted(allowed))}")


def _table(data: dict, key: str, required: bool = True) -> dict:
    value = data.get(key)
    if value is None:
        if required:
            raise FileProblem(key, "missing: the file needs this table")
        return {}
    if not isinstance(value, dict):
        raise FileProblem(key, "a table ([" + key + "]), not a single value")
    return value


def _text(table: dict, key: str, where: str) -> str:
    value = table.get(key)
    if not isinstance(value, str) or not value:
        raise FileProblem(f"{where}.{key}", "missing or not a string in quotes")
    return value


def _number(value, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise FileProblem(where, f"a finite number, not {value!r}")
    return float(value)


def _positive(table: dict, key: str, where: str, unit: str) -> float:
    if key not in table:
        raise FileProblem(f"{where}.{key}", f"missing (a number > 0, {unit})")
    value = _number(table[key], f"{where}.{key}")
    if not value > 0:
        raise FileProblem(f"{where}.{key}", f"a number > 0 ({unit}), not {value!r}")
    return value


def _name(key: str, where: str) -> str:
    if not key.isidentifier() or key.startswith("_"):
        raise FileProblem(where, f"{key!r} is not a name (letters, digits and _, not starting with a digit or _)")
    return key


def _component(key: str, value) -> Component:
    where = f"components.{key}"
    _name(key, where)
    if not isinstance(value, dict):
        raise FileProblem(where, "a table with phase and unit")
    _only(value, _COMPONENT_KEYS, where)
    phase = value.get("phase")
    if phase not in PHASES:
        raise FileProblem(f"{where}.phase", f"one of {', '.join(PHASES)}, not {phase!r}")
    unit = value.get("unit")
    if not isinstance(unit, str):
        raise FileProblem(f"{where}.unit", "missing: a unit in quotes such as 'g COD/l'")
    content = value.get("content", {})
    if not isinstance(content, dict):
        raise FileProblem(f"{where}.content", "a table of quantity = number, e.g. { COD = 1.42 }")
    content = {q: _number(c, f"{where}.content.{q}") for q, c in content.items()}
    for entry in ("steady", "guess"):
        if entry in value and (phase != "fixed" or not isinstance(value[entry], str)):
            raise FileProblem(f"{where}.{entry}", "an expression in quotes, for a fixed component only")
    inlet = value.get("inlet", 0.0)
    if "inlet" in value and phase != "flowing":
        raise FileProblem(f"{where}.inlet", "for a flowing component only")
    if isinstance(inlet, bool) or not isinstance(inlet, (int, float, str)):
        raise FileProblem(f"{where}.inlet", "a number (g/l) or the name of a parameter")
    return Component(key, phase, unit, content, value.get("steady"), value.get("guess"), inlet)


def _parameter(key: str, value) -> Parameter:
    where = f"parameters.{key}"
    _name(key, where)
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        value = {"value": value}
    if not isinstance(value, dict):
        raise FileProblem(where, "a table with value and unit, or a number")
    _only(value, _PARAMETER_KEYS, where)
    if "value" not in value:
        raise FileProblem(f"{where}.value", "missing: the parameter's value")
    v = _number(value["value"], f"{where}.value")
    lo = _number(value.get("min", 0.0), f"{where}.min")
    hi = _number(value["max"], f"{where}.max") if "max" in value else None
    lo_open = value.get("min_open", False)
    if not isinstance(lo_open, bool):
        raise FileProblem(f"{where}.min_open", "true or false")
    if v < lo or (lo_open and v == lo) or (hi is not None and v > hi):
        raise FileProblem(f"{where}.value", f"{v:g} lies outside its range [{lo:g}, {'inf' if hi is None else hi:g}]")
    slider = value.get("slider")
    if slider is not None:
        if not isinstance(slider, list) or len(slider) != 3:
            raise FileProblem(f"{where}.slider", "[start, end, step], three numbers")
        slider = tuple(_number(x, f"{where}.slider") for x in slider)
        start, end, step = slider
        if not (lo <= start < end and step > 0 and (hi is None or end <= hi)):
            raise FileProblem(f"{where}.slider", f"start < end inside [min, max] and step > 0, not {list(slider)}")
    unit = value.get("unit", "")
    if not isinstance(unit, str):
        raise FileProblem(f"{where}.unit", "a unit in quotes such as '1/h' ('' for a pure number)")
    return Parameter(key, v, unit, lo, hi, slider, str(value.get("description", "")), lo_open)


def _reaction(key: str, value) -> Reaction:
    where = f"reactions.{key}"
    _name(key, where)
    if not isinstance(value, dict):
        raise FileProblem(where, "a table with rate and yields")
    _only(value, {"rate", "yields"}, where)
    rate = value.get("rate")
    if isinstance(rate, bool) or not isinstance(rate, (str, int, float)):
        raise FileProblem(f"{where}.rate", "missing: the rate expression in quotes")
    yields = value.get("yields")
    if not isinstance(yields, dict) or not yields:
        raise FileProblem(f"{where}.yields", "missing: a table of component = yield, e.g. { X = 1, S = \"-k1\" }")
    for comp, y in yields.items():
        if isinstance(y, bool) or not isinstance(y, (str, int, float)):
            raise FileProblem(f"{where}.yields.{comp}", f"a number or an expression in quotes, not {y!r}")
    return Reaction(key, str(rate), dict(yields))
