"""Bokeh figures of the dashboard, built once, and the column data that feeds them.

The ``*_data`` functions are pure (result in, dict of equal-length columns
out) so that the tests can check them without a browser.  :class:`Plots`
owns the figures and their named ``ColumnDataSource`` objects; updating a
view only ever assigns ``source.data`` (and a few ranges or spans), never
a new figure.  Source names the tests read: ``outlet`` (t, S_out, ...), ``outlet_plant`` (the same columns, on the
faithful plant),
``profile`` (z, S, X), ``profile_overlay`` (one line per overlaid instant), ``nodes``, ``heatmap``, ``compare``,
``spectrum_collocation``, ``spectrum_fd``, ``spectrum_zero``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from bokeh.models import ColorBar, ColumnDataSource, HoverTool, LinearColorMapper, Range1d, Span
from bokeh.palettes import Viridis256
from bokeh.plotting import figure

from fbr_core.control.base import CONTROLLERS
from fbr_core.results import SimulationResult

__all__ = ["CONTROLLER_COLORS", "CONTROLLER_NAMES", "OUTLET_COLUMNS", "Plots", "comparison_data", "display_order",
           "overlay_data",
           "heatmap_data", "nodes_data", "outlet_columns", "outlet_data", "profile_data", "spectrum_data"]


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
#: colour of the estimator signals
_ESTIMATE_COLOR = "#1f77b4"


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


#: colour of the faithful plant's profile
_PLANT_COLOR = "#d62728"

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


def _fig(title, x_label, y_label, **kw):
    f = figure(title=title, x_axis_label=x_label, y_axis_label=y_label, tools=_TOOLS, sizing_mode="stretch_width",
               height=kw.pop("height", 260), **kw)
    f.toolbar.logo = None
    return f


def _legend(f):
    f.legend.click_policy = "hide"
    f.legend.background_fill_alpha = 0.6
    f.add_layout(f.legend[0], "right")


class Plots:
    """Every figure and data source of one session (build once, then update the data).

    The sources are made at once and always hold the newest data; of the figures only the model's outlet is made
    at once (the first screen), the others when first asked for (:meth:`plant_figure`, :meth:`signals`,
    :meth:`estimates`, :attr:`profiles`, :attr:`comparison`), i.e. when the page or the view opens.
    """

    def __init__(self):
        #: the controllers registered when the figures were built: one line each, one pair of columns each
        self.controllers = display_order()
        self.outlet = ColumnDataSource({k: np.zeros(0) for k in outlet_columns(self.controllers)}, name="outlet")
        #: the same controllers on the faithful plant (app.state.plant_settings), as they come
        self.outlet_plant = ColumnDataSource({k: np.zeros(0) for k in outlet_columns(self.controllers)},
                                             name="outlet_plant")
        self.profile = ColumnDataSource({"z": np.zeros(0), "S": np.zeros(0), "X": np.zeros(0)}, name="profile")
        self.nodes = ColumnDataSource({"z": np.zeros(0), "S": np.zeros(0), "X": np.zeros(0)}, name="nodes")
        #: the faithful plant's profile at the chosen time, under the settings' own controller
        self.profile_plant = ColumnDataSource({"z": np.zeros(0), "S": np.zeros(0), "X": np.zeros(0)},
                                              name="profile_plant")
        #: the profiles at the overlaid instants (one line each: z, S, X, t in h, label, colour)
        self.overlay = ColumnDataSource(overlay_data(None, []), name="profile_overlay")
        self.heatmap = ColumnDataSource({"image": [np.zeros((1, 1))], "x": [0.0], "y": [0.0], "dw": [1.0],
                                         "dh": [1.0]}, name="heatmap")
        self.compare = ColumnDataSource({k: np.zeros(0) for k in ("t", "S_ref", "S_colloc", "S_fd", "err_colloc",
                                                                  "err_fd")}, name="compare")
        self.spec = {k: ColumnDataSource(spectrum_data(None), name=f"spectrum_{k}")
                     for k in ("collocation", "fd", "zero")}
        self.color_mapper = LinearColorMapper(palette=Viridis256, low=0.0, high=1.0)
        self.time_marker = Span(location=0.0, dimension="height", line_color="white", line_width=2,
                                line_dash="dashed")
        self.heatmap_ranges = (Range1d(0, 1), Range1d(0, 1))
        self._plant_title = "The same designs on the faithful plant"
        self._build_closed_loop()
        self._profiles = self._comparison = None
        self._profile_titles = ("Substrate S(z) at the chosen time", "Biomass X(z) at the chosen time")

    @property
    def profiles(self) -> dict:
        """The profiles view's figures, built on first use (the sources are always there and up to date)."""
        if self._profiles is None:
            self._profiles = self._build_profiles()
        return self._profiles

    @property
    def comparison(self) -> dict:
        """The comparison view's figures, built on first use."""
        if self._comparison is None:
            self._comparison = self._build_comparison()
        return self._comparison

    # ---- closed loop
    def _build_closed_loop(self):
        """The outlet on the model: the first screen's figure (the rest: :meth:`plant_figure`, :meth:`signals`,
        :meth:`estimates`, built when the page asks for them)."""
        src = self.outlet
        fs = _fig("Outlet substrate S(t) against the setpoint S*", "t (h)", "S_out (g COD/l)", height=300)
        for c in self.controllers:
            spec = CONTROLLERS[c]
            fs.line("t", f"S_out_{c}", source=src, color=spec.color, line_width=2, legend_label=spec.label)
        fs.line("t", "S_star", source=src, color="black", line_dash="dashed", line_width=1.5, legend_label="S*")
        fs.add_tools(HoverTool(tooltips=[("t", "@t{0.00} h"), ("S_out", "@S_out{0.0000}"), ("S*", "@S_star{0.0000}")],
                               mode="vline", renderers=[fs.renderers[0]]))
        _legend(fs)
        self.closed_loop = {"S": fs}

    def plant_figure(self):
        """The outlet of the same designs on the faithful plant (built on first call)."""
        cl = self.closed_loop
        if "S_plant" not in cl:
            # its own ranges: a plant run arriving must not redraw the model's figures (shared ranges would)
            fp = _fig(self._plant_title, "t (h)", "S_out (g COD/l)", height=300)
            for c in self.controllers:
                spec = CONTROLLERS[c]
                fp.line("t", f"S_out_{c}", source=self.outlet_plant, color=spec.color, line_width=2,
                        legend_label=spec.label)
            fp.line("t", "S_star", source=self.outlet_plant, color="black", line_dash="dashed", line_width=1.5,
                    legend_label="S*")
            _legend(fp)
            cl["S_plant"] = fp
        return cl["S_plant"]

    def signals(self) -> dict:
        """The flow rate F(t) and the disturbance Sin(t), on the outlet's time axis (built on first call)."""
        cl = self.closed_loop
        if "F" not in cl:
            x_range = cl["S"].x_range
            ff = _fig("Flow rate F(t)", "t (h)", "F (m^3/h)", x_range=x_range, height=220)
            for c in self.controllers:
                spec = CONTROLLERS[c]
                ff.line("t", f"F_{c}", source=self.outlet, color=spec.color, line_width=2, legend_label=spec.label)
            _legend(ff)
            fin = _fig("Inlet substrate Sin(t) (the disturbance)", "t (h)", "Sin (g COD/l)", x_range=x_range,
                       height=180)
            fin.line("t", "Sin", source=self.outlet, color="#2ca02c", line_width=2)
            cl.update(F=ff, Sin=fin)
        return {k: cl[k] for k in ("F", "Sin")}

    def estimates(self) -> dict:
        """The adaptive law's estimate rho_hat(t) and its observer's Z_hat(t) against the true Z (built on first
        call)."""
        cl = self.closed_loop
        if "rho" not in cl:
            x_range = cl["S"].x_range
            frho = _fig("Estimated rho(t) (adaptive)", "t (h)", "rho_hat (l/g/h)", x_range=x_range, height=220)
            frho.line("t", "rho_hat", source=self.outlet, color=_ESTIMATE_COLOR, line_width=2)
            fz = _fig("Observer: Z_hat(t) against the true Z = S_out + k1 X_out", "t (h)", "Z (g/l)",
                      x_range=x_range, height=220)
            fz.line("t", "Z_true", source=self.outlet, color="black", line_width=2, legend_label="Z (true)")
            fz.line("t", "Z_hat", source=self.outlet, color=_ESTIMATE_COLOR, line_width=2, line_dash="dashed",
                    legend_label="Z_hat")
            _legend(fz)
            cl.update(rho=frho, Z=fz)
        return {k: cl[k] for k in ("rho", "Z")}

    # ---- profiles
    def _build_profiles(self):
        fS = _fig("Substrate S(z) at the chosen time", "z (m)", "S (g COD/l)", height=300)
        fS.line("z", "S", source=self.profile, color="#1f77b4", line_width=2, legend_label="Lagrange interpolant")
        fS.multi_line("zs", "S", source=self.overlay, color="color", line_dash="dashed", line_width=1.5,
                      legend_field="label")
        fS.scatter("z", "S", source=self.nodes, size=9, color="#ff7f0e", legend_label="nodes")
        fS.line("z", "S", source=self.profile_plant, color=_PLANT_COLOR, line_width=2, line_dash="dotdash",
                legend_label="faithful plant")
        _legend(fS)
        fX = _fig("Biomass X(z) at the chosen time", "z (m)", "X (g VSS/l)", x_range=fS.x_range, height=300)
        fX.line("z", "X", source=self.profile, color="#2ca02c", line_width=2, legend_label="interpolant")
        fX.multi_line("zs", "X", source=self.overlay, color="color", line_dash="dashed", line_width=1.5,
                      legend_field="label")
        fX.scatter("z", "X", source=self.nodes, size=9, color="#ff7f0e", legend_label="nodes")
        fX.line("z", "X", source=self.profile_plant, color=_PLANT_COLOR, line_width=2, line_dash="dotdash",
                legend_label="faithful plant")
        _legend(fX)
        x_range, y_range = self.heatmap_ranges
        fH = _fig("S(t, z) (g COD/l)", "t (h)", "z (m)", height=300, x_range=x_range, y_range=y_range)
        fH.image(image="image", x="x", y="y", dw="dw", dh="dh", source=self.heatmap, color_mapper=self.color_mapper)
        fH.add_layout(ColorBar(color_mapper=self.color_mapper, width=10), "right")
        fH.add_layout(self.time_marker)
        fS.title.text, fX.title.text = self._profile_titles
        return {"S": fS, "X": fX, "heatmap": fH}

    # ---- comparison
    def _build_comparison(self):
        src = self.compare
        fo = _fig("Open-loop outlet S(t): collocation and finite differences against the reference", "t (h)",
                  "S_out (g COD/l)", height=280)
        fo.line("t", "S_ref", source=src, color="black", line_width=3, alpha=0.5, legend_label="reference")
        fo.line("t", "S_colloc", source=src, color="#1f77b4", line_width=2, legend_label="collocation")
        fo.line("t", "S_fd", source=src, color="#d62728", line_width=2, line_dash="dashed",
                legend_label="finite differences")
        _legend(fo)
        fe = _fig("Error against the reference", "t (h)", "S_out - S_ref (g COD/l)", x_range=fo.x_range, height=220)
        fe.line("t", "err_colloc", source=src, color="#1f77b4", line_width=2, legend_label="collocation")
        fe.line("t", "err_fd", source=src, color="#d62728", line_width=2, legend_label="finite differences")
        _legend(fe)
        fsp = _fig("Spectra at the steady state", "Re lambda (1/h)", "Im lambda (1/h)", height=300)
        fsp.scatter("re", "im", source=self.spec["collocation"], size=8, color="#1f77b4", legend_label="collocation")
        fsp.scatter("re", "im", source=self.spec["fd"], size=5, marker="x", color="#d62728",
                    legend_label="finite differences")
        fsp.scatter("re", "im", source=self.spec["zero"], size=9, marker="triangle", color="#9467bd",
                    legend_label="zero dynamics")
        fsp.add_layout(Span(location=0.0, dimension="height", line_color="black", line_width=1))
        _legend(fsp)
        return {"outlet": fo, "error": fe, "spectrum": fsp}

    # ---- updates
    def update_outlet(self, result: SimulationResult, controller: str, companions: dict | None = None):
        self.outlet.data = outlet_data(result, controller, companions, self.controllers)

    def update_outlet_plant(self, runs: dict, controller: str, label: str):
        """The plant view's runs so far (controller -> result or message) on the plant ``label``; ``S_out`` and
        ``F`` are those of ``controller`` (NaN while it has no run)."""
        results = {c: r for c, r in runs.items() if isinstance(r, SimulationResult)}
        if not results:
            data = {k: np.zeros(0) for k in outlet_columns(self.controllers)}
        elif controller in results:
            data = outlet_data(results[controller], controller, results, self.controllers)
        else:
            first = next(iter(results))
            data = outlet_data(results[first], first, results, self.controllers)
            data["S_out"], data["F"] = _nan(data["t"].size), _nan(data["t"].size)
        self.outlet_plant.data = data
        self._plant_title = f"The same designs on the faithful plant ({label})"
        if "S_plant" in self.closed_loop:
            self.closed_loop["S_plant"].title.text = self._plant_title

    def update_heatmap(self, result: SimulationResult):
        data = heatmap_data(result)
        img = data["image"][0]
        self.color_mapper.update(low=float(np.nanmin(img)), high=float(np.nanmax(img)))
        x_range, y_range = self.heatmap_ranges
        x_range.update(start=data["x"][0], end=data["x"][0] + data["dw"][0])
        y_range.update(start=0.0, end=data["dh"][0])
        self.heatmap.data = data

    def update_profile(self, result: SimulationResult, k: int):
        self.profile.data = profile_data(result, k)
        self.nodes.data = nodes_data(result, k)
        t = float(result.t[k])
        self.time_marker.location = t
        # the time goes into the titles (a figure redraw), not into a text pane (a page re-layout)
        self._profile_titles = (f"Substrate S(z) at t = {t:.4g} h", f"Biomass X(z) at t = {t:.4g} h")
        if self._profiles is not None:
            self._profiles["S"].title.text, self._profiles["X"].title.text = self._profile_titles

    def update_profile_plant(self, result: SimulationResult | None, t: float | None) -> str:
        """The plant's profile at its output time nearest to ``t`` (h); empty without a plant run, or after the
        end of a run that broke down, which the returned text says (else "")."""
        if result is None or t is None:
            self._clear_profile_plant()
            return ""
        if t > result.t[-1] + 1e-9 * (1.0 + abs(t)):
            self._clear_profile_plant()
            return f"The plant's run ends at t = {result.t[-1]:.4g} h: no plant profile at t = {t:.4g} h."
        self.profile_plant.data = profile_data(result, time_index(result, t))
        return ""

    def _clear_profile_plant(self):
        """Empty the plant's profile; an empty source is left alone (a drag step must not send it again)."""
        if len(self.profile_plant.data["z"]):
            self.profile_plant.data = {"z": np.zeros(0), "S": np.zeros(0), "X": np.zeros(0)}

    def update_overlay(self, result: SimulationResult, times):
        self.overlay.data = overlay_data(result, times)

    def update_comparison(self, cmp_):
        self.compare.data = comparison_data(cmp_)
        for key, entry in (("collocation", cmp_.collocation), ("fd", cmp_.fd)):
            ev = entry.spectrum.eigenvalues if entry.spectrum is not None else None
            self.spec[key].data = spectrum_data(ev)

    def update_zero_dynamics(self, eigenvalues):
        self.spec["zero"].data = spectrum_data(eigenvalues)
