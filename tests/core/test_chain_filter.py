"""The swing level's chain filter: a leg passing its stretched knee gets smooth torques.

On three legs with the LF foot task at the top level and the base below it, the knee is swept
through the fully stretched leg (0.12 rad around straight at 2.5 rad/s) with a foot reference
that the joint path follows exactly (position, velocity J v, acceleration J̇ v). Without the
filter the top level asks the base for the radial motion the leg cannot make and the torques
jump between samples 2 ms of knee travel apart; with it they do not. Away from the stretched
leg the filter changes nothing.
"""

import numpy as np
import pytest

from pronghorn import _core
from pronghorn.control import core_model, make_controller

STRAIGHT = 0.272  # ANYmal C's LF knee angle with the leg fully stretched [rad]


def _sweep(robot, chain_sigma, offsets):
    kin = _core.Kinematics(core_model(robot))
    ctrl = make_controller(robot, chain_sigma=chain_sigma)
    ctrl.set_contacts(["LH", "RF", "RH"])
    base = ctrl.add_task("base", [True] * 3 + [False] * 3, 1)
    rot = ctrl.add_task("base", [False] * 3 + [True] * 3, 2)
    foot = ctrl.add_task("LF", [True] * 3 + [False] * 3, 0)
    ctrl.set_task_gains(foot, np.full(6, 400.0), np.full(6, 40.0))
    q = np.zeros(19)
    q[0:3], q[6], q[7:] = [-0.06, -0.06, 0.51], 1.0, robot.q_stand  # over the support triangle
    for i in (base, rot):
        ctrl.set_task_reference(i, q[0:3], q[3:7], np.zeros(6), np.zeros(6))
    torques, statuses = [], set()
    for dk in offsets:
        q[7:10] = [0.3, -1.05 + 0.5 * dk, STRAIGHT + dk]
        v = np.zeros(18)
        v[6:9] = [0.0, -1.2, 2.5]
        kin.compute(q, v)
        p = np.asarray(kin.frame_pose("LF")[0])
        J = np.asarray(kin.frame_jacobian("LF"))[:3]
        a = np.asarray(kin.frame_drift("LF"))[:3]
        ctrl.set_task_reference(foot, p, np.array([0, 0, 0, 1.0]), np.r_[J @ v, 0, 0, 0], np.r_[a, 0, 0, 0])
        statuses.add(ctrl.compute(q, v))
        torques.append(np.array(ctrl.tau))
    return np.array(torques), statuses


def test_torques_stay_smooth_through_the_stretched_knee(robot):
    offsets = np.linspace(-0.06, 0.06, 61)
    filtered, status = _sweep(robot, 0.005, offsets)
    unfiltered, _ = _sweep(robot, 0.0, offsets)
    assert status == {_core.Status.OK}
    step = np.abs(np.diff(filtered, axis=0)).max()
    assert step <= 1.0, step  # measured 0.16 N m
    assert np.abs(np.diff(unfiltered, axis=0)).max() >= 4.0  # measured 8.3 N m: what the filter removes


def test_the_filter_is_inert_away_from_the_stretched_knee(robot):
    offsets = [-1.0, -0.6]  # the knee bent as in a stand or a swing
    filtered, _ = _sweep(robot, 0.005, offsets)
    unfiltered, _ = _sweep(robot, 0.0, offsets)
    np.testing.assert_allclose(filtered, unfiltered, atol=0.01)  # measured ≤ 0.002 N m


def test_chain_sigma_is_validated(robot):
    with pytest.raises(ValueError, match="chain_sigma"):
        make_controller(robot, chain_sigma=-0.1)
