"""Record what ``pronghorn robot`` does to an MCAP file that survives ``kill -9``.

The file is a rosbag2-style MCAP (profile ``ros2``, ``ros2msg`` schemas, CDR messages)
written by :class:`pronghorn.record.always_valid.AlwaysValidMcapWriter`: it is flushed, with a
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

What the robot receives, every message as it arrived (through ``node.on_received``, before the
node checks it; log and publish time: ``node.clock()`` on arrival), the bytes unchanged:

* ``/cmd/velocity``, ``/cmd/mode``, ``/cmd/action``, ``/cmd/estop``: the operator commands,
  ``pronghorn_msgs/msg/{VelocityCommand,ModeCommand,ActionCommand,EStop}``; ``/lease``
  ``pronghorn_msgs/msg/LeaseRequest``; ``/cmd/haptic_pose`` ``pronghorn_msgs/msg/HapticCommand``.
  Their schemas carry the full definitions (``pronghorn.comm.messages.DEFINITIONS`` and the
  standard types they use), so readers need no pronghorn code. A command the node then
  refuses (stale, replayed, out of range, no lease) is recorded all the same.
* ``/cmd/undecoded`` ``pronghorn_msgs/msg/UndecodedMessage`` (defined here): a received payload
  that does not decode as its kind's type (or of an unknown kind, or over ``max_payload_bytes``),
  with the kind, the expected type, the decoder's error, the size and the bytes (the first
  ``max_payload_bytes``). A typed channel holds only messages of its type, so any reader can
  decode every message of the file.

With cameras (``offer_frame``, from the camera thread): ``/camera/rgb`` and ``/camera/thermal``
``sensor_msgs/msg/CompressedImage`` (``format`` ``png``, frame ``camera_<name>``; log time: the
frame's stamp), registered with the first frame.

Received messages and frames are queued (any thread) and written by :meth:`NodeRecorder.write_node`
(the control thread: the writer is not thread safe); the queue is bounded in bytes
(``max_queued_bytes``), what does not fit is dropped and counted in :attr:`NodeRecorder.dropped`.
"""

from __future__ import annotations

import json
import math
import os
import re
import threading
import warnings
from typing import Any

import numpy as np

from pronghorn.record.always_valid import AlwaysValidMcapWriter
from pronghorn.record.mcap_format import OFFERED_QOS
from pronghorn.robot.recording_schema import (
    COMPRESSED,
    FORMAT_VERSION,
    JOINT_STATE,
    METADATA_NAME,
    ODOMETRY,
    RECEIVED,
    STRING,
    TOPIC_JOINT_STATES,
    TOPIC_ODOMETRY,
    TOPIC_STATUS,
    TOPIC_UNDECODED,
    UNDECODED,
    received_topic,
    typestore,
)

__all__ = ["NodeRecorder", "UNDECODED", "received_topic"]

_CHUNK_BYTES = 1 << 20  # flush early when the open chunk grows past this (uncompressed)
_CAMERA_NAME_RE = re.compile(r"[A-Za-z][A-Za-z0-9_]*")


def _ns(t: Any) -> int | None:
    """``t`` seconds as integer nanoseconds, None when it is not a finite non-negative number."""
    try:
        t = float(t)
    except (TypeError, ValueError):
        return None
    return round(t * 1e9) if math.isfinite(t) and t >= 0.0 else None


class _Inbox:
    """A thread-safe queue of (topic, type, log time ns or None, CDR bytes), bounded in bytes."""

    def __init__(self, max_bytes: int) -> None:
        self._lock = threading.Lock()
        self._items: list[tuple[str, str, int | None, bytes]] = []
        self._bytes = 0
        self.max_bytes = max_bytes
        self.dropped = 0

    def put(self, topic: str, typ: str, ns: int | None, data: bytes) -> None:
        with self._lock:
            if self._bytes + len(data) > self.max_bytes:
                self.dropped += 1
                return
            self._items.append((topic, typ, ns, data))
            self._bytes += len(data)

    def take(self) -> list[tuple[str, str, int | None, bytes]]:
        with self._lock:
            items, self._items, self._bytes = self._items, [], 0
        return items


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

    The recorder sets ``node.on_received`` (calling the hook that was there before, if any) and
    queues what the node receives (:meth:`offer_received`) and the camera frames
    (:meth:`offer_frame`), from any thread; :meth:`write_node` writes the queue, so a message
    reaches the file at the first flush after the tick that follows its arrival.

    Usable as a context manager; :meth:`close` writes what is queued, flushes and closes the
    file and gives ``node.on_received`` back.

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
        max_payload_bytes: A received payload longer than this is recorded on
            ``/cmd/undecoded``, cut to this length (the node itself refuses commands over
            4096 bytes).
        max_queued_bytes: Bound of the queue between the receiving threads and
            :meth:`write_node`; a message or frame that does not fit is dropped and counted in
            :attr:`dropped` (a control loop that stopped calling :meth:`write_node`).

    Raises:
        ValueError: A non-positive rate, ``flush_every_s`` or bound.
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
        max_payload_bytes: int = 65536,
        max_queued_bytes: int = 32 << 20,
    ) -> None:
        self._period = _period_ns("rate_hz", rate_hz)
        self._status_period = _period_ns("status_rate_hz", status_rate_hz)
        flush_every_s = float(flush_every_s)
        if not (math.isfinite(flush_every_s) and flush_every_s > 0.0):
            raise ValueError(f"flush_every_s must be positive and finite, got {flush_every_s}")
        if int(max_payload_bytes) <= 0 or int(max_queued_bytes) <= 0:
            raise ValueError("max_payload_bytes and max_queued_bytes must be positive")
        self._flush_every = max(1, round(flush_every_s * 1e9))
        self._max_payload = int(max_payload_bytes)
        self._inbox = _Inbox(int(max_queued_bytes))
        self._joint_names = [str(n) for n in node.robot.joint_names]
        ts = self._ts = typestore()
        T = ts.types
        self._Header, self._Time = T["std_msgs/msg/Header"], T["builtin_interfaces/msg/Time"]
        self._JointState, self._Odometry, self._String = T[JOINT_STATE], T[ODOMETRY], T[STRING]
        self._Pose, self._Point = T["geometry_msgs/msg/Pose"], T["geometry_msgs/msg/Point"]
        self._Quaternion = T["geometry_msgs/msg/Quaternion"]
        self._PoseCov = T["geometry_msgs/msg/PoseWithCovariance"]
        self._Twist, self._Vector3 = T["geometry_msgs/msg/Twist"], T["geometry_msgs/msg/Vector3"]
        self._TwistCov = T["geometry_msgs/msg/TwistWithCovariance"]
        self._Compressed, self._Undecoded = T[COMPRESSED], T[UNDECODED]
        self._zero_cov = np.zeros(36)

        self.error: OSError | None = None
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._seq: dict[int, int] = {}
        self._writer: AlwaysValidMcapWriter | None = AlwaysValidMcapWriter(
            path, profile="ros2", library="pronghorn.robot.recording", fsync=fsync
        )
        try:
            w = self._writer
            cfg = getattr(node, "cfg", None)
            w.add_metadata(
                METADATA_NAME,
                {
                    "format_version": FORMAT_VERSION,
                    "robot": str(getattr(cfg, "robot", "")),
                    "control_rate": str(getattr(cfg, "control_rate", "")),
                    "rate_hz": str(float(rate_hz)),
                    "status_rate_hz": str(float(status_rate_hz)),
                    "joint_names": json.dumps(self._joint_names),
                },
            )
            self._ch_joints = self._channel(w, TOPIC_JOINT_STATES, JOINT_STATE)
            self._ch_odom = self._channel(w, TOPIC_ODOMETRY, ODOMETRY)
            self._ch_status = self._channel(w, TOPIC_STATUS, STRING)
            for kind, typ in RECEIVED.items():
                self._channel(w, received_topic(kind), typ)
            self._channel(w, TOPIC_UNDECODED, UNDECODED)
            w.flush()
        except BaseException:
            self._writer.finish()
            self._writer = None
            raise
        self._next_state: int | None = None
        self._next_status: int | None = None
        self._last_flush: int | None = None
        self._last_ns = 0
        self._node, self._clock = node, node.clock
        self._prev_hook = getattr(node, "on_received", None)
        self._hook_fn = self._hook  # one bound method, to recognise it in node.on_received
        node.on_received = self._hook_fn

    @property
    def closed(self) -> bool:
        """Whether the recorder has stopped (closed, or after a write error)."""
        return self._writer is None

    @property
    def writer(self) -> AlwaysValidMcapWriter | None:
        """The underlying writer (flush counts and timings), None once closed."""
        return self._writer

    @property
    def dropped(self) -> int:
        """Received messages and frames dropped because the queue was full."""
        return self._inbox.dropped

    def _channel(self, w: AlwaysValidMcapWriter, topic: str, typ: str) -> int:
        """The channel of ``topic`` (control thread), registered with its schema on first use."""
        ch = self._channels.get(topic)
        if ch is None:
            schema = self._schemas.get(typ)
            if schema is None:
                # the type's definition, then every type it uses (rosbag2's "MSG: pkg/Type" sections)
                text = self._ts.generate_msgdef(typ, ros_version=2)[0]
                schema = self._schemas[typ] = w.register_schema(typ, "ros2msg", text.encode())
            ch = self._channels[topic] = w.register_channel(
                topic, "cdr", schema, {"offered_qos_profiles": OFFERED_QOS}
            )
            self._seq[ch] = 0
        return ch

    # ---------------------------------------------------------------- any thread
    def _hook(self, kind: str, payload: bytes) -> None:
        try:
            self.offer_received(kind, payload)
        finally:
            if self._prev_hook is not None:
                self._prev_hook(kind, payload)

    def _now_ns(self, stamp: float | None) -> int | None:
        return _ns(self._clock() if stamp is None else stamp)

    def offer_received(self, kind: str, payload: bytes, stamp: float | None = None) -> None:
        """Queue a message the node received (any thread; ``node.on_received`` calls it).

        A payload that decodes as its kind's type is queued unchanged for ``/cmd/<kind>``
        (``/lease``), anything else as an ``UndecodedMessage`` for ``/cmd/undecoded``.

        Args:
            kind: velocity, mode, action, estop, lease or haptic.
            payload: The CDR bytes as received.
            stamp: Arrival time on the robot's clock (s); default ``node.clock()`` now. A time
                that is not finite or negative is replaced by the next tick's as log time (an
                ``UndecodedMessage``'s header stamp is then zero).
        """
        if self._writer is None:
            return
        data = bytes(payload)
        ns = self._now_ns(stamp)
        kind = str(kind)
        typ = RECEIVED.get(kind, "")
        if not typ:
            error = f"unknown kind {kind!r}"
        elif len(data) > self._max_payload:
            error = f"{len(data)} bytes, over max_payload_bytes = {self._max_payload}"
        else:
            try:
                self._ts.deserialize_cdr(data, typ)
            except Exception as exc:  # rosbags raises several types on truncated or foreign bytes
                error = f"{type(exc).__name__}: {exc}"[:256]
            else:
                self._inbox.put(received_topic(kind), typ, ns, data)
                return
        msg = self._Undecoded(
            header=self._Header(stamp=self._stamp(ns or 0), frame_id=""),
            kind=kind[:64],
            expected_type=typ,
            error=error,
            size=min(len(data), 0xFFFFFFFF),
            data=np.frombuffer(data[: self._max_payload], dtype=np.uint8),
        )
        self._inbox.put(TOPIC_UNDECODED, UNDECODED, ns, bytes(self._ts.serialize_cdr(msg, UNDECODED)))

    def offer_frame(self, name: str, png: bytes, stamp: float | None = None) -> None:
        """Queue a camera frame for ``/camera/<name>`` (any thread: the camera's).

        Args:
            name: The camera, ``rgb`` or ``thermal`` (a letter, then letters, digits or ``_``).
            png: The PNG-encoded image.
            stamp: Capture time on the robot's clock (s); default ``node.clock()`` now.

        Raises:
            ValueError: ``name`` is not a valid topic name token.
        """
        if _CAMERA_NAME_RE.fullmatch(name) is None:
            raise ValueError(f"camera name {name!r} is not a valid topic name token")
        if self._writer is None:
            return
        ns = self._now_ns(stamp)
        msg = self._Compressed(
            header=self._Header(stamp=self._stamp(ns or 0), frame_id=f"camera_{name}"),
            format="png",
            data=np.frombuffer(png, dtype=np.uint8),
        )
        self._inbox.put(f"/camera/{name}", COMPRESSED, ns, bytes(self._ts.serialize_cdr(msg, COMPRESSED)))

    # ---------------------------------------------------------------- control thread
    def write_node(self, node: Any) -> None:
        """Record ``node`` if its clock reached the next sample time (call once per tick).

        Also writes the received messages and frames queued since the last call. A tick whose
        clock is not finite or negative is skipped (the queue waits for the next one).
        """
        if self._writer is None:
            return
        t = float(node.clock())
        if not (math.isfinite(t) and t >= 0.0):
            return
        ns = self._last_ns = round(t * 1e9)
        if self._last_flush is None:
            self._last_flush = ns
        try:
            self._write_queued(self._writer, ns)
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

    def _write_queued(self, w: AlwaysValidMcapWriter, ns: int) -> None:
        for topic, typ, t, data in self._inbox.take():
            ch = self._channel(w, topic, typ)
            t = ns if t is None else t
            w.add_message(ch, log_time=t, data=data, publish_time=t, sequence=self._seq[ch])
            self._seq[ch] += 1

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
        q, v = node.estimated_state()  # the estimate: the robot has no ground truth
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
        self._add(self._ch_joints, ns, js, JOINT_STATE)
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
        self._add(self._ch_odom, ns, odom, ODOMETRY)

    def _write_status(self, node: Any, ns: int) -> None:
        text = json.dumps(_jsonable(node.status()), allow_nan=False, separators=(",", ":"))
        self._add(self._ch_status, ns, self._String(data=text), STRING)

    def _detach(self) -> None:
        """Give ``node.on_received`` back (if it is still this recorder's) and empty the queue."""
        if getattr(self._node, "on_received", None) is self._hook_fn:
            self._node.on_received = self._prev_hook
        self._inbox.take()

    def _fail(self, err: OSError) -> None:
        self.error = err
        warnings.warn(f"recording stopped: {err}", RuntimeWarning, stacklevel=3)
        writer, self._writer = self._writer, None
        self._detach()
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
        """Write what is queued, flush and close the file (after the control loop). Idempotent."""
        writer, self._writer = self._writer, None
        if writer is None:
            return
        try:
            self._write_queued(writer, self._last_ns)
        finally:
            self._detach()
            writer.finish()

    def __enter__(self) -> NodeRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
