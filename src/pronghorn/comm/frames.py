"""The hardware seam on the wire: ``SensorFrame`` and ``JointCommand`` as compact binary messages.

A plant process (``pronghorn plant``) and a robot program (``pronghorn robot --io``) exchange one of
each per control tick. They are not ROS messages: a frame would take a ``JointState`` and an
``Imu`` (two CDR messages, about 11 µs each to serialise here) where these take about 2 µs.

Layout (little endian): magic (4 bytes), version (u16), joints (u16), flags (u32), sequence (u64),
then float64 values: a frame's stamp, q, q̇, τ (joints each), gyro (3), acc (3), [quat (4)],
[mocap (13)]; a command's τ, [q_d, q̇_d], [kp], [kd]. ``decode_*`` refuse anything else with a
one-line ``MessageError``.

A camera frame (``CameraImage``, sent when a camera delivers one): magic ``PHCI``, version (u16),
pixel type (u16: 0 uint8, 1 float32), height, width, channels (u32 each), stamp (f64), the
camera's name (u16 length, UTF-8), then the pixels, row-major. Raw, not compressed: 0.9 MB for
a 640 × 480 RGB frame, at the few Hz a step asks for (a real camera driver would send JPEG or
a ``sensor_msgs/CompressedImage``).
"""

from __future__ import annotations

import struct

import numpy as np

from pronghorn.comm.messages import MessageError
from pronghorn.robot_io import MOCAP_SIZE, CameraImage, JointCommand, SensorFrame

__all__ = ["encode_frame", "decode_frame", "encode_command", "decode_command", "encode_image", "decode_image"]

_HEAD = struct.Struct("<4sHHIQ")
_FRAME, _COMMAND, _VERSION = b"PHSF", b"PHJC", 1
_QUAT, _MOCAP = 1, 2  # frame flags
_CMD_FIELDS = ("q_d", "qd_d", "kp", "kd")  # command flags: bit i set when field i is given


def _values(data: bytes, magic: bytes, n_joints: int, what: str) -> tuple[int, int, np.ndarray]:
    if len(data) < _HEAD.size:
        raise MessageError(f"{what}: truncated ({len(data)} bytes)")
    tag, version, nj, flags, seq = _HEAD.unpack_from(data)
    if tag != magic or version != _VERSION:
        raise MessageError(f"{what}: not a version {_VERSION} {what} (tag {tag!r}, version {version})")
    if nj != n_joints:
        raise MessageError(f"{what}: {nj} joints, this robot has {n_joints}")
    body = data[_HEAD.size :]
    if len(body) % 8:
        raise MessageError(f"{what}: truncated body ({len(body)} bytes)")
    values = np.frombuffer(body, dtype="<f8")
    if not np.all(np.isfinite(values)):
        raise MessageError(f"{what}: a non-finite value")
    return flags, seq, values


def encode_frame(seq: int, frame: SensorFrame) -> bytes:
    """Bytes of a sensor frame with its sequence number."""
    flags = (_QUAT if frame.quat is not None else 0) | (_MOCAP if frame.mocap is not None else 0)
    parts = [[frame.stamp], frame.q_j, frame.qd_j, frame.tau_j, frame.gyro, frame.acc]
    parts += [p for p in (frame.quat, frame.mocap) if p is not None]
    values = np.concatenate([np.asarray(p, dtype="<f8").reshape(-1) for p in parts])
    return _HEAD.pack(_FRAME, _VERSION, len(frame.q_j), flags, seq) + values.tobytes()


def decode_frame(data: bytes, n_joints: int) -> tuple[int, SensorFrame]:
    """(sequence, frame) of ``encode_frame``'s bytes; MessageError when they are not one."""
    flags, seq, v = _values(bytes(data), _FRAME, n_joints, "sensor frame")
    n = 1 + 3 * n_joints + 6 + (4 if flags & _QUAT else 0) + (MOCAP_SIZE if flags & _MOCAP else 0)
    if len(v) != n or flags & ~(_QUAT | _MOCAP):
        raise MessageError(f"sensor frame: {len(v)} values for flags {flags} (expected {n})")
    j, k = n_joints, 1 + 3 * n_joints
    q, qd, tau = v[1 : 1 + j], v[1 + j : 1 + 2 * j], v[1 + 2 * j : k]
    frame = SensorFrame(float(v[0]), q, qd, tau, v[k : k + 3], v[k + 3 : k + 6])
    k += 6
    if flags & _QUAT:
        frame.quat, k = v[k : k + 4], k + 4
        if abs(float(np.linalg.norm(frame.quat)) - 1.0) > 1e-3:
            raise MessageError("sensor frame: quat is not a unit quaternion")
    if flags & _MOCAP:
        frame.mocap = v[k : k + MOCAP_SIZE]
    return seq, frame


def encode_command(seq: int, command: JointCommand) -> bytes:
    """Bytes of a joint command; ``seq`` is the sequence of the frame it answers."""
    given = [getattr(command, f) for f in _CMD_FIELDS]
    flags = sum(1 << i for i, x in enumerate(given) if x is not None)
    parts = [command.tau] + [x for x in given if x is not None]
    values = np.concatenate([np.asarray(p, dtype="<f8").reshape(-1) for p in parts])
    return _HEAD.pack(_COMMAND, _VERSION, len(command.tau), flags, seq) + values.tobytes()


def decode_command(data: bytes, n_joints: int) -> tuple[int, JointCommand]:
    """(sequence, command) of ``encode_command``'s bytes; MessageError when they are not one."""
    flags, seq, v = _values(bytes(data), _COMMAND, n_joints, "joint command")
    fields = [f for i, f in enumerate(_CMD_FIELDS) if flags >> i & 1]
    if len(v) != (1 + len(fields)) * n_joints or flags >> len(_CMD_FIELDS):
        raise MessageError(f"joint command: {len(v)} values for flags {flags}")
    rows = v.reshape(1 + len(fields), n_joints)
    cmd = JointCommand(rows[0], **dict(zip(fields, rows[1:], strict=True)))
    try:
        cmd.validate(n_joints)
    except ValueError as err:
        raise MessageError(f"joint command: {err}") from None
    return seq, cmd


_IMAGE_HEAD = struct.Struct("<4sHHIIIdH")
_IMAGE, _DTYPES = b"PHCI", (np.dtype(np.uint8), np.dtype("<f4"))


def encode_image(name: str, image: CameraImage) -> bytes:
    """Bytes of camera ``name``'s frame."""
    pixels = np.asarray(image.pixels)
    kind = 0 if pixels.dtype == np.uint8 else 1
    pixels = np.ascontiguousarray(pixels, dtype=_DTYPES[kind])
    h, w = pixels.shape[:2]
    c = pixels.shape[2] if pixels.ndim == 3 else 1
    label = name.encode()
    head = _IMAGE_HEAD.pack(_IMAGE, _VERSION, kind, h, w, c, float(image.stamp), len(label))
    return head + label + pixels.tobytes()


def decode_image(data: bytes) -> tuple[str, CameraImage]:
    """(camera name, frame) of ``encode_image``'s bytes; MessageError when they are not one."""
    data = bytes(data)
    if len(data) < _IMAGE_HEAD.size:
        raise MessageError(f"camera frame: truncated ({len(data)} bytes)")
    tag, version, kind, h, w, c, stamp, n = _IMAGE_HEAD.unpack_from(data)
    if tag != _IMAGE or version != _VERSION or kind > 1:
        raise MessageError(f"camera frame: not a version {_VERSION} camera frame (tag {tag!r}, type {kind})")
    if not (1 <= h <= 8192 and 1 <= w <= 8192 and c in (1, 3, 4)) or not np.isfinite(stamp):
        raise MessageError(f"camera frame: bad size {h} x {w} x {c} or stamp")
    start = _IMAGE_HEAD.size + n
    dtype = _DTYPES[kind]
    if len(data) != start + h * w * c * dtype.itemsize:
        raise MessageError(f"camera frame: {len(data) - start} bytes of pixels for {h} x {w} x {c} {dtype}")
    try:
        name = data[_IMAGE_HEAD.size : start].decode()
    except UnicodeDecodeError:
        raise MessageError("camera frame: the camera's name is not UTF-8") from None
    pixels = np.frombuffer(data, dtype=dtype, offset=start).reshape((h, w, c) if c > 1 else (h, w))
    if kind == 1 and not np.isfinite(pixels).all():
        raise MessageError("camera frame: a non-finite pixel")
    return name, CameraImage(stamp, pixels)
