"""Message types on the wire: ROS 2 standard types where one exists, pronghorn's own otherwise.

Every message is CDR-encoded with ``rosbags``' ROS 2 Humble type store, so a ROS 2 node or a
recording tool decodes it without pronghorn. pronghorn's own types are defined here, in one
place, with a schema version (``SCHEMA_VERSION``) that changes whenever one of them does.

Decoding validates: a payload that does not decode, a wrong type, NaN/Inf or a non-unit
quaternion raises ``MessageError`` with a one-line reason (the receiver drops it).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

__all__ = [
    "SCHEMA_VERSION",
    "MessageError",
    "HapticCommand",
    "encode_haptic_command",
    "decode_haptic_command",
    "encode_wrench",
    "decode_wrench",
]

SCHEMA_VERSION = 1

HAPTIC_COMMAND = "pronghorn_msgs/msg/HapticCommand"
WRENCH_STAMPED = "geometry_msgs/msg/WrenchStamped"

# pronghorn's own message definitions (ROS 2 .msg syntax)
DEFINITIONS = {
    HAPTIC_COMMAND: """\
# A haptic device sample: handle pose (device frame: x forward, y left, z up) and buttons.
# Button 0 is engage (the foot follows only while it is held). seq increases by 1 per sample.
uint32 schema_version
uint32 seq
std_msgs/Header header
geometry_msgs/Pose pose
bool[] buttons
""",
}


class MessageError(ValueError):
    """A message that cannot be accepted (the reason is the message)."""


@dataclass(frozen=True)
class HapticCommand:
    """A decoded ``HapticCommand``."""

    seq: int
    stamp: float
    position: np.ndarray
    quat_xyzw: np.ndarray
    buttons: tuple[bool, ...]


@cache
def typestore():
    """ROS 2 Humble's types plus pronghorn's."""
    ts = get_typestore(Stores.ROS2_HUMBLE)
    for name, text in DEFINITIONS.items():
        ts.register(get_types_from_msg(text, name))
    return ts


def _header(ts, stamp: float, frame: str):
    sec = int(np.floor(stamp))
    return ts.types["std_msgs/msg/Header"](
        stamp=ts.types["builtin_interfaces/msg/Time"](
            sec=sec, nanosec=int(round((stamp - sec) * 1e9)) % 1_000_000_000
        ),
        frame_id=frame,
    )


def _stamp(header) -> float:
    return float(header.stamp.sec) + 1e-9 * float(header.stamp.nanosec)


def encode_haptic_command(seq: int, stamp: float, position, quat_xyzw, buttons) -> bytes:
    """CDR bytes of a ``HapticCommand``."""
    ts = typestore()
    p = np.asarray(position, dtype=float)
    q = np.asarray(quat_xyzw, dtype=float)
    T = ts.types
    pose = T["geometry_msgs/msg/Pose"](
        position=T["geometry_msgs/msg/Point"](x=float(p[0]), y=float(p[1]), z=float(p[2])),
        orientation=T["geometry_msgs/msg/Quaternion"](
            x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])
        ),
    )
    msg = T[HAPTIC_COMMAND](
        schema_version=SCHEMA_VERSION,
        seq=int(seq),
        header=_header(ts, stamp, "haptic_device"),
        pose=pose,
        buttons=np.asarray([bool(b) for b in buttons], dtype=bool),
    )
    return bytes(ts.serialize_cdr(msg, HAPTIC_COMMAND))


def decode_haptic_command(data: bytes) -> HapticCommand:
    """Decode and validate a ``HapticCommand``.

    Raises:
        MessageError: Undecodable bytes, another schema version, NaN/Inf, a non-unit quaternion.
    """
    try:
        msg = typestore().deserialize_cdr(bytes(data), HAPTIC_COMMAND)
    except Exception as exc:  # rosbags raises several types for truncated or foreign payloads
        raise MessageError(f"malformed HapticCommand ({type(exc).__name__})") from None
    if msg.schema_version != SCHEMA_VERSION:
        raise MessageError(f"HapticCommand schema version {msg.schema_version}, expected {SCHEMA_VERSION}")
    p, o = msg.pose.position, msg.pose.orientation
    position = np.array([p.x, p.y, p.z])
    quat = np.array([o.x, o.y, o.z, o.w])
    stamp = _stamp(msg.header)
    if not (np.all(np.isfinite(position)) and np.all(np.isfinite(quat)) and np.isfinite(stamp)):
        raise MessageError("HapticCommand contains NaN or Inf")
    if abs(np.linalg.norm(quat) - 1.0) > 1e-3:
        raise MessageError("HapticCommand quaternion is not unit norm")
    if len(msg.buttons) > 16:
        raise MessageError("HapticCommand has more than 16 buttons")
    return HapticCommand(int(msg.seq), stamp, position, quat, tuple(bool(b) for b in msg.buttons))


def encode_wrench(stamp: float, force, torque=(0.0, 0.0, 0.0), frame: str = "haptic_device") -> bytes:
    """CDR bytes of a ``geometry_msgs/WrenchStamped``."""
    ts = typestore()
    T = ts.types
    f, m = np.asarray(force, dtype=float), np.asarray(torque, dtype=float)
    msg = T[WRENCH_STAMPED](
        header=_header(ts, stamp, frame),
        wrench=T["geometry_msgs/msg/Wrench"](
            force=T["geometry_msgs/msg/Vector3"](x=float(f[0]), y=float(f[1]), z=float(f[2])),
            torque=T["geometry_msgs/msg/Vector3"](x=float(m[0]), y=float(m[1]), z=float(m[2])),
        ),
    )
    return bytes(ts.serialize_cdr(msg, WRENCH_STAMPED))


def decode_wrench(data: bytes) -> tuple[float, np.ndarray]:
    """(stamp, force) of a ``WrenchStamped``; ``MessageError`` when malformed or not finite."""
    try:
        msg = typestore().deserialize_cdr(bytes(data), WRENCH_STAMPED)
    except Exception as exc:
        raise MessageError(f"malformed WrenchStamped ({type(exc).__name__})") from None
    f = msg.wrench.force
    force = np.array([f.x, f.y, f.z])
    if not np.all(np.isfinite(force)):
        raise MessageError("WrenchStamped contains NaN or Inf")
    return _stamp(msg.header), force
