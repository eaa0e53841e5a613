"""The control benchmark of the fixed bed, protocol ``fbr-bench-1``: plant, loop, warm-up and scoring window.

Every number of the protocol is a constant here; the page
``docs/explanation/benchmark.md`` states the same protocol in words.  The
scenarios (their inlet, setpoint, plant and analyser schedules) are the CSV
files of :mod:`fbr_core.benchmark.scenarios`; the scores are
:mod:`fbr_core.benchmark.scores`.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["VERSION", "TS", "S_STAR0", "NOISE_FRACTION", "NOISE_STD", "DELAY", "SEED", "F0", "FMIN", "FMAX", "RATE",
           "SIN0", "KD0", "WARMUP", "BAND", "PECLET", "Plant", "PLANTS", "plant_dispersion_for", "loop_settings",
           "REFERENCE_PI", "QUICK_N", "QUICK_HOURS"]

#: the protocol's name: results of another version are not comparable
VERSION = "fbr-bench-1"

#: sampling period of every controller and of the analyser, h
TS = 0.5
#: the nominal setpoint of the outlet COD, g/l (the plug-flow bed's own outlet at F0, Sin0 is 0.2489 g/l)
S_STAR0 = 0.25
#: the analyser's noise as a fraction of S_STAR0: Gaussian, standard deviation NOISE_FRACTION * S_STAR0
NOISE_FRACTION = 0.02
#: the analyser's noise standard deviation on every reading, g/l
NOISE_STD = NOISE_FRACTION * S_STAR0
#: the analyser's delay, h: the sample at t_k shows the bed at t_k - DELAY
DELAY = 0.5
#: the seed of the analyser's noise: every controller sees the same noise sequence
SEED = 1
#: the nominal flow (the bed's rest state, the open loop's flow, the pump's flow before t = 0), m^3/h
F0 = 0.002
#: the pump's bounds, m^3/h
FMIN, FMAX = 0.0, 0.01
#: the pump's rate limit, m^3/h per h: |F_k - F_{k-1}| <= RATE * TS
RATE = 0.004
#: the nominal inlet COD, g/l
SIN0 = 5.0
#: the bed's nominal death rate of the biomass, 1/h (the digester preset's kd)
KD0 = 0.05
#: the warm-up, h: the run starts at the bed's steady state at F0, SIN0 and is scored from WARMUP on
WARMUP = 48.0
#: the band around the setpoint counted by the "time outside" score: |S_out - S*| > BAND * S*
BAND = 0.05
#: the Péclet number of the dispersive plant, Pe = (F0/A) H / Dax
PECLET = 50.0

#: the coarse plant of ``--quick`` (a smoke test of the machinery, not the protocol): cells of upwind2
QUICK_N = 60
#: ``--quick``: every scenario cut at this many hours after the warm-up
QUICK_HOURS = 24.0


@dataclass(frozen=True)
class Plant:
    """One plant of the benchmark.

    Attributes
    ----------
    name : str
        Its short name in the tables ("plug", "Pe50").
    description : str
        One line for the protocol's page.
    peclet : float
        Its Péclet number (inf: plug flow).
    """

    name: str
    description: str
    peclet: float


#: the benchmark's plants: the faithful upwind2 plant on 400 cells in plug flow, and with dispersion at Pe = 50
PLANTS = (
    Plant("plug", "upwind2 on N = 400 cells, plug flow (the faithful plant of the paper's experiments)", float("inf")),
    Plant("Pe50", f"upwind2 on N = 400 cells with axial dispersion at Pe = {PECLET:g}", PECLET),
)


def plant_dispersion_for(peclet: float, A: float, H: float, F: float = F0) -> float:
    """The axial dispersion Dax (m^2/h) of Péclet number ``peclet`` at flow F (m^3/h): Dax = (F/A) H / Pe.

    The inverse of :func:`fbr_core.model.dispersion.peclet`; 0 for plug flow (Pe = inf).  ``A`` in m^2, ``H`` in m.
    """
    return 0.0 if peclet == float("inf") else (F / A) * H / peclet


#: the reference PI of the benchmark, Kp in m^3/h per g/l, Ti in h.  The paper's Fig. 8 gains (Kp = 0.1, Ti = 2 h,
#: the ``pi`` defaults) drive the faithful plant unstable; these were the best of six hand trials of a 200-h run
#: with an inlet step 5 -> 6 g/l on the plug-flow plant (Kp = 0.03 and 0.01 with Ti from 4 to 50 h were unstable
#: or drifting); chosen, not optimised.
REFERENCE_PI = {"Kp": 0.002, "Ti": 5.0}


def loop_settings(plant: Plant, t_end: float, A: float = 0.02, H: float = 1.0, quick: bool = False) -> dict:
    """The settings overrides of the benchmark's loop on ``plant`` for a run of ``t_end`` h.

    The controller's model is the settings' default (the paper's collocation p = 4); the plant is upwind2 on
    400 cells (``quick``: :data:`QUICK_N`), its dispersion that of the plant's Péclet number.
    """
    return dict(plant="upwind2", plant_N=QUICK_N if quick else 400, plant_Dax=plant_dispersion_for(plant.peclet, A, H),
                init="exact", Ts=TS, Fmin=FMIN, Fmax=FMAX, noise=NOISE_STD, delay=DELAY, seed=SEED, F0=F0, Sin0=SIN0,
                Sin1=SIN0, kd=KD0, S_star0=S_STAR0, t_end=float(t_end), dt_out=0.1)
