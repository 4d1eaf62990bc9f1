"""The topics and message types of a robot recording (:mod:`pronghorn.robot.recording`).

Kept apart from the recorder so the names a reader needs (topics, types, the
``UndecodedMessage`` definition) are in one place, with the type store that knows them all.
"""

from __future__ import annotations

from functools import cache
from typing import Any

from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from pronghorn.comm.messages import COMMANDS, DEFINITIONS, HAPTIC_COMMAND, STATUS, TWIST
from pronghorn.comm.topics import TOPICS
from pronghorn.topics import (
    JOINT_STATE,
    ODOMETRY,
    STRING,
    TF,
    TOPIC_JOINT_STATES,
    TOPIC_ODOM,
    TOPIC_ROBOT_DESCRIPTION,
    TOPIC_TF,
    TOPIC_TF_STATIC,
)

__all__ = [
    "COMPRESSED",
    "DIAGNOSTICS",
    "FORMAT_VERSION",
    "JOINT_STATE",
    "METADATA_NAME",
    "ODOMETRY",
    "RECEIVED",
    "STATUS",
    "STRING",
    "TF",
    "TOPIC_DIAGNOSTICS",
    "TOPIC_JOINT_STATES",
    "TOPIC_ODOM",
    "TOPIC_ROBOT_DESCRIPTION",
    "TOPIC_STATUS",
    "TOPIC_TF",
    "TOPIC_TF_STATIC",
    "TOPIC_TRUTH_ODOMETRY",
    "TOPIC_UNDECODED",
    "UNDECODED",
    "received_topic",
    "typestore",
]

# the live topics' names and types (``pronghorn.comm.topics.TOPICS``: the Foxglove server's;
# those the run recorder writes too from ``pronghorn.topics``)
TOPIC_TRUTH_ODOMETRY = "/truth/odom"
TOPIC_STATUS = "/status"
TOPIC_DIAGNOSTICS = "/diagnostics"
TOPIC_UNDECODED = "/cmd/undecoded"

DIAGNOSTICS = TOPICS[TOPIC_DIAGNOSTICS].type
COMPRESSED = TOPICS["/camera/rgb"].type
UNDECODED = "pronghorn_msgs/msg/UndecodedMessage"
_UNDECODED_DEFINITION = """\
# a payload the robot received that does not decode as its kind's type, as it arrived
# header.stamp: the robot's clock on arrival
std_msgs/Header header
# velocity | mode | action | estop | lease | haptic | cmd_vel (or the unknown kind it came as)
string kind
# the type it should have had (empty: unknown kind)
string expected_type
# why it was not decoded
string error
# bytes received; data holds the first max_payload_bytes of them
uint32 size
uint8[] data
"""
# the kinds ``RobotNode.on_received`` reports, with their types
RECEIVED = {**COMMANDS, "haptic": HAPTIC_COMMAND, "cmd_vel": TWIST}
METADATA_NAME = "pronghorn_robot"
# 2: received commands, undecoded payloads and camera frames; 3: the live topic table (/odom,
# /tf, /tf_static, /robot_description, /diagnostics, /truth/odom; /status typed)
FORMAT_VERSION = "3"


def received_topic(kind: str) -> str:
    """The topic a received message of ``kind`` is recorded on when it decodes."""
    if kind in ("lease", "cmd_vel"):
        return f"/{kind}"
    return "/cmd/haptic_pose" if kind == "haptic" else f"/cmd/{kind}"  # the Zenoh key's name


@cache
def typestore() -> Any:
    """ROS 2 Humble's types, pronghorn's (``pronghorn.comm.messages``) and ``UndecodedMessage``."""
    ts = get_typestore(Stores.ROS2_HUMBLE)
    for name, text in {**DEFINITIONS, UNDECODED: _UNDECODED_DEFINITION}.items():
        ts.register(get_types_from_msg(text, name))
    return ts
