"""Contact events: early and late touchdowns and lost contacts from force and speed."""

import pytest

from pronghorn.planning.contact import ContactDetector, ContactState, DetectorParams


def _detector():
    return ContactDetector(["LF"], DetectorParams(force_on=40, force_off=10, speed_max=0.3, off_ticks=3))


def test_scheduled_liftoff_and_touchdown():
    d = _detector()
    assert d.update("LF", False, 0.1, 0.0, 0.5) == ContactState.SWING
    assert d.update("LF", True, 0.0, 80.0, 0.05) == ContactState.STANCE


def test_early_touchdown_stops_the_swing():
    d = _detector()
    d.update("LF", False, 0.1, 0.0, 0.5)
    assert d.update("LF", False, 0.3, 80.0, 0.05) == ContactState.SWING  # too early in the swing to trust
    assert d.update("LF", False, 0.7, 80.0, 0.05) == ContactState.STANCE
    assert d.in_contact("LF")


def test_late_touchdown_keeps_reaching_until_contact():
    d = _detector()
    d.update("LF", False, 0.5, 0.0, 0.5)
    assert d.update("LF", True, 0.0, 0.0, 0.2) == ContactState.LATE
    assert not d.in_contact("LF")
    assert d.update("LF", True, 0.0, 20.0, 0.1) == ContactState.LATE
    assert d.update("LF", True, 0.0, 60.0, 0.1) == ContactState.STANCE


def test_a_moving_foot_is_not_down_even_with_force():
    d = _detector()
    d.update("LF", False, 0.5, 0.0, 0.5)
    assert d.update("LF", False, 0.8, 80.0, 1.0) == ContactState.SWING


def test_stance_foot_losing_force_is_reported_lost():
    d = _detector()
    for _ in range(2):
        assert d.update("LF", True, 0.0, 2.0, 0.0) == ContactState.STANCE
    assert d.update("LF", True, 0.0, 2.0, 0.0) == ContactState.LOST
    assert d.update("LF", True, 0.0, 60.0, 0.0) == ContactState.STANCE


def test_bad_input():
    d = _detector()
    with pytest.raises(KeyError, match="unknown foot"):
        d.update("XX", True, 0.0, 0.0, 0.0)
    with pytest.raises(ValueError):
        d.update("LF", True, 0.0, float("nan"), 0.0)
    with pytest.raises(ValueError):
        ContactDetector(["LF"], DetectorParams(force_on=5, force_off=10))
