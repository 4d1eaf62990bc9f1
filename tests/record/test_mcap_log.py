import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest
from mcap.exceptions import EndOfFile
from mcap.reader import NonSeekingReader, make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader

from pronghorn.record import McapRecorder, read_log
from tf_tree import assert_links_reach_world

JOINTS = [f"{leg}_{j}" for leg in ("LF", "RF", "LH", "RH") for j in ("HAA", "HFE", "KFE")]
CONTACTS = ["LF_FOOT", "RF_FOOT", "LH_FOOT", "RH_FOOT"]
TASKS = ["base", "arm/ee"]
DT = 0.0025


def synthetic(n=200, seed=0):
    """Ticks of random data; contact i is missing on some ticks, a task on others."""
    rng = np.random.default_rng(seed)
    ticks = []
    for k in range(n):
        q = np.concatenate([rng.standard_normal(3), rng.standard_normal(4), rng.standard_normal(12)])
        q[3:7] /= np.linalg.norm(q[3:7])
        cmd = {c: rng.standard_normal(3) * 100 for i, c in enumerate(CONTACTS) if (k + i) % 5 != 0}
        sim = {c: rng.standard_normal(3) * 100 for i, c in enumerate(CONTACTS) if (k + 2 * i) % 7 != 0}
        err = {"base": rng.standard_normal(6)}
        if k % 3:
            err["arm/ee"] = rng.standard_normal(6)
        ticks.append(
            dict(
                t=k * DT,
                q=q,
                v=rng.standard_normal(18),
                tau=rng.standard_normal(12),
                contact_cmd=cmd,
                contact_sim=sim,
                task_error=err,
            )
        )
    return ticks


def expected(ticks, key, name, width):
    return np.array([tk[key][name] if name in tk[key] else np.full(width, np.nan) for tk in ticks])


def check_equal(log, ticks):
    n = len(ticks)
    assert log["joint_names"] == JOINTS
    np.testing.assert_allclose(log["t"], [tk["t"] for tk in ticks], rtol=0, atol=1e-12)
    for key, width in (("q", 19), ("v", 18), ("tau", 12)):
        assert log[key].shape == (n, width)
        np.testing.assert_array_equal(log[key], [tk[key] for tk in ticks])
    for key, names, width in (
        ("contact_cmd", CONTACTS, 3),
        ("contact_sim", CONTACTS, 3),
        ("task_error", TASKS, 6),
    ):
        assert list(log[key]) == names
        for name in names:
            assert log[key][name].shape == (n, width)
            # equal_nan: NaN exactly where the name was missing from the mapping
            np.testing.assert_array_equal(log[key][name], expected(ticks, key, name, width))


@pytest.fixture(scope="module")
def ticks():
    return synthetic()


@pytest.fixture(scope="module")
def recording(tmp_path_factory, ticks):
    path = tmp_path_factory.mktemp("mcap") / "run.mcap"
    with McapRecorder(path, JOINTS, CONTACTS, TASKS) as rec:
        for tk in ticks:
            rec.write(**tk)
    return path


def test_round_trip(recording, ticks):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a finished file reads without the truncation warning
        log = read_log(recording)
    check_equal(log, ticks)
    assert np.isnan(log["contact_cmd"]["LF_FOOT"][0]).all()  # (k + 0) % 5 == 0 at k = 0
    assert not np.isnan(log["contact_cmd"]["RF_FOOT"][0]).any()


def test_decode_with_mcap_ros2(recording, ticks):
    with open(recording, "rb") as f:
        reader = make_reader(f, validate_crcs=True, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        msgs = list(reader.iter_decoded_messages(topics=["/joint_states"]))
        assert len(msgs) == len(ticks)
        schema, channel, message, js = msgs[10]
        assert schema.encoding == "ros2msg" and schema.name == "sensor_msgs/msg/JointState"
        assert channel.message_encoding == "cdr"
        assert list(js.name) == JOINTS
        np.testing.assert_array_equal(js.position, ticks[10]["q"][7:])
        np.testing.assert_array_equal(js.effort, ticks[10]["tau"])
        assert message.log_time == round(ticks[10]["t"] * 1e9)
        assert js.header.stamp.sec * 10**9 + js.header.stamp.nanosec == message.log_time

        f.seek(0)
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        (*_, odom), *_ = reader.iter_decoded_messages(topics=["/odom"])
        assert odom.header.frame_id == "world" and odom.child_frame_id == "base"
        o, lin = odom.pose.pose.orientation, odom.twist.twist.linear
        np.testing.assert_array_equal([o.x, o.y, o.z, o.w], ticks[0]["q"][3:7])
        np.testing.assert_array_equal([lin.x, lin.y, lin.z], ticks[0]["v"][0:3])


def test_decode_with_rosbags(recording, ticks):
    # rosbags 0.11.9 reads a bare .mcap file (no rosbag2 directory / metadata.yaml needed),
    # but only a finished one: it needs the footer and summary.
    with AnyReader([Path(recording)]) as reader:
        topics = reader.topics
        assert topics["/joint_states"].msgtype == "sensor_msgs/msg/JointState"
        assert topics["/joint_states"].msgcount == len(ticks)
        assert topics["/contacts/LF_FOOT/commanded"].msgtype == "geometry_msgs/msg/WrenchStamped"
        conns = [c for c in reader.connections if c.topic == "/contacts/RF_FOOT/actual"]
        forces = []
        for conn, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            assert msg.header.frame_id == "world"
            forces.append([msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z])
    want = [tk["contact_sim"]["RF_FOOT"] for tk in ticks if "RF_FOOT" in tk["contact_sim"]]
    np.testing.assert_array_equal(forces, want)


def test_crash_safety(tmp_path, ticks):
    path, copy = tmp_path / "live.mcap", tmp_path / "killed.mcap"
    flush_every_s = 0.1
    rec = McapRecorder(path, JOINTS, CONTACTS, TASKS, flush_every_s=flush_every_s)
    for tk in ticks[:150]:
        rec.write(**tk)
    # The flush clock starts at the first tick; the file is flushed after each tick with
    # t - t_last_flush >= flush_every_s. The last such tick is the last one on disk for sure.
    t_last, last_flushed_tick = ticks[0]["t"], -1
    for k, tk in enumerate(ticks[:150]):
        if tk["t"] - t_last >= flush_every_s:
            t_last, last_flushed_tick = tk["t"], k
    assert last_flushed_tick > 0
    # kill -9: copy the bytes on disk while the writer is still open, never calling close()
    shutil.copyfile(path, copy)
    assert copy.stat().st_size > 0

    with pytest.warns(RuntimeWarning, match="no footer"):
        log = read_log(copy)
    n = len(log["t"])
    assert last_flushed_tick + 1 <= n <= 150
    check_equal(log, ticks[:n])

    # An independent reader decodes the unfinished file too, read sequentially: the stock
    # seeking make_reader(f).iter_messages() looks for the footer first and fails on it.
    with open(copy, "rb") as f:
        reader = NonSeekingReader(f, validate_crcs=True, decoder_factories=[DecoderFactory()])
        positions = []
        with pytest.raises(EndOfFile):
            for _, _, _, js in reader.iter_decoded_messages(topics=["/joint_states"], log_time_order=False):
                positions.append(js.position)
    np.testing.assert_array_equal(positions, log["q"][:, 7:])

    rec.close()
    rec.close()  # idempotent
    check_equal(read_log(path), ticks[:150])


def test_bad_input(tmp_path, ticks):
    good = ticks[0]
    with McapRecorder(tmp_path / "bad.mcap", JOINTS, CONTACTS, TASKS) as rec:
        bad_args = [
            dict(q=good["q"][:18]),
            dict(v=np.zeros(19)),
            dict(tau=np.zeros((12, 1))),
            dict(q=np.where(np.arange(19) == 8, np.nan, good["q"])),
            dict(v=np.full(18, np.inf)),
            dict(tau=np.array(["a"] * 12)),
            dict(contact_cmd={"LF_FOOT": np.zeros(6)}),
            dict(contact_sim={"NOSE": np.zeros(3)}),
            dict(task_error={"base": np.zeros(3)}),
            dict(t=float("nan")),
            dict(t=-1.0),
        ]
        for bad in bad_args:
            with pytest.raises(ValueError):
                rec.write(**{**good, **bad})
        rec.write(**good)
        with pytest.raises(ValueError, match="increase"):
            rec.write(**good)  # same t again
    with pytest.raises(ValueError, match="closed"):
        rec.write(**ticks[1])
    # rejected ticks wrote nothing
    check_equal(read_log(tmp_path / "bad.mcap"), ticks[:1])

    with pytest.raises(ValueError):
        McapRecorder(tmp_path / "x.mcap", JOINTS, ["bad name"], TASKS)
    with pytest.raises(ValueError):
        McapRecorder(tmp_path / "x.mcap", JOINTS + JOINTS[:1], CONTACTS, TASKS)
    with pytest.raises(ValueError):
        McapRecorder(tmp_path / "x.mcap", JOINTS, CONTACTS, TASKS, flush_every_s=0.0)


def test_cut_anywhere(tmp_path, ticks):
    """A file cut at any byte (a partial record at the end) reads as a prefix of the ticks."""
    path = tmp_path / "full.mcap"
    with McapRecorder(path, JOINTS, CONTACTS, TASKS, flush_every_s=0.05) as rec:
        for tk in ticks:
            rec.write(**tk)
    data = path.read_bytes()
    cut_path = tmp_path / "cut.mcap"
    seen = set()
    for cut in np.linspace(0, len(data) - 1, 60).astype(int):
        cut_path.write_bytes(data[:cut])
        with pytest.warns(RuntimeWarning, match="no footer"):
            log = read_log(cut_path)
        n = len(log["t"])
        seen.add(n)
        if n:
            check_equal(log, ticks[:n])
    assert len(seen) > 5 and max(seen) == len(ticks)  # the summary is after the last chunk


def test_a_run_recording_holds_the_tf_tree_of_every_link_at_every_tick(tmp_path, robot):
    import xml.etree.ElementTree as ET

    from pronghorn.model.link_tree import LinkTree

    path = tmp_path / "tf.mcap"
    joints = list(robot.joint_names)
    with McapRecorder(path, joints, [], [], link_tree=LinkTree(robot)) as rec:
        for k in range(20):
            q = np.concatenate(
                [[0.01 * k, 0.0, 0.5, 0.0, 0.0, 0.0, 1.0], np.asarray(robot.q_stand) + 0.01 * k]
            )
            rec.write(k * DT, q, np.zeros(6 + len(joints)), np.zeros(len(joints)), {}, {}, {})
    with open(path, "rb") as f:
        got = {}
        for _, channel, _, msg in make_reader(
            f, decoder_factories=[DecoderFactory()]
        ).iter_decoded_messages():
            got.setdefault(channel.topic, []).append(msg)
    (urdf,), (static,) = got["/robot_description"], got["/tf_static"]
    links = {e.get("name") for e in ET.fromstring(urdf.data).iter("link")}
    assert len(got["/tf"]) == len(got["/joint_states"]) == 20
    for tf in got["/tf"]:
        assert_links_reach_world(links, static, tf.transforms)
    np.testing.assert_allclose(read_log(path)["q"][:, 0], 0.01 * np.arange(20))


def test_a_format_1_recording_is_still_read(tmp_path, ticks):
    """Format 1 had the base on /base/pose (PoseStamped) and /base/twist (TwistStamped)."""
    from mcap_ros2.writer import Writer as Ros2Writer

    from pronghorn.topics import typestore

    path = tmp_path / "v1.mcap"
    ts = typestore()
    with open(path, "wb") as f:
        w = Ros2Writer(f)
        schemas = {
            t: w.register_msgdef(t, ts.generate_msgdef(t, ros_version=2)[0])
            for t in (
                "sensor_msgs/msg/JointState",
                "geometry_msgs/msg/PoseStamped",
                "geometry_msgs/msg/TwistStamped",
            )
        }
        for tk in ticks[:5]:
            ns = round(tk["t"] * 1e9)
            sec, nsec = divmod(ns, 10**9)
            header = {"stamp": {"sec": sec, "nanosec": nsec}, "frame_id": "world"}
            q, v = tk["q"], tk["v"]
            js = {"header": header, "name": JOINTS, "position": list(q[7:]), "velocity": list(v[6:])}
            js["effort"] = list(tk["tau"])
            pose = {
                "position": dict(zip("xyz", q[0:3], strict=True)),
                "orientation": dict(zip("xyzw", q[3:7], strict=True)),
            }
            twist = {
                "linear": dict(zip("xyz", v[0:3], strict=True)),
                "angular": dict(zip("xyz", v[3:6], strict=True)),
            }
            for topic, t, msg in (
                ("/joint_states", "sensor_msgs/msg/JointState", js),
                ("/base/pose", "geometry_msgs/msg/PoseStamped", {"header": header, "pose": pose}),
                ("/base/twist", "geometry_msgs/msg/TwistStamped", {"header": header, "twist": twist}),
            ):
                w.write_message(topic, schemas[t], msg, log_time=ns, publish_time=ns)
        w.finish()
    log = read_log(path)
    np.testing.assert_array_equal(log["q"], [tk["q"] for tk in ticks[:5]])
    np.testing.assert_array_equal(log["v"], [tk["v"] for tk in ticks[:5]])
