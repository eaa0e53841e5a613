"""What the page says: one message per failure, the message boxes and the status line, all escaped text.

User text (values from the URL or the widgets, echoed in messages) is
shown as text: every message goes through ``html.escape`` into an HTML
pane, never into Markdown.
"""

from __future__ import annotations

import html

from fbr_core.errors import InputError, SimulationError, SteadyStateError, UnstableDiscretisation

from .runtime.budget import OverBudget
from .runtime.fits import LIGHTER_WHEN_LARGER

__all__ = ["alert_html", "describe_failure", "limit_text", "status_html"]


def _short(text: str, most: int = 80) -> str:
    return text if len(text) <= most else text[: most // 2] + "..."


def describe_failure(exc: BaseException) -> str:
    """One message for a failed run: what happened and what to change."""
    if isinstance(exc, OverBudget):
        return f"Too heavy for the dashboard, not simulated: {exc}. Change {_short(str(exc.key))}."
    if isinstance(exc, InputError):
        return f"Bad setting: {exc}. Change {_short(str(exc.key))}."
    if isinstance(exc, UnstableDiscretisation):
        return f"Unstable discretisation, not simulated: {exc}."
    if isinstance(exc, SteadyStateError):
        return f"No steady state to start from: {exc}. Change the model or the discretisation."
    if isinstance(exc, SimulationError):
        return f"The simulation failed: {exc}."
    return f"The computation failed ({type(exc).__name__}): {exc}."


def _either(words: list) -> str:
    """"a", "a or b", "a, b or c"."""
    return " or ".join([", ".join(words[:-1]), words[-1]] if len(words) > 2 else words)


def limit_text(what: str, limit: float, keys) -> str:
    """One line for a computation a child stopped at its ``"cpu"`` (``limit`` s) or ``"memory"`` (``limit`` bytes)
    limit, where the stage cannot tell which value fits: the limit, and the keys that drive its cost."""
    amount = f"{limit:g} s of CPU" if what == "cpu" else f"{limit / 2**30:g} GB of memory"
    lower = _either([k for k in keys if k not in LIGHTER_WHEN_LARGER])
    higher = _either([k for k in keys if k in LIGHTER_WHEN_LARGER])
    change = "; ".join(x for x in (f"lower {lower}" if lower else "", f"raise {higher}" if higher else "") if x)
    return (f"This computation needs more than {amount} (the limit for one run on this server)"
            + (f": {change}." if change else "."))


def status_html(text: str, busy: bool) -> str:
    """The status line: escaped ``text`` after a spinning mark while ``busy``."""
    mark = '<span class="fbr-spin" aria-label="busy"></span>' if busy else ""
    return f'<div class="fbr-status-line">{mark}{html.escape(text)}</div>' if text or busy else ""


def alert_html(text: str, kind: str) -> str:
    """``text`` as the escaped content of a message box of ``kind`` (danger, warning, info); empty text: nothing."""
    if not text:
        return ""
    return f'<div class="fbr-alert fbr-alert-{kind}" role="alert">{html.escape(text)}</div>'
