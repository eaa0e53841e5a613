"""The value of a settings key at which a computation fits: what a refusal offers instead of the value it refuses."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace

from fbr_core.experiment.settings import FIELDS, Settings

__all__ = ["LIGHTER_WHEN_LARGER", "fitting_value", "fitting_words"]

#: keys whose larger values make a computation lighter (fewer samples, a longer reference time step); the
#: others (grids, horizons, durations) are lighter when smaller
LIGHTER_WHEN_LARGER = ("Ts", "A")

#: bisection steps of a real-valued key (a factor of 1e6 to 4 significant digits)
STEPS = 48


def _range(s: Settings, key: str) -> tuple[float, float]:
    spec = FIELDS.spec(key)
    lo = 0.0 if spec.lo is None else float(spec.lo)
    hi = math.inf if spec.hi is None else float(spec.hi)
    if key == "Ts":
        hi = min(hi, float(s.t_end))
    return lo, hi


def _round(x: float, up: bool) -> float:
    """``x`` > 0 to four significant digits, rounded towards the lighter side (``up``: larger)."""
    scale = 10.0 ** (math.floor(math.log10(x)) - 3)
    return (math.ceil(x / scale - 1e-9) if up else math.floor(x / scale + 1e-9)) * scale


def _passes(s: Settings, key: str, value, ok: Callable[[Settings], bool]) -> bool:
    try:
        return bool(ok(replace(s, **{key: value})))
    except (ValueError, ArithmeticError, KeyError):
        return False


def fitting_value(s: Settings, key: str, ok: Callable[[Settings], bool]):
    """The value of ``key`` nearest to the one of ``s``, on its lighter side, at which ``ok(settings)`` holds.

    Parameters
    ----------
    s : Settings
        The settings refused.
    key : str
        An integer or real settings key (``N``, ``mpc_N``, ``horizon`` in h, ``Ts`` in h, ``t_end`` in h ...).
    ok : callable
        ``ok(settings)``: True when a computation of them fits (false on the heavy side of some value).

    Returns
    -------
    int, float or None
        The largest value not above the current one (the smallest not below it for :data:`LIGHTER_WHEN_LARGER`),
        within the key's range, four significant digits for a real key; None when none fits.
    """
    spec = FIELDS.spec(key) if FIELDS.has(key) else None
    current = getattr(s, key, None)
    if spec is None or spec.kind not in ("int", "float") or not isinstance(current, (int, float)) or current <= 0:
        return None
    lo, hi = _range(s, key)
    up = key in LIGHTER_WHEN_LARGER
    if spec.kind == "int":
        a, b = max(1, math.ceil(lo)), int(current)
        if not _passes(s, key, a, ok):
            return None
        while a < b:  # the largest passing integer in [a, b]
            mid = (a + b + 1) // 2
            a, b = (mid, b) if _passes(s, key, mid, ok) else (a, mid - 1)
        return a
    far = min(hi, current * 1e6) if up else max(lo, current / 1e6)
    if far <= 0 or not _passes(s, key, far, ok):
        return None
    good, bad = math.log(far), math.log(current)
    for _ in range(STEPS):
        mid = 0.5 * (good + bad)
        good, bad = (mid, bad) if _passes(s, key, math.exp(mid), ok) else (good, mid)
    value = _round(math.exp(good), up)
    return value if lo <= value <= hi and _passes(s, key, value, ok) else math.exp(good)


def fitting_words(key: str, value) -> str:
    """``"mpc_N <= 95"``, ``"Ts >= 0.02 h"``: the value of :func:`fitting_value` as a condition on the key."""
    unit = FIELDS.spec(key).unit if FIELDS.has(key) else ""
    sign = ">=" if key in LIGHTER_WHEN_LARGER else "<="
    shown = f"{value:d}" if isinstance(value, int) else f"{value:.4g}"
    return f"{key} {sign} {shown}" + (f" {unit}" if unit else "")
