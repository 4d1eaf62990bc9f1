"""``Body``: what the robot program's modes act through."""

from __future__ import annotations

import collections
from dataclasses import dataclass, field

import numpy as np

from pronghorn.model.description import RobotDescription
from pronghorn.planning.gait import GAITS
from pronghorn.planning.locomotion import LocomotionPlanner
from pronghorn.safety import SafetyLayer

__all__ = ["Body"]


@dataclass
class Body:
    """The robot's controller, kinematics, planner and safety layer, shared by the modes."""

    robot: RobotDescription
    ctrl: object  # _core.WholeBodyController
    kin: object  # _core.Kinematics
    planner: LocomotionPlanner
    safety: SafetyLayer
    control_rate: float
    warnings: collections.deque = field(default_factory=lambda: collections.deque(maxlen=8))

    @property
    def dt(self) -> float:
        """The control period [s]."""
        return 1.0 / self.control_rate

    @property
    def legs(self) -> list[str]:
        """The feet, in the description's order."""
        return [f.name for f in self.robot.feet]

    def standing(self, v: np.ndarray | None = None) -> bool:
        """On four feet in the stand gait (and, given the velocity v, with the base still)."""
        sched = self.planner.sched
        still = v is None or float(np.linalg.norm(v[0:3])) < 0.05
        return (
            sched.gait.name == "stand"
            and sched.pending is None
            and all(self.planner.stance.values())
            and still
        )

    def stand(self) -> None:
        """Ask the planner for the stand gait (at its next all-feet-down instant)."""
        self.planner.request_gait(GAITS["stand"]())

    def start_when_standing(self, owner, start, refusal: type[Exception], v=None) -> bool:
        """Call ``start()`` once standing (still, given v), else ask for the stand; whether it started.

        A start that raises ``refusal`` is retried each tick, its reason reported once.
        """
        if not self.standing(v):
            self.stand()
            return False
        try:
            start()
        except refusal as why:
            self.refused(owner, why)
            return False
        owner.refusal = ""
        return True

    def refused(self, owner, why: Exception) -> None:
        """A mode's start was refused: report the reason once (the start is retried each tick)."""
        if str(why) != owner.refusal:
            owner.refusal = str(why)
            self.warnings.append(owner.refusal)

    def height_over(self, q: np.ndarray, v: np.ndarray, points) -> float:
        """The base's height over the mean of these contact points, by the leg kinematics at (q, v).

        Computed here: while walking nothing else updates these kinematics (the feet stood where
        the robot started, and on the course's 0.5 m platform a body on the ground read 1 m high).
        """
        kin = self.kin
        kin.compute_motion(q, v)
        z = kin.frame_positions(points)[:, 2].tolist()
        return float(q[2]) - sum(z) / len(z)  # np.mean's sum, left to right, without its call cost
