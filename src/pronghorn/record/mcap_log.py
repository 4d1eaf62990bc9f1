"""Record a simulation run to MCAP with ROS 2 message types and read it back into NumPy.

The file is a rosbag2-style MCAP (profile ``ros2``): each channel has a ``ros2msg``
schema holding the full message definition and CDR-encoded messages, so Foxglove,
``mcap`` + ``mcap_ros2`` and ``rosbags`` decode it without this module.

Topics, one message of each per :meth:`McapRecorder.write` call (tick):

* ``/joint_states`` ``sensor_msgs/msg/JointState``: joint ``name``, ``position``,
  ``velocity`` and ``effort`` (the joint torques ``tau``).
* ``/base/pose`` ``geometry_msgs/msg/PoseStamped``, frame ``world``: ``p_WB`` and the
  base orientation quaternion.
* ``/base/twist`` ``geometry_msgs/msg/TwistStamped``, frame ``base``: the base linear
  and angular velocity in the base frame (``v[0:6]`` in Pinocchio's convention).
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
"""

from __future__ import annotations

import io
import json
import math
import os
import re
import struct
import time
import warnings
import zlib
from collections.abc import Mapping, Sequence
from functools import cache
from types import TracebackType
from typing import Any, BinaryIO

import numpy as np
from mcap.data_stream import RecordBuilder
from mcap.exceptions import EndOfFile, UnsupportedCompressionError
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Message,
    MessageIndex,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.stream_reader import StreamReader
from mcap.writer import MCAP0_MAGIC as _MAGIC
from mcap.writer import CompressionType, Writer
from rosbags.typesys import Stores, get_typestore

try:  # the compressors mcap.writer.Writer uses, when installed
    import zstandard as _zstd
except ImportError:  # pragma: no cover - zstandard is a dependency of the venv
    _zstd = None
try:
    import lz4.frame as _lz4
except ImportError:  # pragma: no cover
    _lz4 = None

__all__ = ["AlwaysValidMcapWriter", "McapRecorder", "read_log"]

TOPIC_JOINT_STATES = "/joint_states"
TOPIC_BASE_POSE = "/base/pose"
TOPIC_BASE_TWIST = "/base/twist"

_JOINT_STATE = "sensor_msgs/msg/JointState"
_POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
_TWIST_STAMPED = "geometry_msgs/msg/TwistStamped"
_WRENCH_STAMPED = "geometry_msgs/msg/WrenchStamped"

_METADATA_NAME = "pronghorn"
_FORMAT_VERSION = "1"

# A chunk is closed at the end of the tick that makes it larger than this.
_CHUNK_BYTES = 1 << 20
# Per-message record overhead inside a chunk (opcode, lengths, ids, times) plus its index entry.
_MESSAGE_OVERHEAD = 9 + 2 + 4 + 8 + 8 + 16

# Topic name tokens: a letter, then letters, digits or underscores; "/" separates tokens.
_NAME_RE = re.compile(r"[A-Za-z][A-Za-z0-9_]*(/[A-Za-z][A-Za-z0-9_]*)*")
_CONTACT_TOPIC_RE = re.compile(r"/contacts/(.+)/(commanded|actual)")
_TASK_TOPIC_RE = re.compile(r"/tasks/(.+)/error")
_RECORD_PREFIX = struct.Struct("<BQ")  # MCAP record: opcode, body length

# Offered QoS in the YAML form rosbag2 (Humble) writes: reliable, volatile, keep last 10; zero
# durations are the RMW defaults. Lets ``ros2 bag play`` pick a QoS for each topic.
_OFFERED_QOS = (
    "- history: 1\n  depth: 10\n  reliability: 1\n  durability: 2\n"
    "  deadline:\n    sec: 0\n    nsec: 0\n  lifespan:\n    sec: 0\n    nsec: 0\n"
    "  liveliness: 1\n  liveliness_lease_duration:\n    sec: 0\n    nsec: 0\n"
    "  avoid_ros_namespace_conventions: false"
)


@cache
def _typestore() -> Any:
    return get_typestore(Stores.ROS2_HUMBLE)


def _check_names(kind: str, names: Sequence[str], topic_safe: bool) -> list[str]:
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


def _vector(what: str, x: Any, size: int, finite: bool) -> np.ndarray:
    try:
        a = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be a numeric array of shape ({size},)") from None
    if a.shape != (size,):
        raise ValueError(f"{what} must have shape ({size},), got {a.shape}")
    if finite and not np.all(np.isfinite(a)):
        raise ValueError(f"{what} has non-finite entries at {np.flatnonzero(~np.isfinite(a)).tolist()}")
    return a


_LIBRARY = "pronghorn.record.mcap_log"
_FOOTER_PREFIX = struct.Struct("<BQQQ")  # footer opcode, length, summary_start, summary_offset_start


def _pick_compression(compression: str | None) -> str:
    if compression is None:
        return "zstd" if _zstd is not None else "lz4" if _lz4 is not None else ""
    if compression not in ("", "zstd", "lz4"):
        raise ValueError(f"compression must be 'zstd', 'lz4' or '' (none), got {compression!r}")
    if (compression == "zstd" and _zstd is None) or (compression == "lz4" and _lz4 is None):
        raise UnsupportedCompressionError(compression)
    return compression


class AlwaysValidMcapWriter:
    """An MCAP writer whose file is a complete, indexed MCAP after every :meth:`flush`.

    Same calls as ``mcap.writer.Writer`` (``register_schema``, ``register_channel``,
    ``add_metadata``, ``add_message``, ``flush``, ``finish``) and the same records, built
    with ``mcap.records``. Messages collect in memory until :meth:`flush`, which writes, in
    one positioned ``write`` at the offset where the previous summary started::

        [metadata records] [chunk] [its message indexes] [DataEnd]
        [summary: schemas, channels, statistics, chunk indexes, metadata indexes,
         summary offsets] [footer] [magic]

    so the previous summary and footer are overwritten by the new chunk and a fresh summary
    and footer follow it. The new bytes are always longer than the ones they replace (the
    summary only grows), so nothing is truncated. The file is valid from the constructor on
    (a header and an empty summary). ``mcap.reader.make_reader``, ``rosbags``
    (``AnyReader([Path("x.mcap")])``, which needs the footer, the summary's chunk indexes
    and each chunk's message indexes right after it) and sequential readers all open it.

    Guarantees, if the writing process dies in any way (``kill -9`` included) while the
    machine keeps running:

    * The file holds every message added before the last completed :meth:`flush`, indexed
      and readable as above; messages added after it are lost.
    * Except when the process dies *during* a flush's write (one ``pwrite`` of the new chunk
      plus the summary: tens of microseconds to a millisecond, once per flush): the file may
      then have no valid footer. Everything up to the previous flush is still intact byte
      for byte, so :func:`read_log` (sequential) or ``mcap recover`` get it back.

    Not guaranteed:

    * Power loss or a kernel crash: with ``fsync=True`` (default) the state after the last
      completed flush is on the storage device, but the flush in progress may tear the tail
      (recoverable as above); with ``fsync=False`` anything the kernel had not yet written
      back (up to ~30 s by default on Linux) may be lost or torn.
    * A reader that opens the file while a flush is being written may see a torn file;
      opening it again after the flush is fine.
    * Not thread safe; one writer per file.

    Cost: each flush rewrites the whole summary, which grows by one chunk index (~110 bytes
    with 3 channels) per flush: after an hour of 1 s flushes it is ~0.4 MiB, written once
    per second. ``fsync`` adds a stall of ~1 ms median, tens of ms at worst, per flush.

    Args:
        path: Output file (overwritten).
        profile: MCAP profile of the header (``"ros2"`` for rosbag2-style files).
        library: Writer name stored in the header.
        compression: Chunk compression, ``"zstd"``, ``"lz4"`` or ``""``; default: zstd if
            ``zstandard`` is installed, else lz4, else none.
        fsync: ``fdatasync`` the file after each flush (durability against power loss).

    Raises:
        ValueError: Unknown ``compression``.
        mcap.exceptions.UnsupportedCompressionError: Its module is not installed.
        OSError: The file cannot be created or written.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        profile: str = "ros2",
        library: str = _LIBRARY,
        compression: str | None = None,
        fsync: bool = True,
    ) -> None:
        self._compression = _pick_compression(compression)
        self._fsync = bool(fsync)
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._chunk_indexes = bytearray()  # the summary's chunk index records, appended per chunk
        self._metadata_indexes = bytearray()
        self._pending_meta = RecordBuilder()  # metadata records for the data section, next flush
        self._pending_meta_names: list[str] = []
        self._chunk = RecordBuilder()  # the open chunk's records (uncompressed)
        self._chunk_index: dict[int, list[tuple[int, int]]] = {}
        self._chunk_times = (0, 0)
        self._dirty = True
        self._stats = Statistics(
            attachment_count=0,
            channel_count=0,
            channel_message_counts={},
            chunk_count=0,
            message_count=0,
            message_end_time=0,
            message_start_time=0,
            metadata_count=0,
            schema_count=0,
        )
        self.flush_count = 0
        self.last_flush_s = 0.0
        self.max_flush_s = 0.0
        self.bytes_written = 0
        self._fd: int | None = os.open(path, os.O_RDWR | os.O_CREAT | os.O_TRUNC | os.O_CLOEXEC, 0o644)
        try:
            rb = RecordBuilder()
            Header(profile=profile, library=library).write(rb)
            head = _MAGIC + rb.end()
            self._data_end = 0  # offset of the DataEnd record: where the next flush writes
            self._file_size = 0
            self._commit(head)
        except BaseException:
            os.close(self._fd)
            self._fd = None
            raise

    # ---------------------------------------------------------------- Writer's calls
    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        """Add a schema (written into the next chunk and every summary); returns its id."""
        self._check_open()
        schema = Schema(id=len(self._schemas) + 1, data=bytes(data), encoding=encoding, name=name)
        self._schemas[schema.id] = schema
        schema.write(self._chunk)
        self._stats.schema_count += 1
        self._dirty = True
        return schema.id

    def register_channel(
        self, topic: str, message_encoding: str, schema_id: int, metadata: Mapping[str, str] | None = None
    ) -> int:
        """Add a channel (written into the next chunk and every summary); returns its id.

        Raises:
            ValueError: ``schema_id`` is neither 0 (no schema) nor a registered schema.
        """
        self._check_open()
        if schema_id != 0 and schema_id not in self._schemas:
            raise ValueError(f"unknown schema id {schema_id}")
        channel = Channel(
            id=len(self._channels) + 1,
            topic=topic,
            message_encoding=message_encoding,
            metadata=dict(metadata or {}),
            schema_id=schema_id,
        )
        self._channels[channel.id] = channel
        channel.write(self._chunk)
        self._stats.channel_count += 1
        self._dirty = True
        return channel.id

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Add a metadata record (written at the next flush, indexed in the summary)."""
        self._check_open()
        Metadata(name=name, metadata=dict(data)).write(self._pending_meta)
        self._stats.metadata_count += 1
        self._pending_meta_names.append(name)
        self._dirty = True

    def add_message(
        self, channel_id: int, log_time: int, data: bytes, publish_time: int, sequence: int = 0
    ) -> None:
        """Add a message to the open chunk; it reaches the file at the next :meth:`flush`.

        Raises:
            ValueError: Unknown ``channel_id``.
        """
        self._check_open()
        if channel_id not in self._channels:
            raise ValueError(f"unknown channel id {channel_id}")
        st = self._stats
        if st.message_count == 0:
            st.message_start_time = st.message_end_time = log_time
        else:
            st.message_start_time = min(st.message_start_time, log_time)
            st.message_end_time = max(st.message_end_time, log_time)
        st.message_count += 1
        st.channel_message_counts[channel_id] = st.channel_message_counts.get(channel_id, 0) + 1
        if not self._chunk_index:
            self._chunk_times = (log_time, log_time)
        else:
            self._chunk_times = (min(self._chunk_times[0], log_time), max(self._chunk_times[1], log_time))
        self._chunk_index.setdefault(channel_id, []).append((log_time, self._chunk.count))
        Message(
            channel_id=channel_id, log_time=log_time, data=data, publish_time=publish_time, sequence=sequence
        ).write(self._chunk)
        self._dirty = True

    @property
    def pending_bytes(self) -> int:
        """Uncompressed size of the records not yet flushed (the open chunk, metadata)."""
        return self._chunk.count + self._pending_meta.count

    @property
    def closed(self) -> bool:
        """Whether :meth:`finish` has been called."""
        return self._fd is None

    def flush(self) -> None:
        """Write the open chunk and a new summary and footer (see the class docstring).

        A no-op when nothing was added since the last flush. Schemas and channels with no
        message yet are in the summary, their records go into the next chunk with messages.
        """
        self._check_open()
        if self._dirty:
            self._commit(b"")

    def finish(self) -> None:
        """Flush and close the file. Idempotent."""
        if self._fd is None:
            return
        try:
            self.flush()
        finally:
            fd, self._fd = self._fd, None
            os.close(fd)

    close = finish

    def abort(self) -> None:
        """Close the file without flushing (e.g. after a write error). Idempotent.

        The file keeps what the last completed flush wrote; after a failed one (a full
        disk) its tail may be torn, which :func:`read_log` reads up to.
        """
        fd, self._fd = self._fd, None
        if fd is not None:
            try:
                os.close(fd)
            except OSError:
                pass

    def __enter__(self) -> AlwaysValidMcapWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.finish()

    # ---------------------------------------------------------------- internals
    def _check_open(self) -> None:
        if self._fd is None:
            raise ValueError("the MCAP writer is closed")

    def _commit(self, head: bytes) -> None:
        """Write ``head`` (only at offset 0), pending records, DataEnd, summary, footer, magic."""
        assert self._fd is not None
        t0 = time.perf_counter()
        base = self._data_end if not head else 0
        out = bytearray(head)

        meta = self._pending_meta.end()
        names, self._pending_meta_names = self._pending_meta_names, []
        pos = 0
        rb = RecordBuilder()
        for name in names:  # index each metadata record: walk the record lengths
            (length,) = struct.unpack_from("<Q", meta, pos + 1)
            MetadataIndex(offset=base + len(out) + pos, length=9 + length, name=name).write(rb)
            pos += 9 + length
        self._metadata_indexes += rb.end()
        out += meta

        if self._chunk_index:  # a chunk with messages (records of schemas/channels alone wait)
            raw = self._chunk.end()
            if self._compression == "zstd":
                data = _zstd.compress(raw)
            elif self._compression == "lz4":
                data = _lz4.compress(raw)
            else:
                data = raw
            start, end = self._chunk_times
            Chunk(
                compression=self._compression,
                data=data,
                message_start_time=start,
                message_end_time=end,
                uncompressed_crc=zlib.crc32(raw),
                uncompressed_size=len(raw),
            ).write(rb)
            chunk_start = base + len(out)
            out += rb.end()
            chunk_length = base + len(out) - chunk_start
            offsets = {}
            for ch, entries in self._chunk_index.items():
                offsets[ch] = base + len(out)
                MessageIndex(channel_id=ch, records=entries).write(rb)
                out += rb.end()
            ChunkIndex(
                message_start_time=start,
                message_end_time=end,
                chunk_start_offset=chunk_start,
                chunk_length=chunk_length,
                message_index_offsets=offsets,
                message_index_length=base + len(out) - chunk_length - chunk_start,
                compression=self._compression,
                compressed_size=len(data),
                uncompressed_size=len(raw),
            ).write(rb)
            self._chunk_indexes += rb.end()
            self._chunk_index = {}
            self._stats.chunk_count += 1

        data_end = base + len(out)
        DataEnd(data_section_crc=0).write(rb)
        out += rb.end()

        summary_start = base + len(out)
        summary = bytearray()
        groups = []

        def group(opcode: int, records: bytes) -> None:
            groups.append(SummaryOffset(opcode, summary_start + len(summary), len(records)))
            summary.extend(records)

        for schema in self._schemas.values():
            schema.write(rb)
        group(Opcode.SCHEMA, rb.end())
        for channel in self._channels.values():
            channel.write(rb)
        group(Opcode.CHANNEL, rb.end())
        self._stats.write(rb)
        group(Opcode.STATISTICS, rb.end())
        group(Opcode.CHUNK_INDEX, bytes(self._chunk_indexes))
        group(Opcode.METADATA_INDEX, bytes(self._metadata_indexes))
        summary_offset_start = summary_start + len(summary)
        for g in groups:
            g.write(rb)
        summary += rb.end()
        crc = zlib.crc32(summary)
        crc = zlib.crc32(_FOOTER_PREFIX.pack(Opcode.FOOTER, 20, summary_start, summary_offset_start), crc)
        footer = Footer(
            summary_start=summary_start, summary_offset_start=summary_offset_start, summary_crc=crc
        )
        footer.write(rb)
        out += summary
        out += rb.end()
        out += _MAGIC

        # One positioned write over the old summary: the file is valid before and after it.
        view, offset = memoryview(out), base
        while view:
            n = os.pwrite(self._fd, view, offset)
            view, offset = view[n:], offset + n
        if offset < self._file_size:  # never: the new tail is longer than the old one
            os.ftruncate(self._fd, offset)
        self._file_size = offset
        if self._fsync:
            os.fdatasync(self._fd)
        self._data_end = data_end
        self._dirty = False
        self.bytes_written += len(out)
        self.flush_count += 1
        self.last_flush_s = time.perf_counter() - t0
        self.max_flush_s = max(self.max_flush_s, self.last_flush_s)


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
    ) -> None:
        self._joint_names = _check_names("joint_names", joint_names, topic_safe=False)
        self._contact_names = _check_names("contact_names", contact_names, topic_safe=True)
        self._task_names = _check_names("task_names", task_names, topic_safe=True)
        flush_every_s = float(flush_every_s)
        if not (math.isfinite(flush_every_s) and flush_every_s > 0.0):
            raise ValueError(f"flush_every_s must be positive and finite, got {flush_every_s}")
        self._flush_every_s = flush_every_s
        nj = len(self._joint_names)
        self._nq, self._nv, self._nj = 7 + nj, 6 + nj, nj

        ts = _typestore()
        self._ts = ts
        t = ts.types
        self._Header = t["std_msgs/msg/Header"]
        self._Time = t["builtin_interfaces/msg/Time"]
        self._JointState = t[_JOINT_STATE]
        self._PoseStamped = t[_POSE_STAMPED]
        self._Pose = t["geometry_msgs/msg/Pose"]
        self._Point = t["geometry_msgs/msg/Point"]
        self._Quaternion = t["geometry_msgs/msg/Quaternion"]
        self._TwistStamped = t[_TWIST_STAMPED]
        self._Twist = t["geometry_msgs/msg/Twist"]
        self._Vector3 = t["geometry_msgs/msg/Vector3"]
        self._WrenchStamped = t[_WRENCH_STAMPED]
        self._Wrench = t["geometry_msgs/msg/Wrench"]

        self._writer: Writer | AlwaysValidMcapWriter | None
        self._file: BinaryIO | None = None
        if always_valid:  # valid from here on; closed in close()
            self._writer = AlwaysValidMcapWriter(path, profile="ros2", library=_LIBRARY, fsync=fsync)
        else:
            self._file = open(path, "wb")  # closed in close()
        try:
            if self._file is not None:
                self._writer = self._make_writer(self._file)
                self._writer.start(profile="ros2", library=_LIBRARY)
            assert self._writer is not None
            self._writer.add_metadata(
                _METADATA_NAME,
                {
                    "format_version": _FORMAT_VERSION,
                    "joint_names": json.dumps(self._joint_names),
                    "contact_names": json.dumps(self._contact_names),
                    "task_names": json.dumps(self._task_names),
                },
            )
            schema_ids = {
                name: self._writer.register_schema(
                    name, "ros2msg", ts.generate_msgdef(name, ros_version=2)[0].encode()
                )
                for name in (_JOINT_STATE, _POSE_STAMPED, _TWIST_STAMPED, _WRENCH_STAMPED)
            }

            def channel(topic: str, msgtype: str) -> int:
                assert self._writer is not None
                return self._writer.register_channel(
                    topic, "cdr", schema_ids[msgtype], {"offered_qos_profiles": _OFFERED_QOS}
                )

            self._ch_joints = channel(TOPIC_JOINT_STATES, _JOINT_STATE)
            self._ch_pose = channel(TOPIC_BASE_POSE, _POSE_STAMPED)
            self._ch_twist = channel(TOPIC_BASE_TWIST, _TWIST_STAMPED)
            self._ch_cmd = {
                n: channel(f"/contacts/{n}/commanded", _WRENCH_STAMPED) for n in self._contact_names
            }
            self._ch_sim = {n: channel(f"/contacts/{n}/actual", _WRENCH_STAMPED) for n in self._contact_names}
            self._ch_task = {n: channel(f"/tasks/{n}/error", _TWIST_STAMPED) for n in self._task_names}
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
        q = _vector("q", q, self._nq, finite=True)
        v = _vector("v", v, self._nv, finite=True)
        tau = _vector("tau", tau, self._nj, finite=True)
        # Contact forces and task errors may be non-finite (e.g. a failed solve); they are
        # written as they are and read back as NaN, like a missing entry.
        cmd = self._named(contact_cmd, self._ch_cmd, "contact_cmd", 3)
        sim = self._named(contact_sim, self._ch_sim, "contact_sim", 3)
        err = self._named(task_error, self._ch_task, "task_error", 6)

        ts = self._ts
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
                _JOINT_STATE,
            ),
            (
                self._ch_pose,
                self._PoseStamped(
                    header=world,
                    pose=self._Pose(
                        position=self._Point(x=q[0], y=q[1], z=q[2]),
                        orientation=self._Quaternion(x=q[3], y=q[4], z=q[5], w=q[6]),
                    ),
                ),
                _POSE_STAMPED,
            ),
            (
                self._ch_twist,
                self._TwistStamped(
                    header=self._Header(stamp=stamp, frame_id="base"),
                    twist=self._Twist(linear=V3(x=v[0], y=v[1], z=v[2]), angular=V3(x=v[3], y=v[4], z=v[5])),
                ),
                _TWIST_STAMPED,
            ),
        ]
        zero = V3(x=0.0, y=0.0, z=0.0)
        for forces in (cmd, sim):
            for ch, f in forces:
                wrench = self._Wrench(force=V3(x=f[0], y=f[1], z=f[2]), torque=zero)
                msgs.append((ch, self._WrenchStamped(header=world, wrench=wrench), _WRENCH_STAMPED))
        for ch, e in err:
            # Task error as a twist: linear = position error (m), angular = rotation error (rad).
            twist = self._Twist(linear=V3(x=e[0], y=e[1], z=e[2]), angular=V3(x=e[3], y=e[4], z=e[5]))
            msgs.append((ch, self._TwistStamped(header=world, twist=twist), _TWIST_STAMPED))

        datas = [(ch, bytes(ts.serialize_cdr(msg, typ))) for ch, msg, typ in msgs]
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

    def _named(
        self, values: Mapping[str, np.ndarray], channels: Mapping[str, int], what: str, size: int
    ) -> list[tuple[int, list[float]]]:
        out = []
        for name, x in values.items():
            ch = channels.get(name)
            if ch is None:
                raise ValueError(f"{what} has unknown name {name!r}; known: {list(channels)}")
            out.append((ch, _vector(f"{what}[{name!r}]", x, size, finite=False).tolist()))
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


def _complete_records(data: bytes, name: str) -> tuple[int, bool]:
    """Length of the prefix of ``data`` made of whole MCAP records, and whether it has a footer.

    A writer killed mid-write leaves a partial record at the end, on which the mcap
    stream reader fails in several ways; cutting it off first leaves only ``EndOfFile``.
    """
    if not data.startswith(_MAGIC):
        if _MAGIC.startswith(data):  # killed before the header reached the disk
            return 0, False
        raise ValueError(f"{name}: not an MCAP file")
    pos, size = len(_MAGIC), len(data)
    while pos + 9 <= size:
        opcode, length = _RECORD_PREFIX.unpack_from(data, pos)
        if pos + 9 + length > size:
            break
        pos += 9 + length
        if opcode == Opcode.FOOTER:
            return pos, data[pos:] == _MAGIC
    return pos, False


def _names_from_metadata(meta: Mapping[str, str], key: str) -> list[str] | None:
    try:
        names = json.loads(meta[key])
    except (KeyError, ValueError):
        return None
    if not (isinstance(names, list) and all(isinstance(n, str) for n in names)):
        return None
    return names


def read_log(path: str | os.PathLike) -> dict:
    """Read a recording made by :class:`McapRecorder` into NumPy arrays.

    Ticks are the ``/joint_states`` messages; every other topic is aligned to them by
    exact timestamp, with NaN where a topic has no message at a tick. A file whose
    writer never finished (no footer) is read up to its last complete chunk, with a
    :class:`RuntimeWarning`.

    Args:
        path: The ``.mcap`` file.

    Returns:
        A dict with ``"t"`` (N,) simulation time (s); ``"q"`` (N, 7 + nj),
        ``"v"`` (N, 6 + nj) and ``"tau"`` (N, nj) in the conventions of
        :meth:`McapRecorder.write`; ``"joint_names"`` (list); ``"contact_cmd"`` and
        ``"contact_sim"``: {name: (N, 3)}; ``"task_error"``: {name: (N, 6)}.

    Raises:
        ValueError: The file is not MCAP or not a recording of this format.
        mcap.exceptions.McapError: The file is corrupt (not merely cut short), e.g. a
            chunk CRC mismatch.
    """
    with open(path, "rb") as f:
        data = f.read()
    end, complete = _complete_records(data, os.fspath(path))
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    by_topic: dict[str, list[tuple[int, bytes]]] = {}
    meta: dict[str, str] = {}
    stop = ""
    if end > 0:
        reader = StreamReader(io.BytesIO(data if complete else data[:end]), validate_crcs=True)
        try:
            for rec in reader.records:
                if isinstance(rec, Message):
                    ch = channels.get(rec.channel_id)
                    if ch is None:
                        raise ValueError(f"{path}: message on unknown channel {rec.channel_id}")
                    by_topic.setdefault(ch.topic, []).append((rec.log_time, rec.data))
                elif isinstance(rec, Channel):
                    channels[rec.id] = rec
                    by_topic.setdefault(rec.topic, [])
                elif isinstance(rec, Schema):
                    schemas[rec.id] = rec
                elif isinstance(rec, Metadata) and rec.name == _METADATA_NAME:
                    meta = dict(rec.metadata)
        except EndOfFile:
            if complete:
                raise
        except Exception as e:  # an unfinished file ends where it stops parsing
            if complete:
                raise
            stop = f", stopped at a damaged record ({type(e).__name__}: {e})"
    del data
    if not complete:
        warnings.warn(
            f"{os.fspath(path)}: MCAP has no footer (writer did not finish); read "
            f"{len(by_topic.get(TOPIC_JOINT_STATES, []))} ticks up to the last complete chunk{stop}",
            RuntimeWarning,
            stacklevel=2,
        )

    expected = {
        TOPIC_JOINT_STATES: _JOINT_STATE,
        TOPIC_BASE_POSE: _POSE_STAMPED,
        TOPIC_BASE_TWIST: _TWIST_STAMPED,
    }
    topic_type: dict[str, str] = {}
    for ch in channels.values():
        schema = schemas.get(ch.schema_id)
        topic_type[ch.topic] = schema.name if schema is not None else ""
    for topic, typ in expected.items():
        if topic in topic_type and topic_type[topic] != typ:
            raise ValueError(f"{path}: {topic} has type {topic_type[topic]!r}, expected {typ!r}")

    ts = _typestore()
    joints = sorted(by_topic.get(TOPIC_JOINT_STATES, []), key=lambda m: m[0])
    t_ns = np.array([m[0] for m in joints], dtype=np.int64)
    if len(np.unique(t_ns)) != len(t_ns):
        raise ValueError(f"{path}: /joint_states has repeated timestamps")
    index = {int(s): i for i, s in enumerate(t_ns)}
    n = len(t_ns)

    joint_names = _names_from_metadata(meta, "joint_names")
    if joint_names is None:
        joint_names = list(ts.deserialize_cdr(joints[0][1], _JOINT_STATE).name) if joints else []
    nj = len(joint_names)

    q = np.full((n, 7 + nj), np.nan)
    v = np.full((n, 6 + nj), np.nan)
    tau = np.full((n, nj), np.nan)
    for i, (_, data) in enumerate(joints):
        js = ts.deserialize_cdr(data, _JOINT_STATE)
        if len(js.position) != nj or len(js.velocity) != nj or len(js.effort) != nj:
            raise ValueError(f"{path}: /joint_states message {i} does not have {nj} joints")
        q[i, 7:] = js.position
        v[i, 6:] = js.velocity
        tau[i] = js.effort

    def aligned(topic: str, typ: str, width: int, extract: Any) -> np.ndarray:
        out = np.full((n, width), np.nan)
        for stamp, data in by_topic.get(topic, []):
            i = index.get(stamp)
            if i is not None:
                out[i] = extract(ts.deserialize_cdr(data, typ))
        return out

    def pose(m: Any) -> list[float]:
        p, o = m.pose.position, m.pose.orientation
        return [p.x, p.y, p.z, o.x, o.y, o.z, o.w]

    def twist(m: Any) -> list[float]:
        lin, ang = m.twist.linear, m.twist.angular
        return [lin.x, lin.y, lin.z, ang.x, ang.y, ang.z]

    def force(m: Any) -> list[float]:
        f = m.wrench.force
        return [f.x, f.y, f.z]

    q[:, :7] = aligned(TOPIC_BASE_POSE, _POSE_STAMPED, 7, pose)
    v[:, :6] = aligned(TOPIC_BASE_TWIST, _TWIST_STAMPED, 6, twist)

    contact_names = _names_from_metadata(meta, "contact_names") or []
    task_names = _names_from_metadata(meta, "task_names") or []
    for topic in by_topic:  # channels not named in the metadata (e.g. a foreign writer)
        if (m := _CONTACT_TOPIC_RE.fullmatch(topic)) and m.group(1) not in contact_names:
            contact_names.append(m.group(1))
        elif (m := _TASK_TOPIC_RE.fullmatch(topic)) and m.group(1) not in task_names:
            task_names.append(m.group(1))

    return {
        "t": t_ns.astype(np.float64) * 1e-9,
        "q": q,
        "v": v,
        "tau": tau,
        "joint_names": joint_names,
        "contact_cmd": {
            c: aligned(f"/contacts/{c}/commanded", _WRENCH_STAMPED, 3, force) for c in contact_names
        },
        "contact_sim": {
            c: aligned(f"/contacts/{c}/actual", _WRENCH_STAMPED, 3, force) for c in contact_names
        },
        "task_error": {k: aligned(f"/tasks/{k}/error", _TWIST_STAMPED, 6, twist) for k in task_names},
    }
