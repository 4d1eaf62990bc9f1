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

Up or down a ramp steeper than ``LEAN_DEG`` the base is lowered. Its CoM stands h·tan θ downhill
of the point h above the ground along the normal, and at 30° a base 0.5 m up must lean 0.29 m back
over its feet (0.23 m at 25°): the climb fell at the ramp's foot on 10 of 10 seeds, its third
stance foot unloading to 0 N while a hind foot swung. With the height scaled by tan 25°/tan θ
(``lean_height``; 0.81 at 30°), approached at 0.1 m/s as the fore feet's steps find the ramp, 7 of
10 climbed (measured, the operator's friction bound at 0.8; lowered to 0.84 from the start, 8 of 10).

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

__all__ = ["SteepGround", "STEEP_DEG", "LEAN_DEG", "careful_walk", "lean_height"]

STEEP_DEG = (18.0, 15.0)  # the careful walk over the first slope [°]; the gait it replaced under the second
CYCLE = 1.25  # the careful walk's cycle against the walk it replaces
SWING = 1.875  # ... its swings (0.24 s to 0.45 s for the tuned walk)
LIMITS = VelocityLimits(vx=0.08, vy=0.04, wz=0.1)  # the reference robot's, on steep ground
MIN_DUTY = 0.76  # a static walk keeps three feet down (gait.py: duty ≥ 0.75)
LEAN_DEG = 25.0  # on steeper ground the base is lowered, its CoM's lean kept at this slope's [°]
LEAN_MIN = 0.75  # ... to at most this fraction of its height


def lean_height(deg: float) -> float:
    """The base's height on ground ``deg`` steep, as a fraction of its height on flat ground.

    Above ``LEAN_DEG`` the CoM's downhill lean h·tan θ is kept at its ``LEAN_DEG`` value, down to
    ``LEAN_MIN``.
    """
    if deg <= LEAN_DEG:
        return 1.0
    return max(LEAN_MIN, math.tan(math.radians(LEAN_DEG)) / math.tan(math.radians(min(deg, 89.0))))


def _steepest(normals) -> tuple[float, np.ndarray]:
    """The steepest of upward unit ``normals``: (its slope [°], it)."""
    n = min(normals, key=lambda m: float(m[2]))
    return math.degrees(math.acos(min(max(float(n[2]), -1.0), 1.0))), n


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
        return _steepest(normals)

    def lean_slope(self) -> float:
        """The steepest ground under the feet's latest footholds [°], the base's height is set for.

        The plane's, each foot's normal, and where a foot's normal is in doubt at a bend, what its
        own step measured: just onto a ramp the plane through all four feet and a normal between
        both sides read 12-21° of a 30° ramp, its steps 30°.
        """
        p = self.planner
        normals = [np.asarray(p.terrain.plane.normal, dtype=float), *p.foot_normal.values()]
        normals += [pair[0] for pair in p.normal_pair.values() if pair is not None]
        return _steepest(normals)[0]

    def judge(self) -> None:
        """At a touchdown: the base's height for the slope, and the walk for going down it.

        The careful walk going down steep ground, the walk it replaced off it. Going down: the
        steepest surface falls along the commanded motion (its normal leans that way). While the
        command is zero the judgement of the walk stands.
        """
        self.planner._core.set_height_scale(lean_height(self.lean_slope()))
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
