"""Shared fixtures of the planning tests."""

import numpy as np
import pytest

from pronghorn import _core
from pronghorn.control import core_model, make_controller
from pronghorn.planning.locomotion import LocomotionPlanner


@pytest.fixture
def planner(robot):
    """A locomotion planner for ANYmal C standing at 0.54 m, with a fresh controller."""
    kin = _core.Kinematics(core_model(robot))
    q = np.zeros(19)
    q[2], q[6] = 0.54, 1.0
    q[7:] = robot.q_stand
    return LocomotionPlanner(robot, make_controller(robot), kin, q)
