"""``press_stance``: the hip moved so that a press is inside the leg's joint range (issue 20, 0.50 m).

The geometry is the E-stop's on ANYmal C, from the hip on three legs (the stance the mode takes
at the stop): the press's front point 0.40 and 0.50 m above the floor. Checked against the leg's
own forward kinematics and the URDF's joint limits, not against the function's own search.
"""

import numpy as np
import pytest

from pronghorn.model import load_robot
from pronghorn.scenarios.leg_ik import LegFK, full_stretch, other_knee_ik, press_stance

# the front point from the three-legged hip (base frame, level base) [m], as estop's setup sees it
FRONT_040 = np.array([0.549, 0.146, -0.062])
FRONT_050 = np.array([0.558, 0.146, 0.038])
J_LIFT = np.array([0.08, 0.65, -1.38])  # the lifted foot's joints


@pytest.fixture(scope="module")
def leg():
    robot = load_robot("anymal_c")
    fk = LegFK(robot, "LF")
    k = robot.leg_joints("LF")
    straight, reach = full_stretch(fk, robot.q_stand[k])
    lo, hi = robot.position_limit
    return fk, straight, reach, (lo[k], hi[k])


def test_a_press_already_in_range_moves_nothing(leg):
    fk, straight, _, limits = leg
    offset, j = press_stance(fk, np.zeros(3), FRONT_040, J_LIFT, straight, limits)
    assert np.array_equal(offset, np.zeros(3))
    assert np.linalg.norm(fk(j) - FRONT_040) < 1e-3


def test_a_press_beyond_the_abduction_limit_moves_the_hip_into_range(leg):
    fk, straight, _, (lo, hi) = leg
    # the problem: from where the hip is, the front point needs abduction beyond its limit
    assert other_knee_ik(fk, FRONT_050, J_LIFT, straight)[0] > hi[0]
    offset, j = press_stance(fk, np.zeros(3), FRONT_050, J_LIFT, straight, (lo, hi))
    assert np.any(offset != 0.0) and 0.0 <= offset[2] <= 0.06 and abs(offset[1]) <= 0.05
    moved = FRONT_050 - offset
    # the leg reaches the point from the moved hip (its own FK), as far away as before, with
    # every joint 0.1 rad inside its range and the knee on the other side of the stretched leg
    assert np.linalg.norm(fk(j) - moved) < 1e-3
    assert abs(np.linalg.norm(moved) - np.linalg.norm(FRONT_050)) < 1e-9
    assert np.all(j >= lo + 0.1) and np.all(j <= hi - 0.1)
    assert np.sign(j[2] - straight) != np.sign(J_LIFT[2] - straight)


def test_an_unreachable_press_raises(leg):
    fk, straight, reach, limits = leg
    far = np.array([reach + 0.1, 0.146, 0.0])
    with pytest.raises(RuntimeError, match="no stance within"):
        press_stance(fk, np.zeros(3), far, J_LIFT, straight, limits)
