"""The paper's experiments as named scenarios (Dochain, Babary & Tali-Maamar 1992, §5).

Each scenario is a full :class:`~fbr_core.experiment.settings.Settings`: the defaults
(the paper's model values) plus the overrides listed here.  ``fbr simulate
--scenario NAME --set KEY=VALUE`` applies further overrides on top.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from fbr_core.errors import InputError
from fbr_core.experiment.settings import Settings

__all__ = ["Scenario", "SCENARIOS", "scenario_settings"]


@dataclass(frozen=True)
class Scenario:
    """A named experiment: which figure it reproduces and its settings overrides."""

    name: str
    figure: str
    description: str
    overrides: dict = field(default_factory=dict)

    def settings(self, **more) -> Settings:
        return Settings.from_mapping({**self.overrides, **more})


_OPEN_LOOP = dict(Sin0=5.0, Sin1=6.0, Sin_t0=5.0, Sin_t1=5.0, t_end=80.0, dt_out=0.05, init="discrete",
                  controller="open")

#: the adaptive controller of Figs 5-8.  The paper gives lam = 2 1/h, rho(0) = 0.181 l/(g h) and
#: Z(0) = 1.59 g/l (about 10 % below the truth, 0.2009 and 1.7425), but not omega, gamma, Gamma0.
#: omega = 0.5 1/h: the filter's time constant (2 h) lies between the reference model's (1/lam = 0.5 h)
#: and the observer's (1/kd = 20 h), so the filtered regression follows the process without
#: differentiating noise.  gamma = 0.1 1/h: at steady excitation the adaptation rate Gamma Psi^2 tends to
#: gamma, a memory of 10 h, the residence time; gamma = 0 leaves a bias in rho^ because
#: the gain dies out before the slow observer (error ~ exp(-kd t)) has converged.  Gamma0 = 1: the initial
#: adaptation rate Gamma0 Psi^2 ~ 0.4 1/h once Psi ~ phi/omega has built up.  The run hardly depends on
#: these three (the sweep: benchmarks/results/design_notes.md, _ADAPTIVE).
#: The controller is continuous (Ts = 0), as in the paper's simulations.
_ADAPTIVE = dict(controller="adaptive", init="exact", lam=2.0, omega=0.5, gamma=0.1, Gamma0=1.0, rho0=0.181,
                 Z0=1.59, Ts=0.0, Fmin=0.0, Fmax=0.01)

#: the PI runs of Figs 8-9: the paper's disturbance (Sin ramp 5 -> 6 between 39 and 40 h), 200 h, from
#: the paper's initial table (init = exact), setpoint the initial outlet (0.2489 g/l).  The controller is
#: digital with Ts = 0.5 h (an online COD analyser), zero-order hold: sampled so, Fig. 9's gains turn
#: unstable after the disturbance, as in the paper (the verdicts: benchmarks/results/design_notes.md, _PI).
_PI = dict(controller="pi", init="exact", Sin0=5.0, Sin1=6.0, Sin_t0=39.0, Sin_t1=40.0, t_end=200.0,
           dt_out=0.1, Ts=0.5, Fmin=0.0, Fmax=0.01)

_FIG5 = dict(_ADAPTIVE, Sin0=5.0, Sin1=6.0, Sin_t0=99.0, Sin_t1=100.0, S_star1=0.26, S_star_t=24.0,
             t_end=250.0, dt_out=0.1)

SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario(
            "fig3", "Fig. 3",
            "Open loop, Sin step 5 -> 6 g COD/l at t = 5 h, 80 h, orthogonal collocation p = 4 with the "
            "paper's best choice alpha = 0, beta = 4 (the figure also shows alpha = beta = 0 and "
            "alpha = beta = 2: --set alpha=0 beta=0). Starts from the scheme's discrete steady state.",
            dict(_OPEN_LOOP, method="collocation", p=4, alpha=0.0, beta=4.0),
        ),
        Scenario(
            "fig4", "Fig. 4",
            "The Fig. 3 experiment with first-order upwind finite differences on N = 500 points "
            "(the figure also shows N = 50 and 200: --set N=50).",
            dict(_OPEN_LOOP, method="upwind1", N=500),
        ),
        Scenario(
            "reference", "Figs 3-4 (yardstick)",
            "The Fig. 3 experiment by the method of characteristics on N = 1600 cells, from the exact "
            "steady profile: the reference every accuracy figure is measured against.",
            dict(_OPEN_LOOP, method="characteristics", N=1600, init="exact"),
        ),
        Scenario(
            "fig5", "Fig. 5",
            "Adaptive linearizing control on the paper's 4-point model (collocation p = 4, alpha = 0, "
            "beta = 4, plant = the same model): S* from S_out(0) = 0.2489 to 0.26 g/l at t = 24 h, Sin ramp "
            "5 -> 6 g/l between 99 and 100 h, 250 h; lam = 2 1/h, rho(0) = 0.181, Z(0) = 1.59 (10 % off), "
            "omega = 0.5 1/h, gamma = 0.1 1/h, Gamma0 = 1, continuous. --set plant=upwind2 plant_N=400 "
            "runs it on a faithful plant (where the loop is unstable: see summary.md).",
            dict(_FIG5),
        ),
        Scenario(
            "fig6", "Fig. 6",
            "The Fig. 5 run; the figure shows its substrate profiles S(z) at t = 0, 40 and 250 h.",
            dict(_FIG5),
        ),
        Scenario(
            "fig7", "Fig. 7",
            "Fig. 5 with kd = 0.06 1/h inside the controller (a 20 % model error; the plant keeps 0.05).",
            dict(_FIG5, kd_ctrl=0.06),
        ),
        Scenario(
            "fig8", "Fig. 8",
            "The PI run of Fig. 8: Kp = 0.1 m^3/h per g/l, Ti = 2 h, sampled every Ts = 0.5 h, Sin ramp "
            "5 -> 6 g/l between 39 and 40 h, 200 h (sluggish but stable). The figure compares it with the "
            "adaptive controller: --set controller=adaptive.",
            dict(_PI, Kp=0.1, Ti=2.0),
        ),
        Scenario(
            "fig9", "Fig. 9",
            "PI with Kp = 0.15, Ti = 0.8 h, sampled every Ts = 0.5 h, same disturbance as Fig. 8: stable "
            "before the ramp, unstable after it (F then hits its bounds). With --set Ts=0 (continuous) the "
            "same gains are stable on this 4-point model: the instability comes from the sampling.",
            dict(_PI, Kp=0.15, Ti=0.8),
        ),
    )
}


def scenario_settings(name: str, overrides: dict | None = None) -> Settings:
    """Settings of scenario ``name`` with ``overrides`` applied; an unknown name raises InputError."""
    if name not in SCENARIOS:
        raise InputError("--scenario", name, "one of " + ", ".join(SCENARIOS))
    return SCENARIOS[name].settings(**(overrides or {}))
