"""Crash-safe MCAP recording: ``AlwaysValidMcapWriter`` and ``pronghorn.robot.recording.NodeRecorder``.

A file left by a killed writer must open with the seeking ``mcap`` reader (+ ``mcap_ros2``)
and with ``rosbags`` (which needs the footer, summary, chunk indexes and message indexes).
"""

import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import threading
import time
import types
import warnings
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from pronghorn.comm.messages import encode_command, encode_haptic_command
from pronghorn.record import McapRecorder, read_log
from pronghorn.record.mcap_log import AlwaysValidMcapWriter
from pronghorn.robot.recording import NodeRecorder
from tf_tree import assert_links_reach_world

JOINTS = [f"{leg}_{j}" for leg in ("LF", "LH", "RF", "RH") for j in ("HAA", "HFE", "KFE")]
TS = get_typestore(Stores.ROS2_HUMBLE)
T = TS.types


def read_mcap(path):
    """{topic: [(log_time, decoded message)]} through the seeking mcap reader, CRCs checked."""
    out = {}
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None  # a finished, indexed file
        assert reader.get_header().profile == "ros2"
        for ch in summary.channels.values():
            out[ch.topic] = []
        for _, channel, message, msg in reader.iter_decoded_messages():
            out[channel.topic].append((message.log_time, msg))
        counts = {summary.channels[k].topic: n for k, n in summary.statistics.channel_message_counts.items()}
    for topic, msgs in out.items():
        assert counts.get(topic, 0) == len(msgs), topic
    return out


def read_rosbags(path):
    """{topic: (msgtype, msgcount, [(timestamp, deserialized message)])} through rosbags."""
    out = {}
    with AnyReader([Path(path)]) as reader:
        for topic, info in reader.topics.items():
            conns = [c for c in reader.connections if c.topic == topic]
            raw_msgs = reader.messages(connections=conns)
            msgs = [(t, reader.deserialize(raw, c.msgtype)) for c, t, raw in raw_msgs]
            out[topic] = (info.msgtype, info.msgcount, msgs)
    return out


def killed_copy(path, tmp_path, name="killed.mcap"):
    """What ``kill -9`` leaves: the bytes on disk while the writer is still open."""
    copy = tmp_path / name
    shutil.copyfile(path, copy)
    return copy


# ---------------------------------------------------------------- the writer alone


def fake_messages(seconds=4.0, rate=100.0, seed=0):
    """(log_time ns, topic, CDR bytes, joint positions) at ``rate``; status at a tenth of it."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(int(seconds * rate)):
        ns = 5_000_000 + round(k * 1e9 / rate)
        stamp = T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
        pos = rng.standard_normal(12)
        js = T["sensor_msgs/msg/JointState"](
            header=T["std_msgs/msg/Header"](stamp=stamp, frame_id=""),
            name=JOINTS,
            position=pos,
            velocity=rng.standard_normal(12),
            effort=rng.standard_normal(12),
        )
        out.append((ns, "/joint_states", bytes(TS.serialize_cdr(js, "sensor_msgs/msg/JointState")), pos))
        if k % 10 == 0:
            s = T["std_msgs/msg/String"](data=json.dumps({"k": k}))
            out.append((ns, "/status", bytes(TS.serialize_cdr(s, "std_msgs/msg/String")), None))
    return out


def test_always_valid_writer_every_flush(tmp_path):
    path = tmp_path / "live.mcap"
    w = AlwaysValidMcapWriter(path)
    # valid before anything is registered, and with channels but no message yet
    assert read_mcap(killed_copy(path, tmp_path)) == {}
    schema = {
        typ: w.register_schema(typ, "ros2msg", TS.generate_msgdef(typ, ros_version=2)[0].encode())
        for typ in ("sensor_msgs/msg/JointState", "std_msgs/msg/String")
    }
    ch = {
        "/joint_states": w.register_channel("/joint_states", "cdr", schema["sensor_msgs/msg/JointState"]),
        "/status": w.register_channel("/status", "cdr", schema["std_msgs/msg/String"]),
    }
    w.add_metadata("test", {"a": "1"})
    w.flush()
    copy = killed_copy(path, tmp_path)
    assert read_mcap(copy) == {"/joint_states": [], "/status": []}
    assert {k: v[1] for k, v in read_rosbags(copy).items()} == {"/joint_states": 0, "/status": 0}

    msgs = fake_messages()
    flushed = 0  # messages in the file after the last flush
    checks = 0
    next_flush = msgs[0][0] + 10**9
    for i, (ns, topic, data, _) in enumerate(msgs):
        if ns >= next_flush:  # flush every second of log time, then "kill" a bit later
            w.flush()
            flushed, next_flush = i, next_flush + 10**9
        w.add_message(ch[topic], log_time=ns, data=data, publish_time=ns)
        if flushed == i - 5:  # 5 messages added since the flush: lost by a kill now
            copy = killed_copy(path, tmp_path)
            got = read_mcap(copy)
            want = {t: [m for m in msgs[:flushed] if m[1] == t] for t in ch}
            for topic in ch:
                assert [t for t, _ in got[topic]] == [m[0] for m in want[topic]]
            np.testing.assert_array_equal(
                [m.position for _, m in got["/joint_states"]], [m[3] for m in want["/joint_states"]]
            )
            bag = read_rosbags(copy)
            assert bag["/joint_states"][0] == "sensor_msgs/msg/JointState"
            for topic in ch:
                assert bag[topic][1] == len(want[topic])  # msgcount from the summary
                assert [t for t, _ in bag[topic][2]] == [m[0] for m in want[topic]]
            assert [json.loads(m.data)["k"] for _, m in bag["/status"][2]] == [
                json.loads(TS.deserialize_cdr(m[2], "std_msgs/msg/String").data)["k"] for m in want["/status"]
            ]
            with open(copy, "rb") as f:  # metadata survives too
                assert [m.name for m in make_reader(f).iter_metadata()] == ["test"]
            checks += 1
    assert checks == 4  # before the first timed flush (no message yet), and after each of 3

    w.finish()
    w.finish()  # idempotent
    with pytest.raises(ValueError, match="closed"):
        w.add_message(ch["/status"], log_time=0, data=b"", publish_time=0)
    got, bag = read_mcap(path), read_rosbags(path)
    for topic in ch:
        n = sum(m[1] == topic for m in msgs)
        assert len(got[topic]) == n and bag[topic][1] == n == len(bag[topic][2])
    assert w.flush_count == 3 + 3  # construction, channels, 3 timed flushes, finish


def test_writer_rejects_unknown_ids(tmp_path):
    with AlwaysValidMcapWriter(tmp_path / "x.mcap", compression="") as w:
        with pytest.raises(ValueError, match="schema"):
            w.register_channel("/a", "cdr", 7)
        with pytest.raises(ValueError, match="channel"):
            w.add_message(3, log_time=0, data=b"", publish_time=0)
    with pytest.raises(ValueError, match="compression"):
        AlwaysValidMcapWriter(tmp_path / "y.mcap", compression="gzip")


# ---------------------------------------------------------------- McapRecorder(always_valid=True)


def recorder_ticks(n=150, seed=1):
    rng = np.random.default_rng(seed)
    ticks = []
    for k in range(n):
        q = rng.standard_normal(19)
        q[3:7] /= np.linalg.norm(q[3:7])
        ticks.append(
            dict(
                t=k * 0.0025,
                q=q,
                v=rng.standard_normal(18),
                tau=rng.standard_normal(12),
                contact_cmd={"LF_FOOT": rng.standard_normal(3)},
                contact_sim={},
                task_error={},
            )
        )
    return ticks


def test_mcap_recorder_always_valid(tmp_path):
    ticks = recorder_ticks()
    path = tmp_path / "run.mcap"
    rec = McapRecorder(path, JOINTS, ["LF_FOOT"], [], flush_every_s=0.1, always_valid=True)
    for tk in ticks:
        rec.write(**tk)
    copy = killed_copy(path, tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a finished file: no "no footer" warning
        log = read_log(copy)
    n = len(log["t"])
    t_last, last_flushed = ticks[0]["t"], -1  # flushed after each tick with t - t_last >= 0.1 s
    for k, tk in enumerate(ticks):
        if tk["t"] - t_last >= 0.1:
            t_last, last_flushed = tk["t"], k
    assert last_flushed > 100 and n == last_flushed + 1
    np.testing.assert_array_equal(log["q"], [tk["q"] for tk in ticks[:n]])
    assert len(read_mcap(copy)["/joint_states"]) == n
    bag = read_rosbags(copy)
    assert bag["/joint_states"][1] == bag["/odom"][1] == bag["/contacts/LF_FOOT/commanded"][1] == n
    rec.close()
    assert len(read_log(path)["t"]) == len(ticks)
    assert len(read_rosbags(path)["/odom"][2]) == len(ticks)


def test_kill_during_flush_write_keeps_previous_flush(tmp_path):
    """A kill inside a flush's pwrite leaves new bytes up to some offset and the old ones after.

    Such a file may have no valid footer, but ``read_log`` still gets every tick up to the
    previous flush.
    """
    ticks = recorder_ticks(n=200, seed=2)
    path = tmp_path / "run.mcap"
    rec = McapRecorder(path, JOINTS, ["LF_FOOT"], [], flush_every_s=0.1, always_valid=True)
    states = []  # (file bytes, ticks written) after each flush
    for k, tk in enumerate(ticks):
        before = rec._writer.flush_count
        rec.write(**tk)
        if rec._writer.flush_count != before:
            states.append((path.read_bytes(), k + 1))
    rec.close()
    assert len(states) >= 3
    torn = tmp_path / "torn.mcap"
    for (old, n_old), (new, _) in zip(states[-3:], states[-2:], strict=False):
        start = next(i for i, (a, b) in enumerate(zip(old, new, strict=False)) if a != b)
        for cut in np.linspace(start, len(new) - 1, 12).astype(int):
            torn.write_bytes(new[:cut] + old[cut:])
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)  # "no footer", when it has none
                log = read_log(torn)
            assert len(log["t"]) >= n_old
            np.testing.assert_array_equal(log["q"], [tk["q"] for tk in ticks[: len(log["t"])]])


# ---------------------------------------------------------------- NodeRecorder


class FakeNode:
    """What NodeRecorder reads of a RobotNode: clock, estimated_state(), tau, status(), joint names."""

    def __init__(self):
        self.t = 0.0
        self.cfg = types.SimpleNamespace(robot="fake", control_rate=400.0)
        self.robot = types.SimpleNamespace(joint_names=tuple(JOINTS))
        self.tau = np.zeros(12)

    def clock(self):
        return self.t

    def estimated_state(self):
        t = self.t
        q = np.concatenate([[t, 0.1, 0.5], [0.1, 0.2, 0.3, np.sqrt(1 - 0.14)], t + np.arange(12)])
        v = np.concatenate([[1.0, 2.0, 3.0, 4.0, 5.0, 6.0], -t - np.arange(12)])
        return q, v

    def status(self):
        return dict(mode="semi", base_position=np.array([self.t, 0.0, 0.5]), accepted=np.int64(3), mu=0.6)


# the channels a NodeRecorder file has from the start (camera channels come with the first frame)
RECEIVED_TOPICS = [
    "/cmd/velocity",
    "/cmd/mode",
    "/cmd/action",
    "/cmd/estop",
    "/lease",
    "/cmd/haptic_pose",
    "/cmd_vel",
]
STATE_TOPICS = ["/joint_states", "/odom", "/status", "/diagnostics"]
EMPTY = {t: [] for t in [*STATE_TOPICS, *RECEIVED_TOPICS, "/cmd/undecoded"]}


def test_node_recorder(tmp_path):
    path = tmp_path / "robot.mcap"
    node = FakeNode()
    rec = NodeRecorder(path, node, rate_hz=100.0)
    assert read_mcap(killed_copy(path, tmp_path)) == EMPTY
    for k in range(1, 1201):  # 3 s of 400 Hz ticks
        node.t = k / 400
        node.tau = np.full(12, float(k))
        rec.write_node(node)
        if k == 1000:  # 2.5 s: flushed at 1.0025 s and 2.0025 s
            killed = killed_copy(path, tmp_path)
    rec.close()
    rec.close()
    rec.write_node(node)  # a no-op once closed
    assert rec.error is None

    got = read_mcap(path)
    js, odom, status = got["/joint_states"], got["/odom"], got["/status"]
    # sampled on the grid of the first tick (2.5 ms), every 10 ms / 100 ms
    want_ns = [2_500_000 + 10_000_000 * i for i in range(300)]
    assert [t for t, _ in js] == want_ns == [t for t, _ in odom]
    assert [t for t, _ in status] == want_ns[::10]
    t, m = js[7]
    assert m.header.stamp.sec * 10**9 + m.header.stamp.nanosec == t
    assert list(m.name) == JOINTS
    np.testing.assert_allclose(m.position, t * 1e-9 + np.arange(12))
    np.testing.assert_allclose(m.velocity, -t * 1e-9 - np.arange(12))
    np.testing.assert_array_equal(m.effort, np.full(12, 29.0))  # tick 29 = 72.5 ms
    _, o = odom[7]
    assert o.header.frame_id == "world" and o.child_frame_id == "base"
    p, q = o.pose.pose.position, o.pose.pose.orientation
    want_pose = [0.0725, 0.1, 0.5, 0.1, 0.2, 0.3, np.sqrt(0.86)]  # q[3:7] is x y z w
    np.testing.assert_allclose([p.x, p.y, p.z, q.x, q.y, q.z, q.w], want_pose)
    lin, ang = o.twist.twist.linear, o.twist.twist.angular
    assert [lin.x, lin.y, lin.z, ang.x, ang.y, ang.z] == [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    s = status[1][1]  # a typed pronghorn_msgs/Status (its definition is in the file's schema)
    assert (s.mode, list(s.base_position), s.accepted, s.mu) == ("semi", [0.1025, 0.0, 0.5], 3, 0.6)
    assert [t for t, _ in got["/diagnostics"]] == want_ns[::10]

    bag = read_rosbags(path)
    assert bag["/odom"][0] == "nav_msgs/msg/Odometry" and bag["/status"][0] == "pronghorn_msgs/msg/Status"
    assert [bag[k][1] for k in ("/joint_states", "/odom", "/status")] == [300, 300, 30]
    positions = [m.position for _, m in js]
    np.testing.assert_array_equal([m.position for _, m in bag["/joint_states"][2]], positions)

    # the copy taken at 2.5 s without closing: everything up to the flush at 2.0025 s
    got = read_mcap(killed)
    assert [t for t, _ in got["/joint_states"]] == want_ns[:201]
    assert read_rosbags(killed)["/status"][1] == 21

    with pytest.raises(ValueError):
        NodeRecorder(tmp_path / "x.mcap", node, rate_hz=0.0)
    with pytest.raises(ValueError):
        NodeRecorder(tmp_path / "x.mcap", node, flush_every_s=float("inf"))


def test_node_recorder_write_error_stops_recording(tmp_path, monkeypatch):
    node = FakeNode()
    rec = NodeRecorder(tmp_path / "robot.mcap", node, flush_every_s=0.1)

    def full_disk(*args):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "pwrite", full_disk)
    with pytest.warns(RuntimeWarning, match="recording stopped"):
        for k in range(1, 100):
            node.t = k / 400
            rec.write_node(node)
    assert rec.closed and rec.error is not None and rec.error.errno == 28
    monkeypatch.undo()
    rec.close()
    assert read_mcap(tmp_path / "robot.mcap") == EMPTY


# ---------------------------------------------------------------- NodeRecorder: what the robot receives


def topic_types(path):
    """{topic: schema name} from the file's summary."""
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    return {ch.topic: summary.schemas[ch.schema_id].name for ch in summary.channels.values()}


def raw_messages(path):
    """{topic: [(log_time, sequence, bytes as stored)]}."""
    out = {}
    with open(path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages():
            out.setdefault(channel.topic, []).append((message.log_time, message.sequence, message.data))
    return out


def sent_commands(t, seq=1):
    """(kind, CDR bytes) of a valid message of every kind a robot receives, stamped ``t``."""
    return [
        ("velocity", encode_command("velocity", "op", "L1", seq, t, velocity=(0.2, 0.0, 0.1), expiry_s=0.4)),
        ("mode", encode_command("mode", "op", "L1", seq, t, mode="teleop")),
        ("action", encode_command("action", "op", "L1", seq, t, name="mu", value=0.7)),
        ("estop", encode_command("estop", "op", "L1", seq, t, category=0)),
        ("lease", encode_command("lease", "op", "", seq, t, op="acquire")),
        ("haptic", encode_haptic_command(seq, t, [0.1, 0.2, 0.3], [0.0, 0.0, 0.0, 1.0], [True, False])),
    ]


def topic_of(kind):
    return {"lease": "/lease", "haptic": "/cmd/haptic_pose"}.get(kind, f"/cmd/{kind}")


TYPES = {
    "/cmd/velocity": "pronghorn_msgs/msg/VelocityCommand",
    "/cmd/mode": "pronghorn_msgs/msg/ModeCommand",
    "/cmd/action": "pronghorn_msgs/msg/ActionCommand",
    "/cmd/estop": "pronghorn_msgs/msg/EStop",
    "/lease": "pronghorn_msgs/msg/LeaseRequest",
    "/cmd/haptic_pose": "pronghorn_msgs/msg/HapticCommand",
}


def check_decoded(msgs):
    """The messages of ``sent_commands(t, seq=1)``, decoded, in its order."""
    vel, mode, action, estop, lease, haptic = msgs
    assert (vel.client, vel.lease, vel.seq, vel.expiry_s) == ("op", "L1", 1, 0.4)
    assert (vel.twist.linear.x, vel.twist.angular.z) == (0.2, 0.1)
    assert mode.mode == "teleop" and (action.name, action.value) == ("mu", 0.7)
    assert (estop.category, estop.reset) == (0, False) and lease.op == "acquire"
    assert haptic.seq == 1 and list(haptic.buttons) == [True, False] and haptic.pose.orientation.w == 1.0


def test_cmd_vel_twists_are_recorded_as_they_arrived(tmp_path):
    """A CDR Twist on ``/cmd_vel`` (typed ``geometry_msgs/msg/Twist``); a JSON one from Foxglove
    (kind ``cmd_vel_json``) and a truncated one on ``/cmd/undecoded`` with their bytes."""
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    V3 = ts.types["geometry_msgs/msg/Vector3"]
    twist = ts.types["geometry_msgs/msg/Twist"](
        linear=V3(x=0.3, y=0.0, z=0.0), angular=V3(x=0.0, y=0.0, z=0.2)
    )
    cdr = bytes(ts.serialize_cdr(twist, "geometry_msgs/msg/Twist"))
    path = tmp_path / "robot.mcap"
    node = FakeNode()
    rec = NodeRecorder(path, node)
    arrivals = [
        ("cmd_vel", cdr),
        ("cmd_vel_json", b'{"linear": {"x": 0.3}, "angular": {}}'),
        ("cmd_vel", cdr[:9]),
    ]
    for k, (kind, data) in enumerate(arrivals, start=1):
        node.t = k / 400
        node.on_received(kind, data)
        rec.write_node(node)
    rec.close()
    assert topic_types(path)["/cmd_vel"] == "geometry_msgs/msg/Twist"
    got = read_mcap(path)
    ((_, m),) = got["/cmd_vel"]
    assert (m.linear.x, m.angular.z) == (0.3, 0.2)
    und = [u for _, u in got["/cmd/undecoded"]]
    assert [(u.kind, bytes(u.data)) for u in und] == arrivals[1:]
    assert "unknown kind" in und[0].error and und[1].expected_type == "geometry_msgs/msg/Twist"


def test_node_recorder_received_messages(tmp_path):
    path = tmp_path / "robot.mcap"
    node = FakeNode()
    earlier = []
    node.on_received = lambda kind, payload: earlier.append(kind)  # a hook set before the recorder
    prev_hook = node.on_received
    rec = NodeRecorder(path, node, max_payload_bytes=1000)
    good = sent_commands(0.0)
    velocity = good[0][1]
    bad = [  # (kind, payload, what the error says)
        ("mode", velocity, "SerdeError"),  # a valid message of another type
        ("velocity", velocity[:-5], "SerdeError"),  # truncated
        ("estop", b"", "SerdeError"),
        ("action", bytes(range(256)) * 2, "SerdeError"),
        ("haptic", b"\xff" * 2000, "over max_payload_bytes"),  # oversized: cut to 1000 bytes
        ("bogus", velocity, "unknown kind"),
    ]
    arrivals = good + [(k, d) for k, d, _ in bad]
    for k in range(1, 601):  # 1.5 s at 400 Hz; a message arrives every 50 ticks, between ticks
        node.t = k / 400
        if k % 50 == 0 and k // 50 <= len(arrivals):
            node.on_received(*arrivals[k // 50 - 1])
        rec.write_node(node)
    rec.offer_received("mode", good[1][1], stamp=1.6)  # an explicit arrival time
    rec.close()
    assert node.on_received is prev_hook  # given back
    assert earlier == [k for k, _ in arrivals]  # the earlier hook is still called
    arrived_ns = [round(i * 0.125 * 1e9) for i in range(1, len(arrivals) + 1)]

    types_ = topic_types(path)
    assert {t: types_[t] for t in TYPES} == TYPES
    assert types_["/cmd/undecoded"] == "pronghorn_msgs/msg/UndecodedMessage"
    with open(path, "rb") as f:  # schema text: the type's definition, then each nested type's once
        schemas = {s.name: s.data.decode() for s in make_reader(f).get_summary().schemas.values()}
    text = schemas["pronghorn_msgs/msg/HapticCommand"]
    assert text.startswith("uint32 schema_version\nuint32 seq\nstd_msgs/Header header\n")
    sections = [part.split("\n", 1)[0] for part in text.split("=" * 80 + "\n")[1:]]
    assert sections == [
        "MSG: std_msgs/Header",
        "MSG: builtin_interfaces/Time",
        "MSG: geometry_msgs/Pose",
        "MSG: geometry_msgs/Point",
        "MSG: geometry_msgs/Quaternion",
    ]

    # the bytes as they arrived, logged at their arrival time (node.clock() when the hook ran)
    raw = raw_messages(path)
    for (kind, data), ns in zip(good, arrived_ns, strict=False):
        want = [(ns, 0, data)] + ([(1_600_000_000, 1, data)] if kind == "mode" else [])
        assert raw[topic_of(kind)] == want, kind

    got = read_mcap(path)  # mcap + mcap_ros2 from the file's schemas
    bag = read_rosbags(path)  # AnyReader builds its type store from the file's schemas
    check_decoded([got[t][0][1] for t in TYPES])
    check_decoded([bag[t][2][0][1] for t in TYPES])
    assert {t: bag[t][0] for t in TYPES} == TYPES and bag["/cmd/mode"][1] == 2

    und, bag_und = got["/cmd/undecoded"], bag["/cmd/undecoded"][2]
    assert [t for t, _ in und] == arrived_ns[len(good) :] == [t for t, _ in bag_und]
    for (t, m), (_, bm), (kind, data, error) in zip(und, bag_und, bad, strict=True):
        assert m.kind == kind and error in m.error and m.size == len(data)
        assert bytes(m.data) == data[:1000] == bytes(bm.data)
        assert m.expected_type == TYPES.get(topic_of(kind), "")
        assert m.header.stamp.sec * 10**9 + m.header.stamp.nanosec == t
    assert rec.dropped == 0


def test_node_recorder_received_from_threads(tmp_path):
    """Zenoh threads call the hook while the control thread writes: nothing lost, in order."""
    path = tmp_path / "robot.mcap"
    node = FakeNode()
    rec = NodeRecorder(path, node)
    n_threads, n_each = 4, 300
    stop = threading.Event()

    def sender(i):
        for k in range(n_each):
            node.on_received("velocity", encode_command("velocity", f"op{i}", "L", k, 0.0))
            if k % 10 == 0:
                node.on_received("estop", b"junk")
                time.sleep(0.0005)

    def control():
        k = 0
        while not stop.is_set():
            k += 1
            node.t = k / 400
            rec.write_node(node)

    loop = threading.Thread(target=control)
    loop.start()
    senders = [threading.Thread(target=sender, args=(i,)) for i in range(n_threads)]
    for s in senders:
        s.start()
    for s in senders:
        s.join()
    stop.set()
    loop.join()
    rec.close()
    got = read_mcap(path)
    seqs = {}
    for _, m in got["/cmd/velocity"]:
        seqs.setdefault(m.client, []).append(m.seq)
    assert seqs == {f"op{i}": list(range(n_each)) for i in range(n_threads)}  # each sender's order kept
    assert len(got["/cmd/undecoded"]) == n_threads * n_each // 10
    assert [s for _, s, _ in raw_messages(path)["/cmd/velocity"]] == list(range(n_threads * n_each))
    assert rec.dropped == 0


def test_node_recorder_queue_bound(tmp_path):
    node = FakeNode()
    rec = NodeRecorder(tmp_path / "robot.mcap", node, max_queued_bytes=1000)
    data = encode_command("mode", "op", "L", 1, 0.0, mode="semi")  # ~60 bytes
    for _ in range(100):  # the control loop stalls: no write_node
        node.on_received("mode", data)
    assert rec.dropped == 100 - 1000 // len(data)
    node.t = 0.1
    rec.write_node(node)
    for _ in range(5):
        node.on_received("mode", data)
    rec.close()
    assert len(read_mcap(tmp_path / "robot.mcap")["/cmd/mode"]) == 1000 // len(data) + 5  # the last at close
    node.on_received = None
    rec.offer_received("mode", data)  # a no-op once closed
    rec.offer_frame("rgb", b"png")


def test_robot_node_hook(tmp_path):
    """A real RobotNode: every received message is recorded, and handled as before."""
    from pronghorn.scenarios.worlds import simulated_node

    node = simulated_node()
    path = tmp_path / "robot.mcap"
    rec = NodeRecorder(path, node)
    now = node.clock()
    ok, lease = node.lease(encode_command("lease", "op", "", 1, now, op="acquire"))
    assert ok
    node.submit("mode", encode_command("mode", "op", lease, 2, now, mode="teleop"))
    node.submit("velocity", b"\x00\x01\x00\x00garbage")
    node.submit_haptic(encode_haptic_command(1, now, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0], [False]))
    refused, why = node.lease(b"not a lease")
    node.tick()
    rec.write_node(node)
    assert node.mode == "teleop" and node.gate.rejected == 2 and not refused and "malformed" in why
    rec.close()
    assert node.on_received is None and node.hook_errors == 0
    got = read_mcap(path)
    assert [m.op for _, m in got["/lease"]] == ["acquire"]
    assert [(m.mode, m.lease) for _, m in got["/cmd/mode"]] == [("teleop", lease)]
    assert len(got["/cmd/haptic_pose"]) == 1
    assert [(m.kind, bytes(m.data)) for _, m in got["/cmd/undecoded"]] == [
        ("velocity", b"\x00\x01\x00\x00garbage"),
        ("lease", b"not a lease"),
    ]

    def broken(kind, payload):
        raise RuntimeError("observer bug")

    node.on_received = broken  # an observer's failure never costs a command
    node.submit("estop", encode_command("estop", "op", lease, 3, node.clock(), category=0))
    node.tick()
    assert node.hook_errors == 1 and node.safety.estop == "cat0"


def test_node_recorder_camera_frames(tmp_path):
    from pronghorn.robot.server import RobotServer
    from pronghorn.sim.cameras import _png

    path = tmp_path / "robot.mcap"
    node = FakeNode()
    rec = NodeRecorder(path, node)
    rgb = _png(np.full((24, 32, 3), 200, dtype=np.uint8))
    thermal = _png(np.random.default_rng(0).integers(0, 255, (24, 32, 3), dtype=np.uint8))
    assert rgb.startswith(b"\x89PNG") and thermal.startswith(b"\x89PNG")
    # RobotServer._publish_frame (the camera thread) publishes each frame and offers it to the recorder
    sent = []
    server = types.SimpleNamespace(
        node=types.SimpleNamespace(clock=lambda: 0.25, thermal_max_c=float("nan")),
        recorder=rec,
        foxglove=None,
        _cam_pub={n: types.SimpleNamespace(put=sent.append) for n in ("rgb", "thermal")},
    )
    node.t = 0.1
    rec.write_node(node)
    assert "/camera/rgb" not in read_mcap(killed_copy(path, tmp_path))  # registered with the first frame
    RobotServer._publish_frame(server, rgb, thermal, 42.0)
    assert len(sent) == 2 and server.node.thermal_max_c == 42.0
    rec.offer_frame("rgb", rgb, stamp=0.5)
    with pytest.raises(ValueError):
        rec.offer_frame("../rgb", rgb)
    for k in range(1, 5):
        node.t = 0.1 + k / 400
        rec.write_node(node)
    rec.close()

    assert topic_types(path)["/camera/thermal"] == "sensor_msgs/msg/CompressedImage"
    got, bag = read_mcap(path), read_rosbags(path)
    assert [t for t, _ in got["/camera/rgb"]] == [250_000_000, 500_000_000]
    assert bag["/camera/rgb"][0] == bag["/camera/thermal"][0] == "sensor_msgs/msg/CompressedImage"
    for name, png in (("rgb", rgb), ("thermal", thermal)):
        topic = f"/camera/{name}"
        for (t, m), (bt, bm) in zip(got[topic], bag[topic][2], strict=True):
            assert t == bt and m.format == bm.format == "png" and m.header.frame_id == f"camera_{name}"
            assert bytes(m.data) == bytes(bm.data) == png
            assert m.header.stamp.sec * 10**9 + m.header.stamp.nanosec == t
    assert sent[0] == raw_messages(path)["/camera/rgb"][0][2]  # as published, byte for byte


# ---------------------------------------------------------------- kill -9 of a real RobotNode

CHILD = textwrap.dedent(
    """
    import sys
    from pronghorn.comm.messages import encode_command
    from pronghorn.scenarios.worlds import simulated_node
    from pronghorn.robot.recording import NodeRecorder

    node = simulated_node()
    rec = NodeRecorder(sys.argv[1], node, rate_hz=100.0)
    # printed at 0.25 s + k * 0.5 s, away from the flushes (every 1 s after the first tick),
    # so that the kill does not land inside a flush's write (that case: the test above)
    next_print, seq = 0.25, 0
    while True:
        node.tick()
        rec.write_node(node)
        if node.clock() >= next_print - 1e-9:
            seq += 1  # a command received with each print (refused: no lease), recorded all the same
            node.submit("velocity", encode_command("velocity", "op", "", seq, node.clock()))
            print(f"{node.clock():.4f}", flush=True)
            next_print += 0.5
    """
)


def test_kill9_robot_node(tmp_path):
    path = tmp_path / "robot.mcap"
    proc = subprocess.Popen(
        [sys.executable, "-c", CHILD, str(path)],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    watchdog = threading.Timer(60.0, proc.kill)  # a hung child: readline() sees EOF
    watchdog.start()
    t0 = time.monotonic()
    last = None
    try:
        for line in proc.stdout:
            last = float(line)
            if last >= 3.0:
                os.kill(proc.pid, signal.SIGKILL)
                break
    finally:
        watchdog.cancel()
        proc.kill()
        proc.wait(timeout=10)
        proc.stdout.close()
    assert last is not None and last >= 3.0, "the child did not reach 3 s of sim time"
    assert proc.returncode == -signal.SIGKILL
    elapsed = time.monotonic() - t0

    got = read_mcap(path)
    js = got["/joint_states"]
    times = np.array([t for t, _ in js]) * 1e-9
    assert times[0] < 0.01
    assert times[-1] - times[0] >= last - 1.5, (times[-1], last)
    assert np.all(np.diff(times) > 0.0099) and np.all(np.diff(times) < 0.0101)  # 100 Hz
    for _, m in js:
        assert len(m.name) == 12 and len(m.position) == len(m.velocity) == len(m.effort) == 12
        assert np.all(np.isfinite(m.position))
    odom = got["/odom"]
    assert len(odom) == len(js)
    # the tf tree: every URDF link reaches the world at every recorded tick (/tf_static once)
    import xml.etree.ElementTree as ET

    [(_, urdf)], [(_, static)] = got["/robot_description"], got["/tf_static"]
    links = {e.get("name") for e in ET.fromstring(urdf.data).iter("link")}
    tf = got["/tf"]
    assert [t for t, _ in tf] == [t for t, _ in js]
    for _, m in tf:
        assert_links_reach_world(links, static, m.transforms)
    z = np.array([m.pose.pose.position.z for _, m in odom])
    assert np.all((z > 0.3) & (z < 0.7))  # standing
    status = [m for _, m in got["/status"]]
    assert abs(len(status) - len(js) / 10) <= 1 and status[-1].safety == "ok"

    cmds = got["/cmd/velocity"]  # every command that arrived before the last flush
    assert len(cmds) >= 4 and [m.seq for _, m in cmds] == list(range(1, len(cmds) + 1))
    arrived = np.array([t for t, _ in cmds]) * 1e-9
    np.testing.assert_allclose(arrived, 0.25 + 0.5 * np.arange(len(cmds)), atol=0.003)
    assert arrived[-1] <= times[-1] + 0.01

    bag = read_rosbags(path)
    assert bag["/joint_states"][1] == len(js) == len(bag["/joint_states"][2])
    assert bag["/cmd/velocity"][0] == "pronghorn_msgs/msg/VelocityCommand" and bag["/cmd/velocity"][1] == len(
        cmds
    )
    assert bag["/odom"][1] == len(odom) and bag["/status"][1] == len(status)
    print(f"kill -9 at sim {last:.2f} s after {elapsed:.1f} s: {times[-1]:.2f} s of joint states kept")
