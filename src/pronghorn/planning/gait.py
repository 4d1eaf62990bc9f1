"""Gait scheduler: which feet are in stance, and where each swing is in its phase.

Gaits are periodic contact schedules over a cycle of ``period`` seconds:

- ``stand``: all feet down.
- ``static_walk``: one leg at a time (left hind, left fore, right hind, right
  fore), each swinging for ``(1 − duty) · period`` with ``duty ≥ 0.75`` so that
  three feet are always down; the planner shifts the base over the next support
  triangle before each lift (``lift_delay`` of every leg slot is left for that).
- ``trot``: diagonal pairs (left fore + right hind, then right fore + left hind), ``duty ≥ 0.5``.

A gait change requested at any time takes effect at the next instant when
all feet are down (``walk ↔ trot ↔ stand``), never mid-swing.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

__all__ = ["Gait", "GaitScheduler", "GAITS", "FootPhase", "swing_profile"]


@dataclass(frozen=True)
class Gait:
    """A periodic contact schedule.

    Attributes:
        name: ``stand``, ``static_walk`` or ``trot``.
        period: Cycle duration [s].
        duty: Fraction of the cycle each foot is down.
        offsets: Lift-off time of each leg as a fraction of the cycle, in role order (left fore,
            left hind, right fore, right hind: ``RobotDescription.foot_names``).
        step_height: Swing apex above the line between lift-off and touchdown [m].
    """

    name: str
    period: float
    duty: float
    offsets: tuple[float, float, float, float]
    step_height: float

    def __post_init__(self) -> None:
        if self.name not in ("stand", "static_walk", "trot"):
            raise ValueError(f"unknown gait '{self.name}' (valid: stand, static_walk, trot)")
        if not (np.isfinite(self.period) and 0.1 <= self.period <= 20.0):
            raise ValueError(f"gait period must be in [0.1, 20] s, got {self.period}")
        lowest = {"stand": 0.0, "static_walk": 0.75, "trot": 0.5}[self.name]
        if not (np.isfinite(self.duty) and lowest <= self.duty <= 1.0):
            raise ValueError(f"{self.name} duty factor must be in [{lowest}, 1], got {self.duty}")
        if not (np.isfinite(self.step_height) and 0.0 <= self.step_height <= 0.3):
            raise ValueError(f"step height must be in [0, 0.3] m, got {self.step_height}")
        if len(self.offsets) != 4 or not all(0.0 <= o < 1.0 for o in self.offsets):
            raise ValueError("gait offsets must be four fractions in [0, 1)")

    @property
    def swing_time(self) -> float:
        """Duration of one swing [s]."""
        return (1.0 - self.duty) * self.period


def _static_walk(period: float = 4.0, duty: float = 0.8, step_height: float = 0.08) -> Gait:
    # order left hind, left fore, right hind, right fore: each leg owns a quarter of the cycle;
    # it lifts at the end of its slot so the first part of the slot is left for shifting the base
    slot = 0.25
    lift = slot - (1.0 - duty)
    return Gait(
        "static_walk", period, duty, (slot + lift, 0.0 + lift, 3 * slot + lift, 2 * slot + lift), step_height
    )


def _trot(period: float = 0.5, duty: float = 0.55, step_height: float = 0.08) -> Gait:
    return Gait("trot", period, duty, (0.0, 0.5, 0.5, 0.0), step_height)


GAITS = {
    "stand": lambda **kw: Gait("stand", kw.get("period", 1.0), 1.0, (0.0, 0.0, 0.0, 0.0), 0.0),
    "static_walk": _static_walk,
    "trot": _trot,
}


@dataclass(frozen=True)
class FootPhase:
    """Schedule of one foot at a given time.

    Attributes:
        stance: Whether the schedule wants the foot down.
        swing_phase: Progress of the current swing in [0, 1) (0 when in stance).
        time_to_liftoff: Time until the next lift-off [s] (``inf`` for ``stand``).
    """

    stance: bool
    swing_phase: float
    time_to_liftoff: float


class GaitScheduler:
    """Runs a gait over time and applies gait changes only when all feet are down.

    Args:
        feet: The feet's names in role order (``RobotDescription.foot_names``): the gaits'
            offsets are in that order.
        gait: The gait at ``t0`` (default: stand).
        t0: Start of the first cycle [s].
    """

    def __init__(self, feet: Sequence[str], gait: Gait | None = None, t0: float = 0.0) -> None:
        self.feet = tuple(feet)
        self.gait = gait or GAITS["stand"]()
        self._t0 = t0
        self._pending: Gait | None = None

    def request(self, gait: Gait) -> None:
        """Ask for a gait change; it takes effect at the next all-feet-down instant."""
        if not isinstance(gait, Gait):
            raise TypeError("request() takes a Gait")
        self._pending = gait

    @property
    def pending(self) -> Gait | None:
        """The requested gait not yet in effect."""
        return self._pending

    def _cycle(self, t: float) -> float:
        return ((t - self._t0) / self.gait.period) % 1.0

    def phases(self, t: float) -> dict[str, FootPhase]:
        """Schedule of every foot at time t."""
        g = self.gait
        out = {}
        for leg, off in zip(self.feet, g.offsets, strict=True):
            if g.name == "stand" or g.duty >= 1.0:
                out[leg] = FootPhase(True, 0.0, float("inf"))
                continue
            x = (self._cycle(t) - off) % 1.0  # time since lift-off, in cycles
            swing = 1.0 - g.duty
            if x < swing:
                out[leg] = FootPhase(False, x / swing, (1.0 - x) * g.period)
            else:
                out[leg] = FootPhase(True, 0.0, (1.0 - x) * g.period)
        return out

    def all_down(self, t: float) -> bool:
        """Whether every foot is scheduled in stance at t."""
        return all(p.stance for p in self.phases(t).values())

    def update(self, t: float) -> bool:
        """Apply a pending change if all feet are down at t; returns True when it switched."""
        if self._pending is None or not self.all_down(t):
            return False
        # restart the cycle so that the new gait begins with its first slot
        self.gait, self._pending, self._t0 = self._pending, None, t
        return True

    def with_params(self, **changes) -> Gait:
        """The current gait with some parameters changed (validated), e.g. ``step_height=0.1``."""
        return replace(self.gait, **changes)


def swing_profile(
    p0: np.ndarray, p1: np.ndarray, height: float, s: float, duration: float, horizontal_end: float = 1.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Swing foot position, velocity and acceleration at phase s ∈ [0, 1].

    Horizontal and vertical travel follow a min-jerk blend from p0 to p1; the apex
    bump b(s) = 64 s³(1 − s)³ adds ``height`` at mid-swing. Both have zero velocity
    and acceleration at lift-off and touchdown, so the foot leaves and lands softly.

    Args:
        p0: Lift-off position (3,).
        p1: Touchdown position (3,).
        height: Apex height above the p0–p1 line [m].
        s: Swing phase in [0, 1] (clamped).
        duration: Swing duration [s] (for the time derivatives).
        horizontal_end: Phase at which the horizontal travel is complete (1: with the vertical).
    """
    if duration <= 0:
        raise ValueError("swing duration must be > 0")
    if not 0.0 < horizontal_end <= 1.0:
        raise ValueError("horizontal_end must be in (0, 1]")
    s = min(max(float(s), 0.0), 1.0)
    m, dm, ddm = _min_jerk(s)
    # horizontal travel ends at s = horizontal_end: the foot comes down vertically, so an
    # early contact (a step, a ramp) does not land it while it still moves sideways
    mh, dmh, ddmh = _min_jerk(min(s / horizontal_end, 1.0))
    dmh, ddmh = dmh / horizontal_end, ddmh / horizontal_end**2
    u, r = s * (1 - s), 1 - s
    b = 64 * u**3
    db = 192 * u * u * (1 - 2 * s)  # d/ds 64 s³(1 − s)³
    ddb = 64 * (6 * s * r**3 - 18 * s * s * r * r + 6 * s**3 * r)
    (x0, y0, z0), (x1, y1, z1) = p0, p1  # plain floats: this runs every control tick
    dx, dy, dz = x1 - x0, y1 - y0, z1 - z0
    T, T2 = duration, duration * duration
    pos = np.array([x0 + mh * dx, y0 + mh * dy, z0 + m * dz + b * height])
    vel = np.array([dmh * dx / T, dmh * dy / T, (dm * dz + db * height) / T])
    acc = np.array([ddmh * dx / T2, ddmh * dy / T2, (ddm * dz + ddb * height) / T2])
    return pos, vel, acc


def _min_jerk(s: float) -> tuple[float, float, float]:
    return (
        10 * s**3 - 15 * s**4 + 6 * s**5,
        30 * s**2 - 60 * s**3 + 30 * s**4,
        60 * s - 180 * s**2 + 120 * s**3,
    )
