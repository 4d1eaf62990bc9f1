"""MuJoCo model generated from the same repaired URDF as the controller's model.

The URDF is compiled by MuJoCo with visuals discarded, inertias taken from the
file (``inertiafromgeom`` off, so both engines see the same 52.1 kg robot), then
edited through ``mujoco.MjSpec``: a free joint on the base, torque motors at the
URDF effort limits, foot and prong collision spheres, and a world (floor, scene
objects) added by the scene builder.
"""

from __future__ import annotations

import re
import sys
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from pronghorn.model.description import RobotDescription
from pronghorn.model.robot_file import erd_file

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
    'fusestatic="true" strippath="false" angle="radian"/></mujoco>'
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
    text = _sim_urdf(robot)
    head_end = text.index(">", text.index("<robot")) + 1
    text = text[:head_end] + _COMPILER + text[head_end:]
    spec = mujoco.MjSpec.from_string(text)
    spec.option.timestep = contact.timestep
    spec.option.noslip_iterations = contact.noslip_iterations
    spec.option.cone = (
        mujoco.mjtCone.mjCONE_ELLIPTIC if contact.cone == "elliptic" else mujoco.mjtCone.mjCONE_PYRAMIDAL
    )
    spec.option.impratio = contact.impratio
    model = _pinocchio(robot)  # the frames' tree, read once
    base = spec.body(_root_link(model))
    base.name = "base"  # the simulator's name for the floating base, whatever the URDF calls it
    base.add_freejoint(name="root")
    for g in spec.geoms:
        g.contype, g.conaffinity = ROBOT_CONTYPE, ROBOT_CONAFFINITY
        g.friction = np.array([contact.friction, 0.005, 0.0001])
        g.condim = 3
    for c in robot.contact_points:
        body = _body_of_frame(spec, model, c.parent_frame)
        pos = _point_in_body(model, c.parent_frame, np.asarray(c.offset))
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


def _pinocchio(robot: RobotDescription):
    import pinocchio as pin

    return pin.buildModelFromUrdf(robot.urdf_path, pin.JointModelFreeFlyer())


def _root_link(model) -> str:
    """The URDF's root link (MuJoCo's body for the floating base)."""
    import pinocchio as pin

    return next(f.name for f in model.frames if f.parentJoint == 1 and f.type == pin.FrameType.BODY)


def _body_of_frame(spec: mujoco.MjSpec, model, frame: str) -> mujoco.MjsBody:
    """The MuJoCo body that carries ``frame``: the body of the joint that moves it.

    Links fixed to it were fused into that body by ``fusestatic``.
    """
    if not model.existFrame(frame):
        raise KeyError(f"no frame '{frame}' in the URDF")
    j = model.frames[model.getFrameId(frame)].parentJoint
    return spec.body("base") if j == 1 else spec.joint(model.names[j]).parent


def _point_in_body(model, frame: str, p: np.ndarray) -> np.ndarray:
    """Position of point ``p`` (given in ``frame``) in its MuJoCo body.

    The body's frame is that of the joint that moves it (the root link's for the base).
    """
    return model.frames[model.getFrameId(frame)].placement.act(p)


def _sim_urdf(robot: RobotDescription) -> str:
    """The URDF as MuJoCo reads it.

    Collision meshes by absolute path; in each foot's link the collision geometry at the foot
    (within two radii of its contact point) dropped: the contact sphere replaces it.
    """
    text = open(robot.urdf_path).read()
    source = Path(robot.urdf_source or robot.urdf_path)
    text = _MESH_RE.sub(lambda m: f'filename="{_mesh_path(source, m.group(1))}"', text)
    text = _COLLISION_RE.sub(_readable_collision, text)
    for c in robot.feet:

        def at_foot(m: re.Match[str], c=c) -> str:
            origin = re.search(r'<origin[^>]*xyz="([^"]+)"', m.group(0))
            xyz = np.array([float(x) for x in origin.group(1).split()]) if origin else np.zeros(3)
            return "" if np.linalg.norm(xyz - np.asarray(c.offset)) < 2.0 * c.radius else m.group(0)

        text = re.sub(
            rf'<link\s+name="{re.escape(c.parent_frame)}"\s*>.*?</link>',
            lambda m, f=at_foot: re.sub(r"<collision>.*?</collision>", f, m.group(0), flags=re.S),
            text,
            count=1,
            flags=re.S,
        )
    return text


_MESH_RE = re.compile(r'filename="([^"]+)"')
_COLLISION_RE = re.compile(r"<collision>.*?</collision>", re.S)
_MUJOCO_MESHES = (".stl", ".obj", ".msh")
_REPORTED: set[str] = set()


def _readable_collision(m: re.Match[str]) -> str:
    """A collision mesh MuJoCo cannot decode (COLLADA ...) becomes the box that bounds it.

    The mesh is read by coal, Pinocchio's collision library; the swap is reported once on stderr.
    """
    element = m.group(0)
    mesh = re.search(r'<mesh\s+filename="([^"]+)"(?:\s+scale="([^"]+)")?', element)
    if mesh is None or mesh.group(1).lower().endswith(_MUJOCO_MESHES):
        return element
    import coal

    scale = np.array([float(x) for x in (mesh.group(2) or "1 1 1").split()])
    bvh = coal.MeshLoader().load(mesh.group(1), scale)
    bvh.computeLocalAABB()
    lo, hi = np.asarray(bvh.aabb_local.min_), np.asarray(bvh.aabb_local.max_)
    origin = re.search(r"<origin([^>]*)/>", element)
    xyz, rpy = (_attr(origin.group(1) if origin else "", k) for k in ("xyz", "rpy"))
    centre = xyz + _rpy_matrix(rpy) @ (0.5 * (lo + hi))
    size = " ".join(f"{x:.6g}" for x in hi - lo)
    if mesh.group(1) not in _REPORTED:
        _REPORTED.add(mesh.group(1))
        print(
            f"pronghorn: warning: MuJoCo cannot read the collision mesh {Path(mesh.group(1)).name}: "
            f"its bounding box ({size} m) collides in its place",
            file=sys.stderr,
        )
    return (
        f'<collision><origin xyz="{" ".join(f"{x:.6g}" for x in centre)}" rpy="{" ".join(map(str, rpy))}"/>'
        f'<geometry><box size="{size}"/></geometry></collision>'
    )


def _attr(text: str, key: str) -> np.ndarray:
    found = re.search(rf'{key}="([^"]+)"', text)
    return np.array([float(x) for x in found.group(1).split()]) if found else np.zeros(3)


def _rpy_matrix(rpy: np.ndarray) -> np.ndarray:
    import pinocchio as pin

    return np.asarray(pin.rpy.rpyToMatrix(*rpy))


def _mesh_path(source: Path, name: str) -> str:
    """A mesh's file.

    ``package://PKG/...`` from example-robot-data or a folder PKG above the URDF, else relative
    to the URDF.
    """
    if name.startswith("package://"):
        package, _, rest = name[len("package://") :].partition("/")
        if package == "example-robot-data":
            root = Path(str(erd_file(".")))
            return str(root / rest.split("robots/", 1)[-1])
        for parent in source.parents:
            if parent.name == package:
                return str(parent / rest)
        return name
    return name if Path(name).is_absolute() else str(source.parent / name)
