"""``pronghorn robot --foxglove PORT``: the robot seen live by a Foxglove WebSocket client.

The client here speaks the Foxglove WebSocket protocol itself (``websockets``: JSON control
messages, binary message frames) and decodes with rosbags' stock ROS 2 Humble types, so it
checks the wire, not the bridge's own code. Forward kinematics for the check is Pinocchio's,
built from the URDF the robot published on ``/robot_description``.
"""

from __future__ import annotations

import json
import struct
import time
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore
from tests.robot_process import free_port, start_robot
from websockets.sync.client import connect

TS = get_typestore(Stores.ROS2_HUMBLE)
WANTED = ("/tf", "/tf_static", "/robot_description", "/joint_states", "/odom", "/diagnostics")


def _collect(url: str, seconds: float):
    """{topic: [(receive_ns, log_ns, decoded)]} for ``seconds`` after subscribing to WANTED."""
    out = {t: [] for t in WANTED}
    with connect(url, subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"], open_timeout=10) as ws:
        by_sub, t_end = {}, None
        while t_end is None or time.monotonic() < t_end:
            m = ws.recv(timeout=10)
            now = time.time_ns()
            if isinstance(m, str):
                d = json.loads(m)
                if d["op"] == "advertise":
                    subs = []
                    for c in d["channels"]:
                        if c["topic"] in WANTED:
                            assert c["encoding"] == "cdr" and c["schemaEncoding"] == "ros2msg", c
                            by_sub[len(by_sub) + 1] = (c["topic"], c["schemaName"])
                            subs.append({"id": len(by_sub), "channelId": c["id"]})
                    ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                    t_end = time.monotonic() + seconds
                continue
            assert m[0] == 1  # a message data frame
            sub, log_ns = struct.unpack_from("<IQ", m, 1)
            topic, type_name = by_sub[sub]
            out[topic].append((now, log_ns, TS.deserialize_cdr(bytes(m[13:]), type_name)))
    return out


def _stamp(header) -> int:
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def _matrix(tr):
    import pinocchio as pin

    r, p = tr.rotation, tr.translation
    quat = pin.Quaternion(r.w, r.x, r.y, r.z)
    out = np.eye(4)
    out[:3, :3], out[:3, 3] = quat.matrix(), [p.x, p.y, p.z]
    return out


@pytest.fixture(scope="module")
def live():
    port = free_port()
    listen = f"tcp/127.0.0.1:{free_port()}"
    proc = start_robot("--no-cameras", "--foxglove", str(port), "--duration", "60", "--listen", listen)
    try:
        yield _collect(f"ws://127.0.0.1:{port}", 3.0)
    finally:
        proc.terminate()
        proc.wait(timeout=30)


def test_every_urdf_link_is_in_the_tf_tree_and_matches_forward_kinematics(live):
    import pinocchio as pin

    urdf = live["/robot_description"][0][2].data
    links = {e.get("name") for e in ET.fromstring(urdf).iter("link")}
    static = {t.child_frame_id: t for t in live["/tf_static"][0][2].transforms}
    odoms = {_stamp(m.header): m for _, _, m in live["/odom"]}
    joints = {_stamp(m.header): m for _, _, m in live["/joint_states"]}
    model = pin.buildModelFromXML(urdf, pin.JointModelFreeFlyer())
    data = model.createData()
    checked = 0
    for _, _, tf in live["/tf"][-20:]:
        stamp = _stamp(tf.transforms[0].header)
        if stamp not in odoms or stamp not in joints:
            continue
        edges = {**static, **{t.child_frame_id: t for t in tf.transforms}}
        assert links <= set(edges), f"links not in tf: {sorted(links - set(edges))}"
        world = {"world": np.eye(4)}
        for link in links:  # each link's world pose: its parents' transforms composed
            chain = [link]
            while chain[-1] not in world:
                chain.append(edges[chain[-1]].header.frame_id)
            for child in reversed(chain[:-1]):
                world[child] = world[edges[child].header.frame_id] @ _matrix(edges[child].transform)

        # Pinocchio at the published configuration: the odometry's pose, the joints by name
        o, js = odoms[stamp].pose.pose, joints[stamp]
        q = pin.neutral(model)
        p, r = o.position, o.orientation
        q[0:7] = [p.x, p.y, p.z, r.x, r.y, r.z, r.w]
        for name, position in zip(js.name, js.position, strict=True):
            q[model.joints[model.getJointId(name)].idx_q] = position
        pin.framesForwardKinematics(model, data, q)
        for link in links:
            fk = data.oMf[model.getFrameId(link, pin.FrameType.BODY)]
            err = pin.SE3(world[link]).actInv(fk)
            assert np.linalg.norm(err.translation) <= 1e-3, (link, err)
            assert np.linalg.norm(pin.log3(err.rotation)) <= 1e-3, (link, err)
        checked += 1
    assert checked >= 10, checked


def test_the_state_reaches_the_client_within_20_ms_median(live):
    tf = live["/tf"]
    assert len(tf) >= 50, len(tf)  # 50 Hz for 3 s, less what the start-up took
    latency_ms = np.array([(now - log) / 1e6 for now, log, _ in tf])
    p50, p90, p99 = np.percentile(latency_ms, [50, 90, 99])
    print(f"tick to client: {len(tf)} /tf messages, latency p50 {p50:.1f} p90 {p90:.1f} p99 {p99:.1f} ms")
    assert np.median(latency_ms) <= 20.0, np.percentile(latency_ms, [50, 90, 99])
    diag = live["/diagnostics"][-1][2]
    assert {s.name for s in diag.status} == {"pronghorn/safety", "pronghorn/controller"}
