"""The paper's experiments as named scenarios (Dochain, Babary & Tali-Maamar 1992, §5).

Each scenario is a full :class:`~fbr_core.settings.Settings`: the defaults
(the paper's model values) plus the overrides listed here.  ``fbr simulate
--scenario NAME --set KEY=VALUE`` applies further overrides on top.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from .settings import InputError, Settings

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
    )
}


def scenario_settings(name: str, overrides: dict | None = None) -> Settings:
    """Settings of scenario ``name`` with ``overrides`` applied; an unknown name raises InputError."""
    if name not in SCENARIOS:
        raise InputError("--scenario", name, "one of " + ", ".join(SCENARIOS))
    return SCENARIOS[name].settings(**(overrides or {}))
