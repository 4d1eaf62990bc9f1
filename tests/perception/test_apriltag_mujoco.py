"""The tag detector on MuJoCo's own rendering (the plant's camera): a textured tag plate and a camera.

The plate carries the generated tag as a texture; the camera is a MuJoCo camera with a 40° vertical
field of view, 640 × 480, 8× multisampling, whose OpenCV model is ``PinholeCamera.from_fovy``
(MuJoCo: square pixels, principal point at the centre, looking along its −z with y up). Checked:
issue 15's targets, position ≤ 1 cm + 1 % of the range and normal ≤ 3° where reported known, at
0.5–4 m, plates turned 0 / 25 / −30° and off the optical axis.
"""

import os

import numpy as np
import pytest

from pronghorn.perception.apriltag import PinholeCamera, TagDetector, tag_image

mujoco = pytest.importorskip("mujoco")

SIZE, W, H, FOVY = 0.16, 640, 480, 40.0
# columns: a frame facing −x of the world (its z towards the camera at the origin), x along −y, y up
FACING_CAMERA = np.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
# OpenCV's camera axes (x right, y down, z forward) in the world, for a camera looking along +x
CV_IN_WORLD = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def _quat(R: np.ndarray) -> list[float]:
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R).ravel())
    return q.tolist()


def _scene(p_WT: np.ndarray, yaw_deg: float):
    """(model, data, plate axes R_WT): tag 5's plate at ``p_WT``, turned ``yaw_deg`` about z."""
    spec = mujoco.MjSpec()
    spec.visual.quality.offsamples = 8
    img = tag_image(5, 40, border_cells=1)
    tex = spec.add_texture(
        name="tag", type=mujoco.mjtTexture.mjTEXTURE_2D, width=img.shape[1], height=img.shape[0], nchannel=3
    )
    tex.data = np.repeat(img[:, :, None], 3, axis=2).tobytes()
    spec.add_material(name="tag").textures[int(mujoco.mjtTextureRole.mjTEXROLE_RGB)] = "tag"
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[10, 10, 0.1], rgba=[0.5, 0.5, 0.5, 1])
    c, s = np.cos(np.radians(yaw_deg)), np.sin(np.radians(yaw_deg))
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ FACING_CAMERA
    h = SIZE * 10 / 8 / 2  # the quiet zone's outer half-size
    plate = spec.worldbody.add_body(pos=list(p_WT))
    plate.add_geom(
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[h, h, 0.002],
        material="tag",
        quat=_quat(R),
        pos=list(-0.002 * R[:, 2]),
    )
    camera = spec.worldbody.add_camera(name="head", pos=[0.0, 0.0, 0.0], fovy=FOVY)
    camera.quat = _quat(FACING_CAMERA)  # its −z along +x, its y up
    m = spec.compile()
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    return m, d, R


def test_tags_rendered_by_mujoco_meet_the_accuracy_targets():
    os.environ.setdefault("MUJOCO_GL", "egl")
    detector = TagDetector(PinholeCamera.from_fovy(W, H, FOVY), {5: SIZE})
    checked = 0
    for dist in (0.5, 1.0, 2.0, 3.0, 4.0):
        for lateral, yaw in ((0.0, 0.0), (0.15 * dist, 25.0), (-0.1 * dist, -30.0)):
            p = np.array([dist, lateral, 0.05])
            m, d, R = _scene(p, yaw)
            try:
                renderer = mujoco.Renderer(m, H, W)
            except Exception as err:  # no OpenGL context on this machine
                if os.environ.get("CI"):
                    raise
                pytest.skip(f"offscreen rendering unavailable: {err}")
            renderer.update_scene(d, camera="head")
            found, why = detector.detect(renderer.render())
            renderer.close()
            assert len(found) == 1, (dist, yaw, why)
            err = float(np.linalg.norm(CV_IN_WORLD @ found[0].p_B - p))
            assert err <= 0.01 + 0.01 * dist, (dist, yaw, err)
            if found[0].normal_known:
                normal = CV_IN_WORLD @ found[0].normal_B
                assert np.degrees(np.arccos(np.clip(normal @ -R[:, 2], -1.0, 1.0))) <= 3.0, (dist, yaw)
                checked += 1
    assert checked >= 4  # normals known at close range
