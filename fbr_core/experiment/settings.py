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

from fbr_core.errors import InputError

__all__ = ["InputError", "Settings", "FIELDS", "FieldSpec", "parse_assignment", "settings_from_json"]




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
    _c("controller", "open", ("open", "adaptive", "pi"),
       "controller: open loop, adaptive linearizing (paper eqs 18, 23, 24) or PI", group="control"),
    # adaptive linearizing controller (paper §4-5; SPEC §5)
    _f("lam", 2.0, "1/h", "rate of the reference model dY/dt = lam (S* - Y)", 0, 1e3, lo_open=True, group="control"),
    _f("omega", 0.5, "1/h", "filter constant of the least-squares estimator", 0, 1e3, lo_open=True, group="control"),
    _f("gamma", 0.1, "1/h", "forgetting rate of the least-squares estimator", 0, 1e3, group="control"),
    _f("Gamma0", 1.0, "(l/g COD)^4/h^3", "initial gain of the least-squares estimator", 0, 1e9, lo_open=True,
       group="control"),
    _f("rho0", 0.181, "l/(g COD h)", "initial estimate of rho = mu_out / S_out", 0, 1e3, group="control"),
    _f("Z0", 1.59, "g COD/l", "initial estimate of Z = S_out + k1 X_out", 0, 1e4, group="control"),
    _f("kd_ctrl", None, "1/h", "death rate used inside the controller (auto: kd)", 0, 10, lo_open=True,
       kind="optional_float", group="control"),
    # PI regulator (paper §5, Figs 8-9)
    _f("Kp", 0.1, "m^3/h per g COD/l", "PI gain (F = F0 + Kp (e + int e / Ti), e = S* - S_out)", 0, 100,
       group="control"),
    _f("Ti", 2.0, "h", "PI integral time", 0, 1e5, lo_open=True, group="control"),
    # digital implementation and actuator
    _f("Fmin", 0.0, "m^3/h", "lower bound of the flow rate", 0, 10, group="control"),
    _f("Fmax", 0.01, "m^3/h", "upper bound of the flow rate", 0, 10, lo_open=True, group="control"),
    _f("Ts", 0.0, "h", "sampling period of the controller (0: continuous)", 0, 1e4, group="control"),
    _f("noise", 0.0, "g COD/l", "standard deviation of the measurement noise (needs Ts > 0)", 0, 100,
       group="control"),
    _f("delay", 0.0, "h", "analyser delay of the measurements (needs Ts > 0)", 0, 1e4, group="control"),
    _f("seed", 0, "", "seed of the measurement noise", 0, 2**31 - 1, kind="int", group="control"),
    # the plant the controller acts on (default: its own model, as in the paper)
    _c("plant", "same", ("same", "collocation", "upwind1", "upwind2"),
       "discretisation simulating the plant (same: the controller's model)", group="plant"),
    _f("plant_p", 4, "", "plant: interior collocation points", 1, 30, kind="int", group="plant"),
    _f("plant_alpha", 0.0, "", "plant: Jacobi exponent of (1 - z)", -1, 50, lo_open=True, group="plant"),
    _f("plant_beta", 4.0, "", "plant: Jacobi exponent of z", -1, 50, lo_open=True, group="plant"),
    _f("plant_N", 400, "", "plant: finite-difference grid points", 2, 20000, kind="int", group="plant"),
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
    lam: float = 2.0
    omega: float = 0.5
    gamma: float = 0.1
    Gamma0: float = 1.0
    rho0: float = 0.181
    Z0: float = 1.59
    kd_ctrl: float | None = None
    Kp: float = 0.1
    Ti: float = 2.0
    Fmin: float = 0.0
    Fmax: float = 0.01
    Ts: float = 0.0
    noise: float = 0.0
    delay: float = 0.0
    seed: int = 0
    plant: str = "same"
    plant_p: int = 4
    plant_alpha: float = 0.0
    plant_beta: float = 4.0
    plant_N: int = 400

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
        if self.Fmin >= self.Fmax:
            raise InputError("Fmin", self.Fmin, f"must be >= 0 and < Fmax = {self.Fmax:g} m^3/h")
        if self.controller != "open":
            if not self.Fmin <= self.F0 <= self.Fmax:
                raise InputError("F0", self.F0, f"must lie in [Fmin, Fmax] = [{self.Fmin:g}, {self.Fmax:g}] m^3/h "
                                 "for a closed-loop run")
            if self.method == "characteristics":
                raise InputError("method", self.method, "collocation, upwind1 or upwind2 for a closed-loop run "
                                 "(the characteristics solver needs a constant flow rate)")
            if self.Ts > self.t_end:
                raise InputError("Ts", self.Ts, f"must be >= 0 and <= t_end = {self.t_end:g} h")
            for key in ("noise", "delay"):
                if getattr(self, key) > 0 and self.Ts == 0:
                    raise InputError(key, getattr(self, key), "0 for a continuous controller (Ts = 0); a noisy or "
                                     "delayed analyser samples: set Ts > 0")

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


def settings_from_json(text: str, base: Settings | None = None, source: str | None = None) -> Settings:
    """Settings from JSON text (an object of key -> value); malformed JSON names its line and column.

    ``source`` (e.g. the file name) is what the error message quotes; by default the text's start.
    """
    shown = source if source is not None else text[:40]
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError("settings", shown, f"valid JSON (error at line {exc.lineno}, column {exc.colno}: {exc.msg})") from None
    if not isinstance(data, dict):
        raise InputError("settings", shown, f"a JSON object of KEY: VALUE pairs, not a {type(data).__name__}")
    return Settings.from_mapping(data, base)



