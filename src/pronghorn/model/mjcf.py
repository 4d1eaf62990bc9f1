"""MuJoCo model generated from the same repaired URDF as the controller's model.

The URDF is compiled by MuJoCo with visuals discarded, inertias taken from the
file (``inertiafromgeom`` off, so both engines see the same 52.1 kg robot), then
edited through ``mujoco.MjSpec``: a free joint on the base, torque motors at the
URDF effort limits, foot and prong collision spheres, and a world (floor, scene
objects) added by the scene builder.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from pronghorn.model.description import RobotDescription

__all__ = ["SimContactSettings", "robot_spec", "ROBOT_CONTYPE", "WORLD_CONTYPE"]

# Robot geoms collide with the world only (no self-collision): (contype & conaffinity).
ROBOT_CONTYPE, ROBOT_CONAFFINITY = 2, 1
WORLD_CONTYPE, WORLD_CONAFFINITY = 1, 2


@dataclass(frozen=True)
class SimContactSettings:
    """MuJoCo contact settings (documented in the README).

    MuJoCo's default soft contacts let stance feet creep under the controller's
    internal forces (~3 cm/s on three legs); ``noslip_iterations`` removes that.
    """

    timestep: float = 0.0005
    noslip_iterations: int = 10
    cone: str = "elliptic"
    impratio: float = 1.0
    friction: float = 0.8


_COMPILER = (
    '<mujoco><compiler discardvisual="true" balanceinertia="false" inertiafromgeom="false" '
    'fusestatic="true" strippath="true" angle="radian"/></mujoco>'
)


def robot_spec(robot: RobotDescription, contact: SimContactSettings | None = None) -> mujoco.MjSpec:
    """Build the MjSpec of the robot alone (no world geometry yet).

    Args:
        robot: Description whose ``urdf_path`` is compiled.
        contact: Physics and contact settings.

    Returns:
        An editable spec; the base body is named ``"base"`` and has a free joint ``"root"``.
    """
    contact = contact or SimContactSettings()
    text = open(robot.urdf_path).read()
    head_end = text.index(">", text.index("<robot")) + 1
    text = text[:head_end] + _COMPILER + text[head_end:]
    spec = mujoco.MjSpec.from_string(text)
    spec.option.timestep = contact.timestep
    spec.option.noslip_iterations = contact.noslip_iterations
    spec.option.cone = (
        mujoco.mjtCone.mjCONE_ELLIPTIC if contact.cone == "elliptic" else mujoco.mjtCone.mjCONE_PYRAMIDAL
    )
    spec.option.impratio = contact.impratio
    base = spec.body("base")
    base.add_freejoint(name="root")
    for g in spec.geoms:
        g.contype, g.conaffinity = ROBOT_CONTYPE, ROBOT_CONAFFINITY
        g.friction = np.array([contact.friction, 0.005, 0.0001])
        g.condim = 3
    for c in robot.contact_points:
        body = _body_of_frame(spec, robot, c.parent_frame)
        pos = _point_in_body(spec, robot, c.parent_frame, np.asarray(c.offset))
        geom = body.add_geom(
            name=f"contact_{c.name}",
            type=mujoco.mjtGeom.mjGEOM_SPHERE,
            size=[c.radius, 0, 0],
            pos=pos,
            contype=ROBOT_CONTYPE,
            conaffinity=ROBOT_CONAFFINITY,
            condim=3,
            friction=[contact.friction, 0.005, 0.0001],
            rgba=[0.9, 0.5, 0.1, 1.0],
        )
        geom.mass = 0.0
        body.add_site(name=f"site_{c.name}", pos=pos, size=[0.01, 0, 0])
    # Drop the URDF's own foot spheres: the contact spheres above replace them exactly.
    for g in list(spec.geoms):
        if g.type == mujoco.mjtGeom.mjGEOM_SPHERE and not g.name.startswith("contact_"):
            spec.delete(g)
    for name, limit in zip(robot.joint_names, robot.effort_limit, strict=True):
        spec.add_actuator(
            name=name,
            target=name,
            trntype=mujoco.mjtTrn.mjTRN_JOINT,
            ctrllimited=True,
            ctrlrange=[-limit, limit],
            gainprm=[1.0] + [0.0] * 9,
        )
    spec.add_sensor(
        name="imu_acc",
        type=mujoco.mjtSensor.mjSENS_ACCELEROMETER,
        objtype=mujoco.mjtObj.mjOBJ_SITE,
        objname=_imu_site(spec, robot),
    )
    spec.add_sensor(
        name="imu_gyro", type=mujoco.mjtSensor.mjSENS_GYRO, objtype=mujoco.mjtObj.mjOBJ_SITE, objname="imu"
    )
    _add_cameras(spec, robot)
    # the URDF's visuals were dropped when it was read; the world's visual-only geometry (the
    # targets' tags) stays: it has no collision and no mass, so the physics is the same
    spec.compiler.discardvisual = False
    return spec


def _add_cameras(spec: mujoco.MjSpec, robot: RobotDescription) -> None:
    """The robot's cameras on its base (MuJoCo's camera looks along its −z with y up)."""
    base = spec.body("base")
    for mount in robot.cameras:
        R_BC, p_BC = robot.camera_pose(mount.name)
        R = R_BC @ np.diag([1.0, -1.0, -1.0])  # OpenCV's axes (z forward, y down) to MuJoCo's
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, np.ascontiguousarray(R).ravel())
        base.add_camera(name=mount.name, pos=list(p_BC), quat=list(quat), fovy=mount.fovy_deg)


def _imu_site(spec: mujoco.MjSpec, robot: RobotDescription) -> str:
    spec.body("base").add_site(name="imu", pos=list(robot.imu_offset), size=[0.01, 0, 0])
    return "imu"


def _body_of_frame(spec: mujoco.MjSpec, robot: RobotDescription, frame: str) -> mujoco.MjsBody:
    """Bodies fused by ``fusestatic`` are found through their moving ancestor."""
    chain = {"base": "base"}
    for leg in ("LF", "LH", "RF", "RH"):
        chain[f"{leg}_FOOT"] = f"{leg}_SHANK"
    name = chain.get(frame, frame)
    body = spec.body(name)
    if body is None:
        raise KeyError(f"no MuJoCo body for frame '{frame}'")
    return body


def _point_in_body(spec: mujoco.MjSpec, robot: RobotDescription, frame: str, p: np.ndarray) -> np.ndarray:
    """Position of point ``p`` (given in ``frame``) in its MuJoCo body (the fused static chain)."""
    if frame == "base":
        return p.copy()
    import pinocchio as pin

    model = pin.buildModelFromUrdf(robot.urdf_path)
    fid = model.getFrameId(frame)
    f = model.frames[fid]
    parent_name = _body_of_frame(spec, robot, frame).name
    pid = model.getFrameId(parent_name)
    rel = model.frames[pid].placement.inverse() * f.placement
    return rel.act(p)
