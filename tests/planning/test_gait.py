"""Gait schedules and swing trajectories keep their promises."""

import numpy as np
import pytest

from pronghorn.planning import GAITS, Gait, GaitScheduler, swing_profile

TIMES = np.linspace(0.0, 8.0, 4001)
FEET = ("LF", "LH", "RF", "RH")  # role order: left fore, left hind, right fore, right hind


def _stance_counts(sched):
    return np.array([sum(p.stance for p in sched.phases(t).values()) for t in TIMES])


def test_static_walk_keeps_three_feet_down_and_lifts_every_leg():
    sched = GaitScheduler(FEET, GAITS["static_walk"]())
    counts = _stance_counts(sched)
    assert counts.min() == 3
    lifted = {leg for t in TIMES for leg, p in sched.phases(t).items() if not p.stance}
    assert lifted == set(FEET)


def test_trot_moves_diagonal_pairs_together():
    sched = GaitScheduler(FEET, GAITS["trot"]())
    for t in TIMES:
        p = sched.phases(t)
        assert p["LF"].stance == p["RH"].stance
        assert p["RF"].stance == p["LH"].stance
    assert _stance_counts(sched).min() == 2


def test_gait_change_waits_for_all_feet_down():
    sched = GaitScheduler(FEET, GAITS["trot"]())
    sched.request(GAITS["static_walk"]())
    t_switch = None
    for t in TIMES:
        if sched.update(t):
            t_switch = t
            break
        assert sched.gait.name == "trot"
    assert t_switch is not None
    assert GaitScheduler(FEET, GAITS["trot"]()).all_down(t_switch)
    assert sched.gait.name == "static_walk" and sched.pending is None


def test_stand_is_always_down():
    sched = GaitScheduler(FEET)
    assert _stance_counts(sched).min() == 4


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(name="static_walk", period=4.0, duty=0.6, offsets=(0, 0, 0, 0), step_height=0.1), "duty"),
        (dict(name="trot", period=0.0, duty=0.6, offsets=(0, 0.5, 0.5, 0), step_height=0.1), "period"),
        (dict(name="gallop", period=1.0, duty=0.6, offsets=(0, 0, 0, 0), step_height=0.1), "unknown gait"),
        (
            dict(name="trot", period=1.0, duty=0.6, offsets=(0, 0.5, 0.5, 0), step_height=float("nan")),
            "step height",
        ),
    ],
)
def test_bad_gait_parameters_are_rejected(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Gait(**kwargs)


def test_swing_profile_boundary_conditions_and_apex():
    p0, p1, h, T = np.array([0.3, 0.2, 0.03]), np.array([0.45, 0.2, 0.05]), 0.08, 0.6
    for s, p_expected in ((0.0, p0), (1.0, p1)):
        pos, vel, acc = swing_profile(p0, p1, h, s, T)
        np.testing.assert_allclose(pos, p_expected, atol=1e-12)
        np.testing.assert_allclose(vel, 0.0, atol=1e-12)
        np.testing.assert_allclose(acc, 0.0, atol=1e-9)
    mid, _, _ = swing_profile(p0, p1, h, 0.5, T)
    assert mid[2] == pytest.approx(0.5 * (p0[2] + p1[2]) + h)


def test_swing_profile_derivatives_match_finite_differences():
    p0, p1, h, T = np.array([0.0, 0.0, 0.0]), np.array([0.2, -0.05, 0.1]), 0.1, 0.5
    ds = 1e-6
    for s in np.linspace(0.05, 0.95, 10):
        pos0, vel0, acc0 = swing_profile(p0, p1, h, s, T)
        pos1, vel1, _ = swing_profile(p0, p1, h, s + ds, T)
        np.testing.assert_allclose(vel0, (pos1 - pos0) / (ds * T), atol=1e-4)
        np.testing.assert_allclose(acc0, (vel1 - vel0) / (ds * T), atol=1e-2)
