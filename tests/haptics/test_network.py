"""The networked haptic device: a driver in another process, Zenoh on loopback, every sample validated."""

import socket
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

pytest.importorskip("zenoh")

from pronghorn.comm.messages import MessageError, decode_haptic_command, encode_haptic_command  # noqa: E402
from pronghorn.haptics.network import NetworkDevice  # noqa: E402

DRIVER = textwrap.dedent(
    """
    import sys, time
    import numpy as np
    from pronghorn.comm.messages import encode_haptic_command
    from pronghorn.haptics.network import DeviceLink
    link = DeviceLink(connect=[sys.argv[1]])
    time.sleep(0.8)  # let the session meet the robot's
    link.publish_raw(b"not a message")  # malformed
    link.publish_raw(encode_haptic_command(1000, 0.0, [np.nan, 0, 0], [0, 0, 0, 1], [True]))  # NaN
    for k in range(1, 101):
        link.publish([0.001 * k, 0.0, 0.0], buttons=[True])
        time.sleep(0.005)
    link.publish_raw(encode_haptic_command(50, 0.0, [0.5, 0, 0], [0, 0, 0, 1], [True]))  # a replay
    time.sleep(0.5)
    f = link.force()
    print(link.forces_received, f[0], f[1], f[2], flush=True)
    link.close()
    """
)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_driver_process_moves_the_device_and_feels_the_force():
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    robot = NetworkDevice(max_force_n=5.0, listen=[endpoint])
    try:
        driver = subprocess.Popen([sys.executable, "-c", DRIVER, endpoint], stdout=subprocess.PIPE, text=True)
        samples, t_end = [], time.monotonic() + 20.0
        while driver.poll() is None and time.monotonic() < t_end:
            s = robot.read()
            if s is not None:
                samples.append(s)
                robot.send_force(np.array([-2.0, 0.5, 0.0]))  # what the foot would feel
            time.sleep(0.002)
        out, _ = driver.communicate(timeout=10)
    finally:
        robot.close()
    assert samples, "no device sample arrived"
    x = [s.position[0] for s in samples]
    assert x == sorted(x) and x[-1] == pytest.approx(0.1)  # in order, the replay (0.5) dropped
    assert all(s.engaged for s in samples)
    assert robot.rejected == 3  # malformed, NaN, replay
    assert "sequence number 50" in robot.last_error
    received, *force = out.split()
    assert int(received) > 0
    np.testing.assert_allclose([float(f) for f in force], [-2.0, 0.5, 0.0])


def test_the_robot_side_refuses_forces_above_the_device_limit():
    robot = NetworkDevice(max_force_n=5.0, listen=[f"tcp/127.0.0.1:{_free_port()}"])
    try:
        with pytest.raises(ValueError, match="limit"):
            robot.send_force(np.array([6.0, 0.0, 0.0]))
        with pytest.raises(ValueError, match="finite"):
            robot.send_force(np.array([np.nan, 0.0, 0.0]))
    finally:
        robot.close()


@pytest.mark.parametrize(
    "data, match",
    [
        (b"", "malformed"),
        (encode_haptic_command(1, 0.0, [0, 0, 0], [0, 0, 0, 2.0], [True]), "unit"),
        (encode_haptic_command(1, 0.0, [0, np.inf, 0], [0, 0, 0, 1.0], [True]), "NaN"),
    ],
)
def test_bad_messages_are_refused_with_a_reason(data, match):
    with pytest.raises(MessageError, match=match):
        decode_haptic_command(data)
