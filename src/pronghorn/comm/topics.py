"""The robot's ROS 2 topics (``pronghorn.topics``) with the encoders that need pronghorn's types.

The live Foxglove server (``pronghorn robot --foxglove PORT``) publishes these names and types,
and the robot recorder (``pronghorn robot --record``) writes the same ones, so a live view
and a recording open the same way in Foxglove or ``ros2 bag`` (the robot drawn from
``/robot_description`` and the tf tree). All are CDR with ``ros2msg`` schemas.

The tf tree: ``world`` → the URDF's root link (the estimate) and every link from its parent
(``pronghorn.model.link_tree``). Odometry is the estimate; a simulated robot's truth goes on
``/truth/odom`` only.
"""

from __future__ import annotations

from pronghorn.comm.messages import _header, typestore
from pronghorn.topics import (
    TOPICS,
    Topic,
    encode_joint_state,
    encode_markers,
    encode_odom,
    encode_string,
    encode_tf,
)

__all__ = [
    "TOPICS",
    "Topic",
    "encode_diagnostics",
    "encode_joint_state",
    "encode_markers",
    "encode_odom",
    "encode_string",
    "encode_tf",
    "msgdef",
]


def msgdef(type_name: str) -> bytes:
    """The ``ros2msg`` schema text of a type, with the definitions it uses (MCAP's convention)."""
    return typestore().generate_msgdef(type_name, ros_version=2)[0].encode()


def _cdr(msg, type_name: str) -> bytes:
    return bytes(typestore().serialize_cdr(msg, type_name))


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
