"""The seam's messages on the wire (``comm.frames``): round trips, and bad bytes refused in one line."""

import numpy as np
import pytest

from pronghorn.comm.frames import decode_frame, decode_image, encode_frame, encode_image
from pronghorn.comm.messages import MessageError
from pronghorn.robot_io import CameraImage, SensorFrame


def test_a_sensor_frame_round_trips():
    rng = np.random.default_rng(0)
    f = SensorFrame(1.25, *(rng.normal(size=12) for _ in range(3)), rng.normal(size=3), rng.normal(size=3))
    seq, g = decode_frame(encode_frame(7, f), 12)
    assert seq == 7 and g.stamp == 1.25
    for name in ("q_j", "qd_j", "tau_j", "gyro", "acc"):
        assert np.array_equal(getattr(f, name), getattr(g, name))


@pytest.mark.parametrize(
    "pixels",
    [
        np.random.default_rng(1).integers(0, 256, (48, 64, 3)).astype(np.uint8),
        np.random.default_rng(2).normal(30.0, 5.0, (24, 32)).astype(np.float32),
    ],
    ids=["rgb", "thermal"],
)
def test_a_camera_frame_round_trips_bit_for_bit(pixels):
    name, image = decode_image(encode_image("head", CameraImage(3.5, pixels)))
    assert name == "head" and image.stamp == 3.5
    assert image.pixels.dtype == pixels.dtype and np.array_equal(image.pixels, pixels)


def _good() -> bytes:
    return encode_image("head", CameraImage(1.0, np.zeros((4, 6, 3), np.uint8)))


@pytest.mark.parametrize(
    "data, reason",
    [
        (b"", "truncated"),
        (b"XXXX" + _good()[4:], "not a version"),
        (_good()[:-1], "bytes of pixels"),
        (_good() + b"\0", "bytes of pixels"),
        (encode_image("t", CameraImage(1.0, np.full((2, 2), np.nan, np.float32))), "non-finite"),
        (encode_image("head", CameraImage(float("nan"), np.zeros((2, 2), np.uint8))), "stamp"),
    ],
    ids=["empty", "magic", "short", "long", "nan pixel", "nan stamp"],
)
def test_a_bad_camera_frame_is_refused_with_one_line(data, reason):
    with pytest.raises(MessageError, match=reason) as err:
        decode_image(data)
    assert "\n" not in str(err.value)
