"""The standing configuration of a quadruped, by inverse kinematics on its Pinocchio model.

The base level at ``height`` over flat ground; each foot's contact sphere resting on the ground
under its leg's hip-flexion joint (moved away from the base's centre by ``spread``, along the
base frame's x and y). Each leg is solved alone (three joints, three coordinates) by damped Gauss-Newton
from the seed posture, which picks the knee's direction (a 3-joint leg reaches a point two ways).
"""

from __future__ import annotations

import numpy as np

__all__ = ["stand_ik", "feet_at", "leg_length", "leg_reach"]

_TOL_M = 1e-4  # a leg reaches its foothold to 0.1 mm or the height is refused


def feet_at(model, base_frame: str, feet: list[dict], q_joints: np.ndarray) -> dict[str, np.ndarray]:
    """Each foot's sphere centre in the base frame at joints ``q_joints`` (a level base)."""
    import pinocchio as pin

    data = model.createData()
    q = pin.neutral(model)
    q[7:] = q_joints
    pin.framesForwardKinematics(model, data, q)
    base = data.oMf[model.getFrameId(base_frame)]
    return {
        f["name"]: base.actInv(data.oMf[model.getFrameId(f["frame"])].act(np.asarray(f["offset"])))
        for f in feet
    }


def stand_ik(
    model,
    base_frame: str,
    feet: list[dict],
    legs: dict[str, tuple[str, ...]],
    height: float,
    seed: np.ndarray,
    spread: tuple[float, float] = (0.0, 0.0),
) -> tuple[np.ndarray, float]:
    """(q_stand, worst residual [m]): the joints that stand the base ``height`` over the ground.

    Args:
        model: Pinocchio model with a free-flyer root.
        base_frame: The base's frame (level at the stand).
        feet: ``{"name", "frame", "offset", "radius"}`` per foot (the sphere's centre in the frame).
        legs: Foot name → its three joint names, base first.
        height: The base frame's height over the ground [m].
        seed: Joint posture the solve starts from (picks the knees' direction), model order.
        spread: Foothold offset from under the hip-flexion joint, away from the base's centre [m]:
            along x (fore feet forward, hind feet back) and along y (outward).
    """
    import pinocchio as pin

    data = model.createData()
    q = pin.neutral(model)
    q[7:] = np.clip(seed, model.lowerPositionLimit[7:], model.upperPositionLimit[7:])
    pin.framesForwardKinematics(model, data, q)
    base = data.oMf[model.getFrameId(base_frame)]
    worst = 0.0
    for f in feet:
        idx = [model.idx_qs[model.getJointId(j)] for j in legs[f["name"]]]
        hip = base.actInv(data.oMi[model.getJointId(legs[f["name"]][1])].translation)
        out_x, out_y = (1.0 if c >= 0.0 else -1.0 for c in hip[0:2])
        target_B = np.array([hip[0] + out_x * spread[0], hip[1] + out_y * spread[1], -height + f["radius"]])
        target = base.act(target_B)
        worst = max(worst, _solve_leg(model, data, q, idx, f, target))
    return np.array(q[7:]), worst


def _solve_leg(model, data, q: np.ndarray, idx: list[int], foot: dict, target: np.ndarray) -> float:
    """Move the leg's joints (``idx`` in q) so the foot's point reaches ``target`` (world); residual."""
    import pinocchio as pin

    fid = model.getFrameId(foot["frame"])
    offset = np.asarray(foot["offset"])
    lo, hi = model.lowerPositionLimit, model.upperPositionLimit
    cols = [i - 1 for i in idx]  # a revolute joint's velocity index is its q index - 1 (free flyer)
    err = np.inf
    for _ in range(200):
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        M = data.oMf[fid]
        err_v = target - M.act(offset)
        err = float(np.linalg.norm(err_v))
        if err < _TOL_M * 0.1:
            break
        J6 = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
        J = J6[:3, cols] - pin.skew(M.rotation @ offset) @ J6[3:, cols]  # the point's velocity
        step = J.T @ np.linalg.solve(J @ J.T + 1e-4 * np.eye(3), err_v)
        for k, i in enumerate(idx):
            q[i] = float(np.clip(q[i] + np.clip(step[k], -0.2, 0.2), lo[i], hi[i]))
    return err


def leg_length(model, base_frame: str, feet: list[dict], legs: dict, q_joints: np.ndarray) -> float:
    """The mean distance from each leg's hip-flexion joint to its foot's contact point [m].

    At ``q_joints``: the length the gaits' timing and sizes scale with.
    """
    import pinocchio as pin

    data = model.createData()
    q = pin.neutral(model)
    q[7:] = q_joints
    pin.framesForwardKinematics(model, data, q)
    lengths = [
        np.linalg.norm(
            data.oMf[model.getFrameId(f["frame"])].act(np.asarray(f["offset"]))
            - data.oMi[model.getJointId(legs[f["name"]][1])].translation
        )
        for f in feet
    ]
    return float(np.mean(lengths))


def leg_reach(model, foot: dict, chain: tuple[str, ...]) -> float:
    """The farthest the foot's contact point gets from the leg's hip-flexion joint [m].

    Only the knee changes that distance, as d²(θ) = c₀ + c₁ cos θ + c₂ sin θ (a point turning
    about an axis, seen from a fixed point): three knee angles give c, and the maximum is
    c₀ + √(c₁² + c₂²). The legs' joint limits are not applied (the leg stretched, if it can).
    """
    import pinocchio as pin

    data = model.createData()
    knee = model.idx_qs[model.getJointId(chain[2])]
    fid, hip = model.getFrameId(foot["frame"]), model.getJointId(chain[1])
    d2 = []
    for angle in (0.0, 0.5 * np.pi, np.pi):
        q = pin.neutral(model)
        q[knee] = angle
        pin.framesForwardKinematics(model, data, q)
        p = data.oMf[fid].act(np.asarray(foot["offset"]))
        d2.append(float(np.sum((p - data.oMi[hip].translation) ** 2)))
    c0, c1, c2 = 0.5 * (d2[0] + d2[2]), 0.5 * (d2[0] - d2[2]), d2[1] - 0.5 * (d2[0] + d2[2])
    return float(np.sqrt(c0 + np.hypot(c1, c2)))
