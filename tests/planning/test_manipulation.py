"""Manipulation mode: refusals with reasons, target validation, and smooth, cancellable transitions."""

import numpy as np
import pytest

import pronghorn.scenarios as registry
from conftest import standing
from pronghorn import _core
from pronghorn.control import core_model, make_controller
from pronghorn.planning.manipulation import ManipulationMode, ManipulationParams, ManipulationRefused
from pronghorn.runner import RunConfig, run
from pronghorn.scenarios.teleop import Haptic

# the bound on the torque change of one tick through a whole cycle, incl. a stop mid-lift: 10 % of
# ANYmal C's 80 N m effort limit (measured 4.5-5.1 N m on haptic seeds 0-2)
TORQUE_STEP_NM = 8.0


@pytest.fixture
def mode(robot):
    ctrl = make_controller(robot)
    tasks = {"base": ctrl.add_task("base", [True] * 3 + [False] * 3, 1)}
    tasks["base_rot"] = ctrl.add_task("base", [False] * 3 + [True] * 3, 2)
    ctrl.set_contacts(list(robot.foot_names))
    return ManipulationMode(robot, ctrl, _core.Kinematics(core_model(robot)), tasks, "LF")


def test_a_foot_in_the_air_is_refused(mode, robot):
    q, v = standing(robot)
    with pytest.raises(ManipulationRefused, match="all four feet.*RH"):
        mode.start(0.0, q, v, ["LF", "LH", "RF"])
    assert mode.state == "stand"


def test_a_moving_base_is_refused(mode, robot):
    q, v = standing(robot)
    v[0] = 0.3
    with pytest.raises(ManipulationRefused, match="moving"):
        mode.start(0.0, q, v, list(robot.foot_names))


def test_a_support_triangle_too_small_for_the_margin_is_refused(robot):
    ctrl = make_controller(robot)
    tasks = {"base": ctrl.add_task("base", [True] * 6, 1)}
    m = ManipulationMode(
        robot, ctrl, _core.Kinematics(core_model(robot)), tasks, "LF", ManipulationParams(margin_m=0.3)
    )
    with pytest.raises(ManipulationRefused, match="too small"):
        m.start(0.0, *standing(robot), list(robot.foot_names))


def test_a_second_request_is_refused_while_busy(mode, robot):
    q, v = standing(robot)
    mode.start(0.0, q, v, list(robot.foot_names))
    assert mode.state == "shift"
    with pytest.raises(ManipulationRefused, match="in progress"):
        mode.start(0.1, q, v, list(robot.foot_names))


def test_targets_need_the_manipulate_state(mode):
    with pytest.raises(ValueError, match="manipulate"):
        mode.set_target(np.zeros(3), np.eye(3))


def test_bad_targets_are_refused_and_change_nothing(mode):
    mode.state = "manipulate"  # (white box: the validation alone)
    mode.target_p, mode.target_R = np.array([0.4, 0.25, 0.1]), np.eye(3)
    for p, R, match in [
        ([np.nan, 0.25, 0.1], np.eye(3), "finite"),
        ([0.4, 0.25, 0.1], 2 * np.eye(3), "rotation"),
        ([0.5, 0.25, 0.1], np.eye(3), "jumps"),
    ]:
        with pytest.raises(ValueError, match=match):
            mode.set_target(np.array(p), R)
        np.testing.assert_array_equal(mode.target_p, [0.4, 0.25, 0.1])
    mode.set_target(np.array([0.41, 0.25, 0.1]), np.eye(3))  # a small step is followed
    np.testing.assert_array_equal(mode.target_p, [0.41, 0.25, 0.1])


def test_the_knee_branch_needs_the_manipulate_state_and_finite_values(mode):
    with pytest.raises(ValueError, match="manipulate"):
        mode.set_knee(0.3)
    mode.state = "manipulate"  # (white box: the validation alone)
    with pytest.raises(ValueError, match="finite"):
        mode.set_knee(0.3, np.nan)
    mode.set_knee(0.3, 1.0, 0.0)
    mode.release_knee()


def test_unknown_foot_and_empty_mask_are_errors(robot):
    ctrl = make_controller(robot)
    kin = _core.Kinematics(core_model(robot))
    with pytest.raises(ValueError, match="unknown foot"):
        ManipulationMode(robot, ctrl, kin, {"base": 0}, "XX")
    with pytest.raises(ValueError, match="mask"):
        ManipulationMode(robot, ctrl, kin, {"base": 0}, "LF", ManipulationParams(mask=(False,) * 6))


class StopIn(Haptic):
    """The haptic scenario with the operator's stop arriving during a given phase."""

    phase = "lift"
    states: list = []

    def update(self, ctx, t, q, v):
        super().update(ctx, t, q, v)
        if self.mode.state == self.phase and t - self.mode._t0 > 0.3 and not self._stopped:
            self.mode.stop()
            self._stopped = True
        StopIn.states.append(self.mode.state)


@pytest.mark.parametrize(
    "phase, expected",
    [
        ("shift", ["stand", "shift", "unshift", "stand"]),
        ("unload", ["stand", "shift", "unload", "load", "unshift", "stand"]),
        ("lift", ["stand", "shift", "unload", "lift", "place", "load", "unshift", "stand"]),
    ],
)
def test_a_stop_returns_to_a_stand_smoothly_from_any_phase(monkeypatch, phase, expected):
    scenario = type("Stop", (StopIn,), {"phase": phase})
    monkeypatch.setattr(registry, "get_scenario", lambda name: scenario())
    monkeypatch.setattr("pronghorn.runner.get_scenario", lambda name: scenario())
    StopIn.states = []
    result = run(RunConfig("haptic", duration=9.0))
    states = StopIn.states
    assert not result.document["fell"] and result.document["metrics"]["qp_failures"] == 0
    visited = [s for i, s in enumerate(states) if i == 0 or states[i - 1] != s]
    assert visited == expected
    steps = result.ctx.series("tau_step")
    assert steps.max() <= TORQUE_STEP_NM, steps.max()
    # the foot is back on the ground where it started
    foot = result.ctx.series("foot")
    assert np.linalg.norm(foot[-1, :2] - foot[0, :2]) < 0.02 and foot[-1, 2] < 0.04
