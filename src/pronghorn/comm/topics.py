"""The robot's ROS 2 topics: one table of names and types, and the encoders of the state topics.

The live Foxglove server (``pronghorn robot --foxglove PORT``) publishes these names and types,
and the robot recorder (``pronghorn robot --record``) writes the same ones, so a live view
and a recording open the same way in Foxglove or ``ros2 bag`` (the robot drawn from
``/robot_description`` and the tf tree). All are CDR with ``ros2msg`` schemas.

The tf tree: ``world`` → the URDF's root link (the estimate) and every link from its parent
(``pronghorn.model.link_tree``). Odometry is the estimate; a simulated robot's truth goes on
``/truth/odom`` only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pronghorn.comm.messages import STATUS, _header, typestore

__all__ = [
    "TOPICS",
    "Topic",
    "encode_diagnostics",
    "encode_joint_state",
    "encode_odom",
    "encode_string",
    "encode_tf",
    "msgdef",
]


@dataclass(frozen=True)
class Topic:
    """A topic's name, ROS 2 type and what it carries."""

    name: str
    type: str
    what: str


TOPICS = {
    t.name: t
    for t in (
        Topic("/tf", "tf2_msgs/msg/TFMessage", "world → root link (estimate), moving links from parents"),
        Topic("/tf_static", "tf2_msgs/msg/TFMessage", "the links fixed to their parent (sent on subscribe)"),
        Topic("/robot_description", "std_msgs/msg/String", "the URDF (sent on subscribe)"),
        Topic("/joint_states", "sensor_msgs/msg/JointState", "measured joints; effort: the applied torques"),
        Topic("/odom", "nav_msgs/msg/Odometry", "the base estimate (EKF): pose in world, twist in the base"),
        Topic("/truth/odom", "nav_msgs/msg/Odometry", "simulation only: the simulator's base state"),
        Topic("/status", STATUS, "mode, gait, μ and its estimate, lease, safety, mission"),
        Topic("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", "safety, deadline misses, QP status"),
        Topic("/camera/rgb", "sensor_msgs/msg/CompressedImage", "head camera (PNG)"),
        Topic("/camera/thermal", "sensor_msgs/msg/CompressedImage", "thermal camera (PNG, false colour)"),
    )
}


def msgdef(type_name: str) -> bytes:
    """The ``ros2msg`` schema text of a type, with the definitions it uses (MCAP's convention)."""
    return typestore().generate_msgdef(type_name, ros_version=2)[0].encode()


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
                header=_header(ts, stamp, tr.parent),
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
        header=_header(ts, stamp, ""),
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
        header=_header(ts, stamp, world),
        child_frame_id=child,
        pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
        twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=np.zeros(36)),
    )
    return _cdr(msg, "nav_msgs/msg/Odometry")


def encode_string(text: str) -> bytes:
    """``std_msgs/String``."""
    return _cdr(typestore().types["std_msgs/msg/String"](data=text), "std_msgs/msg/String")


# diagnostic_msgs/DiagnosticStatus levels
_OK, _WARN, _ERROR = 0, 1, 2


def encode_diagnostics(stamp: float, status: dict, qp_failures: int, stale_frames: int) -> bytes:
    """``diagnostic_msgs/DiagnosticArray``: the safety layer and the controller, as two entries.

    Args:
        stamp: The robot's clock [s].
        status: ``RobotNode.status()``.
        qp_failures: Failed contact QPs so far.
        stale_frames: Sensor frames the safety layer found stale so far.
    """
    ts = typestore()
    T = ts.types
    KV, DS = T["diagnostic_msgs/msg/KeyValue"], T["diagnostic_msgs/msg/DiagnosticStatus"]
    safety = str(status.get("safety", ""))
    level = _OK if safety == "ok" else _ERROR if safety in ("fallen", "cat0", "torque_off") else _WARN
    entries = [
        DS(
            level=level,
            name="pronghorn/safety",
            message=safety,
            hardware_id="",
            values=[
                KV(key="estop", value=str(status.get("estop", ""))),
                KV(key="deadline_misses", value=str(int(status.get("deadline_misses", 0)))),
                KV(key="stale_frames", value=str(int(stale_frames))),
                KV(key="warnings", value="; ".join(str(w) for w in status.get("warnings", []))),
            ],
        ),
        DS(
            level=_OK if qp_failures == 0 else _WARN,
            name="pronghorn/controller",
            message=f"{qp_failures} failed QPs",
            hardware_id="",
            values=[
                KV(key="qp_failures", value=str(int(qp_failures))),
                KV(key="max_torque_nm", value=f"{float(status.get('max_torque', 0.0)):.2f}"),
                KV(key="mu", value=f"{float(status.get('mu', 0.0)):.3f}"),
                KV(key="mu_estimate", value=f"{float(status.get('mu_estimate', 0.0)):.3f}"),
            ],
        ),
    ]
    msg = T["diagnostic_msgs/msg/DiagnosticArray"](header=_header(ts, stamp, ""), status=entries)
    return _cdr(msg, "diagnostic_msgs/msg/DiagnosticArray")
