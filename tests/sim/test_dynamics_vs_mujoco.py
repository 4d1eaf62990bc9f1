"""The controller's model and the simulated robot agree: M and h of the core vs MuJoCo."""

import mujoco
import numpy as np

from conftest import random_state
from pronghorn import _core
from pronghorn.sim import Simulator


def _mujoco_terms(sim, q, v):
    sim.set_state(q, v)
    m, d = sim.model, sim.data
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    return M, d.qfrc_bias.copy()


def _transform(sim, q, v):
    """T with v_mj = T v_pin, and the drift term M_mj Ṫ v_pin."""
    R = sim.base_rotation()
    T = np.zeros((18, 18))
    T[0:3, 0:3] = R
    T[3:6, 3:6] = np.eye(3)
    for i, dof in enumerate(sim._idx.dof):
        T[dof, 6 + i] = 1.0
    Tdot_v = np.zeros(18)
    Tdot_v[0:3] = R @ np.cross(v[3:6], v[0:3])
    return T, Tdot_v


def test_mass_matrix_and_bias_match_mujoco(robot, model):
    sim = Simulator(robot)
    kin = _core.Kinematics(model)
    rng = np.random.default_rng(0)
    for _ in range(10):
        q, v = random_state(robot, rng)
        kin.compute(q, v)
        M_pin, h_pin = kin.mass_matrix(), kin.nonlinear_effects()
        M_mj, h_mj = _mujoco_terms(sim, q, v)
        T, Tdot_v = _transform(sim, q, v)
        M_ref = T.T @ M_mj @ T
        h_ref = T.T @ (h_mj + M_mj @ Tdot_v)
        assert np.linalg.norm(M_pin - M_ref) / np.linalg.norm(M_ref) < 1e-6
        assert np.linalg.norm(h_pin - h_ref) / np.linalg.norm(h_ref) < 1e-6


def test_masses_agree(robot, model):
    sim = Simulator(robot)
    assert abs(sim.model.body_subtreemass[sim.base_body] - model.total_mass) < 1e-9
    assert abs(model.total_mass - 52.13485) < 1e-3


def test_contact_point_positions_agree(robot, model):
    sim = Simulator(robot)
    kin = _core.Kinematics(model)
    rng = np.random.default_rng(1)
    q, v = random_state(robot, rng)
    sim.set_state(q, v)
    kin.compute(q, v)
    for c in robot.contact_points:
        p, _ = kin.frame_pose(c.name)
        np.testing.assert_allclose(sim.site_position(c.name), p, atol=1e-9)


def test_state_round_trip(robot):
    sim = Simulator(robot)
    rng = np.random.default_rng(2)
    q, v = random_state(robot, rng)
    sim.set_state(q, v)
    q2, v2 = sim.state()
    if np.dot(q2[3:7], q[3:7]) < 0:
        q2[3:7] *= -1
    np.testing.assert_allclose(q2, q, atol=1e-12)
    np.testing.assert_allclose(v2, v, atol=1e-12)
