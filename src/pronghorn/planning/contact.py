"""Contact events: early and late touchdown from the schedule, the foot force and its velocity.

A swinging foot is declared down early when, in the second half of its swing, the
estimated normal force exceeds ``force_on`` while its speed is small (the ground came
sooner than planned: stop swinging). A foot the schedule puts down is declared down
only once that evidence appears; until then it is ``late`` and keeps reaching down.
A stance foot whose force stays below ``force_off`` for ``off_ticks`` is reported as
lost (slipped off an edge), so the planner can react.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np

__all__ = ["ContactDetector", "ContactState", "DetectorParams"]


class ContactState(Enum):
    """What the detector believes about one foot."""

    SWING = "swing"
    STANCE = "stance"
    LATE = "late"  # scheduled down, no contact yet: keep reaching down
    LOST = "lost"  # was in stance, force vanished


@dataclass(frozen=True)
class DetectorParams:
    """Thresholds (hysteresis: force_on > force_off)."""

    force_on: float = 40.0  # N
    force_off: float = 10.0  # N
    speed_max: float = 0.3  # m/s, a landing foot has nearly stopped
    early_phase: float = 0.5  # earliest swing phase for an early touchdown
    off_ticks: int = 5


class ContactDetector:
    """Per-foot contact state machine."""

    def __init__(self, feet: list[str], params: DetectorParams | None = None) -> None:
        self.params = params or DetectorParams()
        if not self.params.force_on > self.params.force_off >= 0:
            raise ValueError("contact thresholds need force_on > force_off >= 0")
        self.state = dict.fromkeys(feet, ContactState.STANCE)
        self._low = dict.fromkeys(feet, 0)

    def update(
        self, foot: str, scheduled_stance: bool, swing_phase: float, force_n: float, speed: float
    ) -> ContactState:
        """Advance one foot by one tick and return its state.

        Args:
            foot: Foot name.
            scheduled_stance: Whether the gait schedule wants the foot down now.
            swing_phase: Progress of the swing in [0, 1] (ignored in stance).
            force_n: Estimated normal contact force [N].
            speed: Estimated foot speed [m/s].
        """
        if foot not in self.state:
            raise KeyError(f"unknown foot '{foot}' (valid: {', '.join(self.state)})")
        if not (np.isfinite(force_n) and np.isfinite(speed) and np.isfinite(swing_phase)):
            raise ValueError("contact detector inputs must be finite")
        p = self.params
        touching = force_n >= p.force_on and speed <= p.speed_max
        s = self.state[foot]
        if s in (ContactState.STANCE, ContactState.LOST):
            if not scheduled_stance:
                s = ContactState.SWING  # lift-off follows the schedule
            elif force_n < p.force_off:
                self._low[foot] += 1
                if self._low[foot] >= p.off_ticks:
                    s = ContactState.LOST
            else:
                self._low[foot] = 0
                s = ContactState.STANCE
        elif s == ContactState.SWING:
            if touching and swing_phase >= p.early_phase:
                s = ContactState.STANCE  # early touchdown
            elif scheduled_stance:
                s = ContactState.STANCE if touching else ContactState.LATE
        elif s == ContactState.LATE:
            if touching:
                s = ContactState.STANCE
        if s == ContactState.STANCE and self.state[foot] != ContactState.STANCE:
            self._low[foot] = 0
        self.state[foot] = s
        return s

    def in_contact(self, foot: str) -> bool:
        """Whether the foot should be in the controller's contact set."""
        return self.state[foot] == ContactState.STANCE
