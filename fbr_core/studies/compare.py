"""Collocation against finite differences, both against the reference solution.

One open-loop experiment (the settings' model, inputs and horizon, with the
flow held at F0) is simulated three ways: orthogonal collocation with the
settings' (p, alpha, beta), a finite-difference scheme on the settings' N
points, and the reference: the method of characteristics (the yardstick,
paper §5) for plug flow, and for axial dispersion (``Dax > 0``,
which the characteristics solver refuses) upwind2 on doubled grids,
Richardson-extrapolated to an estimated relative RMS error of S_out below
1e-6 (:mod:`fbr_core.studies.dispersive_reference`).  Errors are always
measured against the reference, never against each other, on the common
output grid.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np

from fbr_core.analysis.stability import Spectrum
from fbr_core.errors import SimulationError, SteadyStateError
from fbr_core.experiment.runner import run, spectrum_of
from fbr_core.experiment.settings import Settings
from fbr_core.results import SimulationResult
from fbr_core.spatial.base import SCHEMES
from fbr_core.studies.dispersive_reference import dispersive_reference, reference_key

__all__ = ["SchemeError", "Comparison", "open_loop_settings", "reference_settings", "reference_run", "scheme_error",
           "compare", "comparison_numbers", "REFERENCE_N", "FD_SCHEMES", "FD_FAMILY"]

#: cells of the reference grid: its outlet error against N = 1600 is about 2e-5 g/l for the Fig. 3 experiment
REFERENCE_N = 400

#: the family of the schemes the comparison sets beside collocation
FD_FAMILY = "finite differences"


class _SchemeNames:
    """Live tuple-like view of the registered schemes of one family (a scheme registered later shows up)."""

    def __init__(self, family: str):
        self.family = family

    def _names(self) -> tuple[str, ...]:
        return SCHEMES.names(lambda spec: spec.family == self.family)

    def __iter__(self):
        return iter(self._names())

    def __contains__(self, name) -> bool:
        return name in self._names()

    def __len__(self) -> int:
        return len(self._names())

    def __getitem__(self, i):
        return self._names()[i]

    def __eq__(self, other) -> bool:
        return tuple(self) == tuple(other) if isinstance(other, (tuple, list, _SchemeNames)) else NotImplemented

    __hash__ = None

    def __repr__(self) -> str:
        return repr(self._names())


#: finite-difference schemes the comparison offers: ``SCHEMES.names(where family == "finite differences")``
FD_SCHEMES = _SchemeNames(FD_FAMILY)


@dataclass(frozen=True)
class SchemeError:
    """One discretisation of the experiment, measured against the reference.

    Attributes
    ----------
    label : str
        The discretisation, e.g. "collocation p=4, alpha=0, beta=4".
    result : SimulationResult or None
        Its run; None when it was refused (unstable) or failed.
    outlet_max_error : float
        max over t of |S_out - S_out_ref|, g/l.
    outlet_rms_error : float
        Root mean square over the output grid of S_out - S_out_ref, g/l.
    profile_max_error : float
        max over t and z of |S(t, z) - S_ref(t, z)| on the fine profile grid, g/l (over z > 0 when
        ``Dax > 0``: at z = 0 the schemes give the feed or the bed side of Danckwerts' jump).
    wall_time : float
        Integration time of the run, s.
    spectrum : Spectrum or None
        Spectrum of the discretised system at its steady state (F0, Sin0).
    failure : str
        Why the run is missing (empty when it ran).
    """

    label: str
    result: SimulationResult | None
    outlet_max_error: float
    outlet_rms_error: float
    profile_max_error: float
    wall_time: float
    spectrum: Spectrum | None
    failure: str = ""


@dataclass(frozen=True)
class Comparison:
    """The reference run and each scheme measured against it."""

    reference: SimulationResult
    collocation: SchemeError
    fd: SchemeError


def open_loop_settings(s: Settings) -> Settings:
    """The settings' experiment in open loop (controller off, plant = the discretisation itself)."""
    changes = {"controller": "open"}
    names = {f.name for f in fields(Settings)}
    if "plant" in names:
        changes["plant"] = "same"
    return replace(s, **changes)


def reference_settings(s: Settings, N: int = REFERENCE_N) -> Settings:
    """The key of the reference of the settings' open-loop experiment, computed by :func:`reference_run`.

    Plug flow: characteristics on N cells from the exact profile (a run of
    its own).  ``Dax > 0``: the key of the dispersive reference
    (:func:`~fbr_core.studies.dispersive_reference.reference_key`: the
    model, the inputs and the horizon; its grids are its own, N is ignored).
    """
    if s.Dax > 0:
        return reference_key(open_loop_settings(s))
    return replace(open_loop_settings(s), method="characteristics", N=int(N), init="exact")


def reference_run(key: Settings) -> SimulationResult:
    """The reference of a :func:`reference_settings` key: ``run(key)``, or the dispersive reference for ``Dax > 0``.

    The dispersive one's label names its grids and its estimated error
    ("upwind2 Richardson N=800/1600 (estimated error 1.3e-07)").
    """
    if key.Dax > 0:
        ref = dispersive_reference(key)
        return replace(ref.result, label=ref.label)
    return run(key)


def scheme_error(s: Settings, reference: SimulationResult) -> SchemeError:
    """Run the open-loop settings ``s`` (a method-of-lines scheme) and measure it against ``reference``.

    An unstable discretisation or a solver failure is reported in
    ``failure`` (with NaN errors) instead of raised, so that the other
    scheme of a comparison still shows.
    """
    try:
        sp_ = spectrum_of(s)
    except (SteadyStateError, np.linalg.LinAlgError) as exc:
        sp_ = None
        spec_failure = str(exc)
    else:
        spec_failure = ""
    try:
        res = run(s)
    except (SimulationError, SteadyStateError, np.linalg.LinAlgError) as exc:
        label = sp_.label if sp_ is not None else s.method
        return SchemeError(label, None, np.nan, np.nan, np.nan, np.nan, sp_, str(exc) or spec_failure)
    if res.t.shape != reference.t.shape or np.max(np.abs(res.t - reference.t)) > 1e-9:
        raise ValueError("the run and the reference must share their output times (same t_end and dt_out)")
    e = res.S_out - reference.S_out
    # with dispersion the value at z = 0 is each scheme's convention (the feed for upwind, the bed side of
    # Danckwerts' jump for collocation), and it jumps with the feed: the profiles are compared over z > 0
    first = 1 if s.Dax > 0 else 0
    ep = res.flowing_profile[:, 0, first:] - reference.flowing_profile[:, 0, first:]
    return SchemeError(
        label=res.label, result=res, outlet_max_error=float(np.max(np.abs(e))),
        outlet_rms_error=float(np.sqrt(np.mean(e**2))), profile_max_error=float(np.max(np.abs(ep))),
        wall_time=float(res.info.get("wall_time", np.nan)), spectrum=sp_,
    )


def compare(s: Settings, fd_scheme: str = "upwind1", reference: SimulationResult | None = None,
            N_ref: int = REFERENCE_N) -> Comparison:
    """Collocation (p, alpha, beta of ``s``) and ``fd_scheme`` on N points against the reference.

    Parameters
    ----------
    s : Settings
        The experiment; its controller is switched off (flow F0).
    fd_scheme : str
        One of :data:`FD_SCHEMES` ("upwind1", "upwind2", or another registered finite-difference scheme).
    reference : SimulationResult, optional
        A precomputed ``reference_run(reference_settings(s, N_ref))`` (it depends only on
        the model, the inputs and the horizon, so callers may cache it).
    N_ref : int
        Cells of the characteristics grid (plug flow; the dispersive reference chooses its own grids).
    """
    if fd_scheme not in FD_SCHEMES:
        raise ValueError(f"fd_scheme must be one of {', '.join(FD_SCHEMES)}, got {fd_scheme!r}")
    base = open_loop_settings(s)
    if reference is None:
        reference = reference_run(reference_settings(s, N_ref))
    colloc = scheme_error(replace(base, method="collocation"), reference)
    fd = scheme_error(replace(base, method=fd_scheme), reference)
    return Comparison(reference=reference, collocation=colloc, fd=fd)


def comparison_numbers(collocation: SchemeError, fd: SchemeError) -> dict:
    """The numbers of a comparison's rows as plain JSON values (what the comparison view's table shows and an
    exported notebook checks): per row (``collocation``, ``fd``) its ``label``, ``outlet_max_error``,
    ``outlet_rms_error`` and ``profile_max_error`` (g/l; None when the row has no run), ``max_real`` (1/h) and
    ``stable`` (None without a spectrum); the computing times are measurements and are left out."""
    out = {}
    for key, row in (("collocation", collocation), ("fd", fd)):
        errors = {k: (float(getattr(row, k)) if row.result is not None else None)
                  for k in ("outlet_max_error", "outlet_rms_error", "profile_max_error")}
        sp_ = row.spectrum
        out[key] = {"label": row.label, **errors, "max_real": None if sp_ is None else float(sp_.max_real),
                    "stable": None if sp_ is None else bool(sp_.stable)}
    return out
