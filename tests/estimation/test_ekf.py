"""The Bloesch et al. (2013) leg-kinematics + IMU EKF against the simulator's true state."""

import types

import numpy as np
import pytest

from pronghorn import _core
from pronghorn.control import core_model, make_controller
from pronghorn.estimation import EkfParams, LeggedEkf
from pronghorn.model.mjcf import SimContactSettings
from pronghorn.runner import build_params
from pronghorn.scenarios import get_scenario
from pronghorn.scenarios.base import Context
from pronghorn.sim.sensors import SensorReading, SensorSuite
from pronghorn.sim.world import Simulator

CONTROL_RATE = 400.0


def _quat_to_matrix(quat):
    x, y, z, w = quat / np.linalg.norm(quat)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def _rpy_error(R_true, R_est):
    """Small-angle rotation vector of R_est R_trueᵀ (world axes: ≈ roll, pitch, yaw errors near upright)."""
    E = R_est @ R_true.T
    angle_axis = np.array([E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]]) / 2.0
    return angle_axis


def _run_stand(robot, duration=4.0, seed=0):
    """Closed loop on the true state; the EKF runs alongside on the sensor readings."""
    scenario = get_scenario("stand")
    params = build_params(scenario, [("stand.push_n", "60"), ("stand.push_s", "0.2")])
    np.random.seed(seed)
    n_sub = max(1, int(np.ceil(1.0 / (CONTROL_RATE * params["sim.timestep"]) - 1e-9)))
    dt_sim = 1.0 / (CONTROL_RATE * n_sub)
    contact = SimContactSettings(
        timestep=dt_sim, noslip_iterations=params["sim.noslip_iterations"], friction=params["sim.friction"]
    )
    sim = Simulator(robot, scenario.scene(params), contact)
    ctrl = make_controller(
        robot,
        CONTROL_RATE,
        mode=params["controller.mode"],
        mu=params["controller.mu"],
        rolling=params["controller.rolling_contacts"],
    )
    kin = _core.Kinematics(core_model(robot))
    io = types.SimpleNamespace(sim=sim)  # the scenario reads its simulator (push) through ctx.sim
    ctx = Context(robot=robot, io=io, ctrl=ctrl, kin=kin, params=params, control_rate=CONTROL_RATE)
    q0, v0 = scenario.initial_state(ctx)
    sim.set_state(q0, v0)
    scenario.setup(ctx)
    sensors = SensorSuite(sim, seed=seed)
    ekf = LeggedEkf(robot)  # its own Kinematics: the controller's must not be clobbered
    ekf.reset(q0, v0)
    sensors.read()  # starts the bias random walk clock
    contacts = [True] * len(robot.feet)
    true_q, true_v, est_q, est_v = [], [], [], []
    for _ in range(int(round(duration * CONTROL_RATE))):
        q, v = sim.state()
        scenario.update(ctx, sim.time, q, v)
        ctrl.compute(q, v)
        sim.apply(ctrl.tau)
        sim.step(n_sub)
        ekf.step(sensors.read(), contacts, 1.0 / CONTROL_RATE)
        qt, vt = sim.state()
        qe, ve = ekf.state()
        true_q.append(qt)
        true_v.append(vt)
        est_q.append(qe)
        est_v.append(ve)
    return ekf, sim, np.array(true_q), np.array(true_v), np.array(est_q), np.array(est_v)


def test_imu_offset_matches_the_simulator(robot):
    sim = Simulator(robot)
    site = sim.model.site("imu")
    assert sim.model.site_bodyid[site.id] == sim.base_body
    np.testing.assert_allclose(sim.model.site_pos[site.id], robot.imu_offset)
    assert EkfParams().imu_offset is None  # the filter takes the description's offset
    np.testing.assert_allclose(sim.model.site_quat[site.id], [1, 0, 0, 0])


def test_tracks_true_state_in_stand_with_push(robot):
    ekf, sim, tq, tv, eq, ev = _run_stand(robot)
    assert sim.time == pytest.approx(4.0)
    drift = np.linalg.norm(eq[-1, 0:3] - tq[-1, 0:3])
    rot = np.array(
        [
            _rpy_error(_quat_to_matrix(a), _quat_to_matrix(b))
            for a, b in zip(tq[:, 3:7], eq[:, 3:7], strict=True)
        ]
    )
    # base-frame velocities compared in world axes (both rotated by their own orientation)
    vel_err = np.array(
        [
            _quat_to_matrix(b) @ ve[0:3] - _quat_to_matrix(a) @ vt[0:3]
            for a, b, vt, ve in zip(tq[:, 3:7], eq[:, 3:7], tv, ev, strict=True)
        ]
    )
    vel_rms = np.sqrt(np.mean(np.sum(vel_err**2, axis=1)))
    assert drift < 0.03
    assert np.max(np.abs(rot[:, 0:2])) < 0.02
    assert abs(rot[-1, 2]) < 0.03
    assert vel_rms < 0.05
    # the push did move the robot, so the test is not trivially a robot at rest
    assert np.max(np.linalg.norm(tv[:, 0:3], axis=1)) > 0.05
    # the filter is consistent enough to keep a symmetric positive-definite covariance
    P = ekf.covariance
    np.testing.assert_allclose(P, P.T, atol=1e-12)
    assert np.all(np.linalg.eigvalsh(P) > 0.0)


def _reading(acc=(0.0, 0.0, 9.81), gyro=(0.0, 0.0, 0.0), q_j=None, nj=12):
    return SensorReading(
        t=0.0,
        acc=np.array(acc, dtype=float),
        gyro=np.array(gyro, dtype=float),
        q_j=np.zeros(nj) if q_j is None else np.asarray(q_j, dtype=float),
        qd_j=np.zeros(nj),
        tau_j=np.zeros(nj),
    )


def _initial_state(robot):
    q = np.zeros(19)
    q[0:3] = [0.3, -0.1, 0.55]
    q[3:7] = [0.0, 0.0, np.sin(0.2), np.cos(0.2)]  # yawed by 0.4 rad
    q[7:] = robot.q_stand
    return q, np.zeros(18)


def test_bad_input_raises_and_leaves_state_unchanged(robot):
    ekf = LeggedEkf(robot)
    q0, v0 = _initial_state(robot)
    ekf.reset(q0, v0)
    ekf.step(_reading(q_j=robot.q_stand), [True] * 4, 0.0025)
    q1, v1 = ekf.state()
    P1 = ekf.covariance
    bad = [
        (_reading(acc=(np.nan, 0.0, 9.81), q_j=robot.q_stand), [True] * 4, 0.0025),
        (_reading(gyro=(0.0, np.inf, 0.0), q_j=robot.q_stand), [True] * 4, 0.0025),
        (_reading(q_j=np.zeros(11), nj=11), [True] * 4, 0.0025),
        (_reading(q_j=robot.q_stand), [True] * 3, 0.0025),
        (_reading(q_j=robot.q_stand), [True] * 4, float("nan")),
        (_reading(q_j=robot.q_stand), [True] * 4, -0.0025),
    ]
    for reading, contacts, dt in bad:
        with pytest.raises(ValueError):
            ekf.step(reading, contacts, dt)
        q, v = ekf.state()
        np.testing.assert_array_equal(q, q1)
        np.testing.assert_array_equal(v, v1)
        np.testing.assert_array_equal(ekf.covariance, P1)
    with pytest.raises(ValueError):
        ekf.reset(np.full(19, np.nan), v0)
    with pytest.raises(ValueError):
        ekf.reset(q0, np.zeros(17))
    np.testing.assert_array_equal(ekf.state()[0], q1)
    with pytest.raises(ValueError):
        LeggedEkf(robot).step(_reading(q_j=robot.q_stand), [True] * 4, 0.0025)  # before reset


def test_pure_prediction_at_rest_stays_put(robot):
    ekf = LeggedEkf(robot)
    q0, v0 = _initial_state(robot)
    ekf.reset(q0, v0)
    for _ in range(400):
        ekf.step(_reading(q_j=robot.q_stand), [False] * 4, 0.0025)
    q, v = ekf.state()
    np.testing.assert_allclose(q[0:3], q0[0:3], atol=1e-9)
    np.testing.assert_allclose(abs(np.dot(q[3:7], q0[3:7])), 1.0, atol=1e-12)
    np.testing.assert_allclose(q[7:], robot.q_stand)
    np.testing.assert_allclose(v, 0.0, atol=1e-9)
    np.testing.assert_allclose(ekf.bias_acc, 0.0)
    np.testing.assert_allclose(ekf.bias_gyro, 0.0)
    # without contacts the feet are unconstrained: their variance grows, the base's too
    P = ekf.covariance
    assert np.all(np.diag(P)[9:21] > 1.0)
    assert np.all(np.diag(P)[3:6] > np.diag(EkfParams().init_pos_std ** 2 * np.ones(3)))
