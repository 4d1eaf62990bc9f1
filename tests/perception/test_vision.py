"""The robot's camera perception in the course world: the head camera's frames, rendered by MuJoCo
from the robot's own camera (the robot description's), through ``SimIO`` as a real camera's
frames would arrive, and ``Vision`` on them.

Checked against the truth of the world (the tags' placements): the issue 15 targets over a sweep
of poses in front of the electrical box (range 0.5-4 m, the tags up to the camera's field of view
off its axis, the robot turned), no wrong detection, the frames rendered only while wanted, the
hot spot's bearing and marker, and the bad inputs (a missing frame, a black or corrupted image,
wrong intrinsics) that give a reason and no target.
"""

import math
import os

import numpy as np
import pytest

from pronghorn.perception.apriltag import PinholeCamera, TagDetector
from pronghorn.perception.vision import Vision, camera_model
from pronghorn.robot_io import CameraImage, JointCommand, SensorFrame
from pronghorn.scenarios.course import course_tags, layout
from pronghorn.scenarios.worlds import make_plant

mujoco = pytest.importorskip("mujoco")


@pytest.fixture(scope="module")
def plant():
    p = make_plant("orca", "anymal_c", 400.0)
    p.io.set_camera_rate("head", 30.0)
    try:
        p.io.read()
    except Exception:  # pragma: no cover - reported below
        pass
    p.io.set_camera_rate("head", 0.0)
    if p.io.camera_frames == 0:
        if os.environ.get("CI"):
            raise RuntimeError(f"no offscreen rendering in CI: {p.io.camera_error}")
        pytest.skip(f"offscreen rendering unavailable: {p.io.camera_error}")
    return p


def _place(plant, x: float, y: float, yaw: float) -> np.ndarray:
    """The base standing on the course's deck level at (x, y), turned ``yaw``; its q (Pinocchio order)."""
    sim = plant.sim
    g = layout(plant.params)
    sim.data.qpos[0:3] = [x, y, g["rise"] + 0.54]
    sim.data.qpos[3:7] = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
    sim.data.qvel[:] = 0.0
    mujoco.mj_forward(sim.model, sim.data)
    q = np.zeros(7 + 12)
    q[0:3] = sim.data.qpos[0:3]
    q[3:7] = [0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)]
    return q


def _render(plant, camera: str = "head") -> np.ndarray:
    io = plant.io
    io.set_camera_rate(camera, 30.0)
    io._camera_due[camera] = -1.0
    frame = io.read()
    io.set_camera_rate(camera, 0.0)
    return frame.images[camera].pixels


def _tag_truth(plant, x, y, yaw, tag):
    c, s = math.cos(yaw), math.sin(yaw)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    p = plant.sim.data.qpos[0:3]
    return R.T @ (np.asarray(tag.centre) - p), R.T @ (-np.asarray(tag.R)[:, 2])


def test_sweep_in_front_of_the_electrical_box_meets_the_targets(plant):
    """Range 0.5-4 m, the panel's tag off the axis up to the field of view's edge, the robot turned."""
    desc = plant.io.robot
    cam = camera_model(desc, "head")
    registry = plant.world.registry(plant.params)
    detector = TagDetector(cam, {s.tag_id: s.size_m for s in registry.values()}, max_normal_sigma_deg=2.0)
    tags = {t.tag_id: t for t in course_tags(plant.params) if t.body is None}
    panel = tags[0]
    seen = normals = in_view = 0
    worst = 0.0
    for rng in (0.5, 1.0, 1.5, 2.0, 3.0, 4.0):
        for bearing_deg in (-20.0, 0.0, 20.0):  # where the tag is in the image (hfov: ±25.9°)
            for turn_deg in (0.0, 25.0):  # the robot's heading against the panel's normal
                heading = math.radians(turn_deg)
                # camera at range from the tag, the tag at bearing in the image
                look = heading + math.radians(bearing_deg)
                cam_W = np.asarray(panel.centre) - rng * np.array([math.cos(look), math.sin(look), 0.0])
                base = cam_W - np.array([math.cos(heading), math.sin(heading), 0.0]) * cam.p_BC[0]
                q = _place(plant, base[0], base[1], heading)
                found, why = detector.detect(_render(plant))
                in_view += _in_view(cam, plant, base, heading, panel)
                for det in found:
                    assert det.tag_id in tags, f"unknown id {det.tag_id}"
                    p_true, n_true = _tag_truth(plant, base[0], base[1], heading, tags[det.tag_id])
                    err = float(np.linalg.norm(det.p_B - p_true))
                    if det.tag_id == 0:
                        worst = max(worst, err / (0.01 + 0.01 * det.range_m))
                        assert err <= 0.01 + 0.01 * det.range_m, (rng, bearing_deg, turn_deg, err)
                        seen += 1
                        if det.normal_known:
                            angle = math.degrees(math.acos(np.clip(det.normal_B @ n_true, -1.0, 1.0)))
                            assert angle <= 3.0, (rng, bearing_deg, turn_deg, angle)
                            normals += 1
                    else:  # the other tags: no wrong pose either
                        assert err <= 0.1 + 0.05 * det.range_m, (det.tag_id, err)
                assert q is not None
    assert in_view >= 24 and seen >= in_view, (seen, in_view)  # every tag wholly in view is found
    assert normals >= 4


def _in_view(cam, plant, base, heading, tag) -> bool:
    """Whether the tag's four corners project inside the image, 5 px from its border, unoccluded.

    (Seen from the side, the bridge-end post's tag hides the panel's from 2 m on.)
    """
    h = tag.size_m / 2
    corners_W = [
        np.asarray(tag.centre) + tag.R @ np.array([sx * h, sy * h, 0.0]) for sx in (-1, 1) for sy in (-1, 1)
    ]
    c, s = math.cos(heading), math.sin(heading)
    R_WB = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    p_WB = plant.sim.data.qpos[0:3]
    for p_W in corners_W:
        p_C = cam.R_BC.T @ (R_WB.T @ (p_W - p_WB) - cam.p_BC)
        u, v = cam.fx * p_C[0] / p_C[2] + cam.cx, cam.fy * p_C[1] / p_C[2] + cam.cy
        if not (p_C[2] > 0 and 5 <= u <= cam.width - 6 and 5 <= v <= cam.height - 6):
            return False
        origin = p_WB + R_WB @ cam.p_BC
        ray = p_W - origin
        dist = float(np.linalg.norm(ray))
        hit = np.zeros(1, np.int32)
        m, d = plant.sim.model, plant.sim.data
        first = mujoco.mj_ray(m, d, origin, ray / dist, None, 1, plant.sim.base_body, hit)
        if 0 <= first < dist - 0.01:  # something in front of the corner
            return False
    return True


def test_frames_are_rendered_only_while_wanted_and_give_a_map(plant):
    desc = plant.io.robot
    vision = Vision(desc, plant.world.registry(plant.params))
    g = layout(plant.params)
    pose = (g["panel_face"] - 2.0, g["platform_centre"][1], 0.0)
    io = plant.io
    n0 = io.camera_frames
    for _ in range(400):  # 1 s, nothing wanted
        q, frame = _frame(plant, pose)
        vision.update(frame, q, io)
    assert io.camera_frames == n0
    for _ in range(1200):  # 3 s wanted at 2 Hz
        q, frame = _frame(plant, pose)
        vision.want("head", frame.stamp, 2.0)
        vision.update(frame, q, io)
    assert 6 <= io.camera_frames - n0 <= 7
    point, axis = vision.locate("estop_button", need_axis=False)
    button = next(tag for tag in course_tags(plant.params) if tag.marker == "estop_button").target
    assert np.linalg.norm(point - button) < 0.03 + 0.01 * 2.0
    assert vision.why("estop_button") == "" or "direction" in vision.why("estop_button")
    for _ in range(800):  # 2 s no longer wanted: no more frames after the I/O is told
        q, frame = _frame(plant, pose)
        vision.update(frame, q, io)
    n1 = io.camera_frames
    for _ in range(400):
        q, frame = _frame(plant, pose)
        vision.update(frame, q, io)
    assert io.camera_frames == n1


def _frame(plant, pose) -> tuple[np.ndarray, SensorFrame]:
    """The robot held at ``pose``: one control period of the plant, its sensor frame."""
    q = _place(plant, *pose)
    frame = plant.io.read()
    plant.io.write(JointCommand(np.zeros(12)))
    return q, frame


def _blank(stamp: float, images=None) -> SensorFrame:
    z = np.zeros(12)
    return SensorFrame(stamp, z, z, z, np.zeros(3), np.array([0, 0, 9.81]), images=images or {})


class _NoCameraIO:
    """A robot whose drivers give no camera frames."""


def test_a_missing_frame_is_reported_and_gives_no_target(plant):
    vision = Vision(plant.io.robot, plant.world.registry(plant.params))
    q = np.r_[np.zeros(6), 1.0, np.zeros(12)]
    for k in range(400):
        t = k * 0.01
        vision.want("head", t, 2.0)
        vision.update(_blank(t), q, _NoCameraIO())
    assert vision.locate("estop_button") is None
    assert "no frame for" in vision.why("estop_button")


@pytest.mark.parametrize(
    "pixels, reason",
    [
        (np.zeros((480, 640, 3), np.uint8), "no contrast"),
        (np.zeros((240, 320, 3), np.uint8), "expected"),
        (np.random.default_rng(3).integers(0, 256, (480, 640, 3)).astype(np.uint8), ""),
    ],
    ids=["black", "wrong size", "noise"],
)
def test_a_black_or_corrupted_frame_gives_a_reason_and_no_target(plant, pixels, reason):
    vision = Vision(plant.io.robot, plant.world.registry(plant.params))
    q = np.r_[np.zeros(6), 1.0, np.zeros(12)]
    for k in range(6):
        t = 0.5 * k
        vision.want("head", t, 2.0)
        vision.update(_blank(t, {"head": CameraImage(t, pixels)}), q, _NoCameraIO())
    assert vision.detections == 0
    assert vision.locate("estop_button", need_axis=False) is None
    assert reason in vision.why("estop_button")


def test_wrong_intrinsics_are_found_and_give_no_target(plant):
    """A focal length 15 % too long: each view fits, but the tag moves with the range."""
    desc = plant.io.robot
    registry = plant.world.registry(plant.params)
    vision = Vision(desc, registry)
    good = vision.detector.camera
    wrong = PinholeCamera(
        good.width, good.height, good.fx * 1.15, good.fy * 1.15, good.cx, good.cy, good.R_BC, good.p_BC
    )
    vision.detector = TagDetector(
        wrong, {s.tag_id: s.size_m for s in registry.values()}, max_normal_sigma_deg=2.0
    )
    g = layout(plant.params)
    io = plant.io
    t, given = 0.0, []
    for back in np.arange(3.8, 0.7, -0.1):
        q = _place(plant, g["panel_face"] - back, g["platform_centre"][1], 0.0)
        t += 0.5
        vision.want("head", t, 2.0)
        vision.update(_blank(t, {"head": CameraImage(t, _render(plant))}), q, io)
        given.append(vision.locate("estop_button", need_axis=False))
    assert vision.detections >= 20
    assert vision.locate("estop_button", need_axis=False) is None
    assert "intrinsics" in vision.why("estop_button")


def test_the_hot_spot_is_located_and_belongs_to_the_electrical_box(plant):
    desc = plant.io.robot
    vision = Vision(desc, plant.world.registry(plant.params))
    g = layout(plant.params)
    py = g["platform_centre"][1]
    io = plant.io
    t = 0.0
    for back in (1.6, 1.4, 1.2, 1.0, 0.9):  # see the tags first, from where they are in view
        q = _place(plant, g["panel_face"] - back, py, 0.0)
        t += 0.5
        vision.update(_blank(t, {"head": CameraImage(t, _render(plant))}), q, io)
    q = _place(plant, g["panel_face"] - 0.95, py, 0.0)  # the inspection's pose
    t += 0.5
    vision.update(_blank(t, {"thermal": CameraImage(t, _render(plant, "thermal"))}), q, io)
    spot = vision.hot_spot
    assert spot is not None and spot.temperature_c > 80.0
    breaker = plant.sim.model.geom("hot_breaker").id
    centre = plant.sim.data.geom_xpos[breaker]
    cam = camera_model(desc, "thermal")
    to = centre - (plant.sim.data.qpos[0:3] + cam.p_BC)
    az = math.degrees(math.atan2(to[1], to[0]))
    el = math.degrees(math.atan2(to[2], math.hypot(to[0], to[1])))
    # the hottest pixel is somewhere on the breaker (6 cm radius at 0.45 m: about 8° across)
    assert abs(spot.azimuth_deg - az) < 8.0 and abs(spot.elevation_deg - el) < 8.0, (spot, az, el)
    assert spot.marker == "electrical_box"
