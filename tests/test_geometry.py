"""pronghorn.geometry (NumPy only, for the robot program) against MuJoCo's own conversions."""

import mujoco
import numpy as np

from pronghorn.geometry import quat_matrix, quat_xyzw, rot_exp, rot_log


def _rotations(n, seed=0):
    rng = np.random.default_rng(seed)
    for i in range(n):
        q = rng.normal(size=4)
        if i % 3 == 0:  # near the identity and near half turns: the branches of the conversion
            q = np.eye(4)[i % 4] + 1e-4 * rng.normal(size=4)
        q /= np.linalg.norm(q)
        R = np.empty(9)
        mujoco.mju_quat2Mat(R, q)
        yield q, R.reshape(3, 3)


def test_quat_xyzw_is_mujocos_mat2quat_bitwise():
    for _, R in _rotations(3000):
        wxyz = np.empty(4)
        mujoco.mju_mat2Quat(wxyz, R.reshape(9))
        assert np.array_equal(quat_xyzw(R), wxyz[[1, 2, 3, 0]])


def test_quat_matrix_rot_log_rot_exp_round_trip():
    for q, R in _rotations(500, seed=1):
        xyzw = q[[1, 2, 3, 0]]
        assert np.allclose(quat_matrix(xyzw), R, atol=1e-12)
        assert np.allclose(rot_exp(rot_log(R)), R, atol=1e-9)
    assert np.allclose(rot_log(rot_exp(np.array([0.3, -0.2, 0.1]))), [0.3, -0.2, 0.1], atol=1e-12)


def test_stacked_rotations_match_the_single_ones():
    """``rot_logs`` = ``rot_log`` row by row; ``wxyz_matrices`` = MuJoCo's ``mju_quat2Mat``."""
    import mujoco

    from pronghorn.geometry import rot_exp, rot_log, rot_logs, wxyz_matrices

    rng = np.random.default_rng(4)
    w = rng.normal(size=(300, 3))
    w *= rng.uniform(0.0, 3.0, size=(300, 1)) / np.linalg.norm(w, axis=1, keepdims=True)
    w[0] = 0.0  # the identity: the small-angle branch
    Rs = np.array([rot_exp(x) for x in w])
    np.testing.assert_allclose(rot_logs(Rs), np.array([rot_log(R) for R in Rs]), atol=1e-14)
    quats = rng.normal(size=(50, 4))
    quats /= np.linalg.norm(quats, axis=1, keepdims=True)
    M = np.empty(9)
    for q, R in zip(quats, wxyz_matrices(quats), strict=True):
        mujoco.mju_quat2Mat(M, q)
        np.testing.assert_allclose(R, M.reshape(3, 3), atol=1e-15)
