"""State estimators on the sensor frame: the legged EKF, or a motion-capture base state.

Both turn a ``SensorFrame`` (and the feet the robot program trusts as stance) into the (q, v)
the planner and the controller act on, in Pinocchio conventions.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from pronghorn.estimation.ekf import LeggedEkf
from pronghorn.model.description import RobotDescription
from pronghorn.robot_io import SensorFrame

__all__ = ["EkfEstimator", "MocapEstimator"]


class EkfEstimator:
    """The legged EKF (``LeggedEkf``): one step per control tick on the frame's IMU and encoders.

    Args:
        robot: Robot description.
        control_rate: The tick rate [Hz] (the filter's step).
    """

    name = "ekf"

    def __init__(self, robot: RobotDescription, control_rate: float) -> None:
        self.ekf = LeggedEkf(robot)
        self.dt = 1.0 / control_rate
        self._state = None

    def reset(self, q: np.ndarray, v: np.ndarray) -> None:
        """Start from a known state (the robot's start pose: the odometry's origin)."""
        self.ekf.reset(q, v)
        self._state = self.ekf.state()

    def update(self, frame: SensorFrame, contacts: Sequence[bool]) -> tuple[np.ndarray, np.ndarray]:
        """One EKF step on ``frame``; the estimated (q, v)."""
        self.ekf.step(frame, contacts, self.dt)
        self._state = self.ekf.state()
        return self._state

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """The last estimate."""
        return self._state


class MocapEstimator:
    """The base state of a motion-capture system (``SensorFrame.mocap``) and the encoders.

    A lab setup for testing the whole-body controller on a known state. ``shadow``, an
    ``EkfEstimator``, is stepped alongside (for its metrics) without being acted on.
    """

    name = "mocap"

    def __init__(self, shadow: EkfEstimator | None = None) -> None:
        self.shadow = shadow
        self._state = None

    def reset(self, q: np.ndarray, v: np.ndarray) -> None:
        """Start (the shadow filter from the given state)."""
        if self.shadow is not None:
            self.shadow.reset(q, v)
        self._state = (np.asarray(q, dtype=float).copy(), np.asarray(v, dtype=float).copy())

    def update(self, frame: SensorFrame, contacts: Sequence[bool]) -> tuple[np.ndarray, np.ndarray]:
        """The frame's motion-capture base state with its joint readings."""
        if frame.mocap is None:
            raise ValueError("the sensor frame has no motion-capture state (mocap)")
        if self.shadow is not None:
            self.shadow.update(frame, contacts)
        m = frame.mocap
        self._state = (np.concatenate([m[0:7], frame.q_j]), np.concatenate([m[7:13], frame.qd_j]))
        return self._state

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """The last state."""
        return self._state
