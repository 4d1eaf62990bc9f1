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
WANTED = ("/tf", "/tf_static", "/robot_description", "/joint_states", "/odom", "/diagnostics", "/markers")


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
def served():
    """A robot with ``--foxglove`` and ``--cmd-vel``: (its Foxglove port, its Zenoh endpoint)."""
    port = free_port()
    listen = f"tcp/127.0.0.1:{free_port()}"
    args = ("--no-cameras", "--foxglove", str(port), "--cmd-vel", "--duration", "90", "--listen", listen)
    proc = start_robot(*args)
    try:
        yield port, listen
    finally:
        proc.terminate()
        proc.wait(timeout=30)


@pytest.fixture(scope="module")
def live(served):
    return _collect(f"ws://127.0.0.1:{served[0]}", 3.0)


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


def _twist_cdr(vx: float, wz: float = 0.0) -> bytes:
    V3 = TS.types["geometry_msgs/msg/Vector3"]
    msg = TS.types["geometry_msgs/msg/Twist"](linear=V3(x=vx, y=0.0, z=0.0), angular=V3(x=0.0, y=0.0, z=wz))
    return bytes(TS.serialize_cdr(msg, "geometry_msgs/msg/Twist"))


def test_twists_on_zenoh_and_from_a_foxglove_client_drive_the_robot_under_the_lease(served, live):
    """A CDR Twist on ``<prefix>/cmd_vel`` (what zenoh-bridge-ros2dds forwards from ROS 2's
    ``/pronghorn/anymal_c/cmd_vel``), then a Foxglove client's JSON Twists on ``/cmd_vel`` (the
    Teleop panel's): the robot walks, ``cmd_vel`` holds the lease, a NaN one is rejected."""
    from pronghorn.comm.messages import decode_status
    from pronghorn.comm.session import keys, open_session

    port, listen = served
    k = keys("pronghorn/anymal_c")
    session = open_session(connect=[listen])
    statuses = []
    sub = session.declare_subscriber(
        k["state/status"], lambda s: statuses.append(decode_status(s.payload.to_bytes()))
    )
    pub = session.declare_publisher(k["cmd_vel"])
    try:
        while not statuses:
            time.sleep(0.05)
        x0 = statuses[-1]["base_position"][0]
        for _ in range(50):  # 2.5 s at 20 Hz
            pub.put(_twist_cdr(0.25))
            time.sleep(0.05)
        s = statuses[-1]
        assert s["lease_holder"] == "cmd_vel", s["warnings"]
        x_zenoh = s["base_position"][0]
        assert x_zenoh - x0 > 0.03, (x0, x_zenoh)  # the static walk's first steps
        with connect(
            f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"]
        ) as ws:
            info = json.loads(ws.recv(timeout=10))
            assert info["op"] == "serverInfo" and "clientPublish" in info["capabilities"], info
            assert "json" in info["supportedEncodings"], info
            channel = {
                "id": 7,
                "topic": "/cmd_vel",
                "encoding": "json",
                "schemaName": "geometry_msgs/msg/Twist",
            }
            ws.send(json.dumps({"op": "advertise", "channels": [channel]}))
            frame = lambda d: bytes([1]) + struct.pack("<I", 7) + json.dumps(d).encode()  # noqa: E731
            rejected0 = statuses[-1]["rejected"]
            ws.send(frame({"linear": {"x": float("nan")}, "angular": {}}))
            for _ in range(50):
                ws.send(
                    frame({"linear": {"x": 0.25, "y": 0.0, "z": 0.0}, "angular": {"x": 0, "y": 0, "z": 0}})
                )
                time.sleep(0.05)
            s = statuses[-1]
        assert s["lease_holder"] == "cmd_vel" and s["rejected"] - rejected0 == 1, s["warnings"]
        assert s["base_position"][0] - x_zenoh > 0.1, (x_zenoh, s["base_position"])
    finally:
        sub.undeclare()
        session.close()


def test_the_contact_force_markers_carry_the_robots_weight(live):
    _, _, markers = live["/markers"][-1]
    first, *rest = markers.markers
    assert first.action == first.DELETEALL  # markers of ended contacts and swings go away
    arrows = [m for m in rest if m.ns == "contact_forces"]
    assert len(arrows) == 4 and all(m.type == m.ARROW and m.header.frame_id == "world" for m in arrows)
    z = sum((m.points[1].z - m.points[0].z) / 1e-3 for m in arrows)  # 1 mm per N
    assert 400.0 < z < 700.0, z  # ANYmal C standing: about m g


def test_the_foothold_markers_are_where_the_swinging_feet_land():
    """In process: the planner's footholds, as the markers show them, against where each foot
    then touched down (the simulated robot's leg kinematics at the estimate)."""
    from pronghorn.robot.foxglove_bridge import _markers
    from pronghorn.robot.node import NodeConfig
    from pronghorn.scenarios.worlds import simulated_node

    node = simulated_node(NodeConfig(seed=3, cmd_vel=True))
    for _ in range(200):  # 0.5 s: settled on its feet
        node.tick()
    contacts, footholds = _markers(node)
    assert [c[0] for c in contacts] == list(node.planner.legs) and footholds == []
    weight = sum(c[2][2] for c in contacts)
    assert abs(weight - node.planner.weight) < 0.05 * node.planner.weight, (weight, node.planner.weight)
    planned, errors = {}, []
    for i in range(6 * 400):  # 6 s of static walk: a step every 0.8 s or so
        if i % 20 == 0:
            node.submit_cmd_vel(_twist_cdr(0.3))
        node.tick()
        contacts, footholds = _markers(node)
        swinging = {leg for leg, _ in footholds}
        assert not swinging & {c[0] for c in contacts}  # a swinging foot bears no force
        for leg, p in footholds:
            planned[leg] = p
        for leg in list(planned):
            if leg not in swinging and node.planner.stance[leg]:  # it landed
                foot = np.array(node.body.kin.frame_pose(leg)[0])
                errors.append(np.linalg.norm(foot - planned.pop(leg)))
    print(f"planned foothold to touchdown: {len(errors)} steps, max {max(errors) * 1e3:.1f} mm")
    assert len(errors) >= 6, errors
    assert max(errors) < 0.05, np.round(errors, 3)
