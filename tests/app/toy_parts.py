"""A spatial scheme and a controller written outside fbr_core, as a contributor would add them.

Each is one class following its contract and one registration; nothing
under fbr_core/ or app/ knows their names.

* ``toy_upwind``: first-order upwind differences on ``toy_cells`` cells,
  written from scratch (its own D, d0, interpolation and quadrature).
* ``toy_p``: a proportional controller F = F0 + toy_gain (S* - S_out)
  with no state of its own.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from fbr_core import CONTROLLERS, SCHEMES, ControllerBase, ControllerSpec, FieldSpec, SchemeSpec


class ToyUpwind:
    """First-order upwind on ``cells`` uniform cells of a bed of height H (m)."""

    name = "toy_upwind"
    sparse = True

    def __init__(self, cells: int, H: float):
        self.cells, self.H = int(cells), float(H)
        self.nodes = np.linspace(0.0, H, self.cells + 1)
        self.z = self.nodes[1:]
        h = H / self.cells
        self.D = sp.diags([np.full(self.cells, 1.0 / h), np.full(self.cells - 1, -1.0 / h)], [0, -1], format="csr")
        self.d0 = np.zeros(self.cells)
        self.d0[0] = -1.0 / h
        self.quadrature_weights = np.full(self.cells + 1, h)
        self.quadrature_weights[[0, -1]] = h / 2

    @property
    def label(self) -> str:
        return f"toy_upwind cells={self.cells}"

    def interpolation_matrix(self, z_eval):
        z = np.clip(np.atleast_1d(np.asarray(z_eval, float)), 0.0, self.H)
        h = self.H / self.cells
        k = np.minimum((z / h).astype(int), self.cells - 1)
        w = z / h - k
        rows = np.repeat(np.arange(z.size), 2)
        cols = np.column_stack([k, k + 1]).ravel()
        vals = np.column_stack([1.0 - w, w]).ravel()
        return sp.csr_matrix((vals, (rows, cols)), shape=(z.size, self.cells + 1))

    def extrapolate_inlet(self, values):
        values = np.asarray(values, float)
        return 2.0 * values[..., 0] - values[..., 1]


class ToyProportional(ControllerBase):
    """F = F0 + gain (S* - S_out), m^3/h; no states."""

    n_states = 0
    state_names = ()

    def __init__(self, F0: float, gain: float):
        self.F0, self.gain = float(F0), float(gain)

    @property
    def label(self) -> str:
        return f"toy P gain={self.gain:g}"

    def initial_state(self, m0, r0):
        return np.zeros(0)

    def law(self, t, xc, m, r):
        return self.F0 + self.gain * (r - m[-1])

    def derivative(self, t, xc, m, r, F, F_law):
        return np.zeros(0)

    def signals(self, xc, m, r):
        return {"e": r - m[-1]}


TOY_SCHEME = SchemeSpec(
    name="toy_upwind", doc="a contributor's upwind scheme", family="finite differences",
    fields=(FieldSpec("toy_cells", "int", 40, "", "cells of the toy scheme", 2, 2000, group="Discretisation",
                      ui=(10, 200, 10)),),
    build=lambda v, H: ToyUpwind(v["toy_cells"], H),
    nodes=lambda v: v["toy_cells"],
    hint="use more toy_cells",
)


def _toy_controller(ctx):
    return ToyProportional(ctx.F0, ctx.params["toy_gain"])


TOY_CONTROLLER = ControllerSpec(
    name="toy_p", label="toy proportional", color="#2ca02c", doc="a contributor's proportional controller",
    fields=(FieldSpec("toy_gain", "float", 0.001, "m^3/h per g COD/l", "gain of the toy controller", 0, 1,
                      group="Controller", ui=(0.0, 0.01, 0.0005)),),
    build=_toy_controller,
    linearised=lambda ctx, m_op, F_op: (ToyProportional(F_op, ctx.params["toy_gain"]), np.zeros(0)),
    verdict_label=lambda v: f"toy P (gain = {v['toy_gain']:g})",
    slower=lambda v, Ts: "a smaller toy_gain",
)


def register() -> None:
    SCHEMES.register(TOY_SCHEME)
    CONTROLLERS.register(TOY_CONTROLLER)


def unregister() -> None:
    SCHEMES.unregister(TOY_SCHEME.name)
    CONTROLLERS.unregister(TOY_CONTROLLER.name)

