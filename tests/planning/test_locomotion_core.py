"""The planner's per-tick C++ path against the Python schedule, swing and contact detector.

``GaitScheduler.phases``, ``swing_profile`` and ``ContactDetector`` are the reference
implementations (and carry the unit tests of the behaviour); the C++ twins the planner
runs each tick must give the same answers on random inputs.
"""

import numpy as np
import pytest

from pronghorn import _core
from pronghorn.planning import GAITS, GaitScheduler, swing_profile
from pronghorn.planning.contact import ContactDetector, ContactState, DetectorParams

KIND = {"stand": 0, "static_walk": 1, "trot": 2}
FEET = ("LF", "LH", "RF", "RH")  # role order: the order of the core's answers
STATES = {0: ContactState.SWING, 1: ContactState.STANCE, 2: ContactState.LATE, 3: ContactState.LOST}


@pytest.mark.parametrize("name", ["stand", "static_walk", "trot"])
def test_gait_phases_match_the_scheduler(name):
    rng = np.random.default_rng(1)
    gait = GAITS[name]()
    t0 = 0.37
    sched = GaitScheduler(FEET, gait, t0=t0)
    for t in np.concatenate([rng.uniform(-3.0, 30.0, 500), t0 + gait.period * np.arange(0, 5, 0.25)]):
        ref = sched.phases(t)
        got = _core.gait_phases(KIND[name], gait.period, gait.duty, gait.offsets, gait.step_height, t0, t)
        for leg, (stance, phase, ttl) in zip(FEET, got, strict=True):
            assert stance == ref[leg].stance, (name, t, leg)
            assert phase == pytest.approx(ref[leg].swing_phase, abs=1e-12)
            assert ttl == pytest.approx(ref[leg].time_to_liftoff, abs=1e-12)


def test_swing_profile_matches_the_reference():
    rng = np.random.default_rng(2)
    for _ in range(300):
        p0, p1 = rng.uniform(-0.5, 0.5, 3), rng.uniform(-0.5, 0.5, 3)
        h, s, T, he = (
            rng.uniform(0, 0.15),
            rng.uniform(-0.1, 1.1),
            rng.uniform(0.1, 2.0),
            rng.uniform(0.5, 1.0),
        )
        for a, b in zip(
            _core.swing_profile(p0, p1, h, s, T, he), swing_profile(p0, p1, h, s, T, he), strict=True
        ):
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)


def test_swing_profile_rejects_bad_timing():
    with pytest.raises(ValueError, match="duration"):
        _core.swing_profile(np.zeros(3), np.ones(3), 0.1, 0.5, 0.0, 1.0)
    with pytest.raises(ValueError, match="horizontal_end"):
        _core.swing_profile(np.zeros(3), np.ones(3), 0.1, 0.5, 1.0, 0.0)


@pytest.mark.parametrize("seed", range(4))
def test_contact_detector_matches_the_reference(seed):
    """Random streams that visit every state: swings, early, late and lost contacts, lost footholds."""
    rng = np.random.default_rng(seed)
    params = DetectorParams(
        confirm_ticks=int(rng.integers(1, 4)),
        confirm_window=int(rng.integers(1, 7)),
        arrive_force=25.0,
        max_late_ticks=7,
    )
    ref = ContactDetector(["LF", "LH", "RF", "RH"], params)
    cp = _core.ContactDetectorParams()
    for name in ("force_on", "force_off", "speed_max", "early_phase", "clearance_tol", "arrive_force"):
        setattr(cp, name, getattr(params, name))
    for name in ("off_ticks", "confirm_ticks", "confirm_window", "max_late_ticks"):
        setattr(cp, name, getattr(params, name))
    got = _core.ContactDetector(cp)
    visited = set()
    for _ in range(600):  # bursts of one foot with one schedule and one force level
        foot = int(rng.integers(4))
        sched = bool(rng.random() < 0.6)
        level = float(rng.choice([0.0, 5.0, 12.0, 27.0, 45.0]))
        speed = float(rng.choice([0.05, 0.2, 0.6]))
        for _ in range(int(rng.integers(1, 12))):
            phase = float(rng.uniform(0, 1))
            force = level + float(rng.normal(0, 1))
            clearance = None if rng.random() < 0.2 else float(rng.normal(0, 0.02))
            blocked = bool(rng.random() < 0.1)
            if rng.random() < 0.03:  # a foothold that gives way (any state: both must agree)
                ref.lose(FEET[foot])
                got.lose(foot)
            a = ref.update(["LF", "LH", "RF", "RH"][foot], sched, phase, force, speed, clearance, blocked)
            b = STATES[got.update(foot, sched, phase, force, speed, clearance, blocked)]
            assert a is b
            visited.add(a)
    assert visited == set(ContactState)


def test_contact_detector_rejects_an_unknown_foot():
    d = _core.ContactDetector(_core.ContactDetectorParams())
    with pytest.raises(ValueError, match="leg index"):
        d.update(4, True, 0.0, 0.0, 0.0)
