"""Every error fbr raises on purpose, in one module.

* :class:`InputError` — a bad input (a setting, a CLI flag, a file): exit 2
  in the CLI, a red message naming the key in the dashboard.
* :class:`SimulationError` and its kinds — a computation that could not be
  done or would give garbage (an unstable discretisation, an undefined
  control law, an integrator that gave up): exit 3 with a reason.
* :class:`SteadyStateError` — no steady state to start from.
* :class:`Cancelled` — the caller withdrew the work (:mod:`fbr_core.cancel`).
"""

from __future__ import annotations

from typing import Any

__all__ = ["InputError", "SimulationError", "UnstableDiscretisation", "ControlLawError", "SteadyStateError",
           "Cancelled"]


#: longest key or value text an error message repeats; longer ones are cut with their length
MAX_ECHO = 80


def _echo(text: str) -> str:
    return text if len(text) <= MAX_ECHO else f"{text[:MAX_ECHO // 2]}...({len(text)} characters)"


class InputError(ValueError):
    """A bad input: ``key``, ``value`` and the allowed range in one message (long keys and values cut)."""

    def __init__(self, key: str, value: Any, allowed: str):
        self.key, self.value, self.allowed = key, value, allowed
        try:
            shown = repr(value)
        except ValueError:  # an integer too long for repr
            shown = "a huge number"
        super().__init__(f"{_echo(str(key))}={_echo(shown)} is not allowed: {allowed}")


class SimulationError(RuntimeError):
    """The integration failed or produced a non-finite state; the message says what to change."""


class UnstableDiscretisation(SimulationError):
    """The discretised system is unstable at its steady state: a simulation would diverge."""


class ControlLawError(SimulationError):
    """The linearizing law is undefined: the outlet gradient G vanished or changed sign."""


class SteadyStateError(RuntimeError):
    """No steady state could be found; the message says where and why."""


class Cancelled(RuntimeError):
    """The computation was withdrawn by its caller (a newer setting, a closed session, a server stopping)."""
