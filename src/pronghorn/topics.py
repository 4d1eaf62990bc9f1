"""The robot's ROS 2 topics: one table of names and types for the live server and both recorders.

``pronghorn robot --foxglove`` publishes these (``pronghorn.robot.foxglove_bridge``), the robot
recorder (``pronghorn robot --record``) and the run recorder (``pronghorn run --record``) write
them, so live views and recordings open the same way in Foxglove. At the bottom of the layers, with
the encoders of the standard-typed state topics (those of pronghorn's own types:
``pronghorn.comm.topics``).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np

__all__ = [
    "JOINT_STATE",
    "ODOMETRY",
    "STRING",
    "TF",
    "TOPICS",
    "TOPIC_JOINT_STATES",
    "TOPIC_ODOM",
    "TOPIC_ROBOT_DESCRIPTION",
    "TOPIC_TF",
    "TOPIC_TF_STATIC",
    "Topic",
    "encode_joint_state",
    "encode_markers",
    "encode_odom",
    "encode_string",
    "encode_tf",
    "ros_header",
    "typestore",
]


@dataclass(frozen=True)
class Topic:
    """A topic's name, ROS 2 type and what it carries; ``input``: the robot subscribes to it."""

    name: str
    type: str
    what: str
    input: bool = False


TOPICS = {
    t.name: t
    for t in (
        Topic("/tf", "tf2_msgs/msg/TFMessage", "world → root link (estimate), moving links from parents"),
        Topic("/tf_static", "tf2_msgs/msg/TFMessage", "the links fixed to their parent (sent on subscribe)"),
        Topic("/robot_description", "std_msgs/msg/String", "the URDF (sent on subscribe)"),
        Topic("/joint_states", "sensor_msgs/msg/JointState", "measured joints; effort: the applied torques"),
        Topic("/odom", "nav_msgs/msg/Odometry", "the base estimate (EKF): pose in world, twist in the base"),
        Topic("/truth/odom", "nav_msgs/msg/Odometry", "simulation only: the simulator's base state"),
        Topic(
            "/status", "pronghorn_msgs/msg/Status", "mode, gait, μ and its estimate, lease, safety, mission"
        ),
        Topic("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", "safety, deadline misses, QP status"),
        Topic(
            "/markers",
            "visualization_msgs/msg/MarkerArray",
            "contact forces (arrows, 1 mm per N: the QP's λ*) and the swinging feet's planned footholds",
        ),
        Topic("/camera/rgb", "sensor_msgs/msg/CompressedImage", "head camera (PNG)"),
        Topic("/camera/thermal", "sensor_msgs/msg/CompressedImage", "thermal camera (PNG, false colour)"),
        Topic(
            "/cmd_vel",
            "geometry_msgs/msg/Twist",
            "velocity in the base (x, y, yaw rate), under the lease (pronghorn robot --cmd-vel)",
            input=True,
        ),
    )
}


# the standard topics both recorders write (``record.mcap_format``, ``robot.recording_schema``)
TOPIC_TF, TOPIC_TF_STATIC, TOPIC_ROBOT_DESCRIPTION = "/tf", "/tf_static", "/robot_description"
TOPIC_JOINT_STATES, TOPIC_ODOM = "/joint_states", "/odom"
JOINT_STATE = TOPICS[TOPIC_JOINT_STATES].type
ODOMETRY = TOPICS[TOPIC_ODOM].type
TF = TOPICS[TOPIC_TF].type
STRING = TOPICS[TOPIC_ROBOT_DESCRIPTION].type


@cache
def typestore():
    """ROS 2 Humble's message types (built once: it is slow to build)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


def ros_header(ts, stamp: float, frame: str):
    """A ``std_msgs/Header`` at ``stamp`` seconds in ``frame``."""
    # rounded to whole nanoseconds first: a stamp a hair below a second (1.9999999999999998)
    # must carry into the seconds, not wrap its nanoseconds to 0 (it read 1 s old)
    sec, nanosec = divmod(int(round(stamp * 1e9)), 1_000_000_000)
    return ts.types["std_msgs/msg/Header"](
        stamp=ts.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec),
        frame_id=frame,
    )


def _cdr(msg, type_name: str) -> bytes:
    return bytes(typestore().serialize_cdr(msg, type_name))


def encode_tf(stamp: float, transforms) -> bytes:
    """``tf2_msgs/TFMessage`` of ``pronghorn.model.link_tree.Transform`` s."""
    ts = typestore()
    T = ts.types
    out = []
    for tr in transforms:
        x, y, z = tr.translation
        qx, qy, qz, qw = tr.rotation
        out.append(
            T["geometry_msgs/msg/TransformStamped"](
                header=ros_header(ts, stamp, tr.parent),
                child_frame_id=tr.child,
                transform=T["geometry_msgs/msg/Transform"](
                    translation=T["geometry_msgs/msg/Vector3"](x=x, y=y, z=z),
                    rotation=T["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw),
                ),
            )
        )
    return _cdr(T["tf2_msgs/msg/TFMessage"](transforms=out), "tf2_msgs/msg/TFMessage")


def encode_joint_state(stamp: float, names, position, velocity, effort) -> bytes:
    """``sensor_msgs/JointState`` (frame empty, as robot_state_publisher expects)."""
    ts = typestore()
    msg = ts.types["sensor_msgs/msg/JointState"](
        header=ros_header(ts, stamp, ""),
        name=[str(n) for n in names],
        position=np.asarray(position, dtype=np.float64).copy(),
        velocity=np.asarray(velocity, dtype=np.float64).copy(),
        effort=np.asarray(effort, dtype=np.float64).copy(),
    )
    return _cdr(msg, "sensor_msgs/msg/JointState")


def encode_odom(stamp: float, q: np.ndarray, v: np.ndarray, world: str, child: str) -> bytes:
    """``nav_msgs/Odometry``: pose of ``child`` in ``world`` and its twist in ``child`` (Pinocchio's v)."""
    ts = typestore()
    T = ts.types
    V3 = T["geometry_msgs/msg/Vector3"]
    pose = T["geometry_msgs/msg/Pose"](
        position=T["geometry_msgs/msg/Point"](x=float(q[0]), y=float(q[1]), z=float(q[2])),
        orientation=T["geometry_msgs/msg/Quaternion"](
            x=float(q[3]), y=float(q[4]), z=float(q[5]), w=float(q[6])
        ),
    )
    twist = T["geometry_msgs/msg/Twist"](
        linear=V3(x=float(v[0]), y=float(v[1]), z=float(v[2])),
        angular=V3(x=float(v[3]), y=float(v[4]), z=float(v[5])),
    )
    msg = T["nav_msgs/msg/Odometry"](
        header=ros_header(ts, stamp, world),
        child_frame_id=child,
        pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
        twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=np.zeros(36)),
    )
    return _cdr(msg, "nav_msgs/msg/Odometry")


def encode_string(text: str) -> bytes:
    """``std_msgs/String``."""
    return _cdr(typestore().types["std_msgs/msg/String"](data=text), "std_msgs/msg/String")


FORCE_SCALE_M_PER_N = 1e-3  # a contact force's arrow: 1 mm per newton (100 N: 10 cm)


def encode_markers(stamp: float, world: str, contacts, footholds, radius: float = 0.03) -> bytes:
    """``visualization_msgs/MarkerArray``: contact forces as arrows, planned footholds as spheres.

    A DELETEALL first, so that markers of contacts or swings that ended go away.

    Args:
        stamp: The robot's clock [s].
        world: The frame of every point.
        contacts: ``(name, point, force)`` per active contact (world; force in N).
        footholds: ``(name, point)`` per swinging foot: where its sphere's centre is planned to land.
        radius: The foothold spheres' radius [m].
    """
    ts = typestore()
    T = ts.types
    M = T["visualization_msgs/msg/Marker"]
    header = ros_header(ts, stamp, world)
    P = T["geometry_msgs/msg/Point"]
    pose = T["geometry_msgs/msg/Pose"](
        position=P(x=0.0, y=0.0, z=0.0),
        orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
    )
    V3, RGBA = T["geometry_msgs/msg/Vector3"], T["std_msgs/msg/ColorRGBA"]
    zero = T["builtin_interfaces/msg/Duration"](sec=0, nanosec=0)

    empty = np.zeros(0, dtype=np.uint8)
    no_texture = T["sensor_msgs/msg/CompressedImage"](header=ros_header(ts, 0.0, ""), format="", data=empty)
    no_mesh = T["visualization_msgs/msg/MeshFile"](filename="", data=empty)

    def marker(ns, i, kind, action, at, scale, color, points=()):
        return M(
            header=header,
            ns=ns,
            id=i,
            type=kind,
            action=action,
            pose=at,
            scale=V3(x=scale[0], y=scale[1], z=scale[2]),
            color=RGBA(r=color[0], g=color[1], b=color[2], a=color[3]),
            lifetime=zero,
            frame_locked=False,
            points=list(points),
            colors=[],
            texture_resource="",
            texture=no_texture,
            uv_coordinates=[],
            text="",
            mesh_resource="",
            mesh_file=no_mesh,
            mesh_use_embedded_materials=False,
        )

    out = [marker("", 0, M.ARROW, M.DELETEALL, pose, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0))]
    for i, (_, p, f) in enumerate(contacts):
        tip = np.asarray(p, dtype=float) + FORCE_SCALE_M_PER_N * np.asarray(f, dtype=float)
        ends = [P(x=float(a[0]), y=float(a[1]), z=float(a[2])) for a in (p, tip)]
        out.append(
            marker(
                "contact_forces", i, M.ARROW, M.ADD, pose, (0.012, 0.025, 0.03), (0.2, 0.8, 0.3, 1.0), ends
            )
        )
    for i, (_, p) in enumerate(footholds):
        at = T["geometry_msgs/msg/Pose"](
            position=P(x=float(p[0]), y=float(p[1]), z=float(p[2])), orientation=pose.orientation
        )
        d = 2.0 * radius
        out.append(marker("footholds", i, M.SPHERE, M.ADD, at, (d, d, d), (1.0, 0.6, 0.1, 0.8)))
    return _cdr(T["visualization_msgs/msg/MarkerArray"](markers=out), "visualization_msgs/msg/MarkerArray")
