"""A plant log: a CSV table of measurements read through a column map.

The file has one header row and any columns; a :class:`ColumnMap` says which
header holds the time, the flow rate F (m^3/h), the inlet substrate Sin
(g COD/l) and the measured substrate concentrations (g COD/l) at the outlet
(``S_out``) or at a probe depth z in m (``S@z``).  :func:`read_log` checks
every cell and refuses a bad one with an :class:`~fbr_core.errors.InputError`
naming the file's line and the column; :func:`log_inputs` turns the F and
Sin columns into the inputs of a simulation.
"""

from __future__ import annotations

import csv
import io
import math
import os
import re
from dataclasses import dataclass
from typing import Callable

import numpy as np

from fbr_core.errors import InputError
from fbr_core.inputs import Constant, Inputs, PiecewiseLinear

__all__ = ["TIME_UNITS", "MAX_LOG_BYTES", "MAX_LOG_ROWS", "INTERPOLATIONS", "ColumnMap", "parse_columns",
           "guess_columns", "PlantLog", "read_log", "read_log_bytes", "read_log_file", "log_headers", "log_inputs"]

#: hours per unit of the log's time column
TIME_UNITS = {"h": 1.0, "min": 1 / 60, "d": 24.0}
#: largest log file read, bytes
MAX_LOG_BYTES = 20_000_000
#: most data rows read from a log
MAX_LOG_ROWS = 200_000
#: how the inputs are taken between two rows: a straight line, or the earlier row's value held
INTERPOLATIONS = ("linear", "hold")

_INPUT_NAMES = ("F", "Sin")
_DELIMITERS = (",", ";", "\t")
_DELIMITER_NAMES = {",": "','", ";": "';'", "\t": "tab"}
_ALLOWED_NAMES = "names t, F, Sin, S_out or S@z (z a depth >= 0 in m, e.g. S@0.5)"
_BOM = "\ufeff"
_MAX_LISTED = 20


# ---------------------------------------------------------------- column map


def _probe_depth(name: str) -> float | None:
    """The depth z (m) of a name ``S@z``, or None if the name is not a valid probe name."""
    if name[:2].lower() != "s@":
        return None
    try:
        z = float(name[2:])
    except ValueError:
        return None
    return z if math.isfinite(z) and z >= 0 else None


def _canonical_name(name: str) -> str | None:
    """``name`` spelled as the column map stores it (t, F, Sin, S_out, S@z), or None if it is unknown."""
    fixed = {"t": "t", "f": "F", "sin": "Sin", "s_out": "S_out"}.get(name.lower())
    if fixed is not None:
        return fixed
    return "S@" + name[2:] if _probe_depth(name) is not None else None


def _name_key(name: str):
    """What makes two names the same: ``S@0.5`` and ``S@.50`` are one probe."""
    z = _probe_depth(name)
    return name if z is None else ("S@", z)


def _pairs_problem(pairs: list[tuple[str, str]]) -> str | None:
    """What is wrong with ``(name, header)`` pairs of canonical names, or None."""
    names, headers = {}, {}
    for name, header in pairs:
        if not header:
            return f"a header after '{name}=' (it is empty)"
        if _name_key(name) in names:
            return f"each name once ('{names[_name_key(name)]}' and '{name}' name the same column)"
        if header in headers:
            return f"each header once ('{header}' is given to both {headers[header]} and {name})"
        names[_name_key(name)], headers[header] = name, name
    if "t" not in names:
        return "a time column t=<header> (none given)"
    return None


@dataclass(frozen=True)
class ColumnMap:
    """Which header of a log holds which quantity.

    Parameters
    ----------
    t : str
        Header of the time column (the unit is given to :func:`read_log`).
    F : str or None
        Header of the flow rate column, m^3/h, or None if the log has none.
    Sin : str or None
        Header of the inlet substrate column, g COD/l, or None.
    measured : tuple of (str, str)
        ``(name, header)`` of each measured substrate column, g COD/l; the
        name is ``S_out`` (the outlet) or ``S@z`` (a probe at depth z, m).
    """

    t: str
    F: str | None = None
    Sin: str | None = None
    measured: tuple = ()

    def __post_init__(self):
        object.__setattr__(self, "measured", tuple((str(n), str(h)) for n, h in self.measured))
        for name, _ in self.measured:
            if _canonical_name(name) != name or name in ("t", *_INPUT_NAMES):
                raise InputError("columns", name, "a measured column named S_out or S@z (z >= 0 in m)")
        problem = _pairs_problem(self.pairs())
        if problem:
            raise InputError("columns", self.pairs(), problem)

    def pairs(self) -> list[tuple[str, str]]:
        """Every mapped ``(name, header)``: t, F, Sin (when mapped), then the measured columns."""
        inputs = [(n, h) for n, h in (("F", self.F), ("Sin", self.Sin)) if h is not None]
        return [("t", self.t), *inputs, *self.measured]

    def to_text(self) -> str:
        """The map as ``--columns`` text, ``t=...,F=...,...``, which :func:`parse_columns` reads back."""
        for _, header in self.pairs():
            if "," in header or header != header.strip():
                raise InputError("columns", header, "a header without ',' or surrounding spaces to write as text")
        return ",".join(f"{name}={header}" for name, header in self.pairs())


def _split_item(item: str, text: str) -> tuple[str, str]:
    """One ``name=header`` item of ``--columns`` text as a canonical name and a header."""
    name, eq, header = item.partition("=")
    if not item.strip():
        raise InputError("--columns", text, "name=header items separated by ',' (one is empty)")
    if not eq:
        raise InputError("--columns", text, f"name=header items (missing '=' in '{item.strip()}')")
    canonical = _canonical_name(name.strip())
    if canonical is None:
        raise InputError("--columns", text, f"{_ALLOWED_NAMES} (got '{name.strip()}')")
    return canonical, header.strip()


def parse_columns(text: str) -> ColumnMap:
    """Read ``--columns`` text such as ``t=time_h,F=flow,Sin=inlet,S_out=outlet,S@0.5=probe``.

    Parameters
    ----------
    text : str
        Comma-separated ``name=header`` items; t is required, F, Sin, S_out
        and any number of probes S@z (z in m) are optional.

    Returns
    -------
    ColumnMap

    Raises
    ------
    InputError
        Keyed ``--columns``, naming the offending item.
    """
    pairs = [_split_item(item, text) for item in str(text).split(",")] if str(text).strip() else []
    problem = _pairs_problem(pairs)
    if problem:
        raise InputError("--columns", text, problem)
    mapped = dict(pairs)
    measured = tuple((n, h) for n, h in pairs if n not in ("t", *_INPUT_NAMES))
    return ColumnMap(t=mapped["t"], F=mapped.get("F"), Sin=mapped.get("Sin"), measured=measured)


_GUESSES = {"t": "t", "time": "t", "f": "F", "flow": "F", "sin": "Sin", "s_in": "Sin", "inlet": "Sin",
            "s_out": "S_out", "outlet": "S_out"}


def _guess_name(header: str) -> str | None:
    """The column name a header stands for, ignoring case and a unit suffix (``time_h``, ``F [m3/h]``)."""
    key = header.strip().lower()
    cuts = [key] + [key[:i].strip() for i in range(len(key) - 1, 0, -1) if key[i] in "_ [("]
    for candidate in cuts:
        if candidate in _GUESSES:
            return _GUESSES[candidate]
        if _probe_depth(candidate) is not None:
            return "S@" + candidate[2:]
    return None


def guess_columns(headers: list[str]) -> ColumnMap:
    """A column map guessed from a log's headers, the first header of each name winning.

    t or time is the time, F or flow the flow rate, Sin or inlet the inlet,
    S_out or outlet the outlet and S@z a probe at z m; case and a unit
    suffix after '_', ' ', '[' or '(' are ignored.

    Raises
    ------
    InputError
        Keyed ``columns`` when no header looks like a time column.
    """
    found, keys = {}, set()
    for header in headers:
        name = _guess_name(header)
        if name is not None and _name_key(name) not in keys:
            keys.add(_name_key(name))
            found[name] = header.strip()
    if "t" not in found:
        raise InputError("columns", list(headers),
                         "a time column headed t or time (a unit suffix such as time_h is ok)")
    measured = tuple((n, h) for n, h in found.items() if n not in ("t", *_INPUT_NAMES))
    return ColumnMap(t=found["t"], F=found.get("F"), Sin=found.get("Sin"), measured=measured)


# ---------------------------------------------------------------- the log


@dataclass(frozen=True, eq=False)
class PlantLog:
    """A plant log read by :func:`read_log`.

    Parameters
    ----------
    t : ndarray
        (n,) times of the rows, h, relative to the first row (t[0] == 0), strictly increasing.
    t0 : float
        The first row's time, h, as the file gives it (absolute).
    F : ndarray or None
        (n,) flow rate of every row, m^3/h, empty cells bridged linearly; None if not mapped.
    Sin : ndarray or None
        (n,) inlet substrate of every row, g COD/l, empty cells bridged; None if not mapped.
    measured : dict
        name -> ``(times (h, relative), values (g COD/l))`` without the empty cells.
    columns : ColumnMap
        The map the log was read with.
    source : str
        The file name, for messages.
    """

    t: np.ndarray
    t0: float
    F: np.ndarray | None
    Sin: np.ndarray | None
    measured: dict
    columns: ColumnMap
    source: str

    @property
    def span(self) -> float:
        """Time from the first to the last row, h."""
        return float(self.t[-1])

    def probe_depths(self) -> dict:
        """name -> depth z (m) of every measured ``S@z`` column."""
        return {name: _probe_depth(name) for name in self.measured if _probe_depth(name) is not None}

    def n_obs(self) -> int:
        """Number of measured values, all columns together."""
        return sum(len(values) for _, values in self.measured.values())


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a, float)
    a.flags.writeable = False
    return a


def _hours_per_unit(time_unit: str) -> float:
    if time_unit not in TIME_UNITS:
        raise InputError("--time-unit", time_unit, "one of " + ", ".join(TIME_UNITS))
    return TIME_UNITS[time_unit]


def _check_size(n_bytes: int, source: str) -> None:
    if n_bytes > MAX_LOG_BYTES:
        raise InputError("--data", source,
                         f"a file of at most {MAX_LOG_BYTES / 1e6:g} MB (this one has {n_bytes / 1e6:.3g} MB)")


def _listing(headers) -> str:
    shown = ", ".join(repr(h) for h in headers[:_MAX_LISTED])
    return shown if len(headers) <= _MAX_LISTED else f"{shown}, ... ({len(headers)} in all)"


def _first_line(text: str) -> str:
    return next((line for line in text.splitlines() if line.strip()), "")


def _delimiter(header_line: str) -> str | None:
    """The most frequent of ',', ';' and tab in the header line outside quotes; None if it has none."""
    bare = re.sub(r'"[^"]*"', "", header_line)
    counts = {d: bare.count(d) for d in _DELIMITERS}
    best = max(_DELIMITERS, key=counts.get)
    return best if counts[best] else None


def _records(text: str, delimiter: str, source: str):
    """``(line number, fields)`` of every non-blank record; line numbers are the file's (the last line of a record)."""
    reader = csv.reader(io.StringIO(text, newline=""), delimiter=delimiter, strict=True)
    while True:
        try:
            fields = next(reader)
        except StopIteration:
            return
        except csv.Error as e:
            raise InputError("--data", f"{source} row {reader.line_num}", f"well-formed CSV ({e})") from None
        if any(f.strip() for f in fields):
            yield reader.line_num, fields


def _header(records, source: str) -> tuple[int, list[str]]:
    first = next(records, None)
    if first is None:
        raise InputError("--data", source, "a header row and at least 2 rows of data (the file is empty)")
    line, fields = first
    return line, [f.strip() for f in fields]


def log_headers(text: str) -> list[str]:
    """The headers of a log's header row (its first non-blank line), spaces around them removed."""
    text = text.removeprefix(_BOM)
    return _header(_records(text, _delimiter(_first_line(text)) or ",", "log"), "log")[1]


def _column_index(headers: list[str], header: str, source: str, line: int) -> int:
    where = [i for i, h in enumerate(headers) if h == header]
    if not where:
        raise InputError("--data", f"{source} row {line}",
                         f"a column '{header}' in the header (the headers are {_listing(headers)})")
    if len(where) > 1:
        raise InputError("--data", f"{source} row {line}",
                         f"column '{header}' once in the header (it is there {len(where)} times)")
    return where[0]


def _number(cell: str, header: str, where: str, decimal_comma: bool) -> float | None:
    """The value of a cell, None if it is empty; a cell that is not a finite number is refused."""
    text = cell.strip()
    if not text:
        return None
    try:
        value = float(text.replace(",", ".") if decimal_comma else text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise InputError("--data", where, f"a finite number in column '{header}' (got {text!r})")
    return value


def _check_sign(name: str, value: float | None, header: str, where: str) -> None:
    if value is None or name == "t":
        return
    if name == "F" and value <= 0:
        raise InputError("--data", where, f"a flow rate > 0 in column '{header}' (got {value:g})")
    if value < 0:
        raise InputError("--data", where, f"a concentration >= 0 in column '{header}' (got {value:g})")


def _check_width(fields: list[str], n_headers: int, delimiter: str, where: str) -> None:
    if len(fields) == n_headers:
        return
    extra = delimiter == "," and len(fields) > n_headers
    hint = "; a decimal comma? write 1.5, or separate the columns with ';'" if extra else ""
    raise InputError("--data", where,
                     f"{n_headers} fields like the header, separated by {_DELIMITER_NAMES[delimiter]} "
                     f"(this row has {len(fields)}{hint})")


def _check_time(value: float | None, previous: float | None, header: str, where: str) -> None:
    if value is None:
        raise InputError("--data", where, f"a time in column '{header}' (the cell is empty)")
    if previous is not None and value <= previous:
        raise InputError("--data", where,
                         f"a time in column '{header}' after the previous row's {previous:g} (got {value:g})")


def _table(text: str, columns: ColumnMap, source: str):
    """The mapped cells of every data row: ``(line numbers, {name: [value or None per row]})``."""
    delimiter = _delimiter(_first_line(text))
    records = _records(text, delimiter or ",", source)
    header_line, headers = _header(records, source)
    pairs = columns.pairs()
    if delimiter is None and len(headers) == 1 and len(pairs) > 1:
        raise InputError("--data", f"{source} row {header_line}",
                         f"a header of {len(pairs)} columns separated by ',', ';' or tab (found none)")
    index = {name: _column_index(headers, header, source, header_line) for name, header in pairs}
    header_of = dict(pairs)
    lines, cells = [], {name: [] for name, _ in pairs}
    decimal_comma = delimiter in (";", "\t")
    for line, fields in records:
        where = f"{source} row {line}"
        if len(lines) == MAX_LOG_ROWS:
            raise InputError("--data", where, f"at most {MAX_LOG_ROWS} rows of data")
        _check_width(fields, len(headers), delimiter or ",", where)
        for name, i in index.items():
            value = _number(fields[i], header_of[name], where, decimal_comma)
            _check_sign(name, value, header_of[name], where)
            if name == "t":
                _check_time(value, cells["t"][-1] if lines else None, header_of[name], where)
            cells[name].append(value)
        lines.append(line)
    if len(lines) < 2:
        raise InputError("--data", source, f"at least 2 rows of data below the header (got {len(lines)})")
    return lines, cells


def _bridged(values: list, t: np.ndarray, header: str, lines: list[int], source: str) -> np.ndarray:
    """An input column with its interior empty cells filled by linear interpolation in time."""
    given = np.array([v is not None for v in values])
    if not given.any():
        raise InputError("--data", f"{source} row {lines[0]}", f"a value in column '{header}' (it has none)")
    for k in (0, len(values) - 1):
        if not given[k]:
            raise InputError("--data", f"{source} row {lines[k]}",
                             f"a value in column '{header}' (an empty cell in the first or last row "
                             "cannot be bridged)")
    known = np.array([v for v in values if v is not None], float)
    return np.interp(t, t[given], known)


def _relative_hours(times: list[float], hours_per_unit: float, header: str, lines: list[int], source: str):
    t_abs = np.asarray(times, float)
    t = (t_abs - t_abs[0]) * hours_per_unit
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:  # distinct in the file, equal once converted and made relative
        k = int(bad[0]) + 1
        raise InputError("--data", f"{source} row {lines[k]}",
                         f"times in column '{header}' that stay distinct in h "
                         f"(got {times[k]!r} after {times[k - 1]!r})")
    return t, float(t_abs[0] * hours_per_unit)


def read_log(text: str, columns: ColumnMap, time_unit: str = "h", source: str = "log") -> PlantLog:
    """Read a plant log from CSV text.

    Parameters
    ----------
    text : str
        The file's text: a header row, then one row per time; ',', ';' or
        tab separated (with ';' or tab a decimal comma is read as a point).
    columns : ColumnMap
        Which header holds which quantity.
    time_unit : str
        Unit of the time column, a key of :data:`TIME_UNITS` (h, min or d).
    source : str
        The file name the messages use.

    Returns
    -------
    PlantLog
        Times in h relative to the first row, F in m^3/h, concentrations in g COD/l.

    Raises
    ------
    InputError
        Keyed ``--data`` naming the row (the file's line number) and the
        column of the first bad cell; keyed ``--time-unit`` for an unknown unit.
    """
    hours_per_unit = _hours_per_unit(time_unit)
    _check_size(len(text.encode("utf-8", "surrogatepass")), source)
    lines, cells = _table(text.removeprefix(_BOM), columns, source)
    t, t0 = _relative_hours(cells["t"], hours_per_unit, columns.t, lines, source)
    inputs = {name: None if getattr(columns, name) is None
              else _frozen(_bridged(cells[name], t, getattr(columns, name), lines, source))
              for name in _INPUT_NAMES}
    measured = {}
    for name, _ in columns.measured:
        given = [k for k, v in enumerate(cells[name]) if v is not None]
        measured[name] = (_frozen(t[given]), _frozen([cells[name][k] for k in given]))
    return PlantLog(t=_frozen(t), t0=t0, F=inputs["F"], Sin=inputs["Sin"], measured=measured, columns=columns,
                    source=source)


def read_log_bytes(raw: bytes, columns: ColumnMap, time_unit: str = "h", source: str = "log") -> PlantLog:
    """:func:`read_log` of a file's bytes, UTF-8 with or without a byte order mark."""
    _check_size(len(raw), source)
    try:
        text = raw.decode("utf-8")  # a byte order mark stays a character, which read_log strips
    except UnicodeDecodeError as e:
        line = raw[:e.start].count(b"\n") + 1
        raise InputError("--data", f"{source} byte {e.start}",
                         f"UTF-8 text (byte {raw[e.start]:#04x} on line {line} is not UTF-8)") from None
    return read_log(text, columns, time_unit, source)


def read_log_file(path: str, columns: ColumnMap, time_unit: str = "h") -> PlantLog:
    """:func:`read_log` of a file; an unreadable or too big file is refused keyed ``--data``."""
    _hours_per_unit(time_unit)
    try:
        with open(path, "rb") as f:
            raw = f.read(MAX_LOG_BYTES + 1)
    except OSError as e:
        raise InputError("--data", path, f"a readable file ({e.strerror or e})") from None
    return read_log_bytes(raw, columns, time_unit, os.path.basename(path) or str(path))


# ---------------------------------------------------------------- inputs


def _input(t: np.ndarray, values: np.ndarray | None, default: float, interp: str):
    if values is None:
        return Constant(float(default))
    if interp == "linear":
        return PiecewiseLinear(tuple(t), tuple(values))
    # row k's value on [t_k, t_k+1): a jump (two equal times) at every row after the first
    return PiecewiseLinear(tuple(np.repeat(t, 2)[1:]), tuple(np.repeat(values, 2)[:-1]))


def log_inputs(log: PlantLog, inlet_of: Callable, F_default: float, Sin_default: float,
               interp: str = "linear") -> Inputs:
    """The simulation inputs of a log: F and Sin from its columns, defaults where it has none.

    Parameters
    ----------
    log : PlantLog
    inlet_of : callable
        Turns the Sin input into the inlet inputs of every flowing component
        (a model preset's ``inlet``).
    F_default : float
        Flow rate when the log has no F column, m^3/h.
    Sin_default : float
        Inlet substrate when the log has no Sin column, g COD/l.
    interp : str
        ``linear`` between rows, or ``hold`` (each row's value until the next row).

    Returns
    -------
    Inputs
        On the log's relative time axis (h); after the last row its values hold.
    """
    if interp not in INTERPOLATIONS:
        raise InputError("--interp", interp, "linear or hold")
    F = _input(log.t, log.F, F_default, interp)
    sin = _input(log.t, log.Sin, Sin_default, interp)
    return Inputs(F=F, inlet=tuple(inlet_of(sin)))
