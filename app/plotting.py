"""The column data of the dashboard's figures, and the look every figure shares.

The ``*_data`` functions are pure (result in, dict of equal-length columns
out) so that the tests can check them without a browser.  Each view of
:mod:`app.views` owns its figures and their named ``ColumnDataSource``
objects; updating a view only ever assigns ``source.data`` (and a few
ranges or spans), never a new figure.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from bokeh.plotting import figure

from fbr_core.control.base import CONTROLLERS
from fbr_core.results import SimulationResult

__all__ = ["CONTROLLER_COLORS", "CONTROLLER_NAMES", "OUTLET_COLUMNS", "comparison_data", "display_order",
           "empty_columns", "heatmap_data", "legend_outside", "new_figure", "nodes_data", "outlet_columns",
           "outlet_data", "overlay_data", "profile_data", "spectrum_data", "time_index"]


class _ByController(Mapping):
    """controller name -> one attribute of its registered spec (``color``, ``label``), read live."""

    def __init__(self, attribute: str):
        self._attribute = attribute

    def __getitem__(self, name):
        if name not in CONTROLLERS:
            raise KeyError(name)
        return getattr(CONTROLLERS[name], self._attribute)

    def __iter__(self):
        return iter(display_order())

    def __len__(self):
        return len(CONTROLLERS)


#: every registered controller's colour and legend name (``ControllerSpec.color``, ``.label``)
CONTROLLER_COLORS: Mapping = _ByController("color")
CONTROLLER_NAMES: Mapping = _ByController("label")

#: the estimator signals of the closed-loop view (from whichever run carries them)
_SIGNALS = ("rho_hat", "Z_hat", "Z_true")


def display_order() -> tuple:
    """Registered controllers in the order of legends and tables: the closed loops first, then the open loop."""
    return tuple(sorted(CONTROLLERS.names(), key=lambda c: not CONTROLLERS[c].closed_loop))


def outlet_columns(controllers=None) -> tuple:
    """Columns of the ``outlet`` source for ``controllers`` (default: every registered one)."""
    cs = display_order() if controllers is None else tuple(controllers)
    return ("t", "S_out", "S_star", "F", "Sin", *(f"S_out_{c}" for c in cs), *(f"F_{c}" for c in cs), *_SIGNALS)


class _Columns(Sequence):
    """:func:`outlet_columns` of the controllers registered now."""

    def __getitem__(self, i):
        return outlet_columns()[i]

    def __len__(self):
        return len(outlet_columns())


#: columns of the ``outlet`` source (follows the registry of controllers)
OUTLET_COLUMNS: Sequence = _Columns()

_TOOLS = "pan,wheel_zoom,box_zoom,reset,save"


def _nan(n: int) -> np.ndarray:
    return np.full(n, np.nan)


def empty_columns(columns) -> dict:
    """Empty float columns of the given names."""
    return {k: np.zeros(0) for k in columns}


def outlet_data(result: SimulationResult, controller: str, companions: dict | None = None,
                controllers=None) -> dict:
    """Columns of the ``outlet`` source: the run itself, the companions' S_out and F, the estimator signals.

    Parameters
    ----------
    result : SimulationResult
        The run of the settings (controller ``controller``).
    controller : str
        Its controller (a name of :data:`~fbr_core.control.base.CONTROLLERS`).
    companions : dict, optional
        controller -> SimulationResult (or a message string) on the same output grid.
    controllers : sequence of str, optional
        The controllers that get ``S_out_<c>`` and ``F_<c>`` columns (default:
        every registered one); runs of any other controller are left out.
    """
    cs = display_order() if controllers is None else tuple(controllers)
    runs = {controller: result}
    for c, r in (companions or {}).items():
        if isinstance(r, SimulationResult) and c in cs:
            runs[c] = r
    # a loop that broke down is shorter: every column is padded with NaN to the longest run's times
    longest = max(runs.values(), key=lambda r: r.t.size)
    t = longest.t
    n = t.size

    def pad(v):
        v = np.asarray(v, float)
        return np.concatenate([v, _nan(n - v.size)]) if v.size < n else v[:n]

    star = result if result is longest or "S_star" not in longest.signals else longest
    cols = {"t": t, "S_out": pad(result.S_out), "S_star": pad(star.signals.get("S_star", _nan(star.t.size))),
            "F": pad(result.F), "Sin": longest.Sin}
    for c in cs:
        r = runs.get(c)
        cols[f"S_out_{c}"] = pad(r.S_out) if r is not None else _nan(n)
        cols[f"F_{c}"] = pad(r.F) if r is not None else _nan(n)
    for key in _SIGNALS:
        # the run itself first, then the companions: the first that carries the signal
        src = next((r for r in runs.values() if key in r.signals), None)
        cols[key] = pad(src.signals[key]) if src is not None else _nan(n)
    return {k: np.asarray(v, float) for k, v in cols.items()}


def time_index(result: SimulationResult, t: float) -> int:
    """Index of the output time nearest to t (h)."""
    return int(np.clip(np.searchsorted(result.t, t), 0, result.t.size - 1))


def profile_data(result: SimulationResult, k: int) -> dict:
    """Columns of the ``profile`` source at output index k: z (m), S and X (g/l) through the interpolant."""
    return {"z": result.z_fine, "S": result.flowing_profile[k, 0, :], "X": result.fixed_profile[k, 0, :]}


#: colours of the overlaid instants
_OVERLAY_COLORS = ("#7f7f7f", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#bcbd22")


def overlay_data(result: SimulationResult | None, times) -> dict:
    """Columns of the ``profile_overlay`` source: one line per instant of ``times`` (h, at the nearest output
    time): ``zs`` (m), ``S`` and ``X`` (g/l) through the interpolant, ``t`` (h), ``label`` and ``color``."""
    cols = {"zs": [], "S": [], "X": [], "t": [], "label": [], "color": []}
    if result is None:
        return cols
    for i, t in enumerate(times):
        k = time_index(result, t)
        cols["zs"].append(result.z_fine)
        cols["S"].append(result.flowing_profile[k, 0, :])
        cols["X"].append(result.fixed_profile[k, 0, :])
        cols["t"].append(float(result.t[k]))
        cols["label"].append(f"t = {result.t[k]:.4g} h")
        cols["color"].append(_OVERLAY_COLORS[i % len(_OVERLAY_COLORS)])
    return cols


def nodes_data(result: SimulationResult, k: int) -> dict:
    """Columns of the ``nodes`` source: the node positions with S (the inlet included) and X (not at z = 0)."""
    S = np.concatenate([[result.inlet[k, 0]], result.xi2[k, 0, :]])
    X = np.concatenate([[np.nan], result.xi1[k, 0, :]])
    return {"z": result.nodes, "S": S, "X": X}


def heatmap_data(result: SimulationResult, max_columns: int = 400) -> dict:
    """The ``heatmap`` image of S(t, z): rows are z (fine grid), columns are t (at most ``max_columns``)."""
    step = max(1, int(np.ceil(result.t.size / max_columns)))
    img = result.flowing_profile[::step, 0, :].T
    return {"image": [np.ascontiguousarray(img)], "x": [float(result.t[0])], "y": [0.0],
            "dw": [float(result.t[-1] - result.t[0]) or 1.0], "dh": [float(result.z_fine[-1])]}


def comparison_data(cmp_) -> dict:
    """Columns of the ``compare`` source: reference, collocation and FD outlets, and their errors (g/l)."""
    ref = cmp_.reference
    n = ref.t.size
    cols = {"t": ref.t, "S_ref": ref.S_out}
    for key, entry in (("colloc", cmp_.collocation), ("fd", cmp_.fd)):
        if entry.result is not None:
            cols[f"S_{key}"] = entry.result.S_out
            cols[f"err_{key}"] = entry.result.S_out - ref.S_out
        else:
            cols[f"S_{key}"] = _nan(n)
            cols[f"err_{key}"] = _nan(n)
    return {k: np.asarray(v, float) for k, v in cols.items()}


def spectrum_data(eigenvalues) -> dict:
    """Columns re, im (1/h) of a spectrum; empty when there is none."""
    if eigenvalues is None:
        return {"re": np.zeros(0), "im": np.zeros(0)}
    ev = np.asarray(eigenvalues, complex)
    return {"re": ev.real.copy(), "im": ev.imag.copy()}


def new_figure(title: str, x_label: str, y_label: str, **kw):
    """A figure of the dashboard's look: stretched to the width, ``height`` 260 px unless given, no logo."""
    f = figure(title=title, x_axis_label=x_label, y_axis_label=y_label, tools=_TOOLS, sizing_mode="stretch_width",
               height=kw.pop("height", 260), **kw)
    f.toolbar.logo = None
    return f


def legend_outside(f) -> None:
    """The figure's legend to the right of the plot, half transparent; a click on an entry hides its line."""
    f.legend.click_policy = "hide"
    f.legend.background_fill_alpha = 0.6
    f.add_layout(f.legend[0], "right")
