"""Build the C++ core's model and controller from a robot description."""

from __future__ import annotations

from functools import lru_cache
from typing import Any

import numpy as np

from pronghorn import _core
from pronghorn.model.description import RobotDescription

__all__ = [
    "CONTROLLER_DEFAULTS",
    "core_model",
    "make_controller",
    "controller_from_params",
    "standing_on_ground",
]

# Acceleration-level impedance gains (ẍ_des = ẍ_d − kd ė − kp e), per axis [x y z roll pitch yaw].
CONTROLLER_DEFAULTS: dict[str, Any] = {
    "mu": 0.6,
    "mode": "prioritized",
    "rolling_contacts": False,
    "tangential_weight": 2.0,
    "damping": 1e-3,  # relative damping of the task-space inverses near singularities
    # [m/rad] a swing leg's singular value at which its task keeps half its authority (estop:
    # 0.005-0.01 cross smoothly; at 0.002 the knee did not cross, at 0.02 the crossing made
    # 77-97 N m torque steps)
    "chain_sigma": 0.005,
    "base_split": True,
    "base_kp": 100.0,
    "base_kd": 20.0,
    "base_rot_kp": 100.0,
    "base_rot_kd": 20.0,
    "foot_kp": 400.0,
    "foot_kd": 40.0,
}


@lru_cache(maxsize=8)
def _core_model_cached(urdf_path: str, points: tuple) -> _core.RobotModel:
    return _core.RobotModel(urdf_path, list(points))


def core_model(robot: RobotDescription, rolling: bool = False) -> _core.RobotModel:
    """The core's Pinocchio model with the robot's contact points as frames (cached, read-only).

    The base's frame is also called ``base`` there (a frame at it is added when the URDF names
    it otherwise): the controller's base tasks use that name on every robot.

    Args:
        robot: Robot description.
        rolling: Model each contact as a sphere rolling on the ground (the constrained point
            is the bottom of the sphere, v = v_centre + r n × ω) instead of a point fixed at
            the sphere's centre. Off by default: measured on ``prong`` (README), the rolling
            model lets the rear feet wander 13 cm over 10 s because nothing anchors the
            legs' configuration, against 5.5 mm with fixed centres.
    """
    points = tuple(
        (c.name, c.parent_frame, tuple(c.offset), c.radius if rolling else 0.0) for c in robot.contact_points
    )
    if robot.base_frame != "base":
        points += (("base", robot.base_frame, (0.0, 0.0, 0.0), 0.0),)
    return _core_model_cached(robot.urdf_path, points)


def make_controller(
    robot: RobotDescription,
    control_rate: float = 400.0,
    *,
    mode: str = "prioritized",
    mu: float = 0.6,
    rolling: bool = False,
    tangential_weight: float = 0.0,
    damping: float = 1e-3,
    chain_sigma: float = 0.005,
) -> _core.WholeBodyController:
    """A whole-body controller for ``robot``.

    Args:
        robot: Robot description.
        control_rate: Control frequency [Hz].
        mode: ``"prioritized"`` (exact lower-priority base task, default) or
            ``"paper"`` (eq. 10 as printed).
        mu: Friction coefficient used by the contact QP.
        rolling: Rolling-sphere contact model (see ``core_model``).
        tangential_weight: Weight of the tangential contact forces in the contact QP's cost.
        damping: Relative damping of the task-space inverses Λ = Φ⁻¹ near singular
            configurations (ρ = damping · the largest eigenvalue of Φ).
        chain_sigma: Singular value [m/rad] of a swing point's own joint chain (a leg) at which
            the swing level keeps half its authority along that direction; it fades as
            σ⁴/(σ⁴ + chain_sigma⁴), so a leg passing its stretched knee does not ask the base
            for the motion it cannot make. 0 turns the filter off.
    """
    if mode not in ("prioritized", "paper"):
        raise ValueError(f"unknown controller mode '{mode}' (valid: prioritized, paper)")
    if not (10.0 <= control_rate <= 10000.0):
        raise ValueError("control rate must be in [10, 10000] Hz")
    ctrl = _core.WholeBodyController(
        core_model(robot, rolling),
        control_period=1.0 / control_rate,
        prioritized_base=(mode == "prioritized"),
        mu=mu,
        damping=damping,
        chain_sigma=chain_sigma,
    )
    ctrl.tangential_weight = tangential_weight
    return ctrl


def controller_from_params(robot: RobotDescription, control_rate: float, params) -> _core.WholeBodyController:
    """A whole-body controller set up from the ``controller.*`` parameters."""
    return make_controller(
        robot,
        control_rate,
        mode=params["controller.mode"],
        mu=params["controller.mu"],
        rolling=params["controller.rolling_contacts"],
        tangential_weight=params["controller.tangential_weight"],
        damping=params["controller.damping"],
        chain_sigma=params["controller.chain_sigma"],
    )


def standing_on_ground(
    robot: RobotDescription, kin, q_j, quat=(0.0, 0.0, 0.0, 1.0)
) -> tuple[np.ndarray, np.ndarray]:
    """(q, v) at rest over the origin with joints q_j, the foot spheres resting on z = 0.

    ``kin``: the core's ``Kinematics`` (left computed at q). ``quat``: the base orientation (x y z w).
    """
    nj = len(robot.joint_names)
    q = np.zeros(7 + nj)
    q[3:7] = quat
    q[7:] = q_j
    kin.compute(q, np.zeros(6 + nj))
    z = [kin.frame_pose(f.name)[0][2] - f.radius for f in robot.feet]
    q[2] = -float(np.mean(z))
    return q, np.zeros(6 + nj)
