"""What a recording of :mod:`pronghorn.record.mcap_log` holds: topics, ROS 2 types, metadata.

Shared by the writer (:mod:`pronghorn.record.mcap_recorder`) and the reader
(:mod:`pronghorn.record.mcap_reader`), so that both agree on the names and neither imports
the other; the file format itself is described in :mod:`pronghorn.record.mcap_log`.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from typing import Any

import numpy as np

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
    typestore,
)

__all__ = [
    "CONTACT_TOPIC_RE",
    "FORMAT_VERSION",
    "JOINT_STATE",
    "LIBRARY",
    "METADATA_NAME",
    "ODOMETRY",
    "OFFERED_QOS",
    "POSE_STAMPED",
    "STRING",
    "TF",
    "TASK_TOPIC_RE",
    "TOPIC_BASE_POSE",
    "TOPIC_BASE_TWIST",
    "TOPIC_JOINT_STATES",
    "TOPIC_ODOM",
    "TOPIC_ROBOT_DESCRIPTION",
    "TOPIC_TF",
    "TOPIC_TF_STATIC",
    "TWIST_STAMPED",
    "WRENCH_STAMPED",
    "check_names",
    "checked_vector",
    "typestore",
]

# the live topics' names and types come from ``pronghorn.topics``; format 1's base topics
# (read, no longer written: ``/odom`` holds both since format 2)
TOPIC_BASE_POSE = "/base/pose"
TOPIC_BASE_TWIST = "/base/twist"

POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
TWIST_STAMPED = "geometry_msgs/msg/TwistStamped"
WRENCH_STAMPED = "geometry_msgs/msg/WrenchStamped"

METADATA_NAME = "pronghorn"
FORMAT_VERSION = "2"  # 2: /odom for /base/pose and /base/twist; the tf tree and the URDF
# The writer name in the MCAP header; kept as the original module's so files stay byte-identical.
LIBRARY = "pronghorn.record.mcap_log"

# Topic name tokens: a letter, then letters, digits or underscores; "/" separates tokens.
_NAME_RE = re.compile(r"[A-Za-z][A-Za-z0-9_]*(/[A-Za-z][A-Za-z0-9_]*)*")
CONTACT_TOPIC_RE = re.compile(r"/contacts/(.+)/(commanded|actual)")
TASK_TOPIC_RE = re.compile(r"/tasks/(.+)/error")

# Offered QoS in the YAML form rosbag2 (Humble) writes: reliable, volatile, keep last 10; zero
# durations are the RMW defaults. Lets ``ros2 bag play`` pick a QoS for each topic.
OFFERED_QOS = (
    "- history: 1\n  depth: 10\n  reliability: 1\n  durability: 2\n"
    "  deadline:\n    sec: 0\n    nsec: 0\n  lifespan:\n    sec: 0\n    nsec: 0\n"
    "  liveliness: 1\n  liveliness_lease_duration:\n    sec: 0\n    nsec: 0\n"
    "  avoid_ros_namespace_conventions: false"
)


def check_names(kind: str, names: Sequence[str], topic_safe: bool) -> list[str]:
    """``names`` as a list of strings; ValueError on duplicates, empty or (topic_safe) bad tokens."""
    if isinstance(names, str):
        raise ValueError(f"{kind} must be a sequence of names, not a string")
    out = [str(n) for n in names]
    if len(set(out)) != len(out):
        raise ValueError(f"{kind} has duplicates: {out}")
    for n in out:
        if not n:
            raise ValueError(f"{kind} has an empty name")
        if topic_safe and _NAME_RE.fullmatch(n) is None:
            raise ValueError(f"{kind} entry {n!r} is not a valid ROS topic name token")
    return out


def checked_vector(what: str, x: Any, size: int, finite: bool) -> np.ndarray:
    """``x`` as a float64 array of shape ``(size,)``; ValueError naming ``what`` otherwise."""
    try:
        a = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be a numeric array of shape ({size},)") from None
    if a.shape != (size,):
        raise ValueError(f"{what} must have shape ({size},), got {a.shape}")
    if finite and not np.all(np.isfinite(a)):
        raise ValueError(f"{what} has non-finite entries at {np.flatnonzero(~np.isfinite(a)).tolist()}")
    return a
