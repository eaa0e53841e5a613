"""The reference solution for a dispersive bed (``Dax > 0``): upwind2 on doubled grids, Richardson-extrapolated.

The characteristics solver (:mod:`fbr_core.solvers.characteristics`) shifts
plug flow exactly and refuses ``Dax > 0``.  With dispersion the profiles are
smooth for t > 0, and upwind2 with its dispersion operator
(:meth:`~fbr_core.spatial.finite_differences.FiniteDifferences.dispersion`)
is second order in space, so the outlet of the grid with spacing h is
``S_h = S + c h^2 + O(h^3)`` and the Richardson combination
``R(h) = (4 S_{h/2} - S_h) / 3`` removes the h^2 term.

* **Grids.** N = :data:`N_START` (400), then doubled: 800, 1600, ... up to
  :data:`N_MAX` (6400).  From the third grid on, every new grid gives a new
  extrapolation ``R_k`` from the two finest grids; the estimated error is the
  relative RMS over the output times of ``R_k - R_{k-1}`` (the change of the
  extrapolation when the grids are halved: since ``R`` converges at about
  third order, about 7 times the error of ``R_{k-1}``, a conservative bound on
  that of ``R_k``).  The grids are doubled until it is at most the target
  (:data:`TARGET`, 1e-6); if N_MAX is reached first, :class:`SimulationError`
  names Dax, Pe and the estimate reached.  N is a multiple of 100, so the 101
  points of the profile grid are grid nodes on every level (no interpolation
  error in the profiles).
* **Start.** Every grid starts from its own discrete steady state (the
  reactor at rest, as the methods of the work-precision study): at rest the
  discrete steady states converge to the exact one at order 2, and there is
  no start transient.  The Sin step of the Figs 3-4 experiment (5 -> 6 g/l at
  5 h) does not spoil the order: at Pe = 10 the successive differences of
  S_out over (0, 80] h are 7.36e-5, 1.92e-5, 4.90e-6 (N = 200/400, 400/800,
  800/1600: ratios 3.84, 3.92, order 1.94, 1.97); at Pe = 100 the asymptotic
  range starts later: 5.89e-4, 2.17e-4, 6.51e-5, 1.77e-5 (ratios 2.72, 3.33,
  3.67 up to N = 3200: the outlet layer Dax/v = 0.01 m is resolved from
  N ~ 1000 on).
* **Time.** LSODA at ``rtol`` = :data:`RTOL` (1e-10), ``atol`` = :data:`ATOL`
  (1e-13 g/l), so that the time error is far below the space error: at
  Pe = 10 the extrapolation from N = 800/1600 moves by 3.1e-10 g/l at most
  (relative RMS 2.3e-10) when the tolerances go to 1e-12 / 1e-15.
* **Measured.** The estimates, the observed orders and the wall times at
  Pe = 10 and 100 on the Figs 3-4 experiment, and the agreement with
  collocation on elements and with the closed form of
  :func:`fbr_core.model.dispersion.first_order_outlet` before the step:
  benchmarks/results/design_notes.md, "The dispersive reference".
* **Profiles.** upwind2's profile reads the feed at z = 0; the reference's
  reads the bed side of Danckwerts' jump instead (:func:`_bed_side`), as
  collocation's does.

The result is a :class:`~fbr_core.results.SimulationResult` on the N_START
grid: its node values are the extrapolation of the two finest grids' values
at those nodes, its profiles on ``z_fine`` the extrapolation of theirs; it is
cached by the settings it reads (the model, the bed, the inputs and the
horizon).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np

from fbr_core.errors import InputError, SimulationError
from fbr_core.experiment.build import initial_state, inputs_of, system_of
from fbr_core.experiment.keys import input_keys, model_keys
from fbr_core.experiment.settings import Settings
from fbr_core.model.dispersion import peclet
from fbr_core.results import SimulationResult
from fbr_core.solvers.open_loop import simulate

__all__ = ["DispersiveReference", "dispersive_reference", "reference_key", "TARGET", "N_START", "N_MAX",
           "RTOL", "ATOL", "SCHEME"]

#: largest estimated relative RMS error of S_out accepted
TARGET = 1e-6
#: the first grid, and the largest (the grids double from one to the other)
N_START, N_MAX = 400, 6400
#: LSODA tolerances of every grid's run (relative; g/l)
RTOL, ATOL = 1e-10, 1e-13
#: the second-order scheme extrapolated
SCHEME = "upwind2"


@dataclass(frozen=True)
class DispersiveReference:
    """The extrapolated reference and what it is worth.

    Attributes
    ----------
    result : SimulationResult
        On the N_START grid, label "upwind2 Richardson N=a/b".
    grids : tuple of int
        Every grid run, coarsest first.
    error : float
        Estimated relative RMS error of ``result.S_out`` (dimensionless; see the module docstring).
    order : float
        Observed order of upwind2 on the three finest grids, ``log2(|S_N - S_2N| / |S_2N - S_4N|)`` (RMS).
    differences : tuple of float
        Relative RMS of S_out between successive grids.
    seconds : float
        Wall time of the whole computation, s.
    """

    result: SimulationResult
    grids: tuple
    error: float
    order: float
    differences: tuple
    seconds: float

    @property
    def label(self) -> str:
        """One line: the grids extrapolated and the estimated error."""
        return f"{self.result.label} (estimated error {self.error:.1e})"


def reference_key(s: Settings) -> Settings:
    """The settings the reference reads (model, bed, inputs, horizon), every other one at its default.

    Equal keys give the same reference (the key of :func:`dispersive_reference`'s cache).
    """
    keys = dict.fromkeys((*model_keys(s), *input_keys(s)))
    return replace(Settings(), **{k: getattr(s, k) for k in keys}, method=SCHEME, init="discrete")


def dispersive_reference(s: Settings, target: float = TARGET) -> DispersiveReference:
    """The reference of the open-loop experiment of ``s`` (flow held at F0) for ``Dax > 0``.

    Raises
    ------
    InputError
        For ``Dax = 0`` (the characteristics solver is the reference of plug flow).
    SimulationError
        When the estimate does not reach ``target`` by N_MAX (names Dax, Pe and the estimate).
    """
    if not s.Dax > 0:
        raise InputError("Dax", s.Dax, "> 0 for the dispersive reference (for plug flow the reference is "
                         "method=characteristics)")
    return _cached(reference_key(s), float(target))


@lru_cache(maxsize=2)  # a result of 250 h holds about 40 MB
def _cached(key: Settings, target: float) -> DispersiveReference:
    start = time.perf_counter()
    grids, outlets, last, extrapolations = [], [], [], []
    error, N = np.inf, N_START
    while True:
        level = _level(key, N)
        grids.append(N)
        outlets.append(level["S_out"])
        last = [*last[-1:], level]  # the two finest grids are all an extrapolation reads
        if len(last) == 2:
            extrapolations = [*extrapolations[-1:], _combine(*last)]
        if len(extrapolations) == 2:
            error = _relative_rms(extrapolations[1]["S_out"] - extrapolations[0]["S_out"], extrapolations[1]["S_out"])
        if error <= target:
            break
        if 2 * N > N_MAX:
            raise _not_reached(key, grids, error, target)
        N *= 2
    diffs = tuple(_relative_rms(a - b, b) for a, b in zip(outlets[:-1], outlets[1:]))
    seconds = time.perf_counter() - start
    return DispersiveReference(result=_result(key, grids, extrapolations[1], error, seconds), grids=tuple(grids),
                               error=float(error), order=float(np.log2(diffs[-2] / diffs[-1])), differences=diffs,
                               seconds=seconds)


def _not_reached(key: Settings, grids, error: float, target: float) -> SimulationError:
    Pe = peclet(key.F0, key.A, key.H, key.Dax)
    return SimulationError(
        f"the dispersive reference for Dax = {key.Dax:g} m^2/h (Pe = {Pe:.4g}) reaches an estimated error of "
        f"{error:.2g} on N = {grids[-2]}/{grids[-1]}, above {target:g}, and its grids stop at N = {N_MAX}; "
        "a shorter horizon or a smaller Pe is within reach")


def _relative_rms(d, ref) -> float:
    return float(np.sqrt(np.mean(np.asarray(d) ** 2)) / np.mean(np.asarray(ref)))


def _level(key: Settings, N: int) -> dict:
    """One grid's run: S_out, and the node values at the N_START nodes and the profiles on z_fine (a result)."""
    s = replace(key, N=int(N))
    system = system_of(s)
    res = simulate(system, inputs_of(s), initial_state(s, system), s.t_end, s.dt_out, rtol=RTOL, atol=ATOL)
    idx = np.arange(N // N_START - 1, N, N // N_START)  # z = k H / N_START on this grid
    pair = (res.fixed_profile, _bed_side(res, key.Dax * key.A, key.H / N))
    small = replace(res, xi1=res.xi1[:, :, idx].copy(), xi2=res.xi2[:, :, idx].copy(),
                    nodes=np.linspace(0.0, key.H, N_START + 1), profiles=lambda: pair, signals={})
    return {"S_out": res.S_out.copy(), "result": small}


def _bed_side(res: SimulationResult, Dax_A: float, dz: float) -> np.ndarray:
    """The flowing profiles with the value inside the bed at z = 0+ (not the feed, which upwind2's profile reads).

    Danckwerts' ``F (u0 - u_in) = Dax A u'(0+)`` with ``u'(0+) ~ (-3 u0 + 4 u1 - u2) / (2 dz)`` (second order, so
    the extrapolation keeps its order there too), solved for u0.
    """
    flowing = res.flowing_profile.copy()
    F = np.asarray(res.F, float)[:, None]
    u1, u2 = res.xi2[:, :, 0], res.xi2[:, :, 1]
    flowing[:, :, 0] = (F * res.inlet + Dax_A * (4.0 * u1 - u2) / (2.0 * dz)) / (F + 1.5 * Dax_A / dz)
    return flowing


def _combine(coarse: dict, fine: dict) -> dict:
    """Richardson's (4 fine - coarse) / 3 of S_out, the node values and the profiles of two grids."""
    a, b = coarse["result"], fine["result"]

    def r(u, v):
        return (4.0 * v - u) / 3.0

    prof = (r(a.fixed_profile, b.fixed_profile), r(a.flowing_profile, b.flowing_profile))
    return {"S_out": r(coarse["S_out"], fine["S_out"]),
            "result": replace(b, xi1=r(a.xi1, b.xi1), xi2=r(a.xi2, b.xi2), profiles=lambda: prof)}


def _result(key: Settings, grids, extrapolation: dict, error: float, seconds: float) -> SimulationResult:
    label = f"{SCHEME} Richardson N={grids[-2]}/{grids[-1]}"
    return replace(extrapolation["result"], label=label,
                   info={"method": "richardson", "grids": tuple(grids), "error_estimate": error,
                         "rtol": RTOL, "atol": ATOL, "wall_time": seconds})
