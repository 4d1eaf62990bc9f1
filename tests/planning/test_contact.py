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


def test_a_lost_foothold_is_late_until_fresh_evidence():
    """A stance foot whose foothold gave way reaches again; the evidence before does not count."""
    d = ContactDetector(["LF"], DetectorParams(force_on=40, force_off=10, confirm_ticks=3))
    d.update("LF", False, 0.5, 0.0, 0.5)
    for _ in range(2):  # two ticks of evidence in the swing ...
        d.update("LF", False, 0.3, 80.0, 0.05)
    d.lose("LF")  # ... then (in any state) the foothold is lost
    assert d.state["LF"] is ContactState.LATE and not d.in_contact("LF")
    assert d.update("LF", True, 0.0, 80.0, 0.05) is ContactState.LATE  # 1 of 3 fresh ticks
    assert d.update("LF", True, 0.0, 80.0, 0.05) is ContactState.LATE
    assert d.update("LF", True, 0.0, 80.0, 0.05) is ContactState.STANCE
    with pytest.raises(KeyError, match="unknown foot"):
        d.lose("XX")


def test_bad_input():
    d = _detector()
    with pytest.raises(KeyError, match="unknown foot"):
        d.update("XX", True, 0.0, 0.0, 0.0)
    with pytest.raises(ValueError):
        d.update("LF", True, 0.0, float("nan"), 0.0)
    with pytest.raises(ValueError):
        ContactDetector(["LF"], DetectorParams(force_on=5, force_off=10))


def test_foot_arriving_at_the_expected_ground_is_down_at_the_schedule():
    d = _detector()
    d.update("LF", False, 0.5, 0.0, 0.5, clearance=0.06)
    assert d.update("LF", True, 0.0, 15.0, 0.05, clearance=0.004) == ContactState.STANCE


def test_foot_at_the_expected_ground_without_force_is_late():
    # the terrain estimate can be above the real ground: no force, no touchdown
    d = _detector()
    d.update("LF", False, 0.5, 0.0, 0.5, clearance=0.06)
    assert d.update("LF", True, 0.0, 2.0, 0.05, clearance=0.004) == ContactState.LATE


def test_foot_above_the_expected_ground_is_late():
    d = _detector()
    d.update("LF", False, 0.5, 0.0, 0.5, clearance=0.06)
    assert d.update("LF", True, 0.0, 5.0, 0.05, clearance=0.05) == ContactState.LATE


def test_late_foot_is_put_down_after_the_timeout():
    d = ContactDetector(["LF"], DetectorParams(max_late_ticks=3))
    d.update("LF", False, 0.5, 0.0, 0.5)
    assert d.update("LF", True, 0.0, 0.0, 0.0, clearance=0.1) == ContactState.LATE
    assert d.update("LF", True, 0.0, 0.0, 0.0, clearance=0.1) == ContactState.LATE
    assert d.update("LF", True, 0.0, 0.0, 0.0, clearance=0.1) == ContactState.LATE
    assert d.update("LF", True, 0.0, 0.0, 0.0, clearance=0.1) == ContactState.STANCE


def test_non_finite_clearance_is_rejected():
    d = _detector()
    with pytest.raises(ValueError):
        d.update("LF", True, 0.0, 0.0, 0.0, clearance=float("nan"))


def test_late_foot_starts_its_next_swing_when_the_schedule_says_so():
    d = ContactDetector(["LF"], DetectorParams())
    d.max_late_ticks = 10**9  # a trot never puts a foot down without evidence
    d.update("LF", False, 0.5, 0.0, 0.5)
    assert d.update("LF", True, 0.0, 0.0, 0.0, clearance=0.1) == ContactState.LATE
    assert d.update("LF", False, 0.0, 0.0, 0.0, clearance=0.1) == ContactState.SWING


def test_a_foot_held_up_at_the_expected_ground_is_confirmed_within_confirm_window():
    """3 ticks of a late foot held up (``blocked``) at the expected ground's height within 5
    confirm its touchdown (one sliding on ice is held up on one tick in two or three, measured);
    above that height, with no clearance known, or on force evidence alone, they must be in a row."""
    cases = (  # (window, clearance, blocked, force: every other tick) -> the tick it is put down
        (3, 0.0, True, 0.0, None),
        (5, 0.0, True, 0.0, 4),
        (5, 0.05, True, 0.0, None),
        (5, None, True, 0.0, None),
        (5, 0.0, False, 80.0, None),
    )
    for window, clearance, blocked, force, down_at in cases:
        d = ContactDetector(["LF"], DetectorParams(confirm_ticks=3, confirm_window=window))
        d.update("LF", False, 0.5, 0.0, 0.5)
        states = [
            d.update("LF", True, 0.0, force if on else 0.0, 0.05, clearance, blocked and on)
            for on in (True, False, True, False, True, False)
        ]
        got = states.index(ContactState.STANCE) if ContactState.STANCE in states else None
        assert got == down_at, (window, clearance, blocked, states)


def test_a_swing_starts_with_no_evidence():
    """The evidence a foot gathered before its last touchdown does not count for its next swing."""
    d = ContactDetector(["LF"], DetectorParams(confirm_ticks=3, confirm_window=5))
    d.update("LF", False, 0.5, 0.0, 0.5)
    for _ in range(3):
        d.update("LF", True, 0.0, 80.0, 0.05, 0.0)
    assert d.state["LF"] == ContactState.STANCE
    assert d.update("LF", False, 0.5, 0.0, 0.5) == ContactState.SWING  # lift-off
    assert d.update("LF", True, 0.0, 80.0, 0.05, 0.0) == ContactState.LATE  # one tick of its own: not yet


def test_confirm_window_is_bounded():
    with pytest.raises(ValueError, match="confirm_window"):
        ContactDetector(["LF"], DetectorParams(confirm_ticks=3, confirm_window=33))


def test_touchdown_needs_the_evidence_for_confirm_ticks():
    d = ContactDetector(["LF"], DetectorParams(confirm_ticks=3))
    d.update("LF", False, 0.5, 0.0, 0.5)
    assert d.update("LF", True, 0.0, 80.0, 0.05) == ContactState.LATE  # one sample: not yet
    assert d.update("LF", True, 0.0, 0.0, 0.05) == ContactState.LATE  # the spike is gone
    for _ in range(2):
        assert d.update("LF", True, 0.0, 80.0, 0.05) == ContactState.LATE
    assert d.update("LF", True, 0.0, 80.0, 0.05) == ContactState.STANCE
