"""Record a simulation run to MCAP with ROS 2 message types and read it back into NumPy.

The file is a rosbag2-style MCAP (profile ``ros2``): each channel has a ``ros2msg``
schema holding the full message definition and CDR-encoded messages, so Foxglove,
``mcap`` + ``mcap_ros2`` and ``rosbags`` decode it without this module.

Topics, one message of each per :meth:`McapRecorder.write` call (tick):

* ``/joint_states`` ``sensor_msgs/msg/JointState``: joint ``name``, ``position``,
  ``velocity`` and ``effort`` (the joint torques ``tau``).
* ``/odom`` ``nav_msgs/msg/Odometry``, frame ``world``: ``p_WB`` and the base orientation
  quaternion, and the base linear and angular velocity in the base frame (the child frame;
  ``v[0:6]`` in Pinocchio's convention). Format 1 had them on ``/base/pose``
  (PoseStamped) and ``/base/twist`` (TwistStamped); :func:`read_log` reads both.
* With a ``link_tree``: ``/tf`` ``tf2_msgs/msg/TFMessage`` (world → root link, every moving
  link from its parent) every tick, ``/tf_static`` and ``/robot_description`` (the URDF)
  at the first, so Foxglove draws the robot. The names and types are the live server's
  (``pronghorn.topics.TOPICS``).
* ``/contacts/<name>/commanded`` and ``/contacts/<name>/actual``
  ``geometry_msgs/msg/WrenchStamped``, frame ``world``: contact force in world axes
  (N), torque zero. Written only on ticks where the contact is in the mapping.
* ``/tasks/<name>/error`` ``geometry_msgs/msg/TwistStamped``, frame ``world``: a task
  error ``[x y z roll pitch yaw]`` (m, rad) carried in a twist, ``linear`` = position
  error, ``angular`` = rotation error. Written only on ticks where the task is present.

Log time, publish time and header stamps are all the simulation time ``t``.

Crash safety: messages go into chunks, and a chunk is closed and the file flushed
every ``flush_every_s`` of simulation time (and when a chunk grows past about 1 MiB).
Chunks always end on a tick boundary, so a file whose writer never finished (the
process was killed) still holds every complete tick up to the last flush;
:func:`read_log` reads such a file sequentially and warns that it is truncated. Such a
file has no footer or index: the seeking ``mcap.reader.make_reader`` and
``rosbags`` refuse it, ``mcap recover`` (the mcap CLI) can re-index it.

With ``McapRecorder(..., always_valid=True)`` the file is written by
:class:`AlwaysValidMcapWriter` instead: every flush writes the chunk *and* a complete
summary and footer (overwriting the previous ones), so the file a killed process leaves
is a finished, indexed MCAP up to the last flush, which ``make_reader``, ``rosbags`` and
:func:`read_log` (without a warning) open. See that class for what is guaranteed.

This module is the package's entry point for the format; the code lives in
:mod:`~pronghorn.record.mcap_format` (topics, types, metadata),
:mod:`~pronghorn.record.always_valid` (:class:`AlwaysValidMcapWriter`),
:mod:`~pronghorn.record.mcap_recorder` (:class:`McapRecorder`) and
:mod:`~pronghorn.record.mcap_reader` (:func:`read_log`).
"""

from pronghorn.record.always_valid import AlwaysValidMcapWriter
from pronghorn.record.mcap_format import TOPIC_BASE_POSE, TOPIC_BASE_TWIST, TOPIC_JOINT_STATES, TOPIC_ODOM
from pronghorn.record.mcap_reader import read_log
from pronghorn.record.mcap_recorder import McapRecorder

__all__ = [
    "AlwaysValidMcapWriter",
    "McapRecorder",
    "TOPIC_BASE_POSE",
    "TOPIC_BASE_TWIST",
    "TOPIC_JOINT_STATES",
    "TOPIC_ODOM",
    "read_log",
]
