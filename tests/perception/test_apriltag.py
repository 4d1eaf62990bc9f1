"""The camera tag detector (``perception.apriltag``) on tags rendered by an independent projection.

The renderer here is OpenCV's perspective warp of the library-generated tag image, supersampled
4 × 4 and area-averaged to the camera's pixels: no MuJoCo, no detector code. The targets are
issue 15's: position error ≤ 1 cm + 1 % of the range up to 4 m, normal error ≤ 3° (for the
detections that report their normal as known), no wrong pose from a bad image.
"""

import cv2
import numpy as np
import pytest

from pronghorn.perception.apriltag import PinholeCamera, TagDetector, _Detector, tag_image

SIZE = 0.16  # the tag's printed size [m]
CAM = PinholeCamera.from_fovy(640, 480, 40.0)


def rot_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


FACING = np.diag([1.0, -1.0, -1.0])  # upright, its z (out of the tag) towards the camera


def render(R_CT, p_CT, tag_id=3, size=SIZE, bg=128, cam=CAM, ss=4) -> np.ndarray:
    """The tag (with its one-cell white quiet zone) at pose (R_CT, p_CT) in the camera, on grey."""
    img = tag_image(tag_id, 40, border_cells=1)
    n = img.shape[0]
    h = size * 10 / 8 / 2  # the quiet zone's outer half-size
    src = np.array([[-0.5, -0.5], [n - 0.5, -0.5], [n - 0.5, n - 0.5], [-0.5, n - 0.5]], np.float32)
    obj = np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]])
    K = cam.matrix.copy()
    K[0, 0] *= ss
    K[1, 1] *= ss
    K[0, 2], K[1, 2] = (K[0, 2] + 0.5) * ss - 0.5, (K[1, 2] + 0.5) * ss - 0.5
    pts = (K @ (R_CT @ obj.T + np.asarray(p_CT)[:, None])).T
    H = cv2.getPerspectiveTransform(src, (pts[:, :2] / pts[:, 2:3]).astype(np.float32))
    big = cv2.warpPerspective(
        img, H, (cam.width * ss, cam.height * ss), flags=cv2.INTER_LINEAR, borderValue=bg
    )
    return cv2.resize(big, (cam.width, cam.height), interpolation=cv2.INTER_AREA)


def pose(distance, bearing_deg, view_deg):
    """A tag ``distance`` ahead, ``bearing_deg`` off the axis, turned ``view_deg`` about its vertical."""
    b = np.radians(bearing_deg)
    return rot_y(b) @ FACING @ rot_y(np.radians(view_deg)), distance * np.array([np.sin(b), 0.05, np.cos(b)])


@pytest.fixture(scope="module")
def detector():
    return TagDetector(CAM, {3: SIZE, 7: SIZE})


def test_a_sweep_of_poses_meets_the_accuracy_targets(detector):
    worst, normals = 0.0, 0
    for d in (0.5, 1.0, 2.0, 3.0, 4.0):
        for bearing in (-15, 0, 15):
            for view in (-30, 0, 30):
                R, p = pose(d, bearing, view)
                found, refused = detector.detect(render(R, p))
                assert len(found) == 1 and found[0].tag_id == 3, (d, bearing, view, refused)
                seen = found[0]
                err = float(np.linalg.norm(seen.p_B - p))  # the camera is the base here
                assert err <= 0.01 + 0.01 * d, (d, bearing, view, err)
                worst = max(worst, err / (0.01 + 0.01 * d))
                if seen.normal_known:
                    normals += 1
                    angle = np.degrees(np.arccos(np.clip(seen.normal_B @ -R[:, 2], -1.0, 1.0)))
                    assert angle <= 3.0, (d, bearing, view, angle)
    assert normals >= 20  # the normal is known at close range, off fronto-parallel views


def test_the_covariance_bounds_the_error(detector):
    for d in (0.5, 2.0, 4.0):
        R, p = pose(d, 10, 20)
        (seen,), _ = detector.detect(render(R, p))
        sigma = np.sqrt(np.diag(seen.covariance)[0:3])
        assert np.all(np.abs(seen.p_B - p) <= 4.0 * sigma + 1e-4)


def test_bad_frames_give_a_reason_and_no_detection(detector):
    assert detector.detect(None) == ([], ["no camera frame"])
    found, why = detector.detect(np.zeros((240, 320, 3), np.uint8))
    assert not found and "expected (480, 640" in why[0]
    found, why = detector.detect(np.zeros((480, 640, 3), np.uint8))
    assert not found and "no contrast" in why[0]
    found, why = detector.detect(np.zeros((480, 640), np.float32))
    assert not found and "uint8" in why[0]
    rng = np.random.default_rng(0)
    for _ in range(5):  # a corrupted frame (noise) holds no tag
        found, _ = detector.detect(rng.integers(0, 256, (480, 640, 3), dtype=np.uint8))
        assert not found


def test_a_half_occluded_or_blurred_tag_gives_no_wrong_pose(detector):
    R, p = pose(1.5, 0, 20)
    img = render(R, p)
    (seen,), _ = detector.detect(img)
    x0, y0 = seen.corners_px.min(axis=0).astype(int)
    x1, y1 = seen.corners_px.max(axis=0).astype(int)
    hidden = img.copy()
    hidden[y0 - 5 : y1 + 5, x0 - 5 : (x0 + x1) // 2] = 128  # the left half behind something
    assert detector.detect(hidden)[0] == []
    for length in (5, 9, 15, 25):  # horizontal motion blur
        kernel = np.zeros((length, length), np.float32)
        kernel[length // 2, :] = 1.0 / length
        found, _ = detector.detect(cv2.filter2D(img, -1, kernel))
        for f in found:
            assert f.tag_id == 3 and np.linalg.norm(f.p_B - p) <= 0.01 + 0.015, length


def test_unknown_ids_are_refused():
    """A tag of unknown size has no metric pose (a wrong focal length, by contrast, fits one view
    as well as the right one: a tilt mimics it; it shows only across views at other ranges)."""
    R, p = pose(1.0, 5, 25)
    found, why = TagDetector(CAM, {3: SIZE}).detect(render(R, p, tag_id=11))
    assert not found and why == ["tag 11: unknown id (no known size)"]


def test_bad_configuration_is_refused():
    with pytest.raises(ValueError, match="0-586"):
        TagDetector(CAM, {600: 0.1})
    with pytest.raises(ValueError, match="intrinsics"):
        PinholeCamera(640, 480, -1.0, 500.0, 320.0, 240.0)
    with pytest.raises(ValueError, match="not a rotation"):
        PinholeCamera(640, 480, 500.0, 500.0, 320.0, 240.0, R_BC=np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(ValueError, match="tag36h11"):
        tag_image(587)


@pytest.mark.parametrize("kind", [_Detector])
def test_the_detector_is_freed_before_its_tag_families(kind):
    """pupil-apriltags' own ``Detector.__del__`` frees the tag families first, and the detector's
    destroy then reads them (a use after free: a CI run aborted on heap corruption after these
    tests); ours frees the detector first. (``Detector`` itself fails this test.)"""
    detector = kind(families="tag36h11", nthreads=1)
    real, calls = detector.libc, []

    class Spy:
        def __getattr__(self, name):
            calls.append(name)
            return getattr(real, name)

    detector.libc = Spy()
    detector.__del__()
    assert calls.index("apriltag_detector_destroy") < calls.index("tag36h11_destroy"), calls
    assert detector.tag_detector_ptr is None  # nothing is freed twice when it is collected
