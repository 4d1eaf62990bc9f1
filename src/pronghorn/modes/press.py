"""``Press``: press a target the robot sees (a marker) with a fore foot, on three legs."""

from __future__ import annotations

import numpy as np

from pronghorn.geometry import min_jerk
from pronghorn.planning.manipulation import ManipulationRefused

__all__ = ["Press"]


class Press:
    """Press the target at ``marker`` with the teleoperation foot (the robot's manipulator), on three legs.

    The foot goes on straight min-jerk lines: to 5 cm in front of the target, in along the
    target's axis ``depth`` beyond its face, holds until the eq. 12 force along the axis has been
    over ``force_n`` for 0.2 s (or 2.5 s), and back the same way; then the foot is put down.
    ``perceive(marker)`` gives the target's face point and axis in the estimated world frame (the
    robot's map: detected in the camera's frames, carried by the estimator), or None; ``why(marker)``
    says why not. The foot is lifted only once the map has the target (the robot stands still
    looking for it up to ``LOOK_S``), or the press fails with the map's reason: it never presses
    at a guessed place.
    """

    RADIUS = 0.03  # the foot sphere [m]
    LOOK_S = 4.0  # standing still, the camera looks this long for a target not in the map [s]

    def __init__(
        self, body, mode, perceive, marker: str, depth: float = 0.04, force_n: float = 15.0, why=None
    ) -> None:
        self.body, self.mode, self.perceive = body, mode, perceive
        self.why = why or (lambda marker: f"marker '{marker}' not in view")
        self.marker, self.depth, self.force_n = marker, depth, force_n
        self.state = "waiting"  # waiting | lifting | pressing | returning | done | failed
        self.pressed = False
        self.peak_force_n = 0.0
        self.reason = ""
        self._t_still = None
        self._plan = None

    @property
    def finished(self) -> bool:
        """Done or failed."""
        return self.state in ("done", "failed")

    def cancel(self, why: str) -> None:
        """Fail a press that has not started; put the foot back down if it has."""
        if self.state == "waiting":
            self.state, self.reason = "failed", why
        elif not self.finished:
            self.mode.stop()

    def update(self, t: float, q: np.ndarray, v: np.ndarray) -> bool:
        """Run the press this tick; False when the planner has the robot."""
        body, mode = self.body, self.mode
        if self.state == "waiting" and not self._start(t, q, v):
            return False
        if self.finished:
            return False
        mode.update(t, body.dt, q, v)
        if body.safety.stopped and not mode._stop_requested:
            mode.stop()
        if mode.state == "manipulate" and self.state == "lifting":
            self._plan = self._make_plan(t)
            if self._plan is None:
                self.state, self.reason = "returning", self.why(self.marker)
                mode.stop()
            else:
                self.state = "pressing"
        if mode.state == "manipulate" and self.state == "pressing":
            self._follow(t)
        if mode.state == "stand" and self.state in ("pressing", "returning", "lifting"):
            self.state = "done" if self.pressed else "failed"
            self.reason = self.reason or ("" if self.pressed else "no press force felt")
            body.stand()
        return True

    def _start(self, t: float, q: np.ndarray, v: np.ndarray) -> bool:
        """Stand still for 0.8 s, then lift the foot; whether the press has started."""
        body = self.body
        if body.safety.stopped:
            self.state, self.reason = "failed", "stopped"
            return False
        if not body.standing(v):
            body.stand()
            self._t_still = None
            return False
        self._t_still = t if self._t_still is None else self._t_still
        seen = self.perceive(self.marker)  # (the camera looks while the robot settles)
        if t - self._t_still < 0.8:  # settle on four feet first
            return False
        if seen is None:
            if t - self._t_still >= 0.8 + self.LOOK_S:
                self.state, self.reason = "failed", self.why(self.marker)
            return False
        out_of_reach = self._out_of_reach(q, v, seen[0])
        if out_of_reach:
            self.state, self.reason = "failed", out_of_reach
            return False
        try:
            self.mode.start(t, q, v, body.legs)
        except ManipulationRefused as why:
            self.reason = str(why)
            return False
        self.state = "lifting"
        return True

    def _out_of_reach(self, q: np.ndarray, v: np.ndarray, face: np.ndarray) -> str:
        """Why the foot cannot reach the target's face from this stand ("" when it can)."""
        body, foot = self.body, self.mode.foot
        body.kin.compute(q, v)
        hip = np.array(body.kin.frame_pose(body.robot.hip_frame(foot))[0])
        far = float(np.linalg.norm(face - hip)) - self.RADIUS
        reach = body.robot.leg_reach[foot]
        if far <= reach:
            return ""
        why = f"the target is out of reach: {far:.2f} m from the {foot} foot's hip"
        return f"{why}, its leg reaches {reach:.2f} m"

    def _make_plan(self, t: float):
        seen = self.perceive(self.marker)
        if seen is None:
            return None
        face, axis = seen
        touch = face - axis * self.RADIUS  # the sphere's centre touching the target's face
        start = self.mode.target_p.copy()
        front = touch - axis * 0.05
        press = touch + axis * self.depth
        return dict(
            phase="in",
            t0=t,
            axis=axis,
            press=press,
            over=None,
            legs={
                "in": [(2.0, start, front), (0.3, front, front), (1.5, front, press)],
                "back": [(1.2, press, front), (0.3, front, front), (2.0, front, start), (0.3, start, start)],
            },
        )

    def _follow(self, t: float) -> None:
        plan, mode = self._plan, self.mode
        # eq. 12 is the force on the foot: the target pushes back against the axis
        raw = -float(np.dot(mode.force_estimate(), plan["axis"]))
        # eq. 12 is noisy sample by sample (the estop scenario measured 50-70 % at the press):
        # the press is judged on the estimate low-passed over 0.1 s
        plan["f"] = f = plan.get("f", 0.0) + (raw - plan.get("f", 0.0)) / (0.1 * self.body.control_rate)
        self.peak_force_n = max(self.peak_force_n, f)
        s = t - plan["t0"]
        if plan["phase"] == "hold":  # held in until the force says it is pressed (or 2.5 s)
            target = plan["press"]
            if f >= self.force_n:
                plan["over"] = t if plan["over"] is None else plan["over"]
                self.pressed = self.pressed or t - plan["over"] >= 0.2
            else:
                plan["over"] = None
            if self.pressed or s >= 2.5:
                plan["phase"], plan["t0"] = "back", t
        else:
            target, finished = _along(plan["legs"][plan["phase"]], s)
            if finished and plan["phase"] == "in":
                plan["phase"], plan["t0"] = "hold", t
            elif finished:
                mode.stop()
                self.state = "returning"
        try:
            mode.set_target(target, mode.target_R)
        except ValueError as why:
            self.reason = str(why)
            mode.stop()
            self.state = "returning"


def _along(legs, s: float) -> tuple[np.ndarray, bool]:
    """The point at time s along min-jerk straight lines [(duration, from, to), ...]; and if past them."""
    for duration, a, b in legs:
        if s <= duration:
            x, _, _ = min_jerk(s, 0.0, duration)
            return a + x * (b - a), False
        s -= duration
    return legs[-1][2], True
