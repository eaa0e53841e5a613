"""The one result type every plot and every export reads."""

from __future__ import annotations

import csv
import io
import json
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import Callable

import numpy as np

__all__ = ["SimulationResult", "compacted"]


@dataclass
class SimulationResult:
    """A simulated run.

    Attributes
    ----------
    t : ndarray (nt,)
        Output times, h.
    xi1 : ndarray (nt, n1, M)
        Fixed components at the state nodes, g/l.
    xi2 : ndarray (nt, n2, M)
        Flowing components at the state nodes, g/l.
    inlet : ndarray (nt, n2)
        Inlet concentrations, g/l.
    F : ndarray (nt,)
        Flow rate, m^3/h.
    nodes : ndarray (M+1,)
        All node positions including the inlet, m.
    z_fine : ndarray (nz,)
        Fine grid for the continuous profiles, m.
    fixed_profile, flowing_profile : ndarray (nt, n1, nz), (nt, n2, nz)
        Profiles on ``z_fine`` through the scheme's interpolant, g/l:
        computed from ``profiles`` on first access, then kept.
    profiles : callable
        ``profiles() -> (fixed_profile, flowing_profile)``.  The profiles are
        the largest arrays of a run (nt x nz values per component) and most
        uses of a run (outlet, CSV, performance indices) never read them.
    fixed_names, flowing_names : tuple of str
    label : str
        The discretisation, e.g. "collocation p=4, alpha=0, beta=4".
    signals : dict of str -> ndarray (nt,)
        Further time series: the setpoint ``S_star`` and, for controlled
        runs, controller signals.
    info : dict
        Solver statistics: ``wall_time`` (s), ``nfev``, ``njev``, ``method``...
    """

    t: np.ndarray
    xi1: np.ndarray
    xi2: np.ndarray
    inlet: np.ndarray
    F: np.ndarray
    nodes: np.ndarray
    z_fine: np.ndarray
    profiles: Callable = field(repr=False)
    fixed_names: tuple
    flowing_names: tuple
    label: str
    signals: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)

    @cached_property
    def _profile_pair(self) -> tuple:
        return self.profiles()

    @property
    def fixed_profile(self) -> np.ndarray:
        """Fixed components on ``z_fine``, (nt, n1, nz), g/l."""
        return self._profile_pair[0]

    @property
    def flowing_profile(self) -> np.ndarray:
        """Flowing components on ``z_fine``, (nt, n2, nz), g/l."""
        return self._profile_pair[1]

    @property
    def z(self) -> np.ndarray:
        """State node positions (inlet excluded), m."""
        return self.nodes[1:]

    @property
    def outlet(self) -> np.ndarray:
        """Flowing components at the outlet, (nt, n2), g/l."""
        return self.xi2[:, :, -1]

    @property
    def S_out(self) -> np.ndarray:
        """First flowing component at the outlet, (nt,), g/l."""
        return self.xi2[:, 0, -1]

    @property
    def Sin(self) -> np.ndarray:
        """First inlet concentration, (nt,), g/l."""
        return self.inlet[:, 0]

    def columns(self) -> dict:
        """The time series as named columns (the CSV/JSON export).

        ``t``, ``S_out``, ``F``, ``Sin``, ``S_star``, the other flowing
        components' outlet and inlet values (``<name>_out``, ``<name>_in``),
        then the signals.
        """
        cols = {"t": self.t, "S_out": self.S_out, "F": self.F, "Sin": self.Sin}
        cols["S_star"] = self.signals.get("S_star", np.full_like(self.t, np.nan))
        for k, name in enumerate(self.flowing_names[1:], start=1):
            cols[f"{name}_out"] = self.outlet[:, k]
            cols[f"{name}_in"] = self.inlet[:, k]
        for key, val in self.signals.items():
            if key not in cols:
                cols[key] = val
        return cols

    def to_csv(self) -> str:
        """CSV text with a header row; numbers with 10 significant digits."""
        cols = self.columns()
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(cols.keys())
        data = np.column_stack([np.asarray(v, float) for v in cols.values()])
        for row in data:
            w.writerow([f"{x:.10g}" for x in row])
        return buf.getvalue()

    def to_json(self) -> str:
        """JSON with the columns, the nodes, the node values and the run's label."""
        payload = {
            "label": self.label,
            "columns": {k: np.asarray(v, float).tolist() for k, v in self.columns().items()},
            "nodes": self.nodes.tolist(),
            "fixed": {n: self.xi1[:, i, :].tolist() for i, n in enumerate(self.fixed_names)},
            "flowing": {n: self.xi2[:, i, :].tolist() for i, n in enumerate(self.flowing_names)},
            "info": {k: v for k, v in self.info.items() if isinstance(v, (int, float, str, bool))},
        }
        return json.dumps(payload)

    def is_finite(self) -> bool:
        """True when every state value is finite."""
        return bool(np.all(np.isfinite(self.xi1)) and np.all(np.isfinite(self.xi2)))


def compacted(res: SimulationResult, max_nodes: int = 101) -> SimulationResult:
    """A copy of ``res`` that keeps the node values at about ``max_nodes`` nodes only.

    For fine grids (finite differences, the reference) the node values are
    by far the largest part of a result (times x N x components).  The copy
    keeps every output time, the inlet and the outlet exactly, the profiles
    on ``z_fine`` computed from all nodes, and the node values at evenly
    spaced nodes (the outlet always among them); ``info["nodes_kept"]`` says
    how many.  A result with at most ``max_nodes`` nodes is returned as is.
    """
    M = res.xi2.shape[2]
    if M <= max_nodes:
        return res
    pair = (res.fixed_profile, res.flowing_profile)
    idx = np.unique(np.r_[np.linspace(0, M - 1, max_nodes).round().astype(int), M - 1])
    out = replace(res, xi1=res.xi1[:, :, idx].copy(), xi2=res.xi2[:, :, idx].copy(),
                  nodes=np.r_[res.nodes[0], res.nodes[1:][idx]], profiles=lambda: pair,
                  signals=dict(res.signals), info={**res.info, "nodes_kept": f"{idx.size} of {M}"})
    return out
