"""``Walking``: the base velocity the operator or a mission commands, through the planner's gaits.

The command is rate limited (``ACCEL``/``DECEL``), the gait starts when a velocity is commanded
and the robot stands once idle (``STAND_AFTER_S``); a gait's limits and swing gains
(``planning.tuning``) apply from the instant it takes over.
"""

from __future__ import annotations

import numpy as np

from pronghorn.planning.gait import GAITS
from pronghorn.planning.locomotion import LocomotionPlanner
from pronghorn.planning.tuning import gait_tuning, make_gait

__all__ = ["Walking", "make_planner", "ACCEL", "DECEL", "STAND_AFTER_S"]

ACCEL = np.array([0.5, 0.5, 1.0])  # base acceleration limit of the commands [m/s², m/s², rad/s²]
DECEL = np.array([2.0, 2.0, 3.0])  # ... when slowing down (an expired command stops in < 0.5 s)
# the command and its ramp at zero this long: stand, at the gait's next four-feet phase. A trot in
# place sways the base (0.05-0.1 m/s): the watchdog settled in 0.86-0.91 s (seeds 0-9) with 0.05 s,
# 1.22-1.3 s with 0.2 s, 1.5-1.8 s with 1.0 s after the unramped command. A static walk keeps
# stepping for 1 s, which brings the feet back under the base (standing at once left them where
# the walk stopped, and the operator's three-legged press on the course missed the button).
STAND_AFTER_S = {"trot": 0.05, "static_walk": 1.0}


def make_planner(robot, ctrl, kin, q0: np.ndarray, base_gains) -> LocomotionPlanner:
    """The locomotion planner at the estimated start q0, standing, with the base task gains."""
    planner = LocomotionPlanner(robot, ctrl, kin, q0, make_gait("static_walk", robot))
    for name in ("base", "base_rot"):
        ctrl.set_task_gains(planner.tasks[name], *base_gains)
    planner.request_gait(GAITS["stand"]())  # standing until a velocity is commanded
    return planner


class Walking:
    """The planner driven by a base velocity command (see the module docstring)."""

    def __init__(self, body) -> None:
        self.body = body
        self.walk_gait = "static_walk"  # what a velocity command walks with
        self.ramped = np.zeros(3)
        self._gait = ""
        self._t_moving = -np.inf

    def set_gait(self, name: str) -> None:
        """The gait to walk with (``stand``: stay standing); ValueError when unknown."""
        gait = make_gait(name, self.body.robot)
        self.walk_gait = name
        sched = self.body.planner.sched
        if name == "stand" or (sched.pending or sched.gait).name != "stand":
            self.body.planner.request_gait(gait)

    def gait_settled(self, name: str) -> bool:
        """No gait change pending, and the gait is ``name`` (or the stand it waits in)."""
        sched = self.body.planner.sched
        return sched.pending is None and sched.gait.name in (name, "stand")

    @property
    def gait_name(self) -> str:
        """The gait running, or the one it changes to."""
        sched = self.body.planner.sched
        return (sched.pending or sched.gait).name

    def stop(self) -> None:
        """Forget the ramp (after a stop the base starts again from rest)."""
        self.ramped = np.zeros(3)

    def update(self, now: float, t: float, q, v, target: np.ndarray, stopped: bool) -> None:
        """Ramp toward ``target``, start or stop the gait, and run the planner this tick."""
        body = self.body
        planner = body.planner
        gait = planner.sched.gait.name
        if gait != self._gait:  # switched (at an all-feet-down instant): its limits and gains
            self._gait = gait
            g = gait_tuning(gait, body.robot)
            planner.limits = g.limits
            if gait != "stand":
                kp, kd = np.full(6, g.swing_kp), np.full(6, g.swing_kd)
                for leg in body.legs:
                    body.ctrl.set_task_gains(planner.tasks[leg], kp, kd)
                planner.params.horizontal_end = g.horizontal_end
        target = np.asarray(target, dtype=float)
        ramped = np.array(_ramp(target.tolist(), self.ramped.tolist(), body.control_rate))
        if not stopped:
            self._auto_gait(target, ramped, now)
        self.ramped = ramped
        planner.set_command(*ramped)
        planner.update(t, body.dt, q, v)

    def _auto_gait(self, cmd: np.ndarray, moving: np.ndarray, now: float) -> None:
        """Walk when a velocity is commanded, stand once idle.

        Idle: neither ``cmd`` nor the ramped command the planner follows (``moving``) has been
        non-zero for ``STAND_AFTER_S``.
        """
        current = self.gait_name
        commanded = any(c != 0.0 for c in cmd.tolist())
        if commanded or any(c != 0.0 for c in moving.tolist()):
            self._t_moving = now
        if commanded:
            if current == "stand" and self.walk_gait != "stand":
                planner = self.body.planner
                planner.request_gait(make_gait(self.walk_gait, self.body.robot))
                admitted = (planner.sched.pending or planner.sched.gait).name
                if admitted != self.walk_gait:  # the friction estimate's care: the operator is told
                    self.body.warnings.append(
                        f"{self.walk_gait} refused on the friction estimate {planner.grip.mu:.2f}: {admitted}"
                    )
        elif current != "stand" and now - self._t_moving > STAND_AFTER_S.get(current, 1.0):
            self.body.stand()


_ACCEL, _DECEL = ACCEL.tolist(), DECEL.tolist()


def _ramp(target: list[float], ramped: list[float], rate: float) -> list[float]:
    """One tick of the rate limit (``DECEL`` while slowing, else ``ACCEL``), on Python floats.

    The same operations as the NumPy form (``ramped + clip(target - ramped, -step, step)``), so
    the same values bit for bit, without the cost of six calls on 3-vectors.
    """
    out = []
    for tg, r, up, down in zip(target, ramped, _ACCEL, _DECEL, strict=True):
        step = (down if abs(tg) < abs(r) else up) / rate
        out.append(r + min(max(tg - r, -step), step))
    return out
