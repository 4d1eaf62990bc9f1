"""Message stamps survive the CDR round trip to the nanosecond, across whole seconds."""

import numpy as np

from pronghorn.comm.messages import decode_command, encode_command


def test_a_stamp_just_below_a_whole_second_is_not_a_second_old():
    # 0.0025 s added 800 times is 1.9999999999999998 in floating point: its nanoseconds once
    # wrapped to 0, and the command read 1 s old at the gate
    t = 0.0
    for _ in range(800):
        t += 0.0025
    assert t < 2.0
    for stamp in (t, 2.0, 0.0, 1e-9, 123.456789012, np.nextafter(5.0, 0.0)):
        cmd = decode_command("velocity", encode_command("velocity", "op", "", 1, stamp))
        assert abs(cmd.stamp - stamp) < 1e-9, (stamp, cmd.stamp)
