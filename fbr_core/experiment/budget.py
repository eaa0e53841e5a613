"""The work and memory a run will take, estimated from the settings alone, and refused beyond a budget.

A run is refused before it starts (an :class:`~fbr_core.errors.InputError`
naming the setting that drives the cost and what to change) rather than
found out after minutes or gigabytes.  The estimates are counts, not
seconds, so they do not depend on the machine:

* ``stored`` — floats the result holds: output rows x states;
* ``samples`` — controller samples of a sampled loop, t_end / Ts (each is
  one integration between two samples);
* ``sample_work`` — samples x states integrated per sample;
* ``reference_work`` — cells x time steps of the characteristics reference
  (its step is fixed by v dt = dz);
* ``reference_steps`` — the reference's time steps alone: each costs the
  same whatever the grid (two reaction half-steps of four rate
  evaluations), so a long run on a coarse grid is bounded by its steps, not
  by its cell-steps (the cost of a step and of a cell-step:
  ``benchmarks/results/design_notes.md``, Budget.reference_steps);
* ``dense`` — floats of the dense Jacobian whose eigenvalues the spectrum
  takes (states^2; its eigenvalues cost about states^3 operations): every
  run of a method-of-lines scheme checks the spectrum of its model (and of
  a plant of its own) first, and ``fbr spectrum`` is that spectrum.  A
  transport that couples each node only to upstream ones (upwind finite
  differences) has a block-triangular Jacobian whose eigenvalues are exact
  and O(N) (:mod:`fbr_core.analysis.stability`): its count is 0;
* ``loop_work`` — t_end x states^2 of a continuous closed loop on a plant
  whose transport couples downstream nodes (collocation, dispersion; the
  plant's spectrum is dense): BDF on it takes more steps the more states it
  has, so that an hour costs about states^2 (on an upwind plant the cost
  grows about like the states, and the count is 0);
* ``horizon_floats``, ``filter_work``, ``law_work`` — what an MPC allocates
  and solves (:class:`~fbr_core.control.mpc.DesignSize`): its horizon's
  matrices (Np^2 + Np n floats), its filter's Riccati equation ((n + 1 +
  lag)^3) and the floats its law reads at every sample, times the samples.

The measurements behind the budgets of the spectrum and of the loop (the
2-core machine, seconds of the whole command):

* the spectrum (``fbr spectrum --scenario fig3 --set elements=E``, collocation
  p = 4): 1000 states 0.9 s, 2000 3.3 s, 4000 20 s and 400 MB, 6000 62 s and
  750 MB; 40000 would need a 12.8 GB matrix.  A simulation whose spectrum is
  unstable also searches the stable p below (up to three more spectra at
  p = 4): ``fbr simulate --scenario fig3`` took 23 s at elements = 300 and
  52 s at 400 (15 s at 300 with the stable alpha = 1, beta = 0);
* a continuous loop (fig5 with alpha = 1, beta = 0, elements = E, to its
  failure at 63.6 h): 3.6 s at 500 states, 9.3 s at 1000, 35 s at 2000
  (1.4e-7 s per state^2-hour: 250 h on 2000 states, about 140 s); on an
  upwind1 plant 8 s for 4000 states (tests/app/test_app_limits.py), hence
  no count there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from fbr_core.control.base import CONTROLLERS
from fbr_core.control.mpc import (
    HORIZON_DEFAULT,
    MAX_FILTER_WORK,
    MAX_HORIZON_FLOATS,
    DesignSize,
    check_design_size,
    design_size,
)
from fbr_core.errors import InputError
from fbr_core.experiment.build import network_of, plant_as_model, state_count, system_of
from fbr_core.experiment.settings import PLANT_PREFIX
from fbr_core.spatial.base import SCHEMES

__all__ = ["Estimate", "Budget", "estimate", "check_budget", "check_spectrum_budget", "spectrum_states",
           "grid_fit", "CLI_BUDGET"]


@dataclass(frozen=True)
class Estimate:
    """Counts of one run (see the module docstring); ``dense_states`` is the order of the dense spectrum's matrix,
    ``mpc`` the size of an MPC's design (None for another controller)."""

    states: int
    rows: int
    stored: int
    samples: int
    sample_work: int
    reference_work: float
    reference_steps: float
    dense_states: int = 0
    loop_work: float = 0.0
    mpc: DesignSize | None = None
    law_work: float = 0.0

    @property
    def dense(self) -> int:
        """Floats of the dense Jacobian of the spectrum, states^2."""
        return self.dense_states**2


@dataclass(frozen=True)
class Budget:
    """Largest counts a run may reach (see the module docstring).

    Attributes
    ----------
    stored : float
        Floats of the result (4.5e7: 360 MB; a run holds about 2.5 times its result at its peak: fig4 on upwind1
        with N = 15000, 4.8e7 floats, took 32 s and 0.96 GB, with N = 20000 55 s and 1.2 GB).
    sample_work : float
        Sample-states of a sampled loop.
    reference_work, reference_steps : float
        Cell-steps and time steps of the characteristics reference.
    dense : float
        Floats of the dense Jacobian of a spectrum, states^2 (3300^2: 87 MB a matrix and about 12 s; collocation
        p = 4 up to elements = 330, and upwind2 with dispersion up to N = 1650, the dashboard's reference for
        Dax > 0 at N = 1600).
    loop_work : float
        State^2-hours of a continuous loop on a plant coupling downstream nodes (2.5e8: fig5's 250 h on 1000
        states, elements = 100, about 35 s).
    horizon_floats, filter_work : float
        An MPC's horizon matrices (floats) and the cube of its filter's states:
        :data:`~fbr_core.control.mpc.MAX_HORIZON_FLOATS`, :data:`~fbr_core.control.mpc.MAX_FILTER_WORK`.
    law_work : float
        Floats an MPC's law and update read over the run, samples x (Np n + (n + 1 + lag)^2) (1e10: about 20 s).
    """

    stored: float = 4.5e7
    sample_work: float = 5.0e7
    reference_work: float = 2.0e9
    reference_steps: float = 2.5e5
    dense: float = 3300.0**2
    loop_work: float = 2.5e8
    horizon_floats: float = MAX_HORIZON_FLOATS
    filter_work: float = MAX_FILTER_WORK
    law_work: float = 1.0e10


#: what the command line and the Python API start: at most about 1 GB at a run's peak and a minute of work
CLI_BUDGET = Budget()

#: the largest value of each integer field of a scheme the spectrum's structure is probed on (:func:`spectrum_states`)
PROBE_VALUE = 8


def spectrum_states(s) -> int:
    """The order of the dense matrix whose eigenvalues the spectrum of the settings' model takes; 0 when there is
    none (a reference solver) or when its Jacobian is block triangular (an upwind transport: O(N), exact).

    The structure is the scheme's and the dispersion's, not the grid's: it is probed on the scheme with every
    integer field at most :data:`PROBE_VALUE` (a few milliseconds), never on the grid itself.
    """
    spec = SCHEMES[s.method]
    if not spec.ode:
        return 0
    params = spec.params(s)
    small = {f.key: max(int(f.lo or 1), min(params[f.key], PROBE_VALUE)) for f in spec.fields if f.kind == "int"}
    return 0 if _triangular(s, tuple(sorted({**params, **small}.items())), s.Dax > 0) else _model_states(s)


def _triangular(s, probe: tuple, dispersive: bool) -> bool:
    """Whether the transport of ``s``'s scheme at the probe's fields (and with dispersion or not) is triangular:
    a matter of the scheme's structure alone, so remembered by it (the run's other settings play no part)."""
    key = (s.method, probe, dispersive)
    hit = _TRIANGULAR.get(key)
    if hit is None:
        try:
            hit = bool(system_of(s, **dict(probe)).transport_operator.lower_triangular)
        except Exception:  # the run itself will say what is wrong; the spectrum is counted as dense meanwhile
            hit = False
        if len(_TRIANGULAR) > 512:
            _TRIANGULAR.clear()
        _TRIANGULAR[key] = hit
    return hit


#: the structure of each probed scheme (:func:`_triangular`)
_TRIANGULAR: dict = {}


def _model_states(s) -> int:
    """ODE states of the settings' model (not of a plant of its own)."""
    net = network_of(s)
    spec = SCHEMES[s.method]
    return (net.n1 + net.n2) * int(spec.nodes(spec.params(s)))


def _own_plant(s) -> bool:
    """True for a closed loop on a plant other than its model."""
    return CONTROLLERS[s.controller].closed_loop and s.plant != "same"


def _mpc_size(s) -> DesignSize | None:
    """The size of the settings' MPC design (None for another controller or without sampling)."""
    if s.controller != "mpc" or not s.Ts > 0:
        return None
    net = network_of(s)
    return design_size(CONTROLLERS[s.controller].params(s), s.Ts, s.delay, net.n1 + net.n2)


def estimate(s) -> Estimate:
    """The counts of a run of ``s`` (settings already valid)."""
    states = state_count(s)
    rows = int(math.floor(s.t_end / s.dt_out + 1e-9)) + 2
    closed = CONTROLLERS[s.controller].closed_loop
    sampled = closed and s.Ts > 0
    samples = int(math.ceil(s.t_end / s.Ts - 1e-9)) if sampled else 0
    ref = steps = 0.0
    if not SCHEMES[s.method].ode:
        cells = states  # the grid's nodes times components, as state_count counts them
        steps = s.t_end * s.F0 / (s.A * s.H / max(1, s.N))
        ref = cells * steps
    model_dense = spectrum_states(s)
    plant_dense = spectrum_states(plant_as_model(s)) if _own_plant(s) else model_dense
    coupled = closed and not sampled and plant_dense > 0  # a continuous loop on a plant coupling downstream
    loop = s.t_end * float(states) ** 2 if coupled else 0.0
    size = _mpc_size(s)
    law = samples * float(size.sample_floats) if size is not None else 0.0
    return Estimate(states, rows, rows * states, samples, samples * states, ref, steps,
                    max(model_dense, plant_dense), loop, size, law)


def _largest(lo: int, hi: int, ok) -> int | None:
    """The largest integer v in [lo, hi] with ``ok(v)`` (``ok`` true up to some value, false beyond); None if none."""
    if not ok(lo):
        return None
    while lo < hi:
        mid = (lo + hi + 1) // 2
        lo, hi = (mid, hi) if ok(mid) else (lo, mid - 1)
    return lo


def grid_fit(s, ok, prefix: str = "") -> tuple[str | None, int | None, str]:
    """The integer field that sets the states of the settings' model, and its largest value that fits.

    The field is the scheme's integer field of the largest value (``elements``
    rather than ``p`` for collocation on elements, ``N`` for finite
    differences); the value is the largest, the other fields held, whose
    state count passes ``ok(states)`` (None when none does).  Returns
    ``(prefix + key, value, " at p = 4")``, the last the other integer
    fields held; ``(None, None, "")`` for a scheme without one.
    """
    spec = SCHEMES[s.method]
    params = spec.params(s)
    ints = [f for f in spec.fields if f.kind == "int"]
    if not ints:
        return None, None, ""
    field = max(ints, key=lambda f: params[f.key])
    net = network_of(s)

    def fits(v: int) -> bool:
        return ok((net.n1 + net.n2) * int(spec.nodes({**params, field.key: v})))

    held = ", ".join(f"{f.key} = {params[f.key]}" for f in ints if f is not field)
    fit = _largest(int(field.lo or 1), int(params[field.key]), fits)
    return prefix + field.key, fit, f" at {held}" if held else ""


def _grid_refusal(s, on_plant: bool, ok, what: str, other: str) -> InputError:
    """The refusal naming the integer field of the model (or of the plant, ``on_plant``) with its largest value
    that passes ``ok(states)``: ``what`` says what the run gives, ``other`` what else would make it lighter."""
    key, fit, held = grid_fit(plant_as_model(s) if on_plant else s, ok, PLANT_PREFIX if on_plant else "")
    if key is None:
        return InputError("method", s.method, f"{what}: a scheme on a coarser grid{other}")
    hint = f"{key} <= {fit}{held}" if fit is not None else f"a coarser grid than the smallest {key}"
    return InputError(key, getattr(s, key), f"{what}: {hint}{other}")


def check_spectrum_budget(s, budget: Budget = CLI_BUDGET) -> None:
    """Raise :class:`InputError` when the spectrum of the settings' model needs a dense matrix beyond
    ``budget.dense`` floats, naming the integer field of its grid and its largest value that fits."""
    if float(_model_states(s)) ** 2 <= budget.dense:  # small enough whatever its structure: no probe
        return
    n = spectrum_states(s)
    if float(n) ** 2 > budget.dense:
        raise _dense_refusal(s, n, budget, on_plant=False)


def _dense_refusal(s, n: int, budget: Budget, on_plant: bool) -> InputError:
    top = math.isqrt(int(budget.dense))
    what = (f"gives a dense {n} x {n} Jacobian for the spectrum ({8.0 * n * n / 1e9:.4g} GB, its eigenvalues "
            f"about n^3 operations; at most {top} states, {budget.dense * 8 / 1e6:.0f} MB)")
    return _grid_refusal(s, on_plant, lambda m: m <= top, what, "")


def _check_implicit(s, e: Estimate, budget: Budget) -> None:
    """The dense spectrum and the implicit integration of a loop (:func:`check_budget`)."""
    if e.dense > budget.dense:
        on_plant = _own_plant(s) and e.dense_states != spectrum_states(s)
        raise _dense_refusal(s, e.dense_states, budget, on_plant)
    if e.loop_work > budget.loop_work:
        top = math.sqrt(budget.loop_work / s.t_end)
        raise _grid_refusal(s, _own_plant(s), lambda m: m <= top,
                            f"gives a continuous loop on the {e.states}-state plant over t_end = {s.t_end:g} h "
                            f"({e.loop_work:.3g} state^2-hours of implicit integration, which grows with the square "
                            f"of the states; at most {budget.loop_work:.3g}, {int(top)} states)", ", or shorten t_end")


def _round_up(x: float) -> float:
    """``x`` > 0 rounded up to four significant digits (a value shown as fitting must fit)."""
    scale = 10.0 ** (math.floor(math.log10(x)) - 3)
    return math.ceil(x / scale * (1 - 1e-12)) * scale


def _check_mpc(s, e: Estimate, budget: Budget) -> None:
    """The MPC's design and law (:func:`check_budget`)."""
    size = e.mpc
    if size is None:
        return
    check_design_size(CONTROLLERS[s.controller].params(s), s.Ts, s.delay, size.components,
                      budget.horizon_floats, budget.filter_work)
    if e.law_work > budget.law_work:
        # (t_end / Ts) (horizon / Ts n + n_a^2) <= law_work: the smallest Ts, the lag held
        a, b = s.t_end * s.horizon * size.states, s.t_end * size.estimator**2
        fits = _round_up(2 * a / (math.sqrt(b * b + 4 * a * budget.law_work) - b))
        raise InputError("Ts", s.Ts, f"gives {e.samples} samples of the MPC's law, each reading "
                         f"{size.sample_floats:.3g} floats (Np = {size.samples} prediction samples of the "
                         f"{size.states}-state model; {e.law_work:.3g} floats, at most {budget.law_work:.3g}): "
                         f"Ts >= {fits:.4g} h, or shorten t_end or horizon (default {HORIZON_DEFAULT:g} h)")


def check_budget(s, budget: Budget = CLI_BUDGET) -> Estimate:
    """Raise :class:`InputError` when a run of ``s`` would exceed ``budget``; return the estimate."""
    e = estimate(s)
    if e.stored > budget.stored:
        raise InputError("dt_out", s.dt_out, f"gives {e.rows} output rows of {e.states} states "
                         f"({e.stored * 8 / 1e6:.0f} MB; at most {budget.stored * 8 / 1e6:.0f} MB): raise dt_out "
                         "or use a coarser grid")
    if e.sample_work > budget.sample_work:
        raise InputError("Ts", s.Ts, f"gives {e.samples} samples of a {e.states}-state plant over t_end = "
                         f"{s.t_end:g} h ({e.sample_work:.3g} sample-states; at most {budget.sample_work:.3g}): "
                         "raise Ts, shorten t_end or use a coarser plant")
    if e.reference_work > budget.reference_work:
        key = "A" if s.A < 1e-3 else "N"
        raise InputError(key, getattr(s, key), f"makes the characteristics reference take {e.reference_work:.3g} "
                         f"cell-steps (at most {budget.reference_work:.3g}; its step is dz A / F0): "
                         "lower N, raise A or lower F0")
    if e.reference_steps > budget.reference_steps:
        key = "A" if s.A < 1e-3 else "t_end"
        fits = s.t_end * budget.reference_steps / e.reference_steps
        raise InputError(key, getattr(s, key), f"makes the characteristics reference take {e.reference_steps:.3g} "
                         f"time steps of dz A / F0 = {s.t_end / e.reference_steps:.3g} h (at most "
                         f"{budget.reference_steps:.3g}): t_end <= {fits:.4g} h at this N, A and F0, or lower N, "
                         "raise A or lower F0")
    _check_implicit(s, e, budget)
    _check_mpc(s, e, budget)
    return e
