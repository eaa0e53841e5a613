"""An out-of-tree plug-in of fbr: one module that registers a part of every kind when it is imported.

It is written into a temporary folder with a ``toy_fbr_plugin-0.1.dist-info``
whose ``entry_points.txt`` names it in the ``fbr.parts`` group
(:func:`tests.plugin_toy.write_toy_distribution`); nothing under fbr_core/,
app/ or tests/ imports it by name.

* ``plugin_upwind`` (scheme): first-order upwind differences on
  ``plugin_cells`` uniform cells, written from scratch; on the same grid it
  is the built-in ``upwind1``.
* ``plugin_p`` (controller): F = F0 + plugin_gain (S* - S_out), no states.
* ``plugin_digester`` (model preset): the paper's digester with its maximal
  growth rate as the one setting ``plugin_mumax`` (default: the paper's 0.35 1/h).
* ``plugin_short`` (scenario): a 10-hour Sin step run on ``plugin_upwind``.
* ``plugin_decay`` (study measure): the slowest decay rate of the
  discretisation at its steady state, 1/h (minus the largest real part).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from fbr_core import (
    CONTROLLERS,
    MEASURES,
    MODELS,
    SCENARIOS,
    SCHEMES,
    ControllerBase,
    ControllerSpec,
    Digester,
    FieldSpec,
    Measure,
    ModelSpec,
    SchemeSpec,
)
from fbr_core.experiment.scenarios import Scenario

#: how many times this module was executed in this process (the loader imports it once)
IMPORTS = globals().get("IMPORTS", 0) + 1


class PluginUpwind:
    """First-order upwind on ``cells`` uniform cells of a bed of height H (m)."""

    name = "plugin_upwind"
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
        return f"plugin_upwind cells={self.cells}"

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


class PluginProportional(ControllerBase):
    """F = F0 + gain (S* - S_out), m^3/h; no states."""

    n_states = 0
    state_names = ()

    def __init__(self, F0: float, gain: float):
        self.F0, self.gain = float(F0), float(gain)

    @property
    def label(self) -> str:
        return f"plugin P gain={self.gain:g}"

    def initial_state(self, m0, r0):
        return np.zeros(0)

    def law(self, t, xc, m, r):
        return self.F0 + self.gain * (r - m[-1])

    def derivative(self, t, xc, m, r, F, F_law):
        return np.zeros(0)

    def signals(self, xc, m, r):
        return {"e": r - m[-1]}


SCHEMES.register(SchemeSpec(
    name="plugin_upwind", doc="a plug-in's upwind scheme", family="finite differences",
    fields=(FieldSpec("plugin_cells", "int", 40, "", "cells of the plug-in scheme", 2, 2000,
                      group="Discretisation", ui=(10, 200, 10)),),
    build=lambda v, H: PluginUpwind(v["plugin_cells"], H),
    nodes=lambda v: v["plugin_cells"],
    hint="use more plugin_cells",
))

CONTROLLERS.register(ControllerSpec(
    name="plugin_p", label="plug-in proportional", color="#17becf", doc="a plug-in's proportional controller",
    fields=(FieldSpec("plugin_gain", "float", 0.001, "m^3/h per g COD/l", "gain of the plug-in controller", 0, 1,
                      group="Controller", ui=(0.0, 0.01, 0.0005)),),
    build=lambda ctx: PluginProportional(ctx.F0, ctx.params["plugin_gain"]),
    linearised=lambda ctx, m_op, F_op: (PluginProportional(F_op, ctx.params["plugin_gain"]), np.zeros(0)),
    verdict_label=lambda v: f"plugin P (gain = {v['plugin_gain']:g})",
    slower=lambda v, Ts: "a smaller plugin_gain",
))

MODELS.register(ModelSpec(
    name="plugin_digester", doc="the paper's digester, its maximal growth rate a plug-in's setting",
    fields=(FieldSpec("plugin_mumax", "float", 0.35, "1/h", "maximal specific growth rate of the plug-in model",
                      0.06, 10, group="Model", ui=(0.1, 1.0, 0.01)),),
    build=lambda v, A, H: Digester(A=A, H=H, k1=0.4, kd=0.05, mumax=v["plugin_mumax"], Kc=0.4),
))

SCENARIOS["plugin_short"] = Scenario(
    "plugin_short", "none", "A plug-in's scenario: Sin step 5 -> 6 g COD/l at t = 2 h, 10 h, on plugin_upwind.",
    dict(method="plugin_upwind", plugin_cells=40, controller="open", init="discrete", Sin0=5.0, Sin1=6.0,
         Sin_t0=2.0, Sin_t1=2.0, t_end=10.0, dt_out=0.5),
)

MEASURES.register(Measure(
    "plugin_decay", "slowest decay rate of the discretisation at its steady state, 1/h (a plug-in's measure)",
    lambda p: -float(p.spectrum().max_real),
))
