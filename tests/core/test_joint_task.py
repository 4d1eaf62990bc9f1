"""Joint-space (posture) tasks: validation, and a top-level joint task is achieved exactly."""

import numpy as np
import pytest

from pronghorn.control import make_controller


def _three_legs(robot):
    ctrl = make_controller(robot)
    ctrl.set_contacts(["LH", "RF", "RH"])
    base = ctrl.add_task("base", [True] * 6, 1)
    q = np.zeros(19)
    q[2], q[6] = 0.54, 1.0
    q[7:] = robot.q_stand
    ctrl.set_task_reference(base, q[0:3], q[3:7], np.zeros(6), np.zeros(6))
    return ctrl, q


def test_a_top_level_joint_task_gets_its_acceleration(robot):
    ctrl, q = _three_legs(robot)
    i = ctrl.add_joint_task(["LF_HAA", "LF_HFE", "LF_KFE"], 0)
    kp, kd = 50.0, 10.0
    ctrl.set_task_gains(i, np.full(6, kp), np.full(6, kd))
    q_d = np.asarray(robot.q_stand[0:3]) + np.array([0.1, -0.2, 0.3])
    v_d, a_d = np.array([0.1, 0.0, -0.1]), np.array([1.0, -2.0, 0.5])
    ctrl.set_joint_task_reference(i, q_d, v_d, a_d)
    v = np.zeros(18)
    v[6:9] = [0.2, -0.1, 0.05]
    ctrl.compute(q, v)
    expected = a_d - kd * (v[6:9] - v_d) - kp * (q[7:10] - q_d)
    np.testing.assert_allclose(ctrl.qdd[6:9], expected, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(ctrl.task_error(i)[:3], q[7:10] - q_d)


def test_bad_joint_tasks_are_refused(robot):
    ctrl, _ = _three_legs(robot)
    with pytest.raises(ValueError, match="unknown joint"):
        ctrl.add_joint_task(["LF_XXX"], 0)
    with pytest.raises(ValueError, match="1 to 6"):
        ctrl.add_joint_task([], 0)
    i = ctrl.add_joint_task(["LF_KFE"], 2)
    with pytest.raises(ValueError, match="expected 1"):
        ctrl.set_joint_task_reference(i, np.zeros(2), np.zeros(2), np.zeros(2))
    with pytest.raises(ValueError, match="NaN"):
        ctrl.set_joint_task_reference(i, np.array([np.nan]), np.zeros(1), np.zeros(1))
    with pytest.raises(ValueError, match="joint task"):
        ctrl.set_task_reference(i, np.zeros(3), np.array([0, 0, 0, 1.0]), np.zeros(6), np.zeros(6))
    with pytest.raises(ValueError, match="joints"):
        ctrl.set_task_mask(i, [True] * 6)
