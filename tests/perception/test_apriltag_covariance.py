"""The tag detector's pose covariance (``TagDetector._pose``) against Monte Carlo.

A tag's four corners are projected exactly, Gaussian pixel noise of the detector's own σ is
added, and the detector's pose step is run on each noisy set. The empirical covariance of
(p_B, δθ), δθ = log(R_meas R_meanᵀ) (a rotation on the left, base axes), is compared with the
mean covariance the detector reported. The rotation block is OpenCV's rotation-vector covariance
through SO(3)'s left Jacobian; the naive ``R cov_rvec Rᵀ`` is shown to fail the same comparison
where the rotation vector's length is near π (a tag facing the camera), so the test can tell.
"""

from functools import cache

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pronghorn.perception.apriltag import PinholeCamera, TagDetector

TAG_ID, SIZE = 5, 0.16
N_SAMPLES = 1500  # σ of a variance estimate √(2/n) ≈ 3.7 %: well inside the 25 % tolerance
DIAG_TOL = 0.25
FROB_TOL = 0.3


def Rx(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def Ry(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


FACING = np.diag([1.0, -1.0, -1.0])  # the tag's z towards the camera
R_OPENCV_TO_ROBOT = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])  # optical z → base x
P_BC = np.array([0.5, 0.0, 0.01])

# (camera extrinsics, R_CT, p_CT, seed)
CASES = {
    # oblique: |rvec| ≈ 2.85
    "oblique": (None, None, FACING @ Ry(0.5) @ Rx(0.3), (0.1, -0.05, 1.5), 1),
    "oblique_robot_axes": (R_OPENCV_TO_ROBOT, P_BC, FACING @ Ry(0.5) @ Rx(0.3), (0.1, -0.05, 1.5), 2),
    # near head-on: |rvec| ≈ 3.09 (π − 0.05). At 0.8 m the tag is large enough (≈ 130 px) that
    # the planar ambiguity does not flip samples: at 1.5 m head-on the two IPPE solutions swap
    # between samples, the spread is bimodal and no linear covariance describes it (the detector
    # then reports the normal as not known)
    "head_on": (None, None, FACING @ Ry(0.1) @ Rx(0.05), (0.1, -0.05, 0.8), 3),
}


def object_points() -> np.ndarray:
    h = SIZE / 2
    return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])


def camera_of(R_BC, p_BC) -> PinholeCamera:
    return PinholeCamera.from_fovy(640, 480, 40, R_BC, p_BC)


def exact_corners(camera: PinholeCamera, R_CT: np.ndarray, p_CT) -> np.ndarray:
    rvec, _ = cv2.Rodrigues(R_CT)
    tvec = np.asarray(p_CT, dtype=float).reshape(3, 1)
    px, _ = cv2.projectPoints(object_points(), rvec, tvec, camera.matrix, np.zeros(5))
    return px.reshape(4, 2)


def naive_rotation_block(camera: PinholeCamera, sigma: float, R_B: np.ndarray, p_B: np.ndarray) -> np.ndarray:
    """``R_BC cov_rvec R_BCᵀ`` at a measured pose: the rotation vector's covariance taken for a
    rotation in the camera's axes (no left Jacobian), computed independently of the detector."""
    R = camera.R_BC
    R_CT, p_CT = R.T @ R_B, R.T @ (p_B - camera.p_BC)
    rvec, _ = cv2.Rodrigues(R_CT)
    _, jac = cv2.projectPoints(object_points(), rvec, p_CT.reshape(3, 1), camera.matrix, np.zeros(5))
    J = jac[:, 0:6]
    cov_rvec = sigma**2 * np.linalg.inv(J.T @ J)[0:3, 0:3]
    return R @ cov_rvec @ R.T


@cache
def monte_carlo(case: str) -> dict:
    R_BC, p_BC, R_CT, p_CT, seed = CASES[case]
    camera = camera_of(R_BC, p_BC)
    detector = TagDetector(camera, {TAG_ID: SIZE})
    corners = exact_corners(camera, R_CT, p_CT)
    rng = np.random.default_rng(seed)
    P, Rs, covs, naive = [], [], [], []
    for _ in range(N_SAMPLES):
        noisy = corners + rng.normal(0.0, detector.pixel_sigma, corners.shape)
        det, _why = detector._pose(TAG_ID, noisy)
        if det is None:
            continue
        P.append(det.p_B)
        Rs.append(det.R_B)
        covs.append(det.covariance)
        naive.append(naive_rotation_block(camera, detector.pixel_sigma, det.R_B, det.p_B))
    rots = Rotation.from_matrix(np.array(Rs))
    R_mean = rots.mean()
    dtheta = (rots * R_mean.inv()).as_rotvec()  # log(R_meas R_meanᵀ): on the left, base axes
    samples = np.hstack([np.array(P), dtheta])
    return {
        "camera": camera,
        "R_CT": R_CT,
        "p_CT": np.asarray(p_CT, dtype=float),
        "ok": len(P),
        "p_mean": samples[:, 0:3].mean(axis=0),
        "R_mean": R_mean.as_matrix(),
        "empirical": np.cov(samples.T),
        "reported": np.mean(covs, axis=0),
        "naive_rot": np.mean(naive, axis=0),
    }


def rel_frobenius(A: np.ndarray, B: np.ndarray) -> float:
    return float(np.linalg.norm(A - B) / np.linalg.norm(B))


@pytest.mark.parametrize("case", list(CASES))
def test_reported_covariance_matches_monte_carlo(case):
    mc = monte_carlo(case)
    assert mc["ok"] >= 0.95 * N_SAMPLES, f"only {mc['ok']} of {N_SAMPLES} noisy corner sets gave a pose"
    emp, rep = mc["empirical"], mc["reported"]
    cam = mc["camera"]
    # the estimate is unbiased to well within its spread
    np.testing.assert_allclose(mc["p_mean"], cam.p_BC + cam.R_BC @ mc["p_CT"], atol=1e-3)
    R_err = Rotation.from_matrix(mc["R_mean"] @ (cam.R_BC @ mc["R_CT"]).T).magnitude()
    assert R_err < np.radians(0.1), np.degrees(R_err)
    # each variance within 25 %
    ratio = np.diag(rep) / np.diag(emp)
    assert np.all(np.abs(ratio - 1.0) < DIAG_TOL), ratio
    # the rotation block's shape (its eigen-directions), not just its diagonal
    rot_err = rel_frobenius(rep[3:6, 3:6], emp[3:6, 3:6])
    assert rot_err < FROB_TOL, rot_err
    # the whole 6 × 6, cross terms included: the empirical covariance whitened by the reported
    # one is near the identity (generalised eigenvalues near 1 along every direction)
    eig = np.linalg.eigvals(np.linalg.solve(rep, emp))
    assert np.abs(eig.imag).max() < 1e-6
    assert np.all((eig.real > 0.75) & (eig.real < 1.33)), np.sort(eig.real)


def test_case_premises():
    """The head-on pose is the one near π, where a rotation vector is no rotation in the camera's axes."""
    norms = {case: float(np.linalg.norm(cv2.Rodrigues(CASES[case][2])[0])) for case in CASES}
    assert norms["head_on"] > 3.05
    assert 2.5 < norms["oblique"] < 3.0


@pytest.mark.parametrize("case", ["head_on", "oblique"])
def test_naive_rotation_covariance_fails_the_same_check(case):
    """Without the left Jacobian (``R cov_rvec Rᵀ``) the rotation block is far from the empirical
    one: the comparison above is sensitive to it."""
    mc = monte_carlo(case)
    emp = mc["empirical"][3:6, 3:6]
    naive = mc["naive_rot"]
    assert rel_frobenius(naive, emp) > FROB_TOL
    ratio = np.diag(naive) / np.diag(emp)
    assert np.any(np.abs(ratio - 1.0) > DIAG_TOL), ratio
    if case == "head_on":
        # near π the left Jacobian turns the perpendicular plane by about 90°: the naive block
        # swaps the poorly seen tilt with the well-seen turn about the optical axis
        assert rel_frobenius(naive, emp) > 1.0
        assert ratio.max() > 10.0


def test_extrinsics_rotate_the_covariance():
    """The same corners through a camera mounted with R_BC, p_BC: the pose and its covariance are the
    identity-mounted camera's, rotated (position and rotation blocks alike)."""
    R_CT, p_CT = CASES["oblique"][2], CASES["oblique"][3]
    cam_c = camera_of(None, None)
    cam_b = camera_of(R_OPENCV_TO_ROBOT, P_BC)
    corners = exact_corners(cam_c, R_CT, p_CT) + np.random.default_rng(7).normal(0.0, 0.3, (4, 2))
    det_c, _ = TagDetector(cam_c, {TAG_ID: SIZE})._pose(TAG_ID, corners)
    det_b, _ = TagDetector(cam_b, {TAG_ID: SIZE})._pose(TAG_ID, corners)
    assert det_c is not None and det_b is not None
    R = R_OPENCV_TO_ROBOT
    np.testing.assert_allclose(det_b.p_B, P_BC + R @ det_c.p_B, atol=1e-12)
    np.testing.assert_allclose(det_b.R_B, R @ det_c.R_B, atol=1e-12)
    T = np.kron(np.eye(2), R)
    np.testing.assert_allclose(det_b.covariance, T @ det_c.covariance @ T.T, rtol=1e-9, atol=1e-18)
    np.testing.assert_allclose(det_b.covariance, det_b.covariance.T, atol=1e-18)
    assert det_b.normal_sigma_rad == pytest.approx(det_c.normal_sigma_rad, rel=1e-9)
