"""An MCAP writer whose file stays a complete, indexed MCAP however the writing process ends.

Used by :class:`pronghorn.record.mcap_recorder.McapRecorder` (``always_valid=True``) and by
``pronghorn.robot.recording.NodeRecorder``; see :class:`AlwaysValidMcapWriter` for what it
guarantees.
"""

from __future__ import annotations

import os
import struct
import time
import zlib
from collections.abc import Mapping

from mcap.data_stream import RecordBuilder
from mcap.exceptions import UnsupportedCompressionError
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
from mcap.writer import MCAP0_MAGIC as _MAGIC

from pronghorn.record.mcap_format import LIBRARY

try:  # the compressors mcap.writer.Writer uses, when installed
    import zstandard as _zstd
except ImportError:  # pragma: no cover - zstandard is a dependency of the venv
    _zstd = None
try:
    import lz4.frame as _lz4
except ImportError:  # pragma: no cover
    _lz4 = None

__all__ = ["AlwaysValidMcapWriter"]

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
        library: str = LIBRARY,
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
        self._append_metadata(out, base)
        if self._chunk_index:  # a chunk with messages (records of schemas/channels alone wait)
            self._append_chunk(out, base)
        data_end = base + len(out)
        rb = RecordBuilder()
        DataEnd(data_section_crc=0).write(rb)
        out += rb.end()
        out += self._summary_and_footer(base + len(out))
        out += _MAGIC
        self._write_at(out, base)
        self._data_end = data_end
        self._dirty = False
        self.bytes_written += len(out)
        self.flush_count += 1
        self.last_flush_s = time.perf_counter() - t0
        self.max_flush_s = max(self.max_flush_s, self.last_flush_s)

    def _append_metadata(self, out: bytearray, base: int) -> None:
        """Append the pending metadata records to ``out`` (at file offset ``base``), indexing them."""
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

    def _append_chunk(self, out: bytearray, base: int) -> None:
        """Append the open chunk and its message indexes to ``out``; index the chunk for the summary."""
        raw = self._chunk.end()
        if self._compression == "zstd":
            data = _zstd.compress(raw)
        elif self._compression == "lz4":
            data = _lz4.compress(raw)
        else:
            data = raw
        start, end = self._chunk_times
        rb = RecordBuilder()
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

    def _summary_and_footer(self, summary_start: int) -> bytearray:
        """The summary section (starting at file offset ``summary_start``) and the footer record."""
        rb = RecordBuilder()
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
        summary += rb.end()
        return summary

    def _write_at(self, out: bytes | bytearray, base: int) -> None:
        """Write ``out`` at offset ``base`` in one positioned write (over the old summary), then sync."""
        assert self._fd is not None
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
