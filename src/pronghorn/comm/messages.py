"""Message types on the wire: ROS 2 standard types where one exists, pronghorn's own otherwise.

Every message is CDR-encoded with ``rosbags``' ROS 2 Humble type store, so a ROS 2 node or a
recording tool decodes it without pronghorn. pronghorn's own types are defined here, in one
place, with a schema version (``SCHEMA_VERSION``) that changes whenever one of them does.

Decoding validates: a payload that does not decode, a wrong type, NaN/Inf or a non-unit
quaternion raises ``MessageError`` with a one-line reason (the receiver drops it).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import cache

import numpy as np
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from pronghorn.topics import ros_header as _header

__all__ = [
    "SCHEMA_VERSION",
    "encode_odometry",
    "COMMANDS",
    "Command",
    "encode_command",
    "decode_command",
    "decode_twist",
    "encode_status",
    "decode_status",
    "MessageError",
    "HapticCommand",
    "encode_haptic_command",
    "decode_haptic_command",
    "encode_wrench",
    "decode_wrench",
]

SCHEMA_VERSION = 2

HAPTIC_COMMAND = "pronghorn_msgs/msg/HapticCommand"
WRENCH_STAMPED = "geometry_msgs/msg/WrenchStamped"
VELOCITY = "pronghorn_msgs/msg/VelocityCommand"
MODE = "pronghorn_msgs/msg/ModeCommand"
ACTION = "pronghorn_msgs/msg/ActionCommand"
ESTOP = "pronghorn_msgs/msg/EStop"
LEASE = "pronghorn_msgs/msg/LeaseRequest"
STATUS = "pronghorn_msgs/msg/Status"

# every operator command starts with the same fields: who sends it under which lease, its
# sequence number (strictly increasing per sender) and the sender's clock
_COMMAND_FIELDS = """\
uint32 schema_version
string client
string lease
uint64 seq
std_msgs/Header header
"""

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
    VELOCITY: _COMMAND_FIELDS
    + """\
# base velocity in the base's yaw frame; dropped once older than expiry_s (sender's stamp)
float64 expiry_s
geometry_msgs/Twist twist
""",
    MODE: _COMMAND_FIELDS
    + """\
# autonomous | semi | teleop
string mode
""",
    ACTION: _COMMAND_FIELDS
    + """\
# gait (argument: stand | static_walk | trot), mu (value), base_height (value), mission
# (argument: a mission name), pause, resume, lie_down, stand_up
string name
string argument
float64 value
""",
    ESTOP: _COMMAND_FIELDS
    + """\
# category 0: torque off now; category 1: controlled stop, sit, then torque off. Latched;
# reset = true (with the lease) clears it once heartbeats are fresh.
uint8 category
bool reset
""",
    LEASE: _COMMAND_FIELDS
    + """\
# acquire | keepalive | release | takeover (lease: the current one, for keepalive/release) | watch
# (a console watching a mission without the lease: presence only, lease: the access token)
string op
""",
    STATUS: """\
uint32 schema_version
std_msgs/Header header
string mode
# the gait running (or the one it changes to), and the gait a velocity command walks with
string gait
string walk_gait
# the controller's friction bound, and the robot's own conservative estimate of the ground's
float64 mu
float64 mu_estimate
string lease_holder
# none | cat0 | cat1 (latched)
string estop
# ok | stopping | sitting | torque_off | fallen
string safety
string mission
string mission_step
string[] warnings
uint32 accepted
uint32 rejected
uint32 ignored
float64[] base_position
float64[] base_velocity
float64 max_torque
uint32 deadline_misses
# the teleoperated foot: the manipulation mode's phase and its eq. 12 force estimate (world, N)
string teleop
float64[] foot_force
# the thermal camera's hottest pixel (NaN: no frame yet) [°C]
float64 thermal_max_c
""",
}

# the kinds a robot accepts on cmd/<kind>, with their types
COMMANDS = {"velocity": VELOCITY, "mode": MODE, "action": ACTION, "estop": ESTOP, "lease": LEASE}
MAX_MESSAGE_BYTES = 4096
MODES = ("autonomous", "semi", "teleop")
ACTIONS = ("gait", "mu", "base_height", "mission", "pause", "resume", "lie_down", "stand_up", "push", "press")
LEASE_OPS = ("acquire", "keepalive", "release", "takeover", "watch")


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


def encode_odometry(ts, header, q: np.ndarray, v: np.ndarray) -> bytes:
    """``nav_msgs/Odometry`` (CDR) of the base state (q, v) in Pinocchio conventions."""
    T = ts.types
    pose = T["geometry_msgs/msg/Pose"](
        position=T["geometry_msgs/msg/Point"](x=float(q[0]), y=float(q[1]), z=float(q[2])),
        orientation=T["geometry_msgs/msg/Quaternion"](
            x=float(q[3]),
            y=float(q[4]),
            z=float(q[5]),
            w=float(q[6]),  # Pinocchio's x, y, z, w
        ),
    )
    V3 = T["geometry_msgs/msg/Vector3"]
    twist = T["geometry_msgs/msg/Twist"](
        linear=V3(x=v[0], y=v[1], z=v[2]), angular=V3(x=v[3], y=v[4], z=v[5])
    )
    odom = T["nav_msgs/msg/Odometry"](
        header=header,
        child_frame_id="base",
        pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
        twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=np.zeros(36)),
    )
    return bytes(ts.serialize_cdr(odom, "nav_msgs/msg/Odometry"))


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


# ---------------------------------------------------------------- operator commands


@dataclass(frozen=True)
class Command:
    """A decoded, validated operator command (the fields its kind has; the rest at defaults)."""

    kind: str
    client: str
    lease: str
    seq: int
    stamp: float
    expiry_s: float = 0.0
    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    mode: str = ""
    name: str = ""
    argument: str = ""
    value: float = 0.0
    category: int = 1
    reset: bool = False
    op: str = ""


def encode_command(kind: str, client: str, lease: str, seq: int, stamp: float, **fields) -> bytes:
    """CDR bytes of an operator command of ``kind`` (``COMMANDS``); ``fields`` as in ``Command``."""
    if kind not in COMMANDS:
        raise ValueError(f"unknown command kind '{kind}' (valid: {', '.join(COMMANDS)})")
    ts = typestore()
    T = ts.types
    name = COMMANDS[kind]
    common = dict(
        schema_version=SCHEMA_VERSION, client=client, lease=lease, seq=int(seq), header=_header(ts, stamp, "")
    )
    if kind == "velocity":
        vx, vy, wz = (float(x) for x in fields.get("velocity", (0.0, 0.0, 0.0)))
        V3 = T["geometry_msgs/msg/Vector3"]
        twist = T["geometry_msgs/msg/Twist"](linear=V3(x=vx, y=vy, z=0.0), angular=V3(x=0.0, y=0.0, z=wz))
        msg = T[name](**common, expiry_s=float(fields.get("expiry_s", 0.5)), twist=twist)
    elif kind == "mode":
        msg = T[name](**common, mode=str(fields["mode"]))
    elif kind == "action":
        msg = T[name](
            **common,
            name=str(fields["name"]),
            argument=str(fields.get("argument", "")),
            value=float(fields.get("value", 0.0)),
        )
    elif kind == "estop":
        category, reset = int(fields.get("category", 1)), bool(fields.get("reset", False))
        msg = T[name](**common, category=category, reset=reset)
    else:
        msg = T[name](**common, op=str(fields["op"]))
    return bytes(ts.serialize_cdr(msg, name))


def decode_command(kind: str, data: bytes) -> Command:
    """Decode and validate an operator command.

    Raises:
        MessageError: Oversized, undecodable, another schema version, NaN/Inf, a value out of
            range, or an unknown mode, action or lease operation.
    """
    if kind not in COMMANDS:
        raise MessageError(f"unknown command kind '{kind}'")
    data = bytes(data)
    if len(data) > MAX_MESSAGE_BYTES:
        raise MessageError(f"{kind} command of {len(data)} bytes (limit {MAX_MESSAGE_BYTES})")
    try:
        msg = typestore().deserialize_cdr(data, COMMANDS[kind])
    except Exception as exc:  # truncated or foreign payloads raise several types
        raise MessageError(f"malformed {kind} command ({type(exc).__name__})") from None
    if msg.schema_version != SCHEMA_VERSION:
        raise MessageError(f"{kind} command schema version {msg.schema_version}, expected {SCHEMA_VERSION}")
    stamp = _stamp(msg.header)
    if not np.isfinite(stamp) or len(msg.client) == 0 or len(msg.client) > 64 or len(msg.lease) > 64:
        raise MessageError(f"{kind} command with a bad stamp, client or lease")
    base = dict(kind=kind, client=str(msg.client), lease=str(msg.lease), seq=int(msg.seq), stamp=stamp)
    if kind == "velocity":
        t = msg.twist
        vel = (float(t.linear.x), float(t.linear.y), float(t.angular.z))
        if not np.isfinite(msg.expiry_s):
            raise MessageError("velocity command contains NaN or Inf")
        _check_velocity("velocity command", vel)
        if not (0.0 < msg.expiry_s <= 2.0):
            raise MessageError(f"velocity command expiry {msg.expiry_s} s not in (0, 2]")
        return Command(**base, expiry_s=float(msg.expiry_s), velocity=vel)
    if kind == "mode":
        if msg.mode not in MODES:
            raise MessageError(f"unknown mode '{msg.mode}' (valid: {', '.join(MODES)})")
        return Command(**base, mode=str(msg.mode))
    if kind == "action":
        if msg.name not in ACTIONS:
            raise MessageError(f"unknown action '{msg.name}' (valid: {', '.join(ACTIONS)})")
        if not np.isfinite(msg.value) or len(msg.argument) > 256:
            raise MessageError("action with a non-finite value or an oversized argument")
        return Command(**base, name=str(msg.name), argument=str(msg.argument), value=float(msg.value))
    if kind == "estop":
        if msg.category not in (0, 1):
            raise MessageError(f"E-stop category {msg.category} (valid: 0, 1)")
        return Command(**base, category=int(msg.category), reset=bool(msg.reset))
    if msg.op not in LEASE_OPS:
        raise MessageError(f"unknown lease operation '{msg.op}' (valid: {', '.join(LEASE_OPS)})")
    return Command(**base, op=str(msg.op))


def _check_velocity(what: str, vel: tuple[float, float, float]) -> None:
    if not np.all(np.isfinite(vel)):
        raise MessageError(f"{what} contains NaN or Inf")
    if max(abs(vel[0]), abs(vel[1])) > 2.0 or abs(vel[2]) > 2.0:
        raise MessageError(f"{what} {vel} out of range (|v| ≤ 2 m/s, |ω| ≤ 2 rad/s)")


TWIST = "geometry_msgs/msg/Twist"


def decode_twist(data: bytes, encoding: str = "cdr") -> tuple[float, float, float]:
    """(vx, vy, ωz) of a ``geometry_msgs/Twist`` (``/cmd_vel``): CDR, or JSON as Foxglove sends it.

    The same checks as a velocity command's. The other three components (a legged base in the
    plane cannot follow them) must be finite and are ignored.

    Raises:
        MessageError: Oversized, undecodable, an unknown encoding, NaN/Inf or out of range.
    """
    data = bytes(data)
    if len(data) > MAX_MESSAGE_BYTES:
        raise MessageError(f"cmd_vel of {len(data)} bytes (limit {MAX_MESSAGE_BYTES})")
    try:
        if encoding == "cdr":
            t = typestore().deserialize_cdr(data, TWIST)
            lin = (t.linear.x, t.linear.y, t.linear.z)
            ang = (t.angular.x, t.angular.y, t.angular.z)
        elif encoding == "json":
            d = json.loads(data)
            lin = tuple(float(d["linear"].get(k, 0.0)) for k in "xyz")
            ang = tuple(float(d["angular"].get(k, 0.0)) for k in "xyz")
        else:
            raise MessageError(f"cmd_vel in encoding '{encoding}' (valid: cdr, json)")
    except MessageError:
        raise
    except Exception as exc:  # truncated CDR, bad JSON, missing fields, non-numbers
        raise MessageError(f"malformed cmd_vel Twist ({type(exc).__name__})") from None
    if not np.all(np.isfinite([*lin, *ang])):
        raise MessageError("cmd_vel contains NaN or Inf")
    vel = (float(lin[0]), float(lin[1]), float(ang[2]))
    _check_velocity("cmd_vel", vel)
    return vel


# ---------------------------------------------------------------- robot status


def encode_status(stamp: float, **fields) -> bytes:
    """CDR bytes of a ``pronghorn_msgs/Status`` (the fields of its definition)."""
    ts = typestore()
    defaults = dict(
        mode="",
        gait="",
        walk_gait="",
        mu=0.0,
        mu_estimate=0.0,
        lease_holder="",
        estop="none",
        safety="ok",
        mission="",
        mission_step="",
        warnings=[],
        accepted=0,
        rejected=0,
        ignored=0,
        base_position=np.zeros(3),
        base_velocity=np.zeros(3),
        max_torque=0.0,
        deadline_misses=0,
        teleop="",
        foot_force=np.zeros(3),
        thermal_max_c=float("nan"),
    )
    defaults.update(fields)
    defaults["base_position"] = np.asarray(defaults["base_position"], dtype=float)
    defaults["base_velocity"] = np.asarray(defaults["base_velocity"], dtype=float)
    defaults["foot_force"] = np.asarray(defaults["foot_force"], dtype=float)
    defaults["warnings"] = [str(w) for w in defaults["warnings"]]
    for key in ("accepted", "rejected", "ignored", "deadline_misses"):
        defaults[key] = int(defaults[key])
    for key in ("mu", "mu_estimate", "max_torque", "thermal_max_c"):
        defaults[key] = float(defaults[key])
    msg = ts.types[STATUS](schema_version=SCHEMA_VERSION, header=_header(ts, stamp, "robot"), **defaults)
    return bytes(ts.serialize_cdr(msg, STATUS))


def decode_status(data: bytes) -> dict:
    """A ``Status`` as a dict (``MessageError`` when malformed)."""
    try:
        msg = typestore().deserialize_cdr(bytes(data), STATUS)
    except Exception as exc:
        raise MessageError(f"malformed Status ({type(exc).__name__})") from None
    if msg.schema_version != SCHEMA_VERSION:
        raise MessageError(f"Status schema version {msg.schema_version}, expected {SCHEMA_VERSION}")
    out = {k: getattr(msg, k) for k in msg.__dataclass_fields__ if k not in ("header", "schema_version")}
    out["stamp"] = _stamp(msg.header)
    out["warnings"] = list(out["warnings"])
    out["base_position"] = np.asarray(out["base_position"], dtype=float)
    out["base_velocity"] = np.asarray(out["base_velocity"], dtype=float)
    out["foot_force"] = np.asarray(out["foot_force"], dtype=float)
    return out
