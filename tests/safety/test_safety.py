"""RELIABILITY.md, row by row: each test injects the fault into a simulated robot and measures.

The node runs in process on simulated time (commands are stamped with it); the network path is
tested in ``tests/comm``.
"""

import time

import numpy as np
import pytest

from pronghorn import _core
from pronghorn.comm.messages import decode_command, encode_command
from pronghorn.robot.node import MAX_QP_FAILURES, NodeConfig, RobotNode
from pronghorn.scenarios.base import quat_matrix
from pronghorn.scenarios.worlds import make_plant, plant_of, simulated_node

RATE = 400


class Operator:
    """A scripted console: holds the lease, sends heartbeats and commands."""

    def __init__(self, node: RobotNode, name: str = "op1") -> None:
        self.node, self.name, self.seq, self.lease = node, name, 0, ""

    def send(self, kind: str, **fields) -> bytes:
        self.seq += 1
        data = encode_command(kind, self.name, self.lease, self.seq, self.node.clock(), **fields)
        self.node.submit(kind, data)
        return data

    def acquire(self) -> None:
        self.send("lease", op="acquire")
        self.node.tick()
        ok, lease = self.node.last_lease_reply
        assert ok, lease
        self.lease = lease


def run(node: RobotNode, seconds: float, op: Operator | None = None, every: dict | None = None, record=None):
    """Tick for ``seconds``; ``every``: {kind: fields} sent at 20 Hz with keepalives."""
    for i in range(int(round(seconds * RATE))):
        if op is not None and i % 20 == 0:
            op.send("lease", op="keepalive")
            for kind, fields in (every or {}).items():
                op.send(kind, **fields)
        node.tick()
        if record is not None:
            record(node)


def speed(node: RobotNode) -> float:
    return float(np.linalg.norm(node.status()["base_velocity"][:2]))


def tilt(node: RobotNode) -> float:
    R = quat_matrix(plant_of(node).sim.state()[0][3:7])
    return float(np.arccos(np.clip(R[2, 2], -1, 1)))


@pytest.fixture
def node():
    return simulated_node(NodeConfig(seed=1))


@pytest.fixture
def trotting(node):
    """A node trotting at 0.5 m/s under an operator's lease."""
    op = Operator(node)
    op.acquire()
    op.send("action", name="gait", argument="trot")
    run(node, 2.5, op, {"velocity": dict(velocity=(0.5, 0.0, 0.0), expiry_s=0.5)})
    assert speed(node) > 0.3
    return node, op


def _settling_time(node, op) -> float:
    """Seconds after the last velocity command until the base's speed stays < 0.05 m/s."""
    t_last = node.clock()
    speeds = []
    run(node, 2.0, op, record=lambda n: speeds.append((n.clock() - t_last, speed(n))))
    t, s = np.array(speeds).T
    # the base's speed, averaged over 0.1 s (a trot's speed oscillates within a stride)
    avg = np.convolve(s, np.ones(40) / 40, mode="same")
    return float(t[np.flatnonzero(avg >= 0.05)[-1]]) if (avg >= 0.05).any() else 0.0


def test_watchdog_stops_the_robot_when_velocity_commands_stop(trotting):
    node, op = trotting
    settled = _settling_time(node, op)
    assert settled <= 0.5 + 0.5, settled  # within expiry + 0.5 s
    assert node.safety.state == "ok" and tilt(node) < 0.2


def test_watchdog_stops_the_robot_for_every_seed():
    late = {}
    for seed in range(10):
        node = simulated_node(NodeConfig(seed=seed))
        op = Operator(node)
        op.acquire()
        op.send("action", name="gait", argument="trot")
        run(node, 2.5, op, {"velocity": dict(velocity=(0.5, 0.0, 0.0), expiry_s=0.5)})
        settled = _settling_time(node, op)
        if settled > 1.0:
            late[seed] = round(settled, 2)
    assert not late, late


def test_the_fall_check_measures_the_height_over_the_feet_where_they_are_now(trotting):
    node, _ = trotting  # 2.5 s at a trot: every foot has moved ~1 m from where it started
    q_true = plant_of(node).sim.state()[0]
    for leg in ("LF", "LH", "RF", "RH"):  # the kinematics the fall check reads follow the estimate
        assert np.linalg.norm(node.body.kin.frame_pose(leg)[0] - plant_of(node).sim.site_position(leg)) < 0.05
    feet_z = np.mean([plant_of(node).sim.site_position(leg)[2] for leg in ("LF", "LH", "RF", "RH")])
    assert node._height_now == pytest.approx(q_true[2] - feet_z, abs=0.03)


def test_lost_link_sits_down_and_turns_torque_off(trotting):
    node, op = trotting
    t_silent = node.clock()
    tilts = []  # while it sits down and after (the trot before rolls the body up to 0.6 rad)
    run(
        node,
        6.5,
        record=lambda n: tilts.append(tilt(n)) if n.safety.state in ("sitting", "torque_off") else None,
    )
    assert node.safety.state == "torque_off"
    off = [e.time for e in node.safety.events if "torque off" in e.what]
    assert off and off[0] - t_silent <= 2.0 + 4.0
    assert np.abs(node.tau).max() == 0.0
    assert max(tilts) < 0.3 and node.safety.state != "fallen"  # it sat down, it did not fall over
    assert any("link lost" in e.what for e in node.safety.events)


def test_category_0_estop_cuts_torque_within_one_tick_and_latches(trotting):
    node, op = trotting
    op.send("estop", category=0)
    node.tick()
    assert np.abs(node.tau).max() == 0.0 and node.safety.estop == "cat0"
    run(node, 0.5, op)
    assert np.abs(node.tau).max() == 0.0  # latched
    op.send("velocity", velocity=(0.3, 0.0, 0.0), expiry_s=0.5)
    node.tick()
    assert node.ignored >= 1 and np.abs(node.tau).max() == 0.0


def test_category_1_estop_stops_sits_then_cuts_torque_and_reset_needs_the_lease(trotting):
    node, op = trotting
    t0 = node.clock()
    op.send("estop", category=1)
    states = []
    run(node, 3.5, op, record=lambda n: states.append((n.clock() - t0, n.safety.state)))
    p = node.safety.params
    first = {s: t for t, s in reversed(states)}
    assert first["stopping"] <= 2.0 / RATE and abs(first["sitting"] - p.stop_s) <= 2.0 / RATE
    assert abs(first["torque_off"] - (p.stop_s + p.sit_s)) <= 2.0 / RATE
    assert np.abs(node.tau).max() == 0.0
    # a second console cannot reset it; the lease holder can, with fresh heartbeats
    other = Operator(node, "op2")
    other.send("estop", category=1, reset=True)
    node.tick()
    assert node.safety.estop == "cat1"
    op.send("estop", category=1, reset=True)
    node.tick()
    assert node.safety.estop == "none" and node.safety.state == "rising"


def _sit_and_rise(seed: int):
    node = simulated_node(NodeConfig(seed=seed))
    op = Operator(node)
    op.acquire()
    op.send("action", name="gait", argument="trot")
    run(node, 2.5, op, {"velocity": dict(velocity=(0.5, 0.0, 0.0), expiry_s=0.5)})
    op.send("estop", category=1)
    run(node, 3.5, op)
    op.send("estop", category=1, reset=True)
    run(node, node.safety.params.rise_s + 2.0, op)
    return node


def test_the_robot_stands_up_again_after_a_category_1_reset():
    # limp after the sit, it slumps onto its prongs and knees (pitched 0.25-0.27 rad, feet in the
    # air); the reset unfolds the legs in joint space and rises on the whole-body controller
    fell = {}
    for seed in range(10):
        node = _sit_and_rise(seed)
        if not (node.safety.state == "ok" and tilt(node) < 0.1 and plant_of(node).sim.state()[0][2] > 0.45):
            fell[seed] = (node.safety.state, round(tilt(node), 2))
    assert not fell, fell


def test_the_robot_stands_up_again_after_a_category_0_reset(trotting):
    node, op = trotting
    op.send("estop", category=0)  # torque off mid-stride: it drops onto its prongs and knees
    run(node, 2.0, op)
    assert plant_of(node).sim.state()[0][2] < 0.3 and tilt(node) > 0.1
    op.send("estop", category=0, reset=True)
    run(node, node.safety.params.rise_s + 2.0, op)
    assert node.safety.state == "ok" and tilt(node) < 0.1  # unfolded to the standing posture, then rose
    assert plant_of(node).sim.state()[0][2] > 0.45


def test_a_10x_torque_bug_never_exceeds_the_effort_limits(node):
    node.faults["torque_scale"] = 10.0
    limit = node.robot.effort_limit
    worst = []
    run(node, 0.5, record=lambda n: worst.append(np.max(np.abs(n.tau) / limit)))
    assert max(worst) <= 1.0 + 1e-12
    assert node.safety.saturated_ticks > 0


def test_malformed_and_out_of_range_commands_are_rejected_and_move_nothing(node):
    op = Operator(node)
    op.acquire()
    rng = np.random.default_rng(0)
    good = encode_command("velocity", "op1", op.lease, 10_000, node.clock(), velocity=(0.1, 0, 0))
    bad = [
        b"",
        good[:20],  # truncated
        good + bytes(5000),  # oversized
        bytes(rng.integers(0, 256, 64, dtype=np.uint8)),
        encode_command("velocity", "op1", op.lease, 2, node.clock(), velocity=(np.nan, 0, 0)),
        encode_command("velocity", "op1", op.lease, 3, node.clock(), velocity=(9.0, 0, 0)),
        encode_command("velocity", "op1", op.lease, 4, node.clock(), velocity=(0.1, 0, 0), expiry_s=-1),
        encode_command("mode", "op1", op.lease, 5, node.clock(), mode="warp"),
        encode_command("action", "op1", op.lease, 6, node.clock(), name="gait", argument="gallop"),
        encode_command("action", "op1", op.lease, 7, node.clock(), name="mu", value=-1.0),
        encode_command("estop", "op1", op.lease, 8, node.clock(), category=7),
    ]
    for data in bad:
        node.submit("velocity" if data is not bad[7] else "mode", data)
    for kind, data in [("mode", bad[7]), ("action", bad[8]), ("action", bad[9]), ("estop", bad[10])]:
        node.submit(kind, data)
    rejected0 = node.gate.rejected
    q0 = plant_of(node).sim.state()[0][0:2].copy()
    run(node, 1.0, op)
    assert node.gate.rejected - rejected0 >= len(bad) + 3
    assert np.linalg.norm(plant_of(node).sim.state()[0][0:2] - q0) < 0.01  # no motion
    assert node.planner.sched.gait.name == "stand" and node.ctrl.mu == pytest.approx(0.6)
    assert np.all(np.isfinite(node.tau)) and node.safety.state == "ok"


def test_a_second_console_without_the_lease_gets_nothing_accepted(node):
    op, other = Operator(node), Operator(node, "intruder")
    op.acquire()
    other.send("lease", op="acquire")  # held by op1: refused (a takeover is explicit)
    node.tick()
    assert node.last_lease_reply[0] is False
    accepted0 = node.gate.accepted
    for _ in range(10):
        other.send("velocity", velocity=(0.1, 0, 0))
        other.send("action", name="mu", value=0.3)
        other.send("mode", mode="teleop")
    run(node, 0.2, op)
    assert node.gate.accepted - accepted0 == 4  # op1's own keepalives (20 Hz for 0.2 s) only
    assert node.mode == "semi" and node.ctrl.mu == pytest.approx(0.6)
    # an explicit takeover is granted and logged; op1's commands stop counting
    other.send("lease", op="takeover")
    node.tick()
    assert node.last_lease_reply[0] and node.gate.holder == "intruder"
    assert node.gate.events[-1].op == "takeover" and node.gate.events[-1].previous == "op1"
    ok, why = node.handle(decode_command("action", op.send("action", name="mu", value=0.3)), node.clock())
    assert not ok and "lease" in why


def test_a_replayed_command_is_rejected(node):
    op = Operator(node)
    op.acquire()
    data = op.send("action", name="mu", value=0.4)
    node.tick()
    assert node.ctrl.mu == pytest.approx(0.4)
    op.send("action", name="mu", value=0.5)
    node.tick()
    node.submit("action", data)  # the captured mu = 0.4 again
    node.tick()
    assert node.ctrl.mu == pytest.approx(0.5)
    assert "replayed" in node.gate.last_reason


def test_stale_commands_are_rejected(node):
    op = Operator(node)
    op.acquire()
    op.seq += 1
    stale = encode_command("action", "op1", op.lease, op.seq, node.clock() - 5.0, name="mu", value=0.3)
    node.submit("action", stale)
    node.tick()
    assert node.ctrl.mu == pytest.approx(0.6) and "old" in node.gate.last_reason


def test_stalls_are_counted_and_repeated_misses_stop_the_robot():
    node = simulated_node(NodeConfig(seed=1, deadline_stop=True))  # as on wall time
    node.faults["stall_s"] = 0.005  # 5 ms: twice the 2.5 ms control period
    run(node, 0.01)  # 4 ticks: counted, no stop yet
    assert node.safety.deadline_misses == 4 and node.safety.state == "ok"
    run(node, 0.02)
    assert node.safety.state == "stopping"
    assert any("deadline" in e.what for e in node.safety.events)


class _RunsOn:
    """The simulated robot seen as hardware: the same io without ``lockstep`` (it runs on)."""

    def __init__(self, io) -> None:
        self._io = io

    def __getattr__(self, name):
        if name == "lockstep":
            raise AttributeError(name)
        return getattr(self._io, name)


def test_on_wall_time_misses_stop_a_robot_that_runs_on_and_are_counted_where_the_plant_waits():
    """RELIABILITY.md: the deadline stop's default. A lockstep plant (the simulation in process,
    as in ``pronghorn robot``) waits for the stalled tick; a robot without ``lockstep`` does not."""
    waits = simulated_node(NodeConfig(seed=1), clock=time.time)
    waits.faults["stall_s"] = 0.005
    run(waits, 0.05)  # 20 misses in a row
    assert waits.safety.deadline_misses == 20 and waits.safety.state == "ok"

    plant = make_plant("flat", NodeConfig().robot, RATE, [], 1)
    runs_on = RobotNode(NodeConfig(seed=1), _RunsOn(plant.io), plant.perception, clock=time.time)
    runs_on.faults["stall_s"] = 0.005
    for _ in range(20):
        runs_on.tick()
    assert any("8 deadline misses in a row" in e.what for e in runs_on.safety.events)
    assert runs_on.safety.state != "ok"


def test_a_fall_is_detected_within_50_ms_and_the_joints_are_only_damped(node):
    run(node, 0.5)
    truth, states, taus = [], [], []
    p = node.safety.params
    for i in range(int(2.5 * RATE)):
        # 300 N for 1 s: the robot slides 0.3 rad and stays up; for 2 s it topples
        plant_of(node).sim.push_base(np.array([0.0, 300.0, 0.0]) if i < int(2.0 * RATE) else np.zeros(3))
        node.tick()
        measured = node.loop.frame.qd_j  # the robot damps the joint velocities it measures
        q = plant_of(node).sim.state()[0]
        truth.append(tilt(node) > p.fall_tilt_rad or q[2] < p.fall_height_m)
        states.append(node.safety.state)
        taus.append(node.tau.copy())
        if states[-1] == "fallen":
            np.testing.assert_allclose(node.tau, -p.damping_nms * measured, atol=1e-9)
    truth, states = np.array(truth), np.array(states)
    assert truth.any(), "the 300 N push did not topple the robot"
    fell = np.flatnonzero(truth)[0]
    detected = np.flatnonzero(states == "fallen")[0]
    assert (detected - fell) / RATE <= 0.05, (detected - fell) / RATE
    # from then on τ = −d q̇ exactly, every tick (checked above): no controller torque spikes
    assert (states[detected:] == "fallen").all()  # latched


def test_an_infeasible_friction_model_is_detected_every_tick_and_the_robot_stays_up(node):
    op = Operator(node)
    op.acquire()
    op.send("action", name="mu", value=0.01)  # the controller believes the floor is ice
    statuses = []
    run(node, 2.0, op, record=lambda n: statuses.append(n.ctrl.status.name))
    assert statuses.count("QP_RELAXED") > 0  # detected and solved relaxed in the same tick
    assert node.safety.state in ("ok", "stopping", "sitting") and tilt(node) < 0.2


def test_a_mode_switch_mid_stride_makes_no_torque_jump_beyond_the_gaits_own(node):
    op = Operator(node)
    op.acquire()
    op.send("action", name="gait", argument="trot")
    steps, last = [], [None]

    def record(n):
        if last[0] is not None:
            steps.append(float(np.abs(n.tau - last[0]).max()))
        last[0] = n.tau.copy()

    run(node, 2.0, op, {"velocity": dict(velocity=(0.3, 0.0, 0.0))}, record=record)
    trotting = max(steps[200:])  # the trot's own largest one-tick change (touchdowns)
    steps.clear()
    op.send("mode", mode="teleop")  # mid-stride: stop, stand, go on three legs, lift the foot
    run(node, 6.0, op, record=record)
    assert node.teleop.mode.state == "manipulate"
    assert max(steps) <= trotting, (max(steps), trotting)


class _FailingQp:
    """The node's controller, reporting a failed QP on the ticks ``failing`` says (the torque is its own)."""

    def __init__(self, ctrl, failing) -> None:
        self._ctrl, self.failing = ctrl, failing

    def compute(self, q, v):
        status = self._ctrl.compute(q, v)
        return _core.Status.QP_FAILED if self.failing() else status

    def __getattr__(self, name):
        return getattr(self._ctrl, name)


def test_a_run_of_failed_qps_is_a_category_1_stop_and_a_shorter_one_is_not(node):
    """RELIABILITY.md: MAX_QP_FAILURES failed QPs in a row stop the robot; fewer are counted only."""
    run(node, 0.5)
    ticks = {"n": 0}

    def failing() -> bool:  # 19 failures, one good tick, then failures until the stop
        ticks["n"] += 1
        return ticks["n"] != MAX_QP_FAILURES

    node.loop.ctrl = _FailingQp(node.loop.ctrl, failing)
    run(node, (MAX_QP_FAILURES - 1) / RATE)
    assert node.qp_failures == MAX_QP_FAILURES - 1 and not node.safety.stopped
    run(node, 1.0 / RATE)  # the good tick ends the run
    run(node, (MAX_QP_FAILURES - 1) / RATE)
    assert not node.safety.stopped
    run(node, 1.0 / RATE)  # the 20th in a row
    assert node.safety.stopped and node.safety.estop == "cat1"
    assert any(f"{MAX_QP_FAILURES} failed QPs in a row" in e.what for e in node.safety.events)
