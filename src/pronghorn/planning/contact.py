"""Contact events: early and late touchdown from the schedule, the foot force and its velocity.

A swinging foot is declared down early when, in the second half of its swing, the
estimated normal force exceeds ``force_on`` while its speed is small (the ground came
sooner than planned: stop swinging). A foot the schedule puts down is declared down
only once that evidence appears — or, at the scheduled instant, when it is within
``clearance_tol`` of the estimated terrain, slow, and feels at least ``force_off`` (it
arrived where the ground is expected); until then it is ``late`` and keeps reaching
down, until a force says it found the ground or it has waited ``max_late_ticks`` (then
it is put down anyway, so the gait cannot stall on a foot hanging over a hole).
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

    force_on: float = 30.0  # N
    force_off: float = 10.0  # N
    speed_max: float = 0.3  # m/s, a landing foot has nearly stopped
    early_phase: float = 0.5  # earliest swing phase for an early touchdown
    off_ticks: int = 5
    clearance_tol: float = 0.015  # m, at the scheduled touchdown
    confirm_ticks: int = 1  # ticks of contact evidence before a touchdown ...
    # ... in a row, or within this many ticks for a late foot held up (``blocked``) at the expected
    # ground's height (below confirm_ticks: in a row)
    confirm_window: int = 1
    arrive_force: float = 10.0  # N, the force an on-time arrival needs (at least force_off)
    max_late_ticks: int = 200


class ContactDetector:
    """Per-foot contact state machine."""

    def __init__(self, feet: list[str], params: DetectorParams | None = None) -> None:
        self.params = params or DetectorParams()
        if not self.params.force_on > self.params.force_off >= 0:
            raise ValueError("contact thresholds need force_on > force_off >= 0")
        if self.params.confirm_ticks < 1:
            raise ValueError("confirm_ticks must be >= 1")
        if max(self.params.confirm_window, self.params.confirm_ticks) > 32:  # (the core's 32-bit window)
            raise ValueError("confirm_window and confirm_ticks must be at most 32 ticks")
        self.state = dict.fromkeys(feet, ContactState.STANCE)
        self._low = dict.fromkeys(feet, 0)
        self._late = dict.fromkeys(feet, 0)
        self._evidence = dict.fromkeys(feet, 0)  # the last ticks held at the ground, newest in bit 0
        self._run = dict.fromkeys(feet, 0)  # consecutive ticks of evidence
        self.max_late_ticks = self.params.max_late_ticks  # the planner sets it per gait

    def update(
        self,
        foot: str,
        scheduled_stance: bool,
        swing_phase: float,
        force_n: float,
        speed: float,
        clearance: float | None = None,
        blocked: bool = False,
    ) -> ContactState:
        """Advance one foot by one tick and return its state.

        Args:
            foot: Foot name.
            scheduled_stance: Whether the gait schedule wants the foot down now.
            swing_phase: Progress of the swing in [0, 1] (ignored in stance).
            force_n: Estimated normal contact force [N].
            speed: Estimated foot speed [m/s].
            clearance: Estimated height of the foot above the terrain estimate [m]
                (``None``: force evidence only).
            blocked: The foot stays above its reaching-down reference by more than the
                planner's blocking depth: something stops it (kinematic contact evidence,
                independent of the force estimate).
        """
        if foot not in self.state:
            raise KeyError(f"unknown foot '{foot}' (valid: {', '.join(self.state)})")
        if not (np.isfinite(force_n) and np.isfinite(speed) and np.isfinite(swing_phase)):
            raise ValueError("contact detector inputs must be finite")
        if clearance is not None and not np.isfinite(clearance):
            raise ValueError("contact detector inputs must be finite")
        p = self.params
        slow = speed <= p.speed_max
        touching = (force_n >= p.force_on or blocked) and slow
        # arrival at the expected ground counts only with some force: the terrain estimate
        # can be above the ground (a plane through feet on a ramp and before it is above the
        # ramp's foot), and a foot declared down in the air drops and slides (measured)
        arrived = (
            clearance is not None and abs(clearance) <= p.clearance_tol and slow and force_n >= p.arrive_force
        )
        s = self.state[foot]
        # touchdown evidence must last confirm_ticks: a single noisy force sample of a foot
        # above a mis-estimated crest declared it down 6 cm in the air (measured)
        evidence = touching or (arrived and scheduled_stance)
        # consecutive ticks of any evidence, or ticks within the window of a foot held up at the
        # expected ground's height (blocked there: kinematic evidence, whose force flickers as it
        # slides)
        held = blocked and slow and clearance is not None and abs(clearance) <= p.clearance_tol
        window = max(p.confirm_window, p.confirm_ticks)
        self._evidence[foot] = ((self._evidence[foot] << 1) | int(held)) & ((1 << window) - 1)
        self._run[foot] = self._run[foot] + 1 if evidence else 0
        confirmed = self._run[foot] >= p.confirm_ticks or self._evidence[foot].bit_count() >= p.confirm_ticks
        if s in (ContactState.STANCE, ContactState.LOST):
            if not scheduled_stance:
                s = ContactState.SWING  # lift-off follows the schedule
                self._evidence[foot] = self._run[foot] = 0  # a swing's evidence is its own
            elif force_n < p.force_off:
                self._low[foot] += 1
                if self._low[foot] >= p.off_ticks:
                    s = ContactState.LOST
            else:
                self._low[foot] = 0
                s = ContactState.STANCE
        elif s == ContactState.SWING:
            if touching and confirmed and swing_phase >= p.early_phase:
                s = ContactState.STANCE  # early touchdown
            elif scheduled_stance:
                s = ContactState.STANCE if confirmed else ContactState.LATE
                self._late[foot] = 0
        elif s == ContactState.LATE:
            self._late[foot] += 1
            if confirmed or self._late[foot] >= self.max_late_ticks:
                s = ContactState.STANCE
            elif not scheduled_stance:
                s = ContactState.SWING  # its next swing began before it found the ground
        if s == ContactState.STANCE and self.state[foot] != ContactState.STANCE:
            self._low[foot] = 0
        self.state[foot] = s
        return s

    def lose(self, foot: str) -> None:
        """The foot's foothold gave way under it in stance: late again, reaching for the ground.

        Its next touchdown needs fresh evidence (the core's ``ContactDetector.lose``).
        """
        if foot not in self.state:
            raise KeyError(f"unknown foot '{foot}' (valid: {', '.join(self.state)})")
        self.state[foot] = ContactState.LATE
        self._late[foot] = self._low[foot] = self._run[foot] = self._evidence[foot] = 0

    def in_contact(self, foot: str) -> bool:
        """Whether the foot should be in the controller's contact set."""
        return self.state[foot] == ContactState.STANCE
