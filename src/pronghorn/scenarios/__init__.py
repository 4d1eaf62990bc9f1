"""Scenario registry: every scenario of docs/SCENARIOS.md that exists today."""

from __future__ import annotations

from pronghorn.scenarios.base import Scenario


def _registry() -> dict[str, type[Scenario]]:
    from pronghorn.scenarios.circle import Circle
    from pronghorn.scenarios.estop import EStop
    from pronghorn.scenarios.orca import Orca
    from pronghorn.scenarios.prong import Prong, Prong2
    from pronghorn.scenarios.push_box import PushBox
    from pronghorn.scenarios.stand import Stand
    from pronghorn.scenarios.teleop import Haptic
    from pronghorn.scenarios.terrain import Bridge, Slope, SlopeTrot
    from pronghorn.scenarios.walk import Trot, Walk

    return {
        s.name: s
        for s in (
            Stand,
            Circle,
            Prong,
            Prong2,
            Walk,
            Trot,
            Slope,
            SlopeTrot,
            Bridge,
            Haptic,
            EStop,
            PushBox,
            Orca,
        )
    }


def scenario_names() -> list[str]:
    """Registered scenario names."""
    return sorted(_registry())


def get_scenario(name: str) -> Scenario:
    """A fresh scenario instance; ``ValueError`` listing the valid names if unknown."""
    reg = _registry()
    if name not in reg:
        raise ValueError(f"unknown scenario '{name}' (valid: {', '.join(sorted(reg))})")
    return reg[name]()
