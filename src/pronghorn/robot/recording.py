"""Record what ``pronghorn robot`` does to an MCAP file that survives ``kill -9``.

The file is a rosbag2-style MCAP (profile ``ros2``, ``ros2msg`` schemas, CDR messages)
written by :class:`pronghorn.record.always_valid.AlwaysValidMcapWriter`: it is flushed, with a
complete summary and footer, every ``flush_every_s`` of robot time, so whatever ends the
process, the file opens with ``mcap.reader.make_reader`` + ``mcap_ros2`` and with
``rosbags.highlevel.AnyReader([Path(file)])`` and holds everything up to the last flush
(see that class for the exact guarantees).

Topics (log time, publish time and header stamps: ``node.clock()``), the names and types of
the live Foxglove server (``pronghorn.comm.topics.TOPICS``), so a recording opens in Foxglove
with the robot drawn:

* ``/robot_description`` ``std_msgs/msg/String`` (the URDF) and ``/tf_static``
  ``tf2_msgs/msg/TFMessage`` (the links fixed to their parent), once, at the first tick.
* ``/joint_states`` ``sensor_msgs/msg/JointState`` at ``rate_hz``: joint names, positions,
  velocities and efforts (the torques applied at the last tick, ``node.tau``).
* ``/odom`` ``nav_msgs/msg/Odometry`` at ``rate_hz``: the estimated base pose in frame ``world``
  and its twist in the root link's frame (child frame).
* ``/tf`` ``tf2_msgs/msg/TFMessage`` at ``rate_hz``: world → root link (the estimate) and every
  moving link from its parent, so with ``/tf_static`` every link is in the tree at every sample.
* ``/truth/odom`` (``truth`` given: a simulated robot): the simulator's base state.
* ``/status`` ``pronghorn_msgs/msg/Status`` and ``/diagnostics``
  ``diagnostic_msgs/msg/DiagnosticArray`` at ``status_rate_hz``.

What the robot receives, every message as it arrived (through ``node.on_received``, before the
node checks it; log and publish time: ``node.clock()`` on arrival), the bytes unchanged:

* ``/cmd/velocity``, ``/cmd/mode``, ``/cmd/action``, ``/cmd/estop``: the operator commands,
  ``pronghorn_msgs/msg/{VelocityCommand,ModeCommand,ActionCommand,EStop}``; ``/lease``
  ``pronghorn_msgs/msg/LeaseRequest``; ``/cmd/haptic_pose`` ``pronghorn_msgs/msg/HapticCommand``;
  ``/cmd_vel`` ``geometry_msgs/msg/Twist`` (CDR; a JSON Twist from Foxglove, kind ``cmd_vel_json``,
  goes to ``/cmd/undecoded`` with its bytes).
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
import warnings
from typing import Any

import numpy as np

from pronghorn.comm.messages import encode_status
from pronghorn.comm.topics import (
    encode_diagnostics,
    encode_joint_state,
    encode_odom,
    encode_string,
    encode_tf,
)
from pronghorn.model.link_tree import LinkTree
from pronghorn.record.always_valid import AlwaysValidMcapWriter
from pronghorn.record.mcap_format import OFFERED_QOS
from pronghorn.robot.recording_inbox import Inbox
from pronghorn.robot.recording_schema import (
    COMPRESSED,
    DIAGNOSTICS,
    FORMAT_VERSION,
    JOINT_STATE,
    METADATA_NAME,
    ODOMETRY,
    RECEIVED,
    STATUS,
    STRING,
    TF,
    TOPIC_DIAGNOSTICS,
    TOPIC_JOINT_STATES,
    TOPIC_ODOM,
    TOPIC_ROBOT_DESCRIPTION,
    TOPIC_STATUS,
    TOPIC_TF,
    TOPIC_TF_STATIC,
    TOPIC_TRUTH_ODOMETRY,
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
        rate_hz: Rate of ``/joint_states``, ``/odom`` and ``/tf``.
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
        truth: A simulated robot's true ``() -> (q, v)``, recorded on ``/truth/odom``.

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
        truth=None,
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
        self._inbox = Inbox(int(max_queued_bytes))
        self._joint_names = [str(n) for n in node.robot.joint_names]
        ts = self._ts = typestore()
        T = ts.types
        self._Header, self._Time = T["std_msgs/msg/Header"], T["builtin_interfaces/msg/Time"]
        self._Compressed, self._Undecoded = T[COMPRESSED], T[UNDECODED]
        self._tree_of(node.robot)
        self._truth = truth  # a simulated robot's () -> (q, v), on /truth/odom; None on a robot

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
            self._ch_odom = self._channel(w, TOPIC_ODOM, ODOMETRY)
            self._ch_status = self._channel(w, TOPIC_STATUS, STATUS)
            self._ch_diag = self._channel(w, TOPIC_DIAGNOSTICS, DIAGNOSTICS)
            if self._tree is not None:
                self._ch_tf = self._channel(w, TOPIC_TF, TF)
                self._ch_tf_static = self._channel(w, TOPIC_TF_STATIC, TF)
                self._ch_urdf = self._channel(w, TOPIC_ROBOT_DESCRIPTION, STRING)
            if truth is not None:
                self._ch_truth = self._channel(w, TOPIC_TRUTH_ODOMETRY, ODOMETRY)
            for kind, typ in RECEIVED.items():
                self._channel(w, received_topic(kind), typ)
            self._channel(w, TOPIC_UNDECODED, UNDECODED)
            w.flush()
            self._warm_up(node)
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

    def _tree_of(self, robot: Any) -> None:
        """The tf tree from the robot's URDF (a robot description without one: no tf topics)."""
        urdf = getattr(robot, "urdf_path", None)
        self._tree = LinkTree(robot) if urdf is not None else None
        self._urdf = self._tree.urdf if self._tree is not None else None
        self._root = self._tree.root if self._tree is not None else "base"
        self._static_written = False

    def _warm_up(self, node: Any) -> None:
        """Encode each type once, before the first tick.

        rosbags builds a type's serializer on its first use: without this the first recorded tick
        took 70 ms (measured by ``pronghorn bench record``; 3 ms at most with it).
        """
        n = len(self._joint_names)
        zeros = np.zeros(n)
        encode_joint_state(0.0, self._joint_names, zeros, zeros, zeros)
        encode_odom(0.0, np.array([0, 0, 0, 0, 0, 0, 1.0]), np.zeros(6), "world", self._root)
        encode_status(0.0)
        encode_diagnostics(0.0, {}, 0, 0)
        if self._tree is not None:
            encode_tf(0.0, self._tree.transforms(np.array([0, 0, 0, 0, 0, 0, 1.0]), zeros))
            encode_string("")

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
            if not self._static_written and self._tree is not None:  # once, at the first tick
                self._static_written = True
                self._raw(self._ch_urdf, ns, encode_string(self._urdf))
                self._raw(self._ch_tf_static, ns, encode_tf(ns * 1e-9, self._tree.static_transforms()))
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

    def _raw(self, ch: int, ns: int, data: bytes) -> None:
        assert self._writer is not None
        self._writer.add_message(ch, log_time=ns, data=data, publish_time=ns, sequence=self._seq[ch])
        self._seq[ch] += 1

    def _write_state(self, node: Any, ns: int) -> None:
        q, v = node.estimated_state()  # the estimate: the robot has no ground truth
        q = np.asarray(q, dtype=np.float64)
        v = np.asarray(v, dtype=np.float64)
        t = ns * 1e-9
        tau = np.asarray(node.tau, dtype=np.float64)
        self._raw(self._ch_joints, ns, encode_joint_state(t, self._joint_names, q[7:], v[6:], tau))
        # Pinocchio's v[0:6]: base linear and angular velocity in the base frame = child_frame_id
        self._raw(self._ch_odom, ns, encode_odom(t, q, v, "world", self._root))
        if self._tree is not None:
            self._raw(self._ch_tf, ns, encode_tf(t, self._tree.transforms(q[0:7], q[7:])))
        if self._truth is not None:
            q_true, v_true = self._truth()
            self._raw(self._ch_truth, ns, encode_odom(t, q_true, v_true, "world", self._root))

    def _write_status(self, node: Any, ns: int) -> None:
        status = node.status()
        self._raw(self._ch_status, ns, encode_status(ns * 1e-9, **status))
        qp = int(getattr(node, "qp_failures", 0))
        stale = int(getattr(getattr(node, "safety", None), "stale_frames", 0))
        self._raw(self._ch_diag, ns, encode_diagnostics(ns * 1e-9, status, qp, stale))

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
