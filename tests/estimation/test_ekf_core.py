"""The C++ LeggedEkf against the NumPy ReferenceEkf (the oracle), and its input checks."""

import numpy as np
import pytest

from pronghorn import _core
from pronghorn.control import core_model
from pronghorn.estimation import EkfParams, LeggedEkf
from pronghorn.estimation.ekf_reference import ReferenceEkf
from pronghorn.sim.sensors import SensorReading

DT = 0.0025
# (stance flags, steps): four legs, trot diagonals, flight, and single swing legs
CONTACT_PHASES = [
    ([True, True, True, True], 60),
    ([True, False, False, True], 50),
    ([True, True, True, True], 20),
    ([False, True, True, False], 50),
    ([False, False, False, False], 15),
    ([True, True, True, False], 40),
    ([False, True, True, True], 40),
    ([True, True, True, True], 55),
]


def _readings(robot, seed=1):
    """Synthetic sensor readings: swinging joints, a turning, accelerating base, noise."""
    rng = np.random.default_rng(seed)
    q_stand = np.asarray(robot.q_stand, dtype=float)
    phase = rng.uniform(0.0, 2.0 * np.pi, 12)
    k = 0
    for contacts, n in CONTACT_PHASES:
        for _ in range(n):
            t = k * DT
            arg = 2.0 * np.pi * 1.5 * t + phase
            q_j = q_stand + 0.15 * np.sin(arg)
            qd_j = 0.15 * 2.0 * np.pi * 1.5 * np.cos(arg) + 0.01 * rng.standard_normal(12)
            acc = np.array([0.3 * np.sin(3 * t), -0.2 * np.cos(2 * t), 9.81 + 0.5 * np.sin(5 * t)])
            gyro = np.array([0.2 * np.sin(4 * t), 0.1 * np.cos(3 * t), 0.3])
            reading = SensorReading(
                t=t,
                acc=acc + 0.05 * rng.standard_normal(3),
                gyro=gyro + 0.005 * rng.standard_normal(3),
                q_j=q_j,
                qd_j=qd_j,
                tau_j=np.zeros(12),
            )
            yield reading, contacts
            k += 1


def _initial_state(robot):
    q = np.zeros(19)
    q[0:3] = [0.3, -0.1, 0.55]
    quat = np.array([0.02, -0.01, np.sin(0.2), np.cos(0.2)])
    q[3:7] = quat / np.linalg.norm(quat)
    q[7:] = robot.q_stand
    v = np.zeros(18)
    v[0:3] = [0.2, 0.05, 0.0]
    v[3:6] = [0.01, 0.02, 0.3]
    return q, v


def _rel(a, b):
    """Largest error relative to max(|b|, 1) (states are O(1) in SI units)."""
    return float(np.max(np.abs(a - b) / np.maximum(np.abs(b), 1.0)))


@pytest.mark.parametrize("rolling", [True, False])
def test_core_filter_matches_the_numpy_reference(robot, rolling):
    params = EkfParams(rolling_feet=rolling)
    fast, ref = LeggedEkf(robot, params=params), ReferenceEkf(robot, params=params)
    q0, v0 = _initial_state(robot)
    fast.reset(q0, v0)
    ref.reset(q0, v0)
    feet0 = ref.feet_W
    worst_state, worst_cov, steps = 0.0, 0.0, 0
    for reading, contacts in _readings(robot):
        fast.step(reading, contacts, DT)
        ref.step(reading, contacts, DT)
        (qa, va), (qb, vb) = fast.state(), ref.state()
        worst_state = max(
            worst_state,
            _rel(qa, qb),
            _rel(va, vb),
            _rel(fast.feet_W, ref.feet_W),
            _rel(fast.p_W, ref.p_W),
            _rel(fast.v_W, ref.v_W),
            _rel(fast.R_WB, ref.R_WB),
            _rel(fast.bias_acc, ref.bias_acc),
            _rel(fast.bias_gyro, ref.bias_gyro),
        )
        # covariance entries relative to their scale √(P_ii P_jj): swing-foot variances grow
        # to O(10 m²) while the base's stay O(1e-6)
        Pa, Pb = fast.covariance, ref.covariance
        scale = np.sqrt(np.outer(np.diag(Pb), np.diag(Pb)))
        worst_cov = max(worst_cov, float(np.max(np.abs(Pa - Pb) / scale)))
        steps += 1
    assert steps == sum(n for _, n in CONTACT_PHASES)
    assert worst_state < 1e-8
    assert worst_cov < 1e-8
    # the run is not trivial: the biases were estimated and the feet moved
    assert np.linalg.norm(ref.bias_acc) > 1e-3
    assert np.max(np.abs(ref.feet_W - feet0)) > 0.1


def test_inputs_that_are_not_float_arrays_give_the_same_step(robot):
    q0, v0 = _initial_state(robot)
    a, b = LeggedEkf(robot), LeggedEkf(robot)
    a.reset(q0, v0)
    b.reset(list(q0), list(v0))
    reading, _ = next(_readings(robot))
    as_lists = SensorReading(
        t=0.0,
        acc=list(reading.acc),
        gyro=tuple(reading.gyro),
        q_j=list(reading.q_j),
        qd_j=reading.qd_j[::-1].copy()[::-1],  # non-contiguous view
        tau_j=np.zeros(12),
    )
    a.step(reading, [True, False, True, True], DT)
    b.step(as_lists, np.array([1, 0, 1, 1], dtype=bool), np.float32(DT))
    np.testing.assert_allclose(a.covariance, b.covariance, rtol=1e-6)  # dt through float32
    np.testing.assert_allclose(a.state()[0], b.state()[0], rtol=1e-9)


def test_kin_argument_and_parameters(robot):
    q0, v0 = _initial_state(robot)
    kin = _core.Kinematics(core_model(robot))
    a, b = LeggedEkf(robot, kin=kin), LeggedEkf(robot)
    a.reset(q0, v0)
    b.reset(q0, v0)
    np.testing.assert_array_equal(a.feet_W, b.feet_W)
    np.testing.assert_allclose(a.state()[0], q0, atol=1e-15)
    np.testing.assert_allclose(a.state()[1], v0, atol=1e-15)
    P0 = np.diag(a.covariance)
    p = EkfParams()
    np.testing.assert_allclose(P0[21:24], p.init_acc_bias_std**2)
    # a custom IMU offset reaches the core: the IMU point, not the base, carries the state
    c = LeggedEkf(robot, params=EkfParams(imu_offset=(0.0, 0.0, 0.0)))
    c.reset(q0, v0)
    np.testing.assert_allclose(c.p_W, q0[0:3])
    with pytest.raises(ValueError):
        EkfParams(acc_noise=-1.0)
    with pytest.raises(ValueError):
        EkfParams(imu_offset=(0.0, 1.0))
    bad = _core.EkfParams()
    bad.foot_noise_swing = float("nan")
    assert "foot_noise_swing" in bad.validate()
    feet = [f.name for f in robot.feet]
    with pytest.raises(ValueError, match="foot_noise_swing"):
        _core.LeggedEkf(core_model(robot), feet, [0.03] * 4, bad)
    with pytest.raises(ValueError, match="unknown foot frame"):
        _core.LeggedEkf(core_model(robot), feet[:3] + ["nose"], [0.03] * 4)


def _snapshot(ekf):
    q, v = ekf.state()
    return [q, v, ekf.covariance, ekf.feet_W, ekf.bias_acc, ekf.bias_gyro, ekf.p_W, ekf.v_W, ekf.R_WB]


def test_bad_input_is_rejected_and_leaves_the_core_state_unchanged(robot):
    ekf = LeggedEkf(robot)
    q0, v0 = _initial_state(robot)
    ekf.reset(q0, v0)
    readings = _readings(robot)
    for _ in range(30):
        reading, contacts = next(readings)
        ekf.step(reading, contacts, DT)
    before = _snapshot(ekf)
    good, _ = next(readings)

    def with_(**kw):
        fields = dict(t=0.0, acc=good.acc, gyro=good.gyro, q_j=good.q_j, qd_j=good.qd_j, tau_j=good.tau_j)
        fields.update(kw)
        return SensorReading(**fields)

    nan3 = np.array([0.0, np.nan, 0.0])
    bad = [
        (with_(acc=nan3), [True] * 4, DT),
        (with_(gyro=np.array([np.inf, 0.0, 0.0])), [True] * 4, DT),
        (with_(q_j=np.full(12, np.nan)), [True] * 4, DT),
        (with_(qd_j=np.r_[good.qd_j[:11], np.inf]), [True] * 4, DT),
        (with_(acc=np.zeros(4)), [True] * 4, DT),
        (with_(acc=None), [True] * 4, DT),
        (with_(acc=np.zeros((3, 1))), [True] * 4, DT),
        (with_(q_j=good.q_j[:11]), [True] * 4, DT),
        (with_(qd_j="twelve"), [True] * 4, DT),
        (object(), [True] * 4, DT),
        (good, [True] * 5, DT),
        (good, "TTTT", DT),
        (good, 4, DT),
        (good, [True] * 4, 0.0),
        (good, [True] * 4, 1.5),
        (good, [True] * 4, float("inf")),
        (good, [True] * 4, "soon"),
        (good, [True] * 4, None),
        # finite but absurd: the covariance overflows and the core reports divergence
        (with_(acc=np.array([1e200, 0.0, 0.0])), [True] * 4, DT),
    ]
    for reading, contacts, dt in bad:
        with pytest.raises(ValueError):
            ekf.step(reading, contacts, dt)
        for x, y in zip(_snapshot(ekf), before, strict=True):
            np.testing.assert_array_equal(x, y)
    with pytest.raises(ValueError):
        ekf.reset(np.r_[q0[:3], 0.0, 0.0, 0.0, 0.0, q0[7:]], v0)  # zero quaternion
    with pytest.raises(ValueError):
        ekf.reset(q0[:18], v0)
    for x, y in zip(_snapshot(ekf), before, strict=True):
        np.testing.assert_array_equal(x, y)
    ekf.step(good, [True] * 4, DT)  # and it goes on
    with pytest.raises(ValueError, match="reset"):
        LeggedEkf(robot).step(good, [True] * 4, DT)
