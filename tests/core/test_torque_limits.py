"""The contact QPs plan torques inside the effort limits, so step 6 never clamps a solved tick.

A solution on a torque bound is exact only to the solver's tolerance and to round-off: a course
run (seed 4, the trot turn) had one tick clamped 7.4e-13 N m over the 80 N m limit, counted as a
clipped torque though the QP had met its limit. The QPs now plan within 1e-4 N m of the limits.
"""

import numpy as np
import pytest

from pronghorn.control import make_controller

FEET = ["LF", "LH", "RF", "RH"]
MARGIN = 1e-4  # WholeBodyController::kPlanMargin [N m]


@pytest.mark.parametrize(
    ("offset", "status"),
    [
        (np.array([0.0, 0.0, 0.45]), "OK"),  # a base pulled up 0.45 m: the hard QP on its bounds
        (np.array([0.3, 0.0, 0.0]), "QP_RELAXED"),  # pulled 0.3 m forward: the relaxed QP on them
    ],
)
def test_a_qp_on_its_torque_bounds_is_not_clamped(robot, offset, status):
    ctrl = make_controller(robot)
    task = ctrl.add_task("base", [True] * 6, 1)
    q, v = np.zeros(19), np.zeros(18)
    q[2], q[6] = 0.52, 1.0
    q[7:] = robot.q_stand
    target = q[:3] + offset
    ctrl.set_task_reference(task, target, np.array([0.0, 0, 0, 1]), np.zeros(6), np.zeros(6))
    ctrl.set_contacts(FEET)
    assert ctrl.compute(q, v).name == status
    planned = np.abs(np.asarray(ctrl.tau_m) + np.asarray(ctrl.tau_c))
    limit = robot.effort_limit
    assert np.max(planned - limit) > -2.0 * MARGIN  # a limit is active: the case under test
    assert np.all(planned <= limit - 0.5 * MARGIN)  # ... planned inside it, by the margin
    assert not ctrl.saturated
    np.testing.assert_array_equal(ctrl.tau, np.asarray(ctrl.tau_m) + np.asarray(ctrl.tau_c))
