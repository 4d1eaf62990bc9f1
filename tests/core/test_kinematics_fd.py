"""Jacobians and drifts of the core against finite differences (Pinocchio's integrate for q)."""

import numpy as np
import pinocchio as pin

from conftest import random_state
from pronghorn import _core

FRAMES = ["base", "LF", "RH", "prong_left", "LF_FOOT"]


def _pose(kin, q, frame):
    kin.compute(q, np.zeros(18))
    p, R = kin.frame_pose(frame)
    return np.array(p), np.array(R)


def test_jacobians_and_drifts_match_finite_differences(robot, model):
    pm = pin.buildModelFromUrdf(robot.urdf_path, pin.JointModelFreeFlyer())
    kin = _core.Kinematics(model)
    rng = np.random.default_rng(4)
    q, v = random_state(robot, rng)
    h = 1e-6
    for frame in FRAMES:
        kin.compute(q, v)
        J = kin.frame_jacobian(frame)
        drift = kin.frame_drift(frame)
        # J v vs the motion of the frame along v
        p0, R0 = _pose(kin, q, frame)
        p1, R1 = _pose(kin, pin.integrate(pm, q, h * v), frame)
        fd = np.r_[(p1 - p0) / h, pin.log3(R1 @ R0.T) / h]
        np.testing.assert_allclose(J @ v, fd, atol=1e-4)
        # J̇ v: d/dt (J v) along the trajectory with q̈ = 0
        kin.compute(pin.integrate(pm, q, h * v), v)
        J1 = kin.frame_jacobian(frame)
        np.testing.assert_allclose(drift, (J1 @ v - J @ v) / h, atol=2e-3 * (1 + np.abs(drift).max()))


def test_the_planners_light_kinematics_match_the_full_pass(robot, model):
    """compute_motion (placements and velocities only) gives what compute gives, and J v."""
    full, light = _core.Kinematics(model), _core.Kinematics(model)
    rng = np.random.default_rng(7)
    for _ in range(5):
        q, v = random_state(robot, rng)
        full.compute(q, v)
        light.compute_motion(q, v)
        for frame in FRAMES:
            np.testing.assert_allclose(light.frame_pose(frame)[0], full.frame_pose(frame)[0], atol=1e-12)
            np.testing.assert_allclose(light.frame_pose(frame)[1], full.frame_pose(frame)[1], atol=1e-12)
            np.testing.assert_allclose(
                light.frame_velocity(frame), full.frame_jacobian(frame) @ v, atol=1e-10
            )
