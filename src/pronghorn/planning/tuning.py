"""The gaits' tuning: timing, swing gains and the velocities each is good for.

One place for the robot program (``pronghorn.modes.walking``) and the ``walk``/``trot``
scenarios, which take their defaults from here.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from pronghorn.model.scaling import Similarity
from pronghorn.planning.footstep import VelocityLimits
from pronghorn.planning.gait import GAITS, Gait

__all__ = ["GaitTuning", "GAIT_TUNING", "gait_tuning", "make_gait"]


@dataclass(frozen=True)
class GaitTuning:
    """A gait's schedule, swing tracking and command limits."""

    period: float = 0.0
    duty: float = 1.0
    step_height: float = 0.0
    swing_kp: float = 400.0  # acceleration-level swing-foot gains
    swing_kd: float = 40.0
    horizontal_end: float = 0.85  # the swing's horizontal travel ends at this fraction
    limits: VelocityLimits = VelocityLimits(vx=0.0, vy=0.0, wz=0.0)


GAIT_TUNING = {
    "stand": GaitTuning(),
    # measured: a static walk commanded 0.3 m/s fell after 3 s; turning in place it fell at 0.2
    # and 0.3 rad/s (flat ground, after 5 s) and turned 370° at 0.15 (issue 15: a search turns)
    "static_walk": GaitTuning(2.4, 0.9, 0.06, 400.0, 40.0, 0.85, VelocityLimits(vx=0.15, vy=0.08, wz=0.15)),
    # a trot's 0.225 s swings need stiffer tracking: at 400/40 its feet landed moving sideways and
    # slipped 30-45 mm, at 900/60 up to 21 mm, at 1600/80 up to 9 mm
    "trot": GaitTuning(0.5, 0.55, 0.08, 1600.0, 80.0, 0.7, VelocityLimits(vx=0.5, vy=0.2, wz=0.5)),
}


def gait_tuning(name: str, robot=None) -> GaitTuning:
    """The gait ``name``'s tuning for ``robot``, scaled by its size (``model.scaling``).

    The reference robot's when ``robot`` is None; ValueError when ``name`` is unknown.
    """
    if name not in GAIT_TUNING:
        raise ValueError(f"unknown gait '{name}' (valid: {', '.join(GAIT_TUNING)})")
    g = GAIT_TUNING[name]
    if robot is None or name == "stand":
        return g
    s = Similarity.of(robot)
    return replace(
        g,
        period=s.scale("time", g.period),
        step_height=s.scale("length", g.step_height),
        swing_kp=s.scale("stiffness", g.swing_kp),
        swing_kd=s.scale("damping", g.swing_kd),
        limits=VelocityLimits(
            vx=s.scale("speed", g.limits.vx),
            vy=s.scale("speed", g.limits.vy),
            wz=s.scale("rate", g.limits.wz),
        ),
    )


def make_gait(name: str, robot=None) -> Gait:
    """The gait ``name`` with its tuned timing for ``robot`` (ValueError when unknown)."""
    g = gait_tuning(name, robot)
    if name == "stand":
        return GAITS["stand"]()
    return GAITS[name](period=g.period, duty=g.duty, step_height=g.step_height)
