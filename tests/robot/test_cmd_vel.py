"""``/cmd_vel``: a standard ``geometry_msgs/Twist`` drives the robot under the lease, checked like
a console's velocity command (NaN, out of range, malformed, no lease: rejected with a reason and
counted, nothing moves).

On the node in process (simulated time); the Zenoh and Foxglove paths are in
``tests/robot/test_foxglove.py``.
"""

import json

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from pronghorn.comm.messages import encode_command
from pronghorn.robot.commands import CMD_VEL_CLIENT
from pronghorn.robot.node import NodeConfig
from pronghorn.scenarios.worlds import plant_of, simulated_node

RATE = 400
TS = get_typestore(Stores.ROS2_HUMBLE)  # stock types: what teleop_twist_joy or Nav2 would send


def twist(vx=0.0, vy=0.0, wz=0.0, z=0.0) -> bytes:
    V3 = TS.types["geometry_msgs/msg/Vector3"]
    msg = TS.types["geometry_msgs/msg/Twist"](linear=V3(x=vx, y=vy, z=z), angular=V3(x=0.0, y=0.0, z=wz))
    return bytes(TS.serialize_cdr(msg, "geometry_msgs/msg/Twist"))


def drive(node, seconds: float, payload: bytes | None, encoding: str = "cdr") -> None:
    """Tick for ``seconds``, a Twist every 50 ms (20 Hz, as teleop_twist_joy)."""
    for i in range(int(round(seconds * RATE))):
        if payload is not None and i % 20 == 0:
            node.submit_cmd_vel(payload, encoding)
        node.tick()


def base_xy(node) -> np.ndarray:
    return plant_of(node).sim.state()[0][0:2].copy()


@pytest.fixture
def node():
    return simulated_node(NodeConfig(seed=2, cmd_vel=True))


def test_a_twist_stream_drives_the_robot_and_holds_the_lease_while_it_lasts(node):
    x0 = base_xy(node)
    drive(node, 4.0, twist(0.3))
    moved = base_xy(node) - x0
    assert moved[0] > 0.3 and abs(moved[1]) < 0.1, moved
    assert node.gate.holder == CMD_VEL_CLIENT and node.gate.events[-1].op == "acquire"
    # the stream stops: the velocity expires (0.5 s), the robot stands; the lease lapses (2 s)
    drive(node, 3.0, None)
    assert np.linalg.norm(node.status()["base_velocity"][:2]) < 0.05
    assert not node.gate.heartbeat_fresh(node.clock())
    # a console can acquire it now without a takeover; then Twists are refused for want of it
    lease = encode_command("lease", "console", "", 1, node.clock(), op="acquire")
    ok, reply = node.lease(lease)
    assert ok, reply
    rejected0 = node.gate.rejected
    x1 = base_xy(node)
    for _ in range(5):
        node.submit_cmd_vel(twist(0.3))
        node.tick()
    assert node.gate.rejected - rejected0 == 5 and "without the current lease" in node.gate.last_reason
    assert node.gate.holder == "console"
    drive(node, 0.5, None)
    assert np.linalg.norm(base_xy(node) - x1) < 0.02


def test_json_twists_from_foxglove_drive_the_robot_too(node):
    x0 = base_xy(node)
    msg = json.dumps({"linear": {"x": 0.0, "y": 0.0, "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": 0.4}})
    yaw0 = node.estimated_state()[0][3:7].copy()
    drive(node, 3.0, msg.encode(), "json")
    q = node.estimated_state()[0]
    assert np.linalg.norm(base_xy(node) - x0) < 0.15  # turning in place
    assert abs(float(np.dot(q[3:7], yaw0))) < 0.995  # it turned (> 11 degrees)
    assert node.gate.holder == CMD_VEL_CLIENT


BAD = {
    "NaN": (twist(float("nan")), "cdr", "NaN"),
    "NaN in an ignored component": (twist(0.1, z=float("inf")), "cdr", "NaN"),
    "out of range": (twist(9.0), "cdr", "out of range"),
    "turn out of range": (twist(0.0, wz=-3.0), "cdr", "out of range"),
    "empty": (b"", "cdr", "malformed"),
    "truncated": (twist(0.1)[:20], "cdr", "malformed"),
    "oversized": (twist(0.1) + bytes(5000), "cdr", "limit"),
    "bad JSON": (b"{linear: 1", "json", "malformed"),
    "JSON without angular": (b'{"linear": {"x": 0.1}}', "json", "malformed"),
    "JSON NaN": (b'{"linear": {"x": NaN}, "angular": {}}', "json", "NaN"),
    "unknown encoding": (twist(0.1), "protobuf", "encoding"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_twists_are_rejected_with_a_reason_and_move_nothing(node, case):
    payload, encoding, reason = BAD[case]
    x0, rejected0 = base_xy(node), node.gate.rejected
    drive(node, 0.5, payload, encoding)  # 10 of them
    assert node.gate.rejected - rejected0 == 10, node.gate.last_reason
    assert reason in node.gate.last_reason, node.gate.last_reason
    assert node.gate.holder == ""  # a bad Twist takes no lease
    assert np.linalg.norm(base_xy(node) - x0) < 0.01 and node.safety.state == "ok"


def test_off_unless_enabled_and_ignored_outside_semi_autonomous_mode():
    off = simulated_node(NodeConfig(seed=2))
    drive(off, 0.25, twist(0.3))
    assert off.gate.rejected == 5 and "--cmd-vel" in off.gate.last_reason and off.gate.holder == ""
    auto = simulated_node(NodeConfig(seed=2, cmd_vel=True, mode="autonomous"))
    x0 = base_xy(auto)
    drive(auto, 0.5, twist(0.3))
    assert auto.ignored == 10 and auto.gate.holder == "" and auto.gate.rejected == 0
    assert np.linalg.norm(base_xy(auto) - x0) < 0.01


def test_an_estop_holds_against_a_twist_stream(node):
    drive(node, 1.0, twist(0.3))
    estop = encode_command("estop", "bystander", "", 1, node.clock(), category=1)
    node.submit("estop", estop)
    drive(node, 2.0, twist(0.3))
    assert node.safety.stopped
    assert np.linalg.norm(node.status()["base_velocity"][:2]) < 0.05
