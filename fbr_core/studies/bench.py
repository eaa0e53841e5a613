"""The work-precision study of the paper's Figs 3-4 (``fbr bench``).

The experiment is the open-loop run of Fig. 3: a step in Sin from 5 to
6 g COD/l at t = 5 h, 80 h, the paper's model values (scenario ``fig3``).
Every method starts from its own discrete steady state (a reactor at rest);
the reference starts from the exact steady profile.

* **Cases.** Each registered method-of-lines scheme declares its rows
  (``SchemeSpec.work_precision``, and ``work_precision_quick`` for
  ``--quick``): collocation with five (alpha, beta) and p = 2..12, upwind1
  and upwind2 on N = 25..2000.
* **Reference.** The method of characteristics (:mod:`fbr_core.solvers.characteristics`)
  on N = 800 and N = 1600 cells, combined by Richardson extrapolation
  ``S_ref = 2 S_1600 - S_800``.  On this experiment the characteristics
  solver is only first order after the Sin front has passed (the Strang
  splitting straddles the jump in the cell the front is crossing, and the
  biomass remembers the O(dt) error): successive differences of S_out
  halve with N (relative RMS 2.7e-5, 1.4e-5, 7.0e-6, 3.5e-6 for
  N = 200/400, ..., 1600/3200), so N = 1600 alone is off by about 7e-6.
  The Richardson combination removes the first-order term: the
  combinations from (800, 1600) and (1600, 3200) differ by 9.5e-8 and
  converge at order 2, so the reference's own error is about 1.3e-7
  (:data:`REFERENCE_ERROR`), far below the smallest error in the table.
  With axial dispersion (``Dax > 0``, e.g. ``fbr bench --set Dax=0.01``) the
  reference is upwind2 on doubled grids, Richardson-extrapolated
  (:mod:`fbr_core.studies.dispersive_reference`, estimated error below 1e-6,
  printed in the table's last line).
* **Error** of a method: relative RMS of S_out on the uniform 0.05-h grid
  over [0, 80] h, ``sqrt(mean((S - S_ref)^2)) / mean(S_ref)``.
* **Seconds**: median in-process wall time of one simulation
  (:func:`fbr_core.solvers.open_loop.simulate` from the prepared initial state, which
  includes packaging the result), ``repeats`` runs after one warm-up.  The
  set-up (scheme, discrete steady state, stability check) is not timed.
* **Stability.** A collocation whose linearisation at its discrete steady
  state has an eigenvalue with positive real part is listed with
  ``stable = False`` and ``error = seconds = None``: it would diverge from
  round-off, and :func:`fbr_core.experiment.runner.run` refuses it.  A run
  that fails (or gives a negative concentration, which ``run`` refuses too)
  is listed as stable with no numbers.

Each row is one :func:`fbr_core.studies.evaluate.evaluate` of the measures
``stable``, ``error`` and ``seconds``.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, fields
from functools import lru_cache

import numpy as np

from fbr_core.control.base import CONTROLLERS
from fbr_core.errors import InputError
from fbr_core.experiment.build import inputs_of, network_of, steady_profile_of
from fbr_core.experiment.scenarios import scenario_settings
from fbr_core.experiment.settings import Settings
from fbr_core.model.dispersion import peclet
from fbr_core.solvers.characteristics import characteristics_simulate
from fbr_core.spatial.base import SCHEMES
from fbr_core.studies.dispersive_reference import dispersive_reference
from fbr_core.studies.evaluate import evaluate, relative_rms

__all__ = ["BenchRow", "Case", "COLLOCATION_FAMILIES", "FD_GRIDS", "P_RANGE", "REFERENCE_N", "REFERENCE_ERROR",
           "all_cases", "quick_cases", "reference_outlet", "relative_rms", "run_case", "bench",
           "rows_to_json", "rows_to_table", "family_of", "write_plot", "equivalent_fd", "study_methods",
           "reference_note", "check_base", "title_of"]

#: cells of the two characteristics runs combined by Richardson extrapolation
REFERENCE_N = (800, 1600)
#: estimated relative RMS error of the reference on S_out (see the module docstring)
REFERENCE_ERROR = 1.3e-7

@dataclass(frozen=True)
class Case:
    """One discretisation of the study: ``method`` with its (p, alpha, beta) or N.

    ``extra`` holds ``(key, value)`` pairs of the fields of a scheme that
    has others than these four.
    """

    method: str
    p: int | None = None
    alpha: float | None = None
    beta: float | None = None
    N: int | None = None
    extra: tuple = ()

    @classmethod
    def of(cls, method: str, params) -> Case:
        """The case of scheme ``method`` with the field values ``params`` (a mapping)."""
        return cls(method, **{k: params[k] for k in _COLUMNS if k in params},
                   extra=tuple((k, v) for k, v in params.items() if k not in _COLUMNS))

    def overrides(self) -> dict:
        """The settings of the case (over the study's experiment): ``method`` and its non-None parameters."""
        values = {k: getattr(self, k) for k in _COLUMNS if getattr(self, k) is not None}
        return {"method": self.method, **values, **dict(self.extra)}


@dataclass(frozen=True)
class BenchRow:
    """One row of the study.

    Attributes
    ----------
    method : str
        The scheme ("collocation", "upwind1", "upwind2", or another registered one).
    p : int or None
        Interior collocation points (collocation only).
    alpha, beta : float or None
        Jacobi exponents (collocation only).
    N : int or None
        Grid points (finite differences only).
    error : float or None
        Relative RMS error of S_out against the reference (dimensionless);
        None when the discretisation is unstable or the integration failed.
    seconds : float or None
        Median wall time of one simulation, s; None as for ``error``.
    stable : bool
        The linearisation at the discrete steady state is stable.
    elements : int or None
        Finite elements of a collocation row on elements (None: the global collocation, or not collocation).
    """

    method: str
    p: int | None
    alpha: float | None
    beta: float | None
    N: int | None
    error: float | None
    seconds: float | None
    stable: bool
    elements: int | None = None


#: the scheme parameters a row of the study has columns for (the fields of Case between method and extra);
#: a scheme's other fields go to ``Case.extra``
_COLUMNS = tuple(f.name for f in fields(Case))[1:-1]


def study_methods() -> tuple[str, ...]:
    """The method-of-lines schemes that declare work-precision cases (registry order)."""
    return SCHEMES.names(lambda spec: spec.ode and bool(spec.work_precision))


def _cases(methods, quick: bool) -> list[Case]:
    methods = study_methods() if methods is None else tuple(methods)
    cases = []
    for name in SCHEMES.names(lambda spec: spec.ode):
        if name in methods:
            spec = SCHEMES[name]
            cases += [Case.of(name, params) for params in (spec.work_precision_quick if quick else spec.work_precision)]
    return cases


def all_cases(methods=None) -> list[Case]:
    """Every row of the study, in table order (registry order), for the given methods (default every one)."""
    return _cases(methods, quick=False)


def quick_cases(methods=None) -> list[Case]:
    """A fast subset (a few seconds): each scheme's ``work_precision_quick`` (collocation p = 4 of every family
    and p = 10 of (0, 0), FD with N <= 100)."""
    return _cases(methods, quick=True)


def _constants():
    colloc = SCHEMES["collocation"].work_precision
    families = tuple(dict.fromkeys((c["alpha"], c["beta"]) for c in colloc))
    ps = tuple(dict.fromkeys(c["p"] for c in colloc))
    grids = tuple(c["N"] for c in SCHEMES["upwind1"].work_precision)
    return families, ps, grids


#: (alpha, beta) of the collocation families, interior points, finite-difference grids of the study
#: (from the schemes' ``work_precision``)
COLLOCATION_FAMILIES, P_RANGE, FD_GRIDS = _constants()


def base_settings() -> Settings:
    """The experiment: scenario ``fig3`` (open loop, Sin step 5 -> 6 g COD/l at 5 h, 80 h, dt_out 0.05 h)."""
    return scenario_settings("fig3")


def check_base(base: Settings) -> Settings:
    """``base`` if it is an open-loop experiment (the study's methods run with the flow held at F0)."""
    if CONTROLLERS[base.controller].closed_loop:
        raise InputError("controller", base.controller, "open for fbr bench (the study is of the open loop)")
    return base


def _reference(base: Settings) -> tuple[np.ndarray, np.ndarray]:
    if base.Dax > 0:
        res = dispersive_reference(base).result
        return res.t, res.S_out
    return _characteristics_reference(base)


def reference_note(base: Settings | None = None) -> str:
    """Which reference the errors of the study's experiment ``base`` are measured against, and its own error."""
    base = base or base_settings()
    if base.Dax > 0:
        ref = dispersive_reference(base)
        return (f"{ref.result.label}, Dax = {base.Dax:g} m^2/h, Pe = {peclet(base.F0, base.A, base.H, base.Dax):.4g} "
                f"(own error ~{ref.error:.1e}, upwind2 order {ref.order:.2f})")
    return _CHARACTERISTICS_NOTE


def title_of(base: Settings) -> str:
    """The chart's title: the experiment, with its Péclet number and Dax when it disperses."""
    title = "Work-precision, Figs 3-4 experiment"
    if base.Dax > 0:
        title += f", Pe = {peclet(base.F0, base.A, base.H, base.Dax):.4g} (Dax = {base.Dax:g} m^2/h)"
    return title


_CHARACTERISTICS_NOTE = f"characteristics Richardson {REFERENCE_N} (own error ~{REFERENCE_ERROR:.1e})"


@lru_cache(maxsize=4)
def _characteristics_reference(base: Settings) -> tuple[np.ndarray, np.ndarray]:
    outs = []
    for N in REFERENCE_N:
        xi1, xi2 = steady_profile_of(base, np.linspace(0.0, base.H, N + 1))
        res = characteristics_simulate(network_of(base), inputs_of(base), xi1, xi2, base.t_end, base.dt_out,
                                       N=N, nz=2)
        outs.append(res.S_out)
    t = res.t
    coarse, fine = outs
    return t, 2.0 * fine - coarse


def reference_outlet(base: Settings | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Reference ``(t (h), S_out (g COD/l))``: Richardson extrapolation of two characteristics runs (``Dax = 0``)
    or of upwind2 on doubled grids (``Dax > 0``).

    Cached per settings; see the module docstring for its accuracy.
    """
    t, S = _reference(base or base_settings())
    return t.copy(), S.copy()


def run_case(case: Case, base: Settings | None = None, repeats: int = 3) -> BenchRow:
    """Measure one row: stability, error against the reference, median seconds (:func:`evaluate`)."""
    base = base or base_settings()
    s = Settings.from_mapping(case.overrides(), base)
    row = evaluate(s, ("stable", "error", "seconds"), repeats=repeats, reference=_reference(base))
    error, seconds = row.get("error"), row.get("seconds")
    if error is None or not np.isfinite(error):
        error = seconds = None
    elements = dict(case.extra).get("elements")
    return BenchRow(method=case.method, p=case.p, alpha=case.alpha, beta=case.beta, N=case.N,
                    error=error, seconds=seconds, stable=bool(row.get("stable", False)),
                    elements=None if elements in (None, 1) else int(elements))


def bench(cases=None, repeats: int = 3, base: Settings | None = None, progress=None) -> list[BenchRow]:
    """Run the study (default every case of :func:`all_cases`).

    Parameters
    ----------
    cases : list of Case, optional
    repeats : int
        Timed runs per case after one warm-up (>= 3 as the study defines it; 1 allowed for tests).
    base : Settings, optional
        The experiment (default scenario ``fig3``).
    progress : callable, optional
        Called with each finished row.
    """
    if isinstance(repeats, bool) or int(repeats) != repeats or not 1 <= repeats <= 100:
        raise InputError("--repeats", repeats, "an integer from 1 to 100")
    base = check_base(base or base_settings())
    reference_outlet(base)
    rows = []
    for case in all_cases() if cases is None else cases:
        row = run_case(case, base, int(repeats))
        rows.append(row)
        if progress is not None:
            progress(row)
    return rows


def equivalent_fd(rows, row: BenchRow, scheme: str) -> tuple[float, float] | None:
    """The ``scheme`` grid with the same error as ``row``: ``(N, seconds)`` by log-log interpolation.

    Interpolates log N and log seconds against log error between the two
    measured ``scheme`` rows that bracket ``row.error``.  Returns None when
    no pair brackets it (the error is outside the scheme's measured range).
    """
    fd = sorted((r for r in rows if r.method == scheme and r.error is not None and r.seconds is not None),
                key=lambda r: r.N)
    for lo, hi in zip(fd[:-1], fd[1:]):
        e1, e2 = np.log(lo.error), np.log(hi.error)
        e = np.log(row.error)
        if min(e1, e2) <= e <= max(e1, e2) and e1 != e2:
            w = (e - e1) / (e2 - e1)
            N = float(np.exp((1 - w) * np.log(lo.N) + w * np.log(hi.N)))
            sec = float(np.exp((1 - w) * np.log(lo.seconds) + w * np.log(hi.seconds)))
            return N, sec
    return None


def rows_to_json(rows) -> str:
    """The rows as a JSON list of objects (keys method, p, alpha, beta, N, error, seconds, stable, elements)."""
    return json.dumps([asdict(r) for r in rows])


def _fmt(x, spec):
    return "-" if x is None else format(x, spec)


def rows_to_table(rows, note: str | None = None) -> str:
    """A plain-text table of the rows, one per line; ``note`` names the reference (default :func:`reference_note`
    of the ``fig3`` experiment)."""
    head = f"{'method':<12}{'p':>4}{'alpha':>7}{'beta':>6}{'E':>4}{'N':>6}{'error':>11}{'ms':>10}  stable"
    lines = [head]
    for r in rows:
        ms = None if r.seconds is None else 1e3 * r.seconds
        E = r.elements if r.elements is not None else (1 if r.p is not None else None)
        lines.append(f"{r.method:<12}{_fmt(r.p, 'd'):>4}{_fmt(r.alpha, 'g'):>7}{_fmt(r.beta, 'g'):>6}"
                     f"{_fmt(E, 'd'):>4}{_fmt(r.N, 'd'):>6}{_fmt(r.error, '.3e'):>11}{_fmt(ms, '.2f'):>10}  "
                     f"{'yes' if r.stable else 'NO'}")
    note = _CHARACTERISTICS_NOTE if note is None else note
    lines.append(f"# error: relative RMS of S_out vs {note}; ms: median of one simulation")
    return "\n".join(lines) + "\n"


def family_of(row: BenchRow) -> str:
    """Label of the row's family: "collocation (a,b)" (a scheme with Jacobi exponents; "collocation (a,b) p=P on
    elements" for a row on finite elements, whose line runs over E) or the scheme's name."""
    if row.elements is not None:
        return f"{row.method} ({row.alpha:g},{row.beta:g}) p={row.p} on elements"
    if row.alpha is not None and row.beta is not None:
        return f"{row.method} ({row.alpha:g},{row.beta:g})"
    return row.method


def _size(row: BenchRow) -> str:
    if row.elements is not None:
        return f"E={row.elements}"
    return f"p={row.p}" if row.p is not None else f"N={row.N}"


def write_plot(rows, path: str, title: str = "Work-precision, Figs 3-4 experiment") -> None:
    """Write the work-precision chart (log error vs log seconds, one line per family) as standalone HTML.

    Unstable or failed rows have no point.  Bokeh resources are inlined, so
    the file opens offline.
    """
    from bokeh.models import BasicTickFormatter, ColumnDataSource, FixedTicker, HoverTool
    from bokeh.palettes import Category20
    from bokeh.plotting import figure

    from fbr_core.studies.pages import write_page

    fig = figure(title=title, x_axis_type="log", y_axis_type="log", width=820, height=560,
                 x_axis_label="seconds per simulation (median, in-process)",
                 y_axis_label="relative RMS error of S_out", tools="pan,wheel_zoom,box_zoom,reset,save")
    families = []
    for r in rows:
        if family_of(r) not in families:
            families.append(family_of(r))
    colours = Category20[20]
    for k, fam in enumerate(families):
        pts = [r for r in rows if family_of(r) == fam and r.error is not None and r.seconds is not None]
        if not pts:
            continue
        pts.sort(key=lambda r: (r.p or 0, r.elements or 0, r.N or 0))
        src = ColumnDataSource(dict(
            seconds=[r.seconds for r in pts], error=[r.error for r in pts],
            size=[_size(r) for r in pts], family=[fam] * len(pts)))
        dash = "solid" if getattr(SCHEMES.get(pts[0].method), "family", "") == "collocation" else "dashed"
        dash = "dotted" if pts[0].elements is not None else dash
        fig.line("seconds", "error", source=src, color=colours[k % 20], line_width=2, line_dash=dash,
                 legend_label=fam)
        fig.scatter("seconds", "error", source=src, color=colours[k % 20], size=7, legend_label=fam)
    fig.add_tools(HoverTool(tooltips=[("", "@family @size"), ("error", "@error{0.000e}"),
                                      ("seconds", "@seconds{0.0000}")]))
    # labelled ticks at 1, 2, 5 x 10^k over the whole range (Bokeh's log ticker labels only two decades here)
    ticks = [m * 10.0 ** e for e in range(-6, 3) for m in (1, 2, 5)]
    fig.yaxis.ticker = FixedTicker(ticks=ticks)
    fig.xaxis.ticker = FixedTicker(ticks=ticks)
    fig.xaxis.formatter = BasicTickFormatter(use_scientific=False)
    fig.yaxis.formatter = BasicTickFormatter(use_scientific=False)
    fig.legend.location = "top_right"
    fig.legend.click_policy = "hide"
    write_page(fig, title, path)
