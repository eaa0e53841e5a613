"""Parts instrumented for the tests: a system that counts its evaluations, a PI whose guard crosses at a set
time, and a switch that sends every continuous segment through the mode-by-mode integration."""

import numpy as np

import fbr_core.solvers.closed_loop as closed_loop
from fbr_core.control.pi import PIController
from fbr_core.errors import ControlLawError, SimulationError
from fbr_core.system import DiscreteSystem


class CountingSystem(DiscreteSystem):
    """The system, counting its evaluations class-wide (call :meth:`reset` before a run).

    ``calls``: ``rhs``; ``node_major_calls``: ``rhs_node_major``; ``banded_jacobians``: ``jacobian_banded``.
    """

    calls = node_major_calls = banded_jacobians = 0

    @classmethod
    def reset(cls) -> None:
        cls.calls = cls.node_major_calls = cls.banded_jacobians = 0

    def rhs(self, t, x, F, xi2_in):
        type(self).calls += 1
        return super().rhs(t, x, F, xi2_in)

    def rhs_node_major(self, y, F, xi2_in):
        type(self).node_major_calls += 1
        return super().rhs_node_major(y, F, xi2_in)

    def jacobian_banded(self, y, F):
        type(self).banded_jacobians += 1
        return super().jacobian_banded(y, F)


class GuardedPI(PIController):
    """The PI law with a guard that crosses zero, downwards, at ``t_fail`` h (3.2 h by default)."""

    t_fail = 3.2

    def guard(self, t, xc, m):
        return self.t_fail - np.asarray(t, float) * np.ones(np.shape(xc)[1:] or ())

    def check(self, t, xc, m):
        if np.any(self.t_fail - np.asarray(t) <= 1e-9):
            raise ControlLawError(f"guard crossed at t = {float(np.max(t)):.9f} h")


def force_mode_by_mode(monkeypatch) -> None:
    """Make every continuous segment fail its plain integration, so that it is integrated mode by mode."""

    def give_up(self, fun, a, b, dense=False, use_events=False):
        raise SimulationError("forced: every segment goes mode by mode")

    monkeypatch.setattr(closed_loop.ClosedLoop, "_integrate", give_up)
