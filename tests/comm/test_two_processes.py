"""``pronghorn robot`` and a console in two processes over Zenoh loopback (no router).

Measured from the console's side: the lease, a second console refused, a trot commanded over the
network, an E-stop's latency to zero torque on ``joint_states``, and the lost-link stop when the
console goes silent.
"""

import time

import numpy as np
import pytest

from pronghorn.comm.messages import typestore
from pronghorn.console import ConsoleClient, LeaseRefused


@pytest.fixture
def robot(robot_process):
    return robot_process


def test_a_console_drives_the_robot_and_stops_it(robot):
    op = ConsoleClient("op1", connect=[robot])
    intruder = ConsoleClient("op2", connect=[robot])
    try:
        assert op.status(timeout_s=5.0)["safety"] == "ok"
        op.acquire()
        with pytest.raises(LeaseRefused, match="held by 'op1'"):
            intruder.acquire()
        op.action("gait", argument="trot")
        t0 = time.time()  # the trot starts at the next all-feet-down instant: the window starts then
        while op.status()["gait"] != "trot" and time.time() - t0 < 5.0:
            op.velocity(0.3)
            time.sleep(0.05)
        assert op.status()["gait"] == "trot", op.status()
        x0 = op.status()["base_position"][0]
        t0 = time.time()
        while time.time() - t0 < 3.0:
            op.velocity(0.3)
            intruder.velocity(-0.3)  # without the lease: rejected
            time.sleep(0.05)
        s = op.status()
        assert s["base_position"][0] - x0 > 0.4, s["base_position"]
        assert s["lease_holder"] == "op1" and s["rejected"] >= 50

        # E-stop category 0: the time until the torques on joint_states are zero
        efforts = []
        ts = typestore()

        def on_joints(sample):
            msg = ts.deserialize_cdr(sample.payload.to_bytes(), "sensor_msgs/msg/JointState")
            efforts.append((time.time(), float(np.abs(msg.effort).max())))

        sub = op._session.declare_subscriber(op.k["state/joints"], on_joints)
        time.sleep(0.2)
        t_stop = time.time()
        op.estop(0)
        deadline = time.time() + 2.0
        while time.time() < deadline and not any(t > t_stop and e == 0.0 for t, e in efforts):
            time.sleep(0.002)
        zero = [t for t, e in efforts if t > t_stop and e == 0.0]
        assert zero, "no zero-torque joint state after the E-stop"
        latency = zero[0] - t_stop
        print(f"E-stop category 0 to zero torque on joint_states: {latency * 1e3:.1f} ms")
        assert latency < 0.1
        s, _ = op.wait_for(lambda s: s["estop"] == "cat0", 2.0)
        assert s["safety"] == "torque_off"
        sub.undeclare()
    finally:
        intruder.close()
        op.close()


def test_a_silent_console_makes_the_robot_sit_and_cut_torque(robot):
    op = ConsoleClient("op3", connect=[robot])
    try:
        op.acquire()
        op.wait_for(lambda s: s["lease_holder"] == "op3", 2.0)
        op._quit.set()  # the keepalives stop: the link is lost
        t0 = time.time()
        s, waited = op.wait_for(lambda s: s["safety"] == "torque_off", 9.0)
        print(f"lost link to torque off: {waited:.2f} s (heartbeat timeout 2 s + stop 1 s + sit 2 s)")
        assert waited <= 2.0 + 4.0 + 0.5
        assert time.time() - t0 >= 2.0
    finally:
        op._session.close()


def test_a_console_teleoperates_a_foot_and_receives_the_force(robot):
    op = ConsoleClient("op4", connect=[robot])
    try:
        op.acquire()
        op.mode("teleop")
        s, waited = op.wait_for(lambda s: s["teleop"] == "manipulate", 8.0)
        print(f"teleop: stand to a lifted foot in {waited:.2f} s")
        forces = []
        t0 = time.time()
        while time.time() - t0 < 2.0:
            a = min(1.0, (time.time() - t0) / 1.5)
            op.haptic([0.06 * a, 0.0, 0.04 * a], engaged=True)
            forces.append(np.linalg.norm(op.force))
            time.sleep(0.01)
        s = op.status()
        assert s["teleop"] == "manipulate" and s["safety"] == "ok"
        assert max(forces) <= 12.0 + 1e-9  # the device's limit
        assert np.any(np.asarray(forces) > 0.0)  # the force came back
        op.velocity(0.3)  # not in teleop: ignored
        time.sleep(0.2)
        op.mode("semi")
        s, waited = op.wait_for(lambda s: s["teleop"] == "stand", 10.0)
        print(f"teleop: foot put down and back to a stand in {waited:.2f} s")
        assert s["ignored"] >= 1
    finally:
        op.close()


def test_a_console_starts_a_mission_and_hands_over(robot, tmp_path):
    mission = tmp_path / "short.yaml"
    mission.write_text(
        "name: short\nsteps:\n  - gait: trot\n  - walk: {distance: 0.5, speed: 0.3}\n  - stand: {}\n"
    )
    op = ConsoleClient("op5", connect=[robot])
    try:
        op.acquire()
        x0 = op.status()["base_position"][0]
        op.action("mission", argument=str(mission))
        op.mode("autonomous")
        op.wait_for(lambda s: s["mission"] == "short" and s["mode"] == "autonomous", 3.0)
        op.release()  # the operator steps back: the mission runs on its own
        s, waited = op.wait_for(lambda s: s["mission_step"] == "done", 15.0)
        print(f"mission 'short' (0.5 m at a trot) done {waited:.2f} s after the hand-over")
        assert s["base_position"][0] - x0 > 0.45 and s["safety"] == "ok"
    finally:
        op.close()
