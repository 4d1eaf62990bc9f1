"""Record what ``pronghorn robot`` does to an MCAP file that survives ``kill -9``.

The file is a rosbag2-style MCAP (profile ``ros2``, ``ros2msg`` schemas, CDR messages)
written by :class:`pronghorn.record.mcap_log.AlwaysValidMcapWriter`: it is flushed, with a
complete summary and footer, every ``flush_every_s`` of robot time, so whatever ends the
process, the file opens with ``mcap.reader.make_reader`` + ``mcap_ros2`` and with
``rosbags.highlevel.AnyReader([Path(file)])`` and holds everything up to the last flush
(see that class for the exact guarantees).

Topics (log time, publish time and header stamps: ``node.clock()``):

* ``/joint_states`` ``sensor_msgs/msg/JointState`` at ``rate_hz``: joint names, positions,
  velocities and efforts (the torques applied at the last tick, ``node.tau``).
* ``/base/odometry`` ``nav_msgs/msg/Odometry`` at ``rate_hz``: the simulator's true base
  pose in frame ``world`` and its twist in frame ``base`` (child frame), covariances zero.
* ``/status`` ``std_msgs/msg/String`` at ``status_rate_hz``: ``node.status()`` as JSON
  (arrays as lists, non-finite numbers as ``null``).
"""

from __future__ import annotations

import json
import math
import os
import warnings
from typing import Any

import numpy as np

from pronghorn.record.mcap_log import _OFFERED_QOS, AlwaysValidMcapWriter, _typestore

__all__ = ["NodeRecorder"]

TOPIC_JOINT_STATES = "/joint_states"
TOPIC_ODOMETRY = "/base/odometry"
TOPIC_STATUS = "/status"

_JOINT_STATE = "sensor_msgs/msg/JointState"
_ODOMETRY = "nav_msgs/msg/Odometry"
_STRING = "std_msgs/msg/String"
_METADATA_NAME = "pronghorn_robot"
_FORMAT_VERSION = "1"
_CHUNK_BYTES = 1 << 20  # flush early when the open chunk grows past this (uncompressed)


def _jsonable(x: Any) -> Any:
    """``x`` with NumPy arrays/scalars as lists/numbers and non-finite floats as None."""
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, np.generic):
        return _jsonable(x.item())
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if x is None or isinstance(x, (str, int, float, bool)):
        return x
    return str(x)


def _period_ns(what: str, rate_hz: float) -> int:
    rate_hz = float(rate_hz)
    if not (math.isfinite(rate_hz) and rate_hz > 0.0):
        raise ValueError(f"{what} must be positive and finite, got {rate_hz}")
    return max(1, round(1e9 / rate_hz))


class NodeRecorder:
    """Record a ``RobotNode`` to a crash-safe MCAP file; :meth:`write_node` once per tick.

    Ticks are decimated by robot time: the state is recorded on the first tick at or after
    each multiple of ``1 / rate_hz`` (the status of ``1 / status_rate_hz``) since the first
    one, without bursts after a pause. The file is valid (empty, with its channels) from
    the constructor on. An ``OSError`` while writing (e.g. a full disk) does not reach the
    control loop: the recorder warns once, keeps it in :attr:`error` and stops recording.

    Usable as a context manager; :meth:`close` flushes and closes the file.

    Args:
        path: Output ``.mcap`` file (overwritten).
        node: The node to record (its joint names and configuration go into the file).
        rate_hz: Rate of ``/joint_states`` and ``/base/odometry``.
        status_rate_hz: Rate of ``/status``.
        flush_every_s: Robot time between flushes: a killed process loses at most about
            this much (plus the ticks since the last flush).
        fsync: ``fdatasync`` after each flush, against power loss. Off by default: a killed
            process loses nothing more without it (the data is in the page cache), and it
            stalled the calling tick by up to ~60 ms (median ~1 ms) on a VM's ext4 disk.

    Raises:
        ValueError: A non-positive rate or ``flush_every_s``.
        OSError: The file cannot be created.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        node: Any,
        rate_hz: float = 100.0,
        status_rate_hz: float = 10.0,
        flush_every_s: float = 1.0,
        fsync: bool = False,
    ) -> None:
        self._period = _period_ns("rate_hz", rate_hz)
        self._status_period = _period_ns("status_rate_hz", status_rate_hz)
        flush_every_s = float(flush_every_s)
        if not (math.isfinite(flush_every_s) and flush_every_s > 0.0):
            raise ValueError(f"flush_every_s must be positive and finite, got {flush_every_s}")
        self._flush_every = max(1, round(flush_every_s * 1e9))
        self._joint_names = [str(n) for n in node.ctx.robot.joint_names]
        ts = self._ts = _typestore()
        T = ts.types
        self._Header, self._Time = T["std_msgs/msg/Header"], T["builtin_interfaces/msg/Time"]
        self._JointState, self._Odometry, self._String = T[_JOINT_STATE], T[_ODOMETRY], T[_STRING]
        self._Pose, self._Point = T["geometry_msgs/msg/Pose"], T["geometry_msgs/msg/Point"]
        self._Quaternion = T["geometry_msgs/msg/Quaternion"]
        self._PoseCov = T["geometry_msgs/msg/PoseWithCovariance"]
        self._Twist, self._Vector3 = T["geometry_msgs/msg/Twist"], T["geometry_msgs/msg/Vector3"]
        self._TwistCov = T["geometry_msgs/msg/TwistWithCovariance"]
        self._zero_cov = np.zeros(36)

        self.error: OSError | None = None
        self._writer: AlwaysValidMcapWriter | None = AlwaysValidMcapWriter(
            path, profile="ros2", library="pronghorn.robot.recording", fsync=fsync
        )
        try:
            w = self._writer
            cfg = getattr(node, "cfg", None)
            w.add_metadata(
                _METADATA_NAME,
                {
                    "format_version": _FORMAT_VERSION,
                    "robot": str(getattr(cfg, "robot", "")),
                    "control_rate": str(getattr(cfg, "control_rate", "")),
                    "rate_hz": str(float(rate_hz)),
                    "status_rate_hz": str(float(status_rate_hz)),
                    "joint_names": json.dumps(self._joint_names),
                },
            )
            schema = {
                name: w.register_schema(name, "ros2msg", ts.generate_msgdef(name, ros_version=2)[0].encode())
                for name in (_JOINT_STATE, _ODOMETRY, _STRING)
            }
            qos = {"offered_qos_profiles": _OFFERED_QOS}
            self._ch_joints = w.register_channel(TOPIC_JOINT_STATES, "cdr", schema[_JOINT_STATE], qos)
            self._ch_odom = w.register_channel(TOPIC_ODOMETRY, "cdr", schema[_ODOMETRY], qos)
            self._ch_status = w.register_channel(TOPIC_STATUS, "cdr", schema[_STRING], qos)
            w.flush()
        except BaseException:
            self._writer.finish()
            self._writer = None
            raise
        self._next_state: int | None = None
        self._next_status: int | None = None
        self._last_flush: int | None = None
        self._seq = {self._ch_joints: 0, self._ch_odom: 0, self._ch_status: 0}

    @property
    def closed(self) -> bool:
        """Whether the recorder has stopped (closed, or after a write error)."""
        return self._writer is None

    @property
    def writer(self) -> AlwaysValidMcapWriter | None:
        """The underlying writer (flush counts and timings), None once closed."""
        return self._writer

    def write_node(self, node: Any) -> None:
        """Record ``node`` if its clock reached the next sample time (call once per tick).

        A tick whose clock is not finite or negative is skipped.
        """
        if self._writer is None:
            return
        t = float(node.clock())
        if not (math.isfinite(t) and t >= 0.0):
            return
        ns = round(t * 1e9)
        if self._last_flush is None:
            self._last_flush = ns
        try:
            if self._next_state is None or ns >= self._next_state:
                self._next_state = self._advance(self._next_state, ns, self._period)
                self._write_state(node, ns)
            if self._next_status is None or ns >= self._next_status:
                self._next_status = self._advance(self._next_status, ns, self._status_period)
                self._write_status(node, ns)
            if ns - self._last_flush >= self._flush_every or self._writer.pending_bytes > _CHUNK_BYTES:
                self._last_flush = ns
                self._writer.flush()
        except OSError as err:
            self._fail(err)

    @staticmethod
    def _advance(due: int | None, ns: int, period: int) -> int:
        """The next sample time: on the grid of the first one, never in the past."""
        nxt = ns + period if due is None else due + period
        return nxt if nxt > ns else ns + period

    def _stamp(self, ns: int) -> Any:
        return self._Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)

    def _add(self, ch: int, ns: int, msg: Any, typ: str) -> None:
        assert self._writer is not None
        data = bytes(self._ts.serialize_cdr(msg, typ))
        self._writer.add_message(ch, log_time=ns, data=data, publish_time=ns, sequence=self._seq[ch])
        self._seq[ch] += 1

    def _write_state(self, node: Any, ns: int) -> None:
        q, v = node.ctx.sim.state()
        q = np.asarray(q, dtype=np.float64)
        v = np.asarray(v, dtype=np.float64)
        stamp = self._stamp(ns)
        js = self._JointState(
            header=self._Header(stamp=stamp, frame_id=""),
            name=self._joint_names,
            position=q[7:].copy(),
            velocity=v[6:].copy(),
            effort=np.asarray(node.tau, dtype=np.float64).copy(),
        )
        self._add(self._ch_joints, ns, js, _JOINT_STATE)
        V3 = self._Vector3
        pose = self._Pose(
            position=self._Point(x=float(q[0]), y=float(q[1]), z=float(q[2])),
            orientation=self._Quaternion(x=float(q[3]), y=float(q[4]), z=float(q[5]), w=float(q[6])),
        )
        # Pinocchio's v[0:6]: base linear and angular velocity in the base frame = child_frame_id
        twist = self._Twist(
            linear=V3(x=float(v[0]), y=float(v[1]), z=float(v[2])),
            angular=V3(x=float(v[3]), y=float(v[4]), z=float(v[5])),
        )
        odom = self._Odometry(
            header=self._Header(stamp=stamp, frame_id="world"),
            child_frame_id="base",
            pose=self._PoseCov(pose=pose, covariance=self._zero_cov),
            twist=self._TwistCov(twist=twist, covariance=self._zero_cov),
        )
        self._add(self._ch_odom, ns, odom, _ODOMETRY)

    def _write_status(self, node: Any, ns: int) -> None:
        text = json.dumps(_jsonable(node.status()), allow_nan=False, separators=(",", ":"))
        self._add(self._ch_status, ns, self._String(data=text), _STRING)

    def _fail(self, err: OSError) -> None:
        self.error = err
        warnings.warn(f"recording stopped: {err}", RuntimeWarning, stacklevel=3)
        writer, self._writer = self._writer, None
        if writer is not None:
            writer.abort()

    def flush(self) -> None:
        """Flush now (done every ``flush_every_s`` by :meth:`write_node`)."""
        if self._writer is not None:
            try:
                self._writer.flush()
            except OSError as err:
                self._fail(err)

    def close(self) -> None:
        """Flush and close the file. Idempotent."""
        writer, self._writer = self._writer, None
        if writer is not None:
            writer.finish()

    def __enter__(self) -> NodeRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
