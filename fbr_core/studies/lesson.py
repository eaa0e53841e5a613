"""The lesson on collocation, step by step: the nodes, the interpolant, the spectrum as p grows, the work-precision
chart.

Every step is a pure function of the settings (and, for the chart, of the rows of the work-precision study,
``fbr bench --json``), returning a frozen dataclass of arrays and numbers that a figure, a page or a notebook reads:

1. :func:`nodes_step`: the p + 2 nodes on [0, 1] (inlet, the roots of the Jacobi polynomial P_p^(alpha, beta),
   outlet);
2. :func:`interpolant_step`: the polynomial through the discrete steady profile's nodal values of the first flowing
   component, and its derivative, against the model's exact steady profile;
3. :func:`spectrum_step`: the eigenvalues of the discretised system linearised at its discrete steady state, for
   p = 1 .. p_max at the settings' (alpha, beta);
4. :func:`chart_step`: the settings' collocation measured on the study's experiment (error against the study's
   reference, seconds of one simulation), and the finite-difference grids of the study with the same error.

The lesson is of the global collocation (one element) at the nominal flow F0 and the rest inlet Sin0, whatever the
settings' ``method`` and ``elements``: :func:`lesson_settings` says which settings it reads.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from fbr_core.errors import InputError, SteadyStateError
from fbr_core.experiment.build import inlet_at_rest, network_of, steady_profile_of, system_of
from fbr_core.experiment.runner import spectrum_of
from fbr_core.experiment.settings import Settings
from fbr_core.spatial.collocation import Collocation
from fbr_core.studies import bench
from fbr_core.studies.compare import FD_SCHEMES

__all__ = ["ChartStep", "InterpolantStep", "Lesson", "NodesStep", "SpectrumStep", "P_MAX",
           "chart_step", "interpolant_step", "lesson", "lesson_numbers", "lesson_settings", "nodes_step",
           "fd_grid_schemes", "spectrum_step", "study_rows"]

#: the spectrum step goes up to this p at least (the dashboard's p slider reaches 14)
P_MAX = 14
#: points on [0, H] where the interpolant and the exact profile are compared
PROFILE_POINTS = 201
#: what a step may fail with on settings that are valid one by one (a singular Jacobian, no steady state)
STEP_FAILURES = (InputError, SteadyStateError, np.linalg.LinAlgError, ValueError)


def lesson_settings(s: Settings) -> Settings:
    """The settings the lesson reads: ``s`` with the global collocation (``method="collocation"``, one element) and
    the flow held at F0 (open loop)."""
    changes = {"method": "collocation", "controller": "open"}
    if hasattr(s, "elements"):
        changes["elements"] = 1
    return replace(s, **changes)


# ---------------------------------------------------------------- 1. the nodes

@dataclass(frozen=True)
class NodesStep:
    """The collocation nodes of (p, alpha, beta) on [0, 1].

    Attributes
    ----------
    p : int
        Interior nodes.
    alpha, beta : float
        Jacobi exponents: the weight on [0, 1] is ``z^beta (1 - z)^alpha`` (dimensionless).
    nodes : ndarray (p + 2,)
        0, the p roots of P_p^(alpha, beta) in increasing order, 1 (dimensionless: z / H).
    """

    p: int
    alpha: float
    beta: float
    nodes: np.ndarray

    @property
    def roots(self) -> np.ndarray:
        """The p interior nodes (dimensionless)."""
        return self.nodes[1:-1]


def nodes_step(p: int, alpha: float, beta: float) -> NodesStep:
    """The nodes of :class:`~fbr_core.spatial.collocation.Collocation` (p, alpha, beta) on the unit bed."""
    c = Collocation(p=p, alpha=alpha, beta=beta, H=1.0)
    return NodesStep(c.p, float(alpha), float(beta), c.unit_nodes.copy())


# ---------------------------------------------------------------- 2. the interpolant

@dataclass(frozen=True)
class InterpolantStep:
    """The polynomial through the discrete steady profile's nodal values against the exact steady profile.

    Attributes
    ----------
    component : str
        The flowing component shown (the first: the substrate S of the digester).
    z_nodes : ndarray (p + 2,)
        The nodes, inlet included, m.
    nodal : ndarray (p + 2,)
        The discrete steady state at the nodes (the inlet node reads the rest feed, or the bed side of
        Danckwerts' jump with dispersion), g/l.
    nodal_slope : ndarray (p + 2,)
        The derivative matrix times ``nodal``: the interpolant's derivative at the nodes, g/l per m.
    z : ndarray (PROFILE_POINTS,)
        Positions on [0, H], m.
    interpolant, slope : ndarray
        The polynomial (g/l) and its derivative (g/l per m) at ``z``.
    exact, exact_slope : ndarray
        The exact steady profile (g/l) and its derivative (g/l per m) at ``z``.
    value_error, slope_error : float
        max over z of |interpolant - exact| (g/l) and of |slope - exact_slope| (g/l per m).
    outlet_error : float
        interpolant - exact at z = H, g/l.
    """

    component: str
    z_nodes: np.ndarray
    nodal: np.ndarray
    nodal_slope: np.ndarray
    z: np.ndarray
    interpolant: np.ndarray
    slope: np.ndarray
    exact: np.ndarray
    exact_slope: np.ndarray
    value_error: float
    slope_error: float
    outlet_error: float


def _exact_slope(s: Settings, z: np.ndarray, xi1: np.ndarray, xi2: np.ndarray) -> np.ndarray:
    """d xi2[0]/dz of the exact steady profile (g/l per m): the steady balance ``(F/A) xi2' = K2 phi`` in plug flow;
    with dispersion, second-order differences of the boundary-value solution on ``z``."""
    if s.Dax > 0:
        return np.gradient(xi2[0], z, edge_order=2)
    net = network_of(s)
    return (net.K2 @ net.rates(xi1, xi2))[0] / (s.F0 / net.A)


def interpolant_step(s: Settings) -> InterpolantStep:
    """Step 2 for the settings ``s`` (read through :func:`lesson_settings`).

    The nodal values are the discrete steady state of the collocation at F0 and Sin0 (the state the spectrum is
    taken at, :func:`~fbr_core.experiment.runner.spectrum_of`); the polynomial of degree p + 1 through them is
    evaluated by the scheme's Lagrange basis, its derivative as the polynomial through the derivative matrix's
    values at the nodes (exact: a polynomial of degree p).
    """
    ls = lesson_settings(s)
    system = system_of(ls)
    scheme = system.scheme
    _, xi2_nodes = system.unpack(np.asarray(spectrum_of(ls).x_steady))
    values = xi2_nodes[0]
    inlet = float(inlet_at_rest(ls)[0])
    if ls.Dax > 0:
        inlet = float(scheme.dispersive_inlet_weights() @ values)
    nodal = np.concatenate(([inlet], values))
    z = np.linspace(0.0, ls.H, PROFILE_POINTS)
    L = scheme.interpolation_matrix(z)
    nodal_slope = scheme.full_matrix @ nodal
    interpolant, slope = L @ nodal, L @ nodal_slope
    xi1, xi2 = steady_profile_of(ls, z)
    exact, exact_slope = xi2[0], _exact_slope(ls, z, xi1, xi2)
    return InterpolantStep(component=network_of(ls).flowing[0], z_nodes=scheme.nodes.copy(), nodal=nodal,
                           nodal_slope=nodal_slope, z=z,
                           interpolant=interpolant, slope=slope, exact=exact, exact_slope=exact_slope,
                           value_error=float(np.max(np.abs(interpolant - exact))),
                           slope_error=float(np.max(np.abs(slope - exact_slope))),
                           outlet_error=float(interpolant[-1] - exact[-1]))


# ---------------------------------------------------------------- 3. the spectrum as p grows

@dataclass(frozen=True)
class SpectrumStep:
    """The spectrum of the collocation at (alpha, beta) for p = 1 .. p_max.

    Attributes
    ----------
    p : int
        The settings' p.
    ps : ndarray (p_max,) int
        1 .. p_max.
    max_real : ndarray (p_max,)
        Largest real part of each p's eigenvalues, 1/h (NaN where the discrete steady state was not found).
    stable : ndarray (p_max,) bool
        Each p's verdict (:attr:`~fbr_core.analysis.stability.Spectrum.stable`).
    eigenvalues : ndarray complex
        The eigenvalues at the settings' p, 1/h (empty when its steady state was not found).
    largest_stable : int or None
        The largest p such that every p' <= p is stable (None when p = 1 is not).
    failures : dict
        p -> why its spectrum is missing.
    """

    p: int
    ps: np.ndarray
    max_real: np.ndarray
    stable: np.ndarray
    eigenvalues: np.ndarray
    largest_stable: int | None
    failures: dict

    @property
    def current_stable(self) -> bool:
        """The verdict at the settings' p."""
        return bool(self.stable[self.p - 1])


def spectrum_step(s: Settings, p_max: int = P_MAX) -> SpectrumStep:
    """Step 3: :func:`~fbr_core.experiment.runner.spectrum_of` of the lesson's collocation for p = 1 .. max(p_max,
    p), each at its own discrete steady state (F0, Sin0)."""
    ls = lesson_settings(s)
    top = max(int(p_max), ls.p)
    max_real, stable, failures, current = np.full(top, np.nan), np.zeros(top, bool), {}, np.array([], complex)
    for k in range(1, top + 1):
        try:
            sp_ = spectrum_of(replace(ls, p=k))
        except STEP_FAILURES as exc:
            failures[k] = str(exc)
            continue
        max_real[k - 1], stable[k - 1] = sp_.max_real, sp_.stable
        if k == ls.p:
            current = np.array(sp_.eigenvalues)
    unstable = np.flatnonzero(~stable)
    largest = int(unstable[0]) if unstable.size else top
    return SpectrumStep(p=ls.p, ps=np.arange(1, top + 1), max_real=max_real, stable=stable, eigenvalues=current,
                        largest_stable=largest or None, failures=failures)


# ---------------------------------------------------------------- 4. the work-precision chart

def fd_grid_schemes() -> tuple[str, ...]:
    """The finite-difference schemes of the study whose grid of equal error the chart marks (registry order)."""
    return tuple(name for name in FD_SCHEMES if name in bench.study_methods())


def study_rows(path: str | Path) -> list[bench.BenchRow]:
    """The rows of a work-precision study written by ``fbr bench --json`` (a JSON list of
    :class:`~fbr_core.studies.bench.BenchRow` fields)."""
    rows = json.loads(Path(path).read_text())
    return [bench.BenchRow(**{"elements": None, **row}) for row in rows]


@dataclass(frozen=True)
class ChartStep:
    """The lesson's collocation on the work-precision chart of the study.

    Attributes
    ----------
    case : Case
        The collocation (p, alpha, beta) as a row of the study.
    row : BenchRow
        It measured now on the study's experiment (scenario fig3): error against the study's reference
        (dimensionless relative RMS of S_out) and seconds of one simulation (the study's median when the study
        has the row, so that the point sits among lines timed alike; else the median measured now); no numbers
        when unstable.
    timed : str
        "study" or "now": where ``row.seconds`` comes from.
    equal : dict
        scheme -> ``(N, seconds)``: the grid of the study's rows of that finite-difference scheme with the same
        error, by log-log interpolation between the two rows that bracket it (:func:`~fbr_core.studies.bench.
        equivalent_fd`); None when no pair does.
    fd_rows : dict
        scheme -> its rows in the study (``(N, error, seconds)`` of each, increasing N).
    """

    case: bench.Case
    row: bench.BenchRow
    equal: dict
    fd_rows: dict
    timed: str = "now"


def chart_step(s: Settings, rows, repeats: int = 3) -> ChartStep:
    """Step 4: the settings' p, alpha, beta measured on the study's experiment (:func:`~fbr_core.studies.bench.
    run_case`, ``repeats`` timed runs), and the study's finite-difference grids of the same error.

    The error is always measured now; the seconds are the study's when it has the row (a time measured now, beside
    a server's other work, is not comparable with the study's lines)."""
    ls = lesson_settings(s)
    case = bench.Case("collocation", p=ls.p, alpha=float(ls.alpha), beta=float(ls.beta))
    row = bench.run_case(case, bench.base_settings(), repeats=repeats)
    same = [r for r in rows if (r.method, r.p, r.alpha, r.beta, r.elements) == ("collocation", row.p, row.alpha,
                                                                                row.beta, None)]
    timed = "now"
    if row.error is not None and same and same[0].seconds is not None:
        row, timed = replace(row, seconds=same[0].seconds), "study"
    equal = {k: (bench.equivalent_fd(rows, row, k) if row.error is not None else None) for k in fd_grid_schemes()}
    fd_rows = {k: sorted((r.N, r.error, r.seconds) for r in rows if r.method == k and r.error is not None)
               for k in fd_grid_schemes()}
    return ChartStep(case=case, row=row, equal=equal, fd_rows=fd_rows, timed=timed)


# ---------------------------------------------------------------- the whole lesson

@dataclass(frozen=True)
class Lesson:
    """The four steps of the lesson for one setting (a step is None while it is not computed)."""

    settings: Settings
    nodes: NodesStep
    interpolant: InterpolantStep | None = None
    spectra: SpectrumStep | None = None
    chart: ChartStep | None = None


def lesson(s: Settings, rows, repeats: int = 3) -> Lesson:
    """Every step of the lesson for the settings ``s`` and the study's ``rows`` (:func:`study_rows`)."""
    ls = lesson_settings(s)
    return Lesson(ls, nodes_step(ls.p, ls.alpha, ls.beta), interpolant_step(ls), spectrum_step(ls),
                  chart_step(ls, rows, repeats))


def _number(x) -> float | None:
    return None if x is None or not np.isfinite(x) else float(x)


def lesson_numbers(les: Lesson) -> dict:
    """The numbers the lesson shows, as plain JSON values (what the view prints and an exported notebook checks).

    Keys: ``nodes`` (dimensionless), ``value_error`` (g/l), ``slope_error`` (g/l per m), ``outlet_error`` (g/l),
    ``max_real`` (1/h, per p from 1), ``stable`` (per p), ``largest_stable_p``, ``error`` (relative RMS),
    ``equal_N`` (scheme -> N of equal error or None).  The chart's seconds are measurements and are left out.
    """
    out = {"p": les.nodes.p, "alpha": les.nodes.alpha, "beta": les.nodes.beta, "nodes": les.nodes.nodes.tolist()}
    if les.interpolant is not None:
        it = les.interpolant
        out.update(value_error=it.value_error, slope_error=it.slope_error, outlet_error=it.outlet_error)
    if les.spectra is not None:
        sp_ = les.spectra
        out.update(max_real=[_number(x) for x in sp_.max_real], stable=[bool(x) for x in sp_.stable],
                   largest_stable_p=sp_.largest_stable)
    if les.chart is not None:
        out.update(error=_number(les.chart.row.error),
                   equal_N={k: (None if v is None else v[0]) for k, v in les.chart.equal.items()})
    return out
