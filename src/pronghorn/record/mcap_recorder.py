"""Write a simulation run to MCAP, one tick per :meth:`McapRecorder.write`.

The file's topics, types and crash-safety are described in :mod:`pronghorn.record.mcap_log`.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping, Sequence
from types import TracebackType
from typing import Any, BinaryIO

import numpy as np
from mcap.exceptions import UnsupportedCompressionError
from mcap.writer import CompressionType, Writer

from pronghorn.record.always_valid import AlwaysValidMcapWriter
from pronghorn.record.mcap_format import (
    FORMAT_VERSION,
    JOINT_STATE,
    LIBRARY,
    METADATA_NAME,
    ODOMETRY,
    OFFERED_QOS,
    STRING,
    TF,
    TOPIC_JOINT_STATES,
    TOPIC_ODOM,
    TOPIC_ROBOT_DESCRIPTION,
    TOPIC_TF,
    TOPIC_TF_STATIC,
    TWIST_STAMPED,
    WRENCH_STAMPED,
    check_names,
    checked_vector,
    typestore,
)
from pronghorn.topics import encode_odom, encode_string, encode_tf

__all__ = ["McapRecorder"]

# A chunk is closed at the end of the tick that makes it larger than this.
_CHUNK_BYTES = 1 << 20
# Per-message record overhead inside a chunk (opcode, lengths, ids, times) plus its index entry.
_MESSAGE_OVERHEAD = 9 + 2 + 4 + 8 + 8 + 16


class McapRecorder:
    """Write one simulation run to an MCAP file, one tick per :meth:`write`.

    Usable as a context manager; :meth:`close` writes the summary and index.

    Args:
        path: Output file (overwritten).
        joint_names: Actuated joints in Pinocchio order (``q[7:]``, ``v[6:]``, ``tau``).
        contact_names: Contacts whose forces may be recorded (topic name tokens).
        task_names: Tasks whose errors may be recorded (topic name tokens, "/" allowed).
        flush_every_s: Simulation time between closing a chunk and flushing the file;
            a killed process loses at most this much of the recording.
        always_valid: Write with :class:`AlwaysValidMcapWriter`: every flush also writes
            a summary and footer, so a killed process leaves a complete, indexed file
            that ``make_reader`` and ``rosbags`` open (see the module docstring).
        fsync: With ``always_valid``, ``fdatasync`` the file after each flush.
        link_tree: The robot's ``pronghorn.model.link_tree.LinkTree``: ``/tf`` every tick,
            ``/tf_static`` and ``/robot_description`` at the first (None: no tf topics).

    Raises:
        ValueError: Duplicate, empty or non-topic-safe names, or a non-positive
            ``flush_every_s``.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        joint_names: Sequence[str],
        contact_names: Sequence[str],
        task_names: Sequence[str],
        flush_every_s: float = 1.0,
        always_valid: bool = False,
        fsync: bool = True,
        link_tree=None,
    ) -> None:
        self._joint_names = check_names("joint_names", joint_names, topic_safe=False)
        self._contact_names = check_names("contact_names", contact_names, topic_safe=True)
        self._task_names = check_names("task_names", task_names, topic_safe=True)
        flush_every_s = float(flush_every_s)
        if not (math.isfinite(flush_every_s) and flush_every_s > 0.0):
            raise ValueError(f"flush_every_s must be positive and finite, got {flush_every_s}")
        self._flush_every_s = flush_every_s
        nj = len(self._joint_names)
        self._nq, self._nv, self._nj = 7 + nj, 6 + nj, nj
        self._ts = typestore()
        self._bind_types(self._ts.types)
        self._tree = link_tree
        self._root = link_tree.root if link_tree is not None else "base"

        self._writer: Writer | AlwaysValidMcapWriter | None
        self._file: BinaryIO | None = None
        if always_valid:  # valid from here on; closed in close()
            self._writer = AlwaysValidMcapWriter(path, profile="ros2", library=LIBRARY, fsync=fsync)
        else:
            self._file = open(path, "wb")  # closed in close()
        try:
            if self._file is not None:
                self._writer = self._make_writer(self._file)
                self._writer.start(profile="ros2", library=LIBRARY)
            self._register()
            if always_valid:  # the metadata, schemas and channels are in the file before any tick
                self._writer.flush()
        except BaseException:
            if self._file is not None:
                self._file.close()
            elif isinstance(self._writer, AlwaysValidMcapWriter):
                self._writer.finish()
            self._file = None
            self._writer = None
            raise

        self._last_ns: int | None = None
        self._last_flush_t = 0.0
        self._chunk_bytes = 0
        self._seq = 0

    def _bind_types(self, t: Mapping[str, Any]) -> None:
        """Keep the message classes :meth:`write` builds, looked up once rather than per tick."""
        self._Header = t["std_msgs/msg/Header"]
        self._Time = t["builtin_interfaces/msg/Time"]
        self._JointState = t[JOINT_STATE]
        self._TwistStamped = t[TWIST_STAMPED]
        self._Twist = t["geometry_msgs/msg/Twist"]
        self._Vector3 = t["geometry_msgs/msg/Vector3"]
        self._WrenchStamped = t[WRENCH_STAMPED]
        self._Wrench = t["geometry_msgs/msg/Wrench"]

    def _register(self) -> None:
        """Add the metadata, the schemas and every channel (a tick only adds messages)."""
        writer, ts = self._writer, self._ts
        assert writer is not None
        writer.add_metadata(
            METADATA_NAME,
            {
                "format_version": FORMAT_VERSION,
                "joint_names": json.dumps(self._joint_names),
                "contact_names": json.dumps(self._contact_names),
                "task_names": json.dumps(self._task_names),
            },
        )
        schema_ids = {
            name: writer.register_schema(name, "ros2msg", ts.generate_msgdef(name, ros_version=2)[0].encode())
            for name in (JOINT_STATE, ODOMETRY, TWIST_STAMPED, WRENCH_STAMPED, TF, STRING)
        }

        def channel(topic: str, msgtype: str) -> int:
            return writer.register_channel(
                topic, "cdr", schema_ids[msgtype], {"offered_qos_profiles": OFFERED_QOS}
            )

        self._ch_joints = channel(TOPIC_JOINT_STATES, JOINT_STATE)
        self._ch_odom = channel(TOPIC_ODOM, ODOMETRY)
        if self._tree is not None:
            self._ch_urdf = channel(TOPIC_ROBOT_DESCRIPTION, STRING)
            self._ch_tf_static = channel(TOPIC_TF_STATIC, TF)
            self._ch_tf = channel(TOPIC_TF, TF)
        self._ch_cmd = {n: channel(f"/contacts/{n}/commanded", WRENCH_STAMPED) for n in self._contact_names}
        self._ch_sim = {n: channel(f"/contacts/{n}/actual", WRENCH_STAMPED) for n in self._contact_names}
        self._ch_task = {n: channel(f"/tasks/{n}/error", TWIST_STAMPED) for n in self._task_names}

    @staticmethod
    def _make_writer(stream: BinaryIO) -> Writer:
        # Chunks are closed by this class on tick boundaries, never by the writer itself.
        for compression in (CompressionType.ZSTD, CompressionType.LZ4, CompressionType.NONE):
            try:
                return Writer(stream, chunk_size=1 << 62, compression=compression)
            except UnsupportedCompressionError:
                continue
        raise AssertionError("unreachable: CompressionType.NONE is always supported")

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` has been called."""
        return self._writer is None

    def write(
        self,
        t: float,
        q: np.ndarray,
        v: np.ndarray,
        tau: np.ndarray,
        contact_cmd: Mapping[str, np.ndarray],
        contact_sim: Mapping[str, np.ndarray],
        task_error: Mapping[str, np.ndarray],
    ) -> None:
        """Record one tick. Nothing is written if any argument is rejected.

        Args:
            t: Simulation time (s), non-negative and increasing by at least 1 ns per tick.
            q: ``[p_WB (3), quat x y z w (4), joint positions]``, finite.
            v: ``[base linear velocity (3), base angular velocity (3), joint velocities]``,
                base velocities in the base frame, finite.
            tau: Joint torques, finite.
            contact_cmd: Commanded contact force in world axes (N) per contact; a contact
                not in the mapping is not written on this tick.
            contact_sim: Contact force measured in simulation, same convention.
            task_error: ``[x y z roll pitch yaw]`` error (m, rad) per task; a task not in
                the mapping is not written on this tick.

        Raises:
            ValueError: The recorder is closed, ``t`` is not increasing, an array has the
                wrong size, ``q``/``v``/``tau`` is not finite, or a name is unknown.
        """
        if self._writer is None:
            raise ValueError("write() on a closed McapRecorder")
        t = float(t)
        if not (math.isfinite(t) and t >= 0.0):
            raise ValueError(f"t must be finite and non-negative, got {t}")
        ns = round(t * 1e9)
        if self._last_ns is not None and ns <= self._last_ns:
            raise ValueError(f"t must increase by at least 1 ns per tick: {t} after {self._last_ns * 1e-9}")
        q = checked_vector("q", q, self._nq, finite=True)
        v = checked_vector("v", v, self._nv, finite=True)
        tau = checked_vector("tau", tau, self._nj, finite=True)
        # Contact forces and task errors may be non-finite (e.g. a failed solve); they are
        # written as they are and read back as NaN, like a missing entry.
        cmd = self._named(contact_cmd, self._ch_cmd, "contact_cmd", 3)
        sim = self._named(contact_sim, self._ch_sim, "contact_sim", 3)
        err = self._named(task_error, self._ch_task, "task_error", 6)

        msgs = self._tick_messages(ns, q, v, tau, cmd + sim, err)
        ts = self._ts
        datas = [(ch, bytes(ts.serialize_cdr(msg, typ))) for ch, msg, typ in msgs]
        datas.insert(1, (self._ch_odom, encode_odom(t, q, v, "world", self._root)))
        if self._tree is not None:
            datas.insert(2, (self._ch_tf, encode_tf(t, self._tree.transforms(q[0:7], q[7:]))))
            if self._last_ns is None:  # the first tick: the robot and its fixed links
                static = encode_tf(t, self._tree.static_transforms())
                datas[:0] = [(self._ch_urdf, encode_string(self._tree.urdf)), (self._ch_tf_static, static)]
        for ch, data in datas:
            self._writer.add_message(ch, log_time=ns, data=data, publish_time=ns, sequence=self._seq)
            self._chunk_bytes += len(data) + _MESSAGE_OVERHEAD
        self._seq += 1

        if self._last_ns is None:
            self._last_flush_t = t  # the flush clock starts at the first tick
        self._last_ns = ns
        if t - self._last_flush_t >= self._flush_every_s:
            self._flush()
            self._last_flush_t = t
        elif self._chunk_bytes > _CHUNK_BYTES:
            self._flush()

    def _tick_messages(
        self,
        ns: int,
        q: np.ndarray,
        v: np.ndarray,
        tau: np.ndarray,
        forces: list[tuple[int, list[float]]],
        errors: list[tuple[int, list[float]]],
    ) -> list[tuple[int, Any, str]]:
        """A tick's messages as (channel, message, type), in the order they go into the file."""
        stamp = self._Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
        world = self._Header(stamp=stamp, frame_id="world")
        V3 = self._Vector3
        msgs: list[tuple[int, Any, str]] = [
            (
                self._ch_joints,
                self._JointState(
                    header=self._Header(stamp=stamp, frame_id=""),
                    name=self._joint_names,
                    position=q[7:].copy(),
                    velocity=v[6:].copy(),
                    effort=tau.copy(),
                ),
                JOINT_STATE,
            ),
        ]
        zero = V3(x=0.0, y=0.0, z=0.0)
        for ch, f in forces:  # the commanded, then the simulated contact forces
            wrench = self._Wrench(force=V3(x=f[0], y=f[1], z=f[2]), torque=zero)
            msgs.append((ch, self._WrenchStamped(header=world, wrench=wrench), WRENCH_STAMPED))
        for ch, e in errors:
            # Task error as a twist: linear = position error (m), angular = rotation error (rad).
            twist = self._Twist(linear=V3(x=e[0], y=e[1], z=e[2]), angular=V3(x=e[3], y=e[4], z=e[5]))
            msgs.append((ch, self._TwistStamped(header=world, twist=twist), TWIST_STAMPED))
        return msgs

    def _named(
        self, values: Mapping[str, np.ndarray], channels: Mapping[str, int], what: str, size: int
    ) -> list[tuple[int, list[float]]]:
        out = []
        for name, x in values.items():
            ch = channels.get(name)
            if ch is None:
                raise ValueError(f"{what} has unknown name {name!r}; known: {list(channels)}")
            out.append((ch, checked_vector(f"{what}[{name!r}]", x, size, finite=False).tolist()))
        return out

    def _flush(self) -> None:
        assert self._writer is not None
        self._writer.flush()  # closes the open chunk and flushes the file object
        self._chunk_bytes = 0

    def flush(self) -> None:
        """Close the open chunk and flush the file now (done every ``flush_every_s``)."""
        if self._writer is not None:
            self._flush()

    def close(self) -> None:
        """Write the last chunk, summary and footer, and close the file. Idempotent."""
        writer, file = self._writer, self._file
        self._writer = None
        self._file = None
        if writer is None:
            return
        try:
            writer.finish()  # AlwaysValidMcapWriter closes its own file
        finally:
            if file is not None:
                file.close()

    def __enter__(self) -> McapRecorder:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
