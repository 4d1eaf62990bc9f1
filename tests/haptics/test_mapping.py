"""The haptic mapping: clutch, scaling, workspace and force bounds, rate limits, bad samples, feedback."""

import numpy as np
import pytest

from pronghorn.haptics import DeviceState, HapticMapping, KeyboardDevice, MappingParams, ScriptedDevice

HIP = np.array([0.3, 0.2, 0.5])
FOOT = np.array([0.35, 0.2, 0.05])  # 0.45 m below the hip, in reach
I3 = np.eye(3)


def sample(t, pos, engaged=True, quat=(0.0, 0.0, 0.0, 1.0)):
    return DeviceState(t, np.asarray(pos, dtype=float), np.asarray(quat, dtype=float), (engaged,))


def mapping(**kw):
    return HapticMapping(MappingParams(**kw), FOOT, I3, device_limit_n=10.0)


def settle(m, pos, t0=0.0, n=400, dt=0.0025, foot=None, engaged=True, start=None):
    """n samples; the device moves from ``start`` (default: where it is) to ``pos`` over the first half."""
    r = None
    pos = np.asarray(pos, dtype=float)
    start = pos if start is None else np.asarray(start, dtype=float)
    for k in range(n):
        t = t0 + k * dt
        x = start + min(1.0, 2.0 * k / n) * (pos - start)
        r = m.update(sample(t, x, engaged), t, FOOT if foot is None else foot, HIP, I3)
    return r


def test_engaged_motion_is_scaled_and_released_motion_is_not_followed():
    m = mapping(scale=0.5)
    settle(m, [0.0, 0.0, 0.0], n=2)  # engage at the device origin
    r = settle(m, [0.04, 0.0, 0.0], t0=0.01, start=[0.0, 0.0, 0.0])
    np.testing.assert_allclose(r.position, FOOT + [0.02, 0.0, 0.0], atol=1e-9)
    # released: the device moves back, the target stays
    r = settle(m, [0.0, 0.0, 0.0], t0=2.0, engaged=False, start=[0.04, 0.0, 0.0])
    np.testing.assert_allclose(r.position, FOOT + [0.02, 0.0, 0.0], atol=1e-9)
    # re-engaged at the origin (the clutch): moving again continues from the held target
    r = settle(m, [0.0, 0.02, 0.0], t0=4.0, foot=FOOT + [0.02, 0.0, 0.0], start=[0.0, 0.0, 0.0])
    np.testing.assert_allclose(r.position, FOOT + [0.02, 0.01, 0.0], atol=1e-9)


def test_the_target_moves_at_the_rate_limit():
    m = mapping(max_speed_mps=0.1, max_jump_m=1.0)
    m.update(sample(0.0, [0.0, 0.0, 0.0]), 0.0, FOOT, HIP, I3)
    r = m.update(sample(0.01, [0.05, 0.0, 0.0]), 0.01, FOOT, HIP, I3)
    assert np.linalg.norm(r.position - FOOT) == pytest.approx(0.1 * 0.01)
    assert "rate limit" in r.reasons


def test_a_jump_is_rejected_until_the_operator_re_engages():
    m = mapping(max_jump_m=0.03)
    settle(m, [0.0, 0.0, 0.0], n=2)
    r = m.update(sample(0.1, [0.2, 0.0, 0.0]), 0.1, FOOT, HIP, I3)
    assert any("jump" in why for why in r.reasons) and not r.engaged
    r = settle(m, [0.21, 0.0, 0.0], t0=0.2)  # still held after the jump: not followed
    np.testing.assert_allclose(r.position, FOOT, atol=1e-12)
    settle(m, [0.21, 0.0, 0.0], t0=2.0, n=2, engaged=False)  # release ...
    settle(m, [0.21, 0.0, 0.0], t0=2.1, n=2)  # ... and re-engage there
    r = settle(m, [0.22, 0.0, 0.0], t0=2.2, start=[0.21, 0.0, 0.0])
    np.testing.assert_allclose(r.position, FOOT + [0.01, 0.0, 0.0], atol=1e-9)


@pytest.mark.parametrize(
    "pos, quat, why",
    [
        ([np.nan, 0.0, 0.0], (0, 0, 0, 1), "NaN"),
        ([0.0, np.inf, 0.0], (0, 0, 0, 1), "NaN"),
        ([0.0, 0.0, 0.0], (0, 0, 0, 2.0), "unit"),
        ([0.0, 0.0, 0.0], (0, 0, np.nan, 1.0), "NaN"),
    ],
)
def test_bad_samples_are_rejected_and_change_nothing(pos, quat, why):
    m = mapping()
    settle(m, [0.0, 0.0, 0.0], n=2)
    r = m.update(sample(0.1, pos, quat=quat), 0.1, FOOT, HIP, I3)
    assert any(why in reason for reason in r.reasons)
    np.testing.assert_allclose(r.position, FOOT)
    np.testing.assert_allclose(r.rotation, I3)


def test_targets_stay_in_the_reach_and_the_box():
    m = mapping(max_offset_m=5.0, max_jump_m=10.0, max_speed_mps=100.0)
    settle(m, [0.0, 0.0, 0.0], n=2)
    rng = np.random.default_rng(0)
    p = m.params
    for k in range(200):
        r = m.update(sample(0.01 * (k + 1), rng.uniform(-1.0, 1.0, 3)), 0.01 * (k + 1), FOOT, HIP, I3)
        rel = r.position - HIP
        assert p.reach_min_m - 1e-9 <= np.linalg.norm(rel) <= p.reach_max_m + 1e-9
        assert np.all(rel >= np.array(p.box_lo_m) - 1e-9) and np.all(rel <= np.array(p.box_hi_m) + 1e-9)


def test_the_force_bound_keeps_the_target_near_the_blocked_foot():
    """Against a wall the foot stops; the target may not run away from it (bounded push)."""
    m = mapping(max_offset_m=0.04)
    settle(m, [0.0, 0.0, 0.0], n=2)
    r = settle(m, [0.3, 0.0, 0.0], t0=0.01, n=800, start=[0.0, 0.0, 0.0])
    assert np.linalg.norm(r.position - FOOT) == pytest.approx(0.04, abs=1e-9)
    assert any("force bound" in why for why in r.reasons)


def test_rotation_follows_the_device_within_its_bound():
    m = mapping(max_rotation_rad=0.3, max_rate_rps=100.0)
    settle(m, [0.0, 0.0, 0.0], n=2)
    half = 0.2 / 2  # 0.2 rad about z
    for k in range(10):
        r = m.update(
            sample(0.1 + k * 0.01, [0, 0, 0], quat=(0, 0, np.sin(half), np.cos(half))),
            0.1 + k * 0.01,
            FOOT,
            HIP,
            I3,
        )
    assert np.arctan2(r.rotation[1, 0], r.rotation[0, 0]) == pytest.approx(0.2, abs=1e-9)
    half = 1.0 / 2  # 1 rad: beyond the 0.3 rad bound
    for k in range(10):
        r = m.update(
            sample(0.3 + k * 0.01, [0, 0, 0], quat=(0, 0, np.sin(half), np.cos(half))),
            0.3 + k * 0.01,
            FOOT,
            HIP,
            I3,
        )
    assert np.arctan2(r.rotation[1, 0], r.rotation[0, 0]) == pytest.approx(0.3, abs=1e-9)


def test_feedback_is_filtered_scaled_and_never_above_the_device_limit():
    m = mapping(force_scale=0.2, force_filter_hz=10.0)
    f = np.array([30.0, 0.0, 0.0])
    first = m.feedback(f, I3, 0.0025)
    assert 0.0 < first[0] < 0.2 * 30.0  # filtered: it builds up
    for _ in range(400):
        out = m.feedback(f, I3, 0.0025)
    np.testing.assert_allclose(out, 0.2 * f, rtol=1e-6)
    for _ in range(400):
        out = m.feedback(np.array([0.0, -500.0, 300.0]), I3, 0.0025)
        assert np.linalg.norm(out) <= 10.0 + 1e-12
    assert np.linalg.norm(out) == pytest.approx(10.0)
    np.testing.assert_allclose(m.feedback(np.array([np.nan, 0, 0]), I3, 0.0025), np.zeros(3))


def test_feedback_is_in_the_device_frame():
    m = mapping(force_scale=1.0, force_filter_hz=1e6)
    R = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # base yawed 90°
    out = m.feedback(np.array([0.0, 5.0, 0.0]), R, 0.0025)  # world +y is the base's +x
    np.testing.assert_allclose(out, [5.0, 0.0, 0.0], atol=1e-9)


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"scale": 0.0}, "scale"),
        ({"max_speed_mps": np.nan}, "max_speed"),
        ({"reach_min_m": 0.7}, "reach"),
        ({"box_lo_m": (0.5, 0.0, 0.0)}, "box"),
        ({"force_limit_n": -1.0}, "force_limit"),
    ],
)
def test_bad_parameters_are_refused(kw, match):
    with pytest.raises(ValueError, match=match):
        mapping(**kw)


def test_the_device_limit_caps_a_larger_configured_limit():
    m = HapticMapping(MappingParams(force_limit_n=50.0), FOOT, I3, device_limit_n=8.0)
    assert m.force_limit == 8.0


def test_scripted_and_keyboard_devices():
    clock = [0.0]
    dev = ScriptedDevice(lambda t: ([t, 0.0, 0.0], None, t > 0.5), lambda: clock[0], max_force_n=5.0)
    clock[0] = 1.0
    s = dev.read()
    assert s.position[0] == 1.0 and s.engaged
    dev.send_force(np.array([1.0, 2.0, 3.0]))
    assert dev.forces[-1][0] == 1.0
    with pytest.raises(ValueError):
        dev.send_force(np.array([np.nan, 0, 0]))
    kb = KeyboardDevice(lambda: clock[0], step_m=0.01)
    kb.press("w")
    kb.press("space")
    s = kb.read()
    assert s.position[0] == pytest.approx(0.01) and s.engaged
    assert kb.read() is None  # nothing new
    with pytest.raises(ValueError, match="unknown key"):
        kb.press("x")
