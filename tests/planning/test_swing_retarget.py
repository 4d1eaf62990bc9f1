"""A static walk's swing takes the foothold of a command that changed after its lift-off.

The planner runs open-loop here (the robot held in its stand, the lift-off balance check off),
so each tick's references are the core's alone: ``ctrl.task_reference`` reads them.
"""

import numpy as np
import pytest
from tests.open_loop import DT, standing

from pronghorn.planning.tuning import make_gait


def _walk(robot, speed):
    """A static walk at ``speed`` from the stand, up to its first lift-off: (planner, leg, q, v, t)."""
    planner, q, v = standing(robot, make_gait("static_walk", robot))
    planner.set_command(speed, 0.0, 0.0)
    t = 0.0
    while not planner.footholds:
        t += DT
        planner.update(t, DT, q, v)
        assert t < 5.0, "no lift-off"
    return planner, next(iter(planner.footholds)), q, v, t


@pytest.fixture
def walking(robot):
    return _walk(robot, 0.15)


def _swing(planner, leg, q, v, t, stop_after):
    """Tick to the end of the swing's motion, the command 0 after ``stop_after`` ticks: references."""
    refs = []
    swing = planner.sched.gait.swing_time
    for i in range(int(round(swing / DT)) - 1):
        if i == stop_after:
            planner.set_command(0.0, 0.0, 0.0)
        t += DT
        planner.update(t, DT, q, v)
        refs.append(planner.ctrl.task_reference(planner.tasks[leg]))
    return [np.array([r[j][:3] for r in refs]) for j in range(3)]


def test_a_stop_just_after_a_lift_off_moves_the_foothold_smoothly(walking):
    planner, leg, q, v, t = walking
    planned = planner.footholds[leg].copy()
    p, vel, _ = _swing(planner, leg, q, v, t, stop_after=8)
    (when, moved_leg, moved), *rest = planner.retargets
    assert moved_leg == leg and not rest
    # the zero command's foothold: 19 cm back from the cruise's (its reach is 0.2 m)
    new = planner.footholds[leg]
    assert moved == pytest.approx(float(np.linalg.norm(new - planned))) and 0.18 < moved < 0.2
    assert new[0] < planned[0] - 0.18
    np.testing.assert_allclose(p[-1, :2], new[:2], atol=1e-9)  # there by the motion's end
    # smooth: no step in position or velocity at the retarget beyond a swing's own per tick
    normal_p, normal_v = _reference_steps(planner.robot)
    assert np.abs(np.diff(p, axis=0)).max() <= 1.5 * normal_p
    assert np.abs(np.diff(vel, axis=0)).max() <= 1.5 * normal_v
    # the reference's velocity is its position's rate (finite differences)
    fd = (p[2:] - p[:-2]) / (2 * DT)
    assert np.abs(fd - vel[1:-1]).max() <= 0.02 * np.abs(vel).max()


def _reference_steps(robot):
    """The largest per-tick steps of an unchanged swing's position and velocity references."""
    planner, leg, q, v, t = _walk(robot, 0.15)
    p, vel, _ = _swing(planner, leg, q, v, t, stop_after=-1)
    assert not planner.retargets
    return np.abs(np.diff(p, axis=0)).max(), np.abs(np.diff(vel, axis=0)).max()


def test_a_late_stop_keeps_the_foothold(walking):
    """In the second half of the swing's motion the foot lands where it was going."""
    planner, leg, q, v, t = walking
    planned = planner.footholds[leg].copy()
    half = int(0.5 * planner.params.horizontal_end * planner.sched.gait.swing_time / DT) + 2
    p, _, _ = _swing(planner, leg, q, v, t, stop_after=half)
    assert planner.retargets == []
    np.testing.assert_allclose(planner.footholds[leg], planned)
    np.testing.assert_allclose(p[-1, :2], planned[:2], atol=1e-9)


def test_only_a_stop_retargets_and_only_once(walking):
    planner, leg, q, v, t = walking
    k = planner.legs.index(leg)
    planner.set_command(0.05, 0.0, 0.0)  # slower: the next footholds' velocity feedback
    planner.update(t + DT, DT, q, v)
    assert planner.retargets == []
    planner.set_command(0.0, 0.0, 0.0)
    planner.update(t + 2 * DT, DT, q, v)
    assert len(planner.retargets) == 1
    assert not planner._core.retarget_swing(k, planner.footholds[leg] + [0.05, 0.0, 0.0])
    planner.set_command(0.15, 0.0, 0.0)
    planner.update(t + 3 * DT, DT, q, v)
    planner.set_command(0.0, 0.0, 0.0)
    planner.update(t + 4 * DT, DT, q, v)
    assert len(planner.retargets) == 1


def test_a_stop_that_moves_the_foothold_under_2_cm_keeps_it(robot):
    planner, leg, q, v, t = _walk(robot, 0.01)  # the stop from here moves the foothold 1.3 cm
    planner.set_command(0.0, 0.0, 0.0)
    planner.update(t + 2 * DT, DT, q, v)
    assert planner.retargets == []


def test_a_foot_in_stance_is_not_retargeted(walking):
    planner, leg, _, _, _ = walking
    other = next(k for k, down in enumerate(planner._core.stance) if down)
    assert not planner._core.retarget_swing(other, np.zeros(3))
    with pytest.raises(ValueError, match="NaN"):
        planner._core.retarget_swing(planner.legs.index(leg), np.array([np.nan, 0.0, 0.0]))
