"""One flat set of run settings, and the one validation layer for them.

The same keys are used by ``fbr simulate --set KEY=VALUE``, by the JSON
settings files, by the dashboard's controls (CSS class ``fbr-<key>``) and
by the Python API.  Every value is checked here for type, finiteness and
range; a bad one raises :class:`InputError`, whose message names the key,
the value and what is allowed.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, fields, replace
from typing import Any

__all__ = ["InputError", "Settings", "FIELDS", "FieldSpec", "parse_assignment", "settings_from_json"]


class InputError(ValueError):
    """A bad input: ``key``, ``value`` and the allowed range in one message."""

    def __init__(self, key: str, value: Any, allowed: str):
        self.key, self.value, self.allowed = key, value, allowed
        super().__init__(f"{key}={value!r} is not allowed: {allowed}")


@dataclass(frozen=True)
class FieldSpec:
    """Type, range, unit and meaning of one setting."""

    key: str
    kind: str  # "float", "int", "choice", "optional_float"
    default: Any
    unit: str = ""
    doc: str = ""
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple = ()
    group: str = ""

    def allowed(self) -> str:
        if self.kind == "choice":
            return "one of " + ", ".join(self.choices)
        what = "an integer" if self.kind == "int" else "a finite number"
        parts = []
        if self.lo is not None:
            parts.append(f"{'>' if self.lo_open else '>='} {self.lo:g}")
        if self.hi is not None:
            parts.append(f"{'<' if self.hi_open else '<='} {self.hi:g}")
        unit = f" {self.unit}" if self.unit else ""
        rng = (" " + " and ".join(parts)) if parts else ""
        extra = " (or 'auto')" if self.kind == "optional_float" else ""
        return f"{what}{rng}{unit}{extra}"

    def coerce(self, value: Any):
        """Parse and check one value (a string from the command line, or a JSON/Python value)."""
        key = self.key
        if self.kind == "choice":
            if not isinstance(value, str) or value not in self.choices:
                raise InputError(key, value, self.allowed())
            return value
        if self.kind == "optional_float" and (value is None or (isinstance(value, str) and value.strip().lower() in ("auto", "none", ""))):
            return None
        if isinstance(value, bool):
            raise InputError(key, value, self.allowed())
        if isinstance(value, str):
            text = value.strip()
            try:
                num = float(text)
            except ValueError:
                raise InputError(key, value, self.allowed()) from None
        elif isinstance(value, (int, float)):
            num = float(value)
        else:
            raise InputError(key, value, self.allowed())
        if not math.isfinite(num):
            raise InputError(key, value, self.allowed())
        if self.kind == "int":
            if num != int(num):
                raise InputError(key, value, self.allowed())
            num = int(num)
        if self.lo is not None and (num < self.lo or (self.lo_open and num == self.lo)):
            raise InputError(key, value, self.allowed())
        if self.hi is not None and (num > self.hi or (self.hi_open and num == self.hi)):
            raise InputError(key, value, self.allowed())
        return num


def _f(key, default, unit="", doc="", lo=None, hi=None, lo_open=False, hi_open=False, group="", kind="float"):
    return FieldSpec(key, kind, default, unit, doc, lo, hi, lo_open, hi_open, (), group)


def _c(key, default, choices, doc="", group=""):
    return FieldSpec(key, "choice", default, "", doc, choices=tuple(choices), group=group)


#: every setting, in display order
FIELDS: tuple[FieldSpec, ...] = (
    # model (paper §5)
    _f("A", 0.02, "m^2", "cross-section of the bed", 0, 100, lo_open=True, group="model"),
    _f("H", 1.0, "m", "height of the bed", 0, 100, lo_open=True, group="model"),
    _f("k1", 0.4, "g COD/g VSS", "yield coefficient", 0, 100, lo_open=True, group="model"),
    _f("kd", 0.05, "1/h", "death rate of the biomass", 0, 10, lo_open=True, group="model"),
    _f("mumax", 0.35, "1/h", "maximal specific growth rate (must exceed kd)", 0, 10, lo_open=True, group="model"),
    _f("Kc", 0.4, "g COD/g VSS", "Contois constant", 0, 100, lo_open=True, group="model"),
    # discretisation
    _c("method", "collocation", ("collocation", "upwind1", "upwind2", "characteristics"),
       "spatial discretisation", group="discretisation"),
    _f("p", 4, "", "interior collocation points", 1, 30, kind="int", group="discretisation"),
    _f("alpha", 0.0, "", "Jacobi exponent of (1 - z)", -1, 50, lo_open=True, group="discretisation"),
    _f("beta", 4.0, "", "Jacobi exponent of z", -1, 50, lo_open=True, group="discretisation"),
    _f("N", 200, "", "finite-difference / characteristics grid points", 2, 20000, kind="int", group="discretisation"),
    _c("init", "discrete", ("exact", "discrete"),
       "initial state: the exact steady profile at the nodes, or the scheme's own discrete steady state",
       group="discretisation"),
    # inputs
    _f("F0", 0.002, "m^3/h", "flow rate (open loop) / nominal flow", 0, 10, lo_open=True, group="inputs"),
    _f("Sin0", 5.0, "g COD/l", "inlet substrate before the disturbance", 0, 1000, group="inputs"),
    _f("Sin1", 6.0, "g COD/l", "inlet substrate after the disturbance", 0, 1000, group="inputs"),
    _f("Sin_t0", 5.0, "h", "start of the Sin ramp", 0, 1e6, group="inputs"),
    _f("Sin_t1", 5.0, "h", "end of the Sin ramp (equal to Sin_t0: a step)", 0, 1e6, group="inputs"),
    _f("S_star0", None, "g COD/l", "setpoint before S_star_t (auto: the initial outlet concentration)", 0, 1000,
       lo_open=True, kind="optional_float", group="inputs"),
    _f("S_star1", None, "g COD/l", "setpoint from S_star_t on (auto: S_star0)", 0, 1000, lo_open=True,
       kind="optional_float", group="inputs"),
    _f("S_star_t", 0.0, "h", "time of the setpoint change", 0, 1e6, group="inputs"),
    # run
    _f("t_end", 80.0, "h", "horizon", 0, 1e5, lo_open=True, group="run"),
    _f("dt_out", 0.05, "h", "output interval", 0, 1e5, lo_open=True, group="run"),
    _c("controller", "open", ("open",), "controller (open loop)", group="control"),
)

_SPECS = {f.key: f for f in FIELDS}


@dataclass(frozen=True)
class Settings:
    """All settings of one run; see :data:`FIELDS` for units and ranges."""

    A: float = 0.02
    H: float = 1.0
    k1: float = 0.4
    kd: float = 0.05
    mumax: float = 0.35
    Kc: float = 0.4
    method: str = "collocation"
    p: int = 4
    alpha: float = 0.0
    beta: float = 4.0
    N: int = 200
    init: str = "discrete"
    F0: float = 0.002
    Sin0: float = 5.0
    Sin1: float = 6.0
    Sin_t0: float = 5.0
    Sin_t1: float = 5.0
    S_star0: float | None = None
    S_star1: float | None = None
    S_star_t: float = 0.0
    t_end: float = 80.0
    dt_out: float = 0.05
    controller: str = "open"

    def __post_init__(self):
        for f in fields(self):
            spec = _SPECS[f.name]
            object.__setattr__(self, f.name, spec.coerce(getattr(self, f.name)))
        if self.mumax <= self.kd:
            raise InputError("mumax", self.mumax, f"must exceed kd = {self.kd:g} 1/h, or the biomass dies out")
        if self.Sin_t1 < self.Sin_t0:
            raise InputError("Sin_t1", self.Sin_t1, f"must be >= Sin_t0 = {self.Sin_t0:g} h")
        if self.dt_out > self.t_end:
            raise InputError("dt_out", self.dt_out, f"must be > 0 and <= t_end = {self.t_end:g} h")
        if self.t_end / self.dt_out > 2_000_000:
            raise InputError("dt_out", self.dt_out, f"gives more than 2e6 output rows for t_end = {self.t_end:g} h")

    @classmethod
    def from_mapping(cls, values: dict, base: "Settings | None" = None) -> "Settings":
        """Settings from a mapping of key -> value (strings are parsed); unknown keys are refused."""
        base = base or cls()
        known = {f.name for f in fields(cls)}
        for key in values:
            if key not in known:
                raise InputError(str(key), values[key], "unknown key; the keys are " + " ".join(sorted(known, key=str.lower)))
        return replace(base, **dict(values))

    def to_dict(self) -> dict:
        """Plain JSON-able dict of every key."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=1)


def parse_assignment(text: str) -> tuple[str, str]:
    """Split ``KEY=VALUE``; an assignment without ``=`` or with an empty key raises :class:`InputError`."""
    if "=" not in text:
        raise InputError("--set", text, "KEY=VALUE, e.g. --set p=6")
    key, value = text.split("=", 1)
    key = key.strip()
    if not key:
        raise InputError("--set", text, "KEY=VALUE with a non-empty KEY")
    return key, value.strip()


def settings_from_json(text: str, base: Settings | None = None) -> Settings:
    """Settings from JSON text (an object of key -> value); malformed JSON names its line and column."""
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError("settings", text[:40], f"valid JSON (error at line {exc.lineno}, column {exc.colno}: {exc.msg})") from None
    if not isinstance(data, dict):
        raise InputError("settings", type(data).__name__, "a JSON object of KEY: VALUE pairs")
    return Settings.from_mapping(data, base)
