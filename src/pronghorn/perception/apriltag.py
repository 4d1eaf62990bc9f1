"""Fiducial markers in the robot's own camera images: AprilTag 36h11 detection and pose.

The robot program's camera detector (issue 15): it runs on the RGB frames that arrive in the
``SensorFrame``, as a real camera's would, and knows only the camera's model (``PinholeCamera``:
intrinsics, and the camera's pose on the base from the robot description) and each tag's printed
size. The AprilTag library (``pupil_apriltags``, AprilTag 3) finds and decodes the tags, with its
edge refinement; OpenCV's ``solvePnP`` gives each tag's pose in the camera (both planar solutions
of ``SOLVEPNP_IPPE_SQUARE`` and the iterative one, refined by Levenberg-Marquardt; the best fit
wins), and the pose goes to the base frame through the camera's extrinsics. AprilTag's corners
were the more accurate on rendered tags: with OpenCV's ``aruco`` corners (sub-pixel refined) a
16 cm tag at 3 m in a 640 × 480, 45° camera came out up to 55 mm off, with AprilTag's 41 mm.

Each detection carries a covariance from the corners' reprojection: Σ = σ² (JᵀJ)⁻¹, with J the
Jacobian of the four projected corners with respect to the pose (``projectPoints``) and σ the
corner noise in pixels, rotated into the base frame (the rotation vector's part mapped to a rotation in
base axes by SO(3)'s left Jacobian; ``tests/perception/test_apriltag_covariance.py``). A detection is
refused, with the reason, when it cannot be trusted:

- its corners' reprojection error exceeds ``max_reprojection_px`` (a bent, occluded or blurred
  tag: its corners are no longer a square's);
- it is too small in the image (``min_side_px``) or too close to the image border (a tag cut by
  the border has a wrong corner);
- its id has no known size (``tag_sizes``): a tag of unknown size has no metric pose;
- its code was decoded with corrected bits (``hamming`` > 0) or a low decision margin: a wrong
  id would put a target where there is none;
- its range is past ``max_range_m`` or its viewing angle past ``max_view_deg``.

A wrong focal length is not seen in one view: a scaled one fits the corners at another range,
and a wrong aspect at another tilt. It shows across views from other ranges (the tag's world
position moves with the range), which is for the fusion of detections over frames to check.

Tag frame (OpenCV's): origin at the tag's centre, x to the right and y up as printed, z out of
the tag towards the viewer. The tag's normal into its surface is −z.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np
from pupil_apriltags import Detector

__all__ = ["PinholeCamera", "TagDetection", "TagDetector", "tag_image", "TAG_FAMILY"]

TAG_FAMILY = cv2.aruco.DICT_APRILTAG_36h11


class _Detector(Detector):
    """``pupil_apriltags.Detector`` with its C resources freed in the right order.

    Its ``__del__`` (1.0.4.post11) destroys the tag families before the detector, whose destroy
    still reads them: a use after free that corrupts the heap now and then (a CI run aborted with
    "malloc(): mismatching next->prev_size" after these tests; pupil-labs/apriltags#39 and the
    unmerged fix #65). Here the detector goes first, then its families, as in AprilTag's own
    examples.
    """

    def __del__(self) -> None:
        ptr = getattr(self, "tag_detector_ptr", None)
        if ptr is None:
            return
        self.tag_detector_ptr = None  # the base class's __del__ is not called; nothing is freed twice
        self.libc.apriltag_detector_destroy.restype = None
        self.libc.apriltag_detector_destroy(ptr)
        for family, tf in self.tag_families.items():
            destroy = getattr(self.libc, f"{family}_destroy")
            destroy.restype = None
            destroy(tf)


def tag_image(tag_id: int, pixels_per_cell: int = 10, border_cells: int = 1) -> np.ndarray:
    """The printed tag (uint8, white quiet zone ``border_cells`` wide around the 8 × 8 black-framed code).

    The tag's printed size is the black square's (8 cells of 36h11: 6 data cells, 1 black border).
    """
    if not (0 <= tag_id < 587):
        raise ValueError(f"tag id {tag_id} is not in tag36h11 (0-586)")
    dictionary = cv2.aruco.getPredefinedDictionary(TAG_FAMILY)
    side = 8 * pixels_per_cell
    code = cv2.aruco.generateImageMarker(dictionary, int(tag_id), side)
    pad = border_cells * pixels_per_cell
    return cv2.copyMakeBorder(code, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=255)


@dataclass(frozen=True)
class PinholeCamera:
    """A camera's intrinsics and its pose on the base.

    Args:
        width, height: Image size [px].
        fx, fy, cx, cy: Focal lengths and principal point [px].
        R_BC: Camera axes in the base frame (OpenCV's: x right, y down, z along the optical axis).
        p_BC: Camera centre in the base frame [m].
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    R_BC: np.ndarray = field(default_factory=lambda: np.eye(3))
    p_BC: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        if not (16 <= self.width <= 8192 and 16 <= self.height <= 8192):
            raise ValueError(f"camera size {self.width} x {self.height} is outside 16-8192 px")
        values = (self.fx, self.fy, self.cx, self.cy)
        if not all(np.isfinite(values)) or self.fx <= 0 or self.fy <= 0:
            raise ValueError("camera intrinsics must be finite with fx, fy > 0")
        R = np.asarray(self.R_BC, dtype=float)
        p = np.asarray(self.p_BC, dtype=float)
        if R.shape != (3, 3) or p.shape != (3,) or not (np.isfinite(R).all() and np.isfinite(p).all()):
            raise ValueError("camera extrinsics: R_BC must be 3 x 3 and p_BC 3 finite values")
        if np.abs(R.T @ R - np.eye(3)).max() > 1e-6 or np.linalg.det(R) < 0:
            raise ValueError("camera extrinsics: R_BC is not a rotation")
        object.__setattr__(self, "R_BC", R)
        object.__setattr__(self, "p_BC", p)

    @classmethod
    def from_fovy(cls, width: int, height: int, fovy_deg: float, R_BC=None, p_BC=None) -> PinholeCamera:
        """Square pixels, the principal point at the image centre, vertical field of view ``fovy_deg``."""
        if not (1.0 <= fovy_deg <= 170.0):
            raise ValueError(f"vertical field of view {fovy_deg} deg is outside 1-170")
        f = 0.5 * height / np.tan(np.radians(fovy_deg) / 2)
        return cls(
            width,
            height,
            f,
            f,
            (width - 1) / 2,
            (height - 1) / 2,
            np.eye(3) if R_BC is None else R_BC,
            np.zeros(3) if p_BC is None else p_BC,
        )

    @property
    def matrix(self) -> np.ndarray:
        """The intrinsic matrix K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class TagDetection:
    """One tag seen in one image, in the base frame.

    ``p_B``: the tag's centre [m]; ``R_B``: its axes (columns; z out of the tag); ``covariance``:
    6 × 6 over (position [m], rotation [rad]), base axes; ``range_m``: distance from the camera;
    ``reprojection_px``: RMS corner residual; ``corners_px``: the four corners in the image;
    ``normal_sigma_rad``: the normal's 1σ angle from the covariance; ``normal_known``: False when
    another pose fits the corners nearly as well with the normal elsewhere (the planar ambiguity)
    or the normal's σ is past the detector's ``max_normal_sigma_deg``: use the position only.
    """

    tag_id: int
    p_B: np.ndarray
    R_B: np.ndarray
    covariance: np.ndarray
    range_m: float
    reprojection_px: float
    corners_px: np.ndarray
    normal_sigma_rad: float = 0.0
    normal_known: bool = True

    @property
    def normal_B(self) -> np.ndarray:
        """The tag's normal into its surface (−z of the tag), base frame."""
        return -self.R_B[:, 2]


class TagDetector:
    """AprilTag 36h11 detection and pose on a camera's images.

    Args:
        camera: The camera's model.
        tag_sizes: Printed size (the black square's side) [m] of each tag id that may be used.
        pixel_sigma: Corner noise [px] for the covariance.
        max_reprojection_px: Largest RMS corner residual of a trusted detection.
        min_side_px: Smallest tag side in the image.
        border_px: Corners must lie this far inside the image.
        max_range_m: Farthest trusted detection.
        max_view_deg: Largest angle between the tag's normal and the line of sight.
        min_margin: Smallest decoding margin (AprilTag's ``decision_margin``) of a trusted tag.
        max_normal_sigma_deg: Largest 1σ normal angle of a detection whose normal is reported known.
    """

    def __init__(
        self,
        camera: PinholeCamera,
        tag_sizes: dict[int, float],
        pixel_sigma: float = 0.3,
        max_reprojection_px: float = 1.0,
        min_side_px: float = 12.0,
        border_px: float = 3.0,
        max_range_m: float = 6.0,
        max_view_deg: float = 70.0,
        min_margin: float = 30.0,
        max_normal_sigma_deg: float = 1.0,
    ) -> None:
        for tag_id, size in tag_sizes.items():
            if not (0 <= int(tag_id) < 587) or not (0.01 <= float(size) <= 2.0):
                raise ValueError(f"tag {tag_id}: id must be in 0-586 and its size in 0.01-2 m, got {size}")
        if not (pixel_sigma > 0 and max_reprojection_px > 0 and min_side_px > 0 and max_range_m > 0):
            raise ValueError("detector thresholds must be > 0")
        self.camera = camera
        self.tag_sizes = {int(k): float(v) for k, v in tag_sizes.items()}
        self.pixel_sigma, self.max_reprojection_px = pixel_sigma, max_reprojection_px
        self.min_side_px, self.border_px = min_side_px, border_px
        self.max_range_m, self.max_cos = max_range_m, float(np.cos(np.radians(max_view_deg)))
        self.min_margin = min_margin
        self.max_normal_sigma = float(np.radians(max_normal_sigma_deg))
        self._detector = _Detector(
            families="tag36h11", nthreads=1, quad_decimate=1.0, refine_edges=True, decode_sharpening=0.25
        )
        self._K, self._dist = camera.matrix, np.zeros(5)

    def detect(self, image: np.ndarray | None) -> tuple[list[TagDetection], list[str]]:
        """The trusted detections in an RGB (or grey) image, and the reasons for what was refused.

        A missing, wrongly sized or corrupted image gives no detection and its reason; so does a
        blank one (no contrast: a camera that delivers black frames).
        """
        gray, why = self._gray(image)
        if gray is None:
            return [], [why]
        found, refused = [], []
        for tag in self._detector.detect(gray):
            if tag.hamming > 0 or tag.decision_margin < self.min_margin:
                margin = f"hamming {tag.hamming}, margin {tag.decision_margin:.0f}"
                refused.append(f"tag {tag.tag_id}: uncertain code ({margin})")
                continue
            # AprilTag's corner order (top right, top left, bottom left, bottom right as printed)
            # to OpenCV's for the planar square (top left, top right, bottom right, bottom left)
            corners = np.asarray(tag.corners, dtype=np.float64)[[1, 0, 3, 2]]
            detection, reason = self._pose(int(tag.tag_id), corners)
            if detection is None:
                refused.append(f"tag {tag.tag_id}: {reason}")
            else:
                found.append(detection)
        return found, refused

    # ---------------------------------------------------------------- pieces
    def _solve(self, obj: np.ndarray, corners: np.ndarray):
        """(rvec, tvec, RMS residual [px], projection Jacobian) of the best pose, or None.

        Candidates: both planar solutions (IPPE) and the iterative solver's, each refined by
        Levenberg-Marquardt on the reprojection error; the one that fits the corners best wins.
        IPPE alone left 0.2 px where the refined pose leaves 0.04 px on rendered tags, and can
        fail on a fronto-parallel tag at the image centre.
        """
        K, dist = self._K, self._dist
        candidates = []
        n, rvecs, tvecs, _ = cv2.solvePnPGeneric(obj, corners, K, dist, flags=cv2.SOLVEPNP_IPPE_SQUARE)
        candidates += [(r, t) for r, t in zip(rvecs[:n], tvecs[:n], strict=True)]
        ok, r, t = cv2.solvePnP(obj, corners, K, dist, flags=cv2.SOLVEPNP_ITERATIVE)
        if ok:
            candidates.append((r, t))
        best, fits = None, []
        for r, t in candidates:
            r, t = cv2.solvePnPRefineLM(obj, corners, K, dist, r.copy(), t.copy())
            if not (np.isfinite(r).all() and np.isfinite(t).all()) or t[2, 0] <= 0:
                continue
            projected, jac = cv2.projectPoints(obj, r, t, K, dist)
            residual = float(np.sqrt(np.mean(np.sum((projected.reshape(4, 2) - corners) ** 2, axis=1))))
            fits.append((residual, cv2.Rodrigues(r)[0][:, 2]))
            if best is None or residual < best[2]:
                best = (r, t, residual, jac)
        if best is None:
            return None
        # another pose that fits nearly as well with the tag's normal elsewhere: the planar
        # ambiguity of a small or fronto-parallel tag (its normal is then not known)
        z_best = cv2.Rodrigues(best[0])[0][:, 2]
        rivals = [res for res, z in fits if float(z @ z_best) < np.cos(np.radians(3.0))]
        ambiguous = bool(rivals) and min(rivals) < max(2.0 * best[2], best[2] + 0.2)
        return best + (ambiguous,)

    def _gray(self, image) -> tuple[np.ndarray | None, str]:
        cam = self.camera
        if image is None:
            return None, "no camera frame"
        image = np.asarray(image)
        if image.dtype != np.uint8 or image.shape[:2] != (cam.height, cam.width):
            expected = f"({cam.height}, {cam.width}[, 3]) uint8"
            return None, f"camera frame is {image.shape} {image.dtype}, expected {expected}"
        if image.ndim == 3 and image.shape[2] == 3:
            gray = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
        elif image.ndim == 2:
            gray = image
        else:
            return (
                None,
                f"camera frame has {image.shape[2] if image.ndim == 3 else '?'} channels, expected 1 or 3",
            )
        if int(gray.max()) - int(gray.min()) < 20:
            return None, "camera frame has no contrast (black, white or blank)"
        return gray, ""

    def _pose(self, tag_id: int, corners: np.ndarray) -> tuple[TagDetection | None, str]:
        cam = self.camera
        size = self.tag_sizes.get(tag_id)
        if size is None:
            return None, "unknown id (no known size)"
        b = self.border_px
        inside = (corners[:, 0] >= b) & (corners[:, 0] <= cam.width - 1 - b)
        inside &= (corners[:, 1] >= b) & (corners[:, 1] <= cam.height - 1 - b)
        if not inside.all():
            return None, "at the image border"
        side = float(np.min(np.linalg.norm(corners - np.roll(corners, 1, axis=0), axis=1)))
        if side < self.min_side_px:
            return None, f"too small ({side:.1f} px side)"
        h = size / 2
        obj = np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])
        pose = self._solve(obj, corners)
        if pose is None:
            return None, "no pose in front of the camera"
        rvec, tvec, residual, jac, ambiguous = pose
        if residual > self.max_reprojection_px:
            return None, f"corners do not fit a {size * 100:.1f} cm square ({residual:.2f} px RMS)"
        R_CT, _ = cv2.Rodrigues(rvec)
        p_CT = tvec.reshape(3)
        rng = float(np.linalg.norm(p_CT))
        if rng > self.max_range_m:
            return None, f"too far ({rng:.2f} m)"
        if float(-R_CT[:, 2] @ (p_CT / rng)) < self.max_cos:  # the tag's normal into it vs the line of sight
            return None, "seen too obliquely"
        J = jac[:, 0:6]  # ∂corners/∂(rvec, tvec)
        info = J.T @ J
        try:
            if not np.isfinite(info).all() or np.linalg.cond(info) > 1e12:
                return None, "pose not observable from its corners"
        except np.linalg.LinAlgError:
            return None, "pose not observable from its corners"
        cov_C = self.pixel_sigma**2 * np.linalg.inv(info)
        R = cam.R_BC
        # the rotation vector's covariance as a rotation in the camera's axes (R(r + δr) ≈
        # exp([J_l δr]×) R(r), J_l the left Jacobian of SO(3)): a tag facing the camera has
        # |r| near π, where δr itself is no rotation about the camera's axes
        Jl = _left_jacobian(rvec.reshape(3))
        cov = np.zeros((6, 6))
        cov[0:3, 0:3] = R @ cov_C[3:6, 3:6] @ R.T  # position
        cov[3:6, 3:6] = R @ Jl @ cov_C[0:3, 0:3] @ Jl.T @ R.T  # rotation, base axes (left)
        cov[0:3, 3:6] = R @ cov_C[3:6, 0:3] @ Jl.T @ R.T
        cov[3:6, 0:3] = cov[0:3, 3:6].T
        p_B = cam.p_BC + R @ p_CT
        R_BT = R @ R_CT
        # the normal's 1σ angle: the rotation covariance across the normal (x, y of the tag)
        cov_rot_T = R_BT.T @ cov[3:6, 3:6] @ R_BT
        normal_sigma = float(np.sqrt(max(np.linalg.eigvalsh(cov_rot_T[0:2, 0:2]).max(), 0.0)))
        normal_known = not ambiguous and normal_sigma <= self.max_normal_sigma
        return TagDetection(tag_id, p_B, R_BT, cov, rng, residual, corners, normal_sigma, normal_known), ""


def _left_jacobian(r: np.ndarray) -> np.ndarray:
    """SO(3)'s left Jacobian at the rotation vector r."""
    theta = float(np.linalg.norm(r))
    K = np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])
    if theta < 1e-8:
        return np.eye(3) + 0.5 * K
    return np.eye(3) + (1 - np.cos(theta)) / theta**2 * K + (theta - np.sin(theta)) / theta**3 * K @ K
