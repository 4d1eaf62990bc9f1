"""Read a recording of :class:`~pronghorn.record.mcap_recorder.McapRecorder` back into NumPy.

Reads the file sequentially, so that a file whose writer was killed (no footer, no index) is
read up to its last complete chunk; see :mod:`pronghorn.record.mcap_log` for the format.
"""

from __future__ import annotations

import io
import json
import os
import struct
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from mcap.exceptions import EndOfFile
from mcap.opcode import Opcode
from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import MCAP0_MAGIC as _MAGIC

from pronghorn.record.mcap_format import (
    CONTACT_TOPIC_RE,
    JOINT_STATE,
    METADATA_NAME,
    ODOMETRY,
    POSE_STAMPED,
    TASK_TOPIC_RE,
    TOPIC_BASE_POSE,
    TOPIC_BASE_TWIST,
    TOPIC_JOINT_STATES,
    TOPIC_ODOM,
    TWIST_STAMPED,
    WRENCH_STAMPED,
    typestore,
)

__all__ = ["read_log"]

_RECORD_PREFIX = struct.Struct("<BQ")  # MCAP record: opcode, body length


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


@dataclass
class _Records:
    """What a sequential pass over the file found: its schemas, channels, messages and metadata."""

    complete: bool  # the file has its footer (the writer finished)
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    by_topic: dict[str, list[tuple[int, bytes]]] = field(default_factory=dict)  # (log time, CDR)
    meta: dict[str, str] = field(default_factory=dict)
    stop: str = ""  # why an unfinished file's reading stopped early, for the warning


def _read_records(path: str | os.PathLike) -> _Records:
    """Read every record of the file; an unfinished one only up to its last whole record."""
    with open(path, "rb") as f:
        data = f.read()
    end, complete = _complete_records(data, os.fspath(path))
    out = _Records(complete)
    if end == 0:
        return out
    reader = StreamReader(io.BytesIO(data if complete else data[:end]), validate_crcs=True)
    try:
        for rec in reader.records:
            if isinstance(rec, Message):
                ch = out.channels.get(rec.channel_id)
                if ch is None:
                    raise ValueError(f"{path}: message on unknown channel {rec.channel_id}")
                out.by_topic.setdefault(ch.topic, []).append((rec.log_time, rec.data))
            elif isinstance(rec, Channel):
                out.channels[rec.id] = rec
                out.by_topic.setdefault(rec.topic, [])
            elif isinstance(rec, Schema):
                out.schemas[rec.id] = rec
            elif isinstance(rec, Metadata) and rec.name == METADATA_NAME:
                out.meta = dict(rec.metadata)
    except EndOfFile:
        if complete:
            raise
    except Exception as e:  # an unfinished file ends where it stops parsing
        if complete:
            raise
        out.stop = f", stopped at a damaged record ({type(e).__name__}: {e})"
    return out


def _check_types(path: str | os.PathLike, recs: _Records) -> None:
    """ValueError when a topic of this format has another message type (not a recording of it)."""
    expected = {
        TOPIC_JOINT_STATES: JOINT_STATE,
        TOPIC_ODOM: ODOMETRY,
        TOPIC_BASE_POSE: POSE_STAMPED,
        TOPIC_BASE_TWIST: TWIST_STAMPED,
    }
    topic_type: dict[str, str] = {}
    for ch in recs.channels.values():
        schema = recs.schemas.get(ch.schema_id)
        topic_type[ch.topic] = schema.name if schema is not None else ""
    for topic, typ in expected.items():
        if topic in topic_type and topic_type[topic] != typ:
            raise ValueError(f"{path}: {topic} has type {topic_type[topic]!r}, expected {typ!r}")


def _joint_arrays(
    path: str | os.PathLike, joints: list[tuple[int, bytes]], nj: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``q``, ``v`` (their joint parts; the base parts NaN) and ``tau`` from the joint states."""
    ts = typestore()
    n = len(joints)
    q = np.full((n, 7 + nj), np.nan)
    v = np.full((n, 6 + nj), np.nan)
    tau = np.full((n, nj), np.nan)
    for i, (_, data) in enumerate(joints):
        js = ts.deserialize_cdr(data, JOINT_STATE)
        if len(js.position) != nj or len(js.velocity) != nj or len(js.effort) != nj:
            raise ValueError(f"{path}: /joint_states message {i} does not have {nj} joints")
        q[i, 7:] = js.position
        v[i, 6:] = js.velocity
        tau[i] = js.effort
    return q, v, tau


def _pose(m: Any) -> list[float]:
    p, o = m.pose.position, m.pose.orientation
    return [p.x, p.y, p.z, o.x, o.y, o.z, o.w]


def _twist(m: Any) -> list[float]:
    lin, ang = m.twist.linear, m.twist.angular
    return [lin.x, lin.y, lin.z, ang.x, ang.y, ang.z]


def _force(m: Any) -> list[float]:
    f = m.wrench.force
    return [f.x, f.y, f.z]


def _topic_names(recs: _Records) -> tuple[list[str], list[str]]:
    """The contacts and tasks: those named in the metadata, then any other with a channel."""
    contact_names = _names_from_metadata(recs.meta, "contact_names") or []
    task_names = _names_from_metadata(recs.meta, "task_names") or []
    for topic in recs.by_topic:  # channels not named in the metadata (e.g. a foreign writer)
        if (m := CONTACT_TOPIC_RE.fullmatch(topic)) and m.group(1) not in contact_names:
            contact_names.append(m.group(1))
        elif (m := TASK_TOPIC_RE.fullmatch(topic)) and m.group(1) not in task_names:
            task_names.append(m.group(1))
    return contact_names, task_names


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
    recs = _read_records(path)
    by_topic = recs.by_topic
    if not recs.complete:
        warnings.warn(
            f"{os.fspath(path)}: MCAP has no footer (writer did not finish); read "
            f"{len(by_topic.get(TOPIC_JOINT_STATES, []))} ticks up to the last complete chunk{recs.stop}",
            RuntimeWarning,
            stacklevel=2,
        )
    _check_types(path, recs)

    ts = typestore()
    joints = sorted(by_topic.get(TOPIC_JOINT_STATES, []), key=lambda m: m[0])
    t_ns = np.array([m[0] for m in joints], dtype=np.int64)
    if len(np.unique(t_ns)) != len(t_ns):
        raise ValueError(f"{path}: /joint_states has repeated timestamps")
    index = {int(s): i for i, s in enumerate(t_ns)}
    n = len(t_ns)

    joint_names = _names_from_metadata(recs.meta, "joint_names")
    if joint_names is None:
        joint_names = list(ts.deserialize_cdr(joints[0][1], JOINT_STATE).name) if joints else []
    q, v, tau = _joint_arrays(path, joints, len(joint_names))

    def aligned(topic: str, typ: str, width: int, extract: Callable[[Any], list[float]]) -> np.ndarray:
        out = np.full((n, width), np.nan)
        for stamp, data in by_topic.get(topic, []):
            i = index.get(stamp)
            if i is not None:
                out[i] = extract(ts.deserialize_cdr(data, typ))
        return out

    if TOPIC_ODOM in by_topic:
        q[:, :7] = aligned(TOPIC_ODOM, ODOMETRY, 7, lambda m: _pose(m.pose))
        v[:, :6] = aligned(TOPIC_ODOM, ODOMETRY, 6, lambda m: _twist(m.twist))
    else:  # format 1
        q[:, :7] = aligned(TOPIC_BASE_POSE, POSE_STAMPED, 7, _pose)
        v[:, :6] = aligned(TOPIC_BASE_TWIST, TWIST_STAMPED, 6, _twist)
    contact_names, task_names = _topic_names(recs)
    return {
        "t": t_ns.astype(np.float64) * 1e-9,
        "q": q,
        "v": v,
        "tau": tau,
        "joint_names": joint_names,
        "contact_cmd": {
            c: aligned(f"/contacts/{c}/commanded", WRENCH_STAMPED, 3, _force) for c in contact_names
        },
        "contact_sim": {
            c: aligned(f"/contacts/{c}/actual", WRENCH_STAMPED, 3, _force) for c in contact_names
        },
        "task_error": {k: aligned(f"/tasks/{k}/error", TWIST_STAMPED, 6, _twist) for k in task_names},
    }
