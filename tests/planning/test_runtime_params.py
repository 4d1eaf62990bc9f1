"""The locomotion planner's runtime-parameter interface: validated, atomic, applied at the right time."""

import numpy as np
import pytest


def test_parameters_change_at_runtime(planner):
    planner.set(mu=0.2, velocity=(0.1, 0.0, 0.0), step_height=0.1, gait="static_walk", base_height=0.45)
    assert planner.ctrl.mu == pytest.approx(0.2)
    np.testing.assert_allclose(planner.cmd, [0.1, 0.0, 0.0])
    assert planner.params.base_height == 0.45
    pending = planner.sched.pending
    assert pending is not None and pending.name == "static_walk" and pending.step_height == 0.1
    planner.sched.update(0.0)  # all feet down at the start: the change takes effect
    assert planner.sched.gait.name == "static_walk"


def test_velocity_is_clamped_and_reported(planner):
    planner.set(velocity=(5.0, 0.0, 0.0))
    assert planner.cmd_clamped and planner.cmd[0] == pytest.approx(planner.limits.vx)


@pytest.mark.parametrize(
    "changes, match",
    [
        (dict(mu=0.0), "mu"),
        (dict(gait="gallop"), "unknown gait"),
        (dict(velocity=(np.nan, 0, 0)), "velocity"),
        (dict(step_height=1.0), "step height"),
        (dict(base_height=2.0), "base_height"),
        (dict(speed=1.0), "unknown parameter"),
    ],
)
def test_bad_changes_are_rejected_and_change_nothing(planner, changes, match):
    mu, cmd = planner.ctrl.mu, planner.cmd.copy()
    with pytest.raises(ValueError, match=match):
        planner.set(mu=0.3, **changes) if "mu" not in changes else planner.set(**changes)
    assert planner.ctrl.mu == mu
    np.testing.assert_array_equal(planner.cmd, cmd)
    assert planner.sched.pending is None


def _standing(planner):
    q = np.zeros(19)
    q[2], q[6] = 0.54, 1.0
    q[7:] = planner.robot.q_stand
    return q, np.zeros(18)


def test_changes_reach_the_per_tick_path(planner):
    """Parameters, command and gait reach the C++ core at the next tick."""
    q, v = _standing(planner)
    planner.params.base_height = 0.45
    planner.set(gait="static_walk", velocity=(0.1, 0.0, 0.2))
    planner.update(0.0, 0.0025, q, v)
    assert planner._core.params.base_height == 0.45
    # all feet are down at the start: the walk takes effect at once, in both halves
    assert planner.sched.gait.name == "static_walk" and planner.sched.pending is None
    assert planner._core.gait_kind == 1 and not planner._core.has_pending
    assert planner.yaw == pytest.approx(0.2 * 0.0025)
