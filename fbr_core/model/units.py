"""Units of a model file: parsing with pint, with the currencies of wastewater models, and the check of a rate.

A unit is written as in the literature: ``g COD/l``, ``g VSS/l``,
``g N/l``, ``mmol/l``, ``1/h``, ``g COD/g VSS``.  A currency word (COD,
BOD, VSS, TSS, N, P) after a mass unit belongs to it (``g COD`` is one
unit), and each currency is a dimension of its own: g COD and g VSS differ,
so a yield that turns one into the other must say so.

fbr computes with the raw numbers of a file, its clock in hours.  So the
check is stricter than a dimension check: every sum adds the same units (a
factor 1 between them), every argument of exp or log is a pure number, and
``yield x rate`` of every component is its own unit per hour, exactly (a
parameter in 1/d, or a rate in mg/l/h for a component in g/l, is refused
with the factor it is off by).
"""

from __future__ import annotations

import math
import re
from functools import lru_cache

import numpy as np
import pint

__all__ = ["CURRENCIES", "UnitCheckError", "registry", "parse_unit", "Dimensioned", "UNIT_FUNCTIONS", "factor",
           "unit_text"]

#: the currencies a mass can be counted in
CURRENCIES = ("COD", "BOD", "VSS", "TSS", "N", "P")

_CURRENCY_AFTER_UNIT = re.compile(r"([A-Za-z_µ]\w*)\s+(" + "|".join(CURRENCIES) + r")\b")


class UnitCheckError(ValueError):
    """A unit that cannot be read, or units that do not agree (the message says which, in words)."""


@lru_cache(maxsize=1)
def registry() -> pint.UnitRegistry:
    """The unit registry (pint's, with one dimension per currency), made once per process."""
    ureg = pint.UnitRegistry(autoconvert_offset_to_baseunit=False)
    for c in CURRENCIES:
        ureg.define(f"currency_{c} = [{c}]")
    return ureg


def _pint_text(text: str) -> str:
    """``g COD/g VSS`` -> ``(g*currency_COD)/(g*currency_VSS)``: a currency binds to the unit before it."""
    return _CURRENCY_AFTER_UNIT.sub(lambda m: f"({m.group(1)}*currency_{m.group(2)})", text)


def parse_unit(text) -> pint.Unit:
    """The pint unit of ``text`` (``""``, ``"1"`` and ``"-"``: a pure number); :class:`UnitCheckError` if unread."""
    if not isinstance(text, str):
        raise UnitCheckError(f"a unit is a string such as 'g COD/l' or '1/h', not {type(text).__name__}")
    if text.strip() in ("", "1", "-"):
        return registry().dimensionless
    if len(text) > 100:
        raise UnitCheckError("a unit of at most 100 characters")
    try:
        q = registry().parse_expression(_pint_text(text))
    except Exception as exc:  # pint raises its own errors and also SyntaxError/TokenError for garbage
        raise UnitCheckError(f"the unit {text!r} cannot be read ({_one_line(exc)})") from None
    if not isinstance(q, pint.Quantity) or q.magnitude != 1:
        raise UnitCheckError(f"the unit {text!r} is a number times a unit; write the number in the value")
    return q.units


def _one_line(exc) -> str:
    return " ".join(str(exc).split())[:120]


def unit_text(unit) -> str:
    """A unit as a person writes it: ``gram * currency_COD / liter`` -> ``g COD/l``, ``1/h``, ``1``."""
    ureg = registry()
    top, bottom = [], []
    for name, power in ureg.Quantity(1.0, unit).unit_items():
        word = name[len("currency_"):] if name.startswith("currency_") else f"{ureg.Unit(name):~}"
        word = {"hr": "h", "L": "l"}.get(word, word)
        p = abs(power)
        part = word if p == 1 else f"{word}^{p:g}"
        (top if power > 0 else bottom).append((name.startswith("currency_"), part))
    def joined(parts):
        return " ".join(p for _, p in sorted(parts, key=lambda c: c[0]))  # a currency after its mass unit
    text = joined(top) or "1"
    times = ("h", "d", "min", "s")
    for _, part in sorted(bottom, key=lambda c: (c[0], c[1].split("^")[0] in times)):  # per litre, then per hour
        text += f"/{part}"
    return text


def factor(unit, target) -> float:
    """The number that converts 1 ``unit`` to ``target`` (NaN when their dimensions differ)."""
    try:
        return float(registry().Quantity(1.0, unit).to(target).magnitude)
    except pint.DimensionalityError:
        return math.nan


def _same(a, b) -> bool:
    return abs(factor(a, b) - 1.0) <= 1e-12


class Dimensioned:
    """A value with a unit that refuses what fbr's raw-number arithmetic would get wrong.

    Used as the unit backend of :func:`fbr_core.model.expressions.evaluate`:
    sums and comparisons of different units, and exp/log/sqrt arguments that
    are not pure numbers, raise :class:`UnitCheckError`.

    Parameters
    ----------
    value : float
        A representative magnitude (the parameter's value; 1 for a concentration).
    unit : pint.Unit
        Its unit.
    """

    __slots__ = ("q",)

    def __init__(self, value, unit=None):
        self.q = value if isinstance(value, pint.Quantity) else registry().Quantity(float(value), unit or "")

    @property
    def unit(self):
        return self.q.units

    @staticmethod
    def of(x) -> "Dimensioned":
        return x if isinstance(x, Dimensioned) else Dimensioned(float(x), registry().dimensionless)

    def summed(self, other, sign: float) -> "Dimensioned":
        """``self + sign * other``, refused when the units differ (by more than a factor 1)."""
        a, b = self, Dimensioned.of(other)
        if not _same(a.unit, b.unit):
            raise UnitCheckError(f"adds {unit_text(a.unit)} and {unit_text(b.unit)}")
        return Dimensioned(registry().Quantity(a.q.magnitude + sign * b.q.magnitude, a.unit))

    def __add__(self, other):
        return self.summed(other, 1.0)

    def __radd__(self, other):
        return Dimensioned.of(other).summed(self, 1.0)

    def __sub__(self, other):
        return self.summed(other, -1.0)

    def __rsub__(self, other):
        return Dimensioned.of(other).summed(self, -1.0)

    def __mul__(self, other):
        return Dimensioned(self.q * Dimensioned.of(other).q)

    __rmul__ = __mul__

    def __truediv__(self, other):
        return Dimensioned(self.q / Dimensioned.of(other).q)

    def __rtruediv__(self, other):
        return Dimensioned(Dimensioned.of(other).q / self.q)

    def __pow__(self, other):
        exponent = Dimensioned.of(other)
        if not _same(exponent.unit, registry().dimensionless):
            raise UnitCheckError(f"raises to a power in {unit_text(exponent.unit)} (an exponent is a pure number)")
        return Dimensioned(self.q ** float(exponent.q.magnitude))

    def __rpow__(self, other):
        return Dimensioned.of(other).__pow__(self)

    def __neg__(self):
        return Dimensioned(-self.q)

    def __pos__(self):
        return self

    def pure(self, what: str) -> "Dimensioned":
        if not _same(self.unit, registry().dimensionless):
            raise UnitCheckError(f"takes {what} of {unit_text(self.unit)} (its argument must be a pure number)")
        return self


def _extreme(pick):
    """min or max: the arguments in one unit; a bare number among them (``max(S, 0.001)``) takes that unit."""
    def f(*args):
        dims = [a for a in args if isinstance(a, Dimensioned)]
        unit = dims[0].unit if dims else registry().dimensionless
        vals = [a if isinstance(a, Dimensioned) else Dimensioned(float(a), unit) for a in args]
        for a in vals[1:]:
            vals[0].summed(a, 1.0)  # refuses different units
        return Dimensioned(registry().Quantity(pick(float(a.q.magnitude) for a in vals), unit))
    return f


#: the functions of an expression on :class:`Dimensioned` values
UNIT_FUNCTIONS = {
    "exp": lambda x: Dimensioned(np.exp(Dimensioned.of(x).pure("exp").q.magnitude), ""),
    "log": lambda x: Dimensioned(math.log(abs(Dimensioned.of(x).pure("log").q.magnitude) or 1.0), ""),
    "sqrt": lambda x: Dimensioned(Dimensioned.of(x).q ** 0.5),
    "min": _extreme(min),
    "max": _extreme(max),
}
