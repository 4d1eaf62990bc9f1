"""``Prone``: lie on the prongs, push with both fore legs, stand up (``planning.prone.ProneMode``)."""

from __future__ import annotations

import numpy as np

from pronghorn.planning.prone import ProneMode, ProneRefused, PushStroke

__all__ = ["Prone"]


class Prone:
    """Requests to lie down, push ``strokes`` times and stand up, run on the ``ProneMode``."""

    def __init__(self, body) -> None:
        self.body = body
        self.mode = ProneMode(body.robot, body.ctrl, body.kin, body.planner.tasks)
        self.strokes_left = 0
        self.stand_after = False  # stand up once the strokes are done
        self._stroke = None
        self.pending = False  # lie down once standing still
        self.strokes_done = 0
        self.refusal = ""
        self.failed = ""  # why the last request ended without its strokes
        self._lay = False

    @property
    def active(self) -> bool:
        """Whether the robot is lying down, prone, or rising."""
        return self.mode.state != "stand"

    @property
    def idle(self) -> bool:
        """Standing, with no request waiting."""
        return not self.active and not self.pending

    def request(self, strokes: int, stand_after: bool) -> None:
        """Lie down (when standing still), push ``strokes`` times, then stand up if asked.

        Raises ProneRefused on a robot without prongs.
        """
        if self.mode.refusal:
            raise ProneRefused(self.mode.refusal)
        self.pending = not self.active
        self.strokes_left += strokes
        self.stand_after = stand_after

    def update(self, t: float, q: np.ndarray, v: np.ndarray) -> bool:
        """Run the prone mode this tick; False when the planner has the robot."""
        body, mode = self.body, self.mode
        if self.pending and not self.active:
            if body.safety.stopped:
                self.pending = False
            elif body.start_when_standing(self, lambda: mode.lie_down(t, q, v, body.legs), ProneRefused, v):
                self.pending, self.failed, self._lay = False, "", False
        if not self.active:
            return False
        mode.update(t, body.dt, q, v)
        self._lay = self._lay or mode.state == "prone"
        if mode.state == "rise" and not self._lay and self.strokes_left:
            self.failed, self.strokes_left = "the prongs never touched the ground: stood up again", 0
        if mode.state == "prone":
            self._prone_tick(t)
        if not self.active:  # standing again: the planner takes over
            body.stand()
        return True

    def _prone_tick(self, t: float) -> None:
        if self.body.safety.stopped:
            self.strokes_left, self._stroke, self.stand_after = 0, None, True
        if self._stroke is not None or self.strokes_left > 0:
            self._stroke = self._stroke or PushStroke(self.mode)
            if self._stroke.step(t):
                self._stroke, self.strokes_left = None, self.strokes_left - 1
                self.strokes_done += 1
        elif self.stand_after:
            self.mode.stand_up()
            self.stand_after = False
