"""The address bar: settings to a query string and back (a link reproduces the view)."""

from __future__ import annotations

import urllib.parse

from fbr_core.experiment.scenarios import SCENARIOS
from fbr_core.experiment.settings import Settings

from .fields import SPECS, available

__all__ = ["query_to_values", "settings_to_query"]


def settings_to_query(s: Settings, scenario: str, extra: dict | None = None) -> str:
    """``?scenario=NAME&key=value...`` with only the keys that differ from the scenario's settings."""
    base = SCENARIOS[scenario].settings() if scenario in SCENARIOS else Settings()
    pairs = [("scenario", scenario)]
    for key in SPECS:
        v, b = getattr(s, key), getattr(base, key)
        if v != b:
            pairs.append((key, "auto" if v is None else repr(v) if isinstance(v, float) else str(v)))
    for key, v in (extra or {}).items():
        pairs.append((key, str(v)))
    return "?" + urllib.parse.urlencode(pairs)


def query_to_values(query: dict) -> tuple[str | None, dict, dict]:
    """Split URL query arguments into (scenario, settings overrides, other arguments).

    ``query`` maps a name to a string, bytes, or a list of them (the last one wins).
    """
    def last(v):
        if isinstance(v, (list, tuple)):
            v = v[-1] if v else ""
        return v.decode() if isinstance(v, bytes) else str(v)

    flat = {k: last(v) for k, v in query.items()}
    scenario = flat.pop("scenario", None)
    overrides = {k: v for k, v in flat.items() if available(k)}
    others = {k: v for k, v in flat.items() if not available(k)}
    return scenario, overrides, others
