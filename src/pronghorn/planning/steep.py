"""Steep ground: down a steep ramp a static walk slows its swings and its stride, its base glides.

Going down a ramp steeper than ``STEEP_DEG``, the walk's swings and stride are slower and its
base glides to each new terrain estimate.

A swing throws its leg's reaction at the base, and in a static walk the three stance feet hold
the base with the CoM a few centimetres inside their triangle. On a steep ramp they hold it near
their friction limit too. Measured on ANYmal, walking down a 25° ramp with the tuned walk (a 2.4-s
cycle, 0.24-s swings over a 0.24-m stride at 0.1 m/s): while a fore foot swung, the third stance
foot unloaded to 0 N, the other two ran at the friction pyramid's limit, and the robot fell on
10 of 10 seeds, each time just past the crest, where the terrain estimate stepped by 1.5-2.5° at
each touchdown and the base's reference with it. The careful walk has 0.45-s swings in a 3.0-s
cycle and at most 0.08 m/s (the same 0.24-m stride), and its base's tilt and height glide to a
new estimate with their rates fed forward (``LocomotionCore.terrain_glide``): 20 of 20 seeds
came down, the stance feet slipping 2.3-13.6 mm. Either alone: the careful walk 1 of 6, the
glide 0 of 4. Going up, the glide made the 25° climb fall on 1-2 of 10 seeds (the tuned walk
with its reference taken at once: 20 of 20, 13.9-17.9 mm), so a climb keeps the tuned walk.

``STEEP_DEG``: with the glide, the tuned walk came down 22° and 23° ramps on 10 of 10 seeds with
3.6-11 mm of slip, and 24° on 6 of 6 with 13.5-20 mm. Taking over from 22°, the careful walk fell
at the ramp's foot on 1 of 10 seeds (25°), from 18° on none.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from pronghorn.model.scaling import Similarity
from pronghorn.planning.footstep import VelocityLimits
from pronghorn.planning.gait import Gait

__all__ = ["SteepGround", "STEEP_DEG", "careful_walk"]

STEEP_DEG = (18.0, 15.0)  # the careful walk over the first slope [°]; the gait it replaced under the second
CYCLE = 1.25  # the careful walk's cycle against the walk it replaces
SWING = 1.875  # ... its swings (0.24 s to 0.45 s for the tuned walk)
LIMITS = VelocityLimits(vx=0.08, vy=0.04, wz=0.1)  # the reference robot's, on steep ground
MIN_DUTY = 0.76  # a static walk keeps three feet down (gait.py: duty ≥ 0.75)


def careful_walk(gait: Gait) -> Gait:
    """The static walk ``gait`` with a longer cycle and longer swings (``CYCLE``, ``SWING``)."""
    period = gait.period * CYCLE
    duty = max(1.0 - SWING * gait.swing_time / period, MIN_DUTY)
    walk = replace(gait, period=period, duty=duty)
    # the offsets are fractions of the cycle: each leg still lifts at the end of its slot
    lift = 0.25 - (1.0 - duty)
    shift = lift - (0.25 - (1.0 - gait.duty))
    return replace(walk, offsets=tuple((o + shift) % 1.0 for o in gait.offsets))


class SteepGround:
    """The careful static walk for a ``LocomotionPlanner`` on ground steeper than ``STEEP_DEG``.

    The slope is the steepest of the terrain plane and the stance feet's surface normals (the
    fore feet find a ramp before the plane through all four does). It is judged at touchdowns,
    where those change; the gait changes at the next all-feet-down instant, the speed limit at
    once.
    """

    def __init__(self, planner) -> None:
        self.planner = planner
        self.steep = False
        self.entries = 0  # times the walk became the careful one
        s = Similarity.of(planner.robot)
        self._limits = VelocityLimits(
            vx=s.scale("speed", LIMITS.vx), vy=s.scale("speed", LIMITS.vy), wz=s.scale("rate", LIMITS.wz)
        )
        self._plain: Gait | None = None  # the walk the careful one replaced
        self._careful: Gait | None = None
        self._cache = (None, None, None)  # (limits, steep, limits on steep ground)

    def steepest(self) -> tuple[float, np.ndarray]:
        """The steepest of the terrain plane and the stance feet's normals: (slope [°], normal)."""
        p = self.planner
        normals = [np.asarray(p.terrain.plane.normal, dtype=float)]
        normals += [p.foot_normal[leg] for leg, down in zip(p.legs, p.stance_flags, strict=True) if down]
        n = min(normals, key=lambda m: float(m[2]))
        return math.degrees(math.acos(min(max(float(n[2]), -1.0), 1.0))), n

    def judge(self) -> None:
        """At a touchdown: the careful walk going down steep ground, the walk it replaced off it.

        Going down: the steepest surface falls along the commanded motion (its normal leans that
        way). While the command is zero the judgement stands.
        """
        deg, n = self.steepest()
        v = np.asarray(self.planner._core.command_velocity_world, dtype=float)[:2]
        speed = float(np.hypot(*v))
        if speed < 1e-6:
            return
        down = float(n[:2] @ v) / speed > math.sin(math.radians(STEEP_DEG[1]))
        if not self.steep and down and deg > STEEP_DEG[0]:
            self.steep = True
            self.entries += 1
        elif self.steep and not (down and deg >= STEEP_DEG[1]):
            self.steep = False
        else:
            return
        self.planner._core.terrain_glide = self.steep
        s = self.planner.sched
        current = s.pending or s.gait
        if current.name != "static_walk":
            return
        wanted = self.admit(current)
        if wanted is not current:
            self.planner.request_gait(wanted)

    def admit(self, gait: Gait) -> Gait:
        """The gait the planner runs for ``gait``.

        On steep ground a static walk's careful version, off it the walk the careful one replaced.
        """
        if gait.name != "static_walk":
            return gait
        if self.steep:
            if gait is not self._careful:
                self._plain, self._careful = gait, careful_walk(gait)
            return self._careful
        if gait is self._careful and self._plain is not None:
            return self._plain
        return gait

    def limits(self, limits: VelocityLimits) -> VelocityLimits:
        """``limits``, capped on steep ground at the careful walk's (the same object while unchanged)."""
        if self._cache[0] is not limits or self._cache[1] != self.steep:
            capped = limits
            if self.steep:
                lim = self._limits
                capped = VelocityLimits(
                    vx=min(limits.vx, lim.vx), vy=min(limits.vy, lim.vy), wz=min(limits.wz, lim.wz)
                )
            self._cache = (limits, self.steep, capped)
        return self._cache[2]
