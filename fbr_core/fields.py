"""One setting: its type, range, unit, meaning and the slider range a user explores.

Every part that reads settings (a model preset, a spatial scheme, a
controller, the loop) declares its fields here as :class:`FieldSpec`
objects; :mod:`fbr_core.experiment.settings` assembles them into the flat
:class:`~fbr_core.experiment.settings.Settings` that the CLI, the JSON
files, the dashboard and the Python API share.  Validation of a single
value lives here (:meth:`FieldSpec.coerce`); rules across fields live with
the part that needs them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

from fbr_core.errors import InputError

__all__ = ["FieldSpec", "number", "integer", "choice", "optional_number", "MAX_NUMBER_TEXT"]

#: longest text accepted as a number (a 5000-digit value is refused before Python parses it)
MAX_NUMBER_TEXT = 64


@dataclass(frozen=True)
class FieldSpec:
    """Type, range, unit and meaning of one setting.

    Attributes
    ----------
    key : str
        The name used by ``--set KEY=VALUE``, the JSON files, the URL and the CSS class ``fbr-<key>``.
    kind : {"float", "int", "choice", "optional_float"}
        ``optional_float`` also takes ``auto`` (None).
    default : object
        The value when the key is not given.
    unit, doc : str
        Unit (e.g. ``m^3/h``) and one-line meaning.
    lo, hi : float or None
        Bounds; ``lo_open`` / ``hi_open`` make them strict.
    choices : tuple of str
        The allowed words of a ``choice`` (filled from a registry for ``method``, ``controller``, ...).
    group : str
        Dashboard group (its card title).
    ui : tuple or None
        ``(start, end, step)`` of the dashboard slider, inside [lo, hi]; None: no slider.
    """

    key: str
    kind: str
    default: Any
    unit: str = ""
    doc: str = ""
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple = ()
    group: str = ""
    ui: tuple | None = None

    def allowed(self) -> str:
        """What the field accepts, in words: "an integer >= 1 and <= 30", "one of a, b"."""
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
        """Parse and check one value (a string from the command line or a URL, or a JSON/Python value)."""
        if self.kind == "choice":
            if not isinstance(value, str) or value not in self.choices:
                raise InputError(self.key, value, self.allowed())
            return value
        if self.kind == "optional_float" and (value is None or (isinstance(value, str) and value.strip().lower()
                                                                in ("auto", "none", ""))):
            return None
        num = self._number(value)
        if self.kind == "int":
            if num != int(num):
                raise InputError(self.key, value, self.allowed())
            num = int(num)
        if self.lo is not None and (num < self.lo or (self.lo_open and num == self.lo)):
            raise InputError(self.key, value, self.allowed())
        if self.hi is not None and (num > self.hi or (self.hi_open and num == self.hi)):
            raise InputError(self.key, value, self.allowed())
        return num

    def _number(self, value: Any) -> float:
        if isinstance(value, bool):
            raise InputError(self.key, value, self.allowed())
        if isinstance(value, str):
            text = value.strip()
            if len(text) > MAX_NUMBER_TEXT:
                raise InputError(self.key, text[:20] + "...", f"{self.allowed()}, written in at most "
                                 f"{MAX_NUMBER_TEXT} characters")
            if not text.isascii():  # float() reads other scripts' digits (٣ is 3); the fields are written in ASCII
                raise InputError(self.key, value, f"{self.allowed()}, written with the digits 0-9")
            try:
                num = float(text)
            except ValueError:
                raise InputError(self.key, value, self.allowed()) from None
        elif isinstance(value, int):
            try:
                num = float(value)
            except OverflowError:
                digits = int(value.bit_length() * 0.30103) + 1
                raise InputError(self.key, f"an integer of about {digits} digits", self.allowed()) from None
        elif isinstance(value, float):
            num = value
        else:
            raise InputError(self.key, value, self.allowed())
        if not math.isfinite(num):
            raise InputError(self.key, value, self.allowed())
        return num

    def renamed(self, key: str, **changes) -> "FieldSpec":
        """The same field under another key (e.g. the plant's twin ``plant_N`` of ``N``)."""
        return replace(self, key=key, **changes)


def number(key, default, unit="", doc="", lo=None, hi=None, lo_open=False, hi_open=False, group="", ui=None):
    """A float field."""
    return FieldSpec(key, "float", default, unit, doc, lo, hi, lo_open, hi_open, (), group, ui)


def integer(key, default, unit="", doc="", lo=None, hi=None, group="", ui=None):
    """An integer field."""
    return FieldSpec(key, "int", default, unit, doc, lo, hi, False, False, (), group, ui)


def optional_number(key, default, unit="", doc="", lo=None, hi=None, lo_open=False, group="", ui=None):
    """A float field that also takes ``auto`` (None)."""
    return FieldSpec(key, "optional_float", default, unit, doc, lo, hi, lo_open, False, (), group, ui)


def choice(key, default, choices, doc="", group=""):
    """A field taking one of a few words."""
    return FieldSpec(key, "choice", default, "", doc, choices=tuple(choices), group=group)
