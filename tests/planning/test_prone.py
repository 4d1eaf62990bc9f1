"""Prone mode: refusals with reasons and validated fore-leg references."""

import numpy as np
import pytest

from conftest import standing
from pronghorn import _core
from pronghorn.control import core_model, make_controller
from pronghorn.planning.prone import ProneMode, ProneRefused


@pytest.fixture
def mode(robot):
    ctrl = make_controller(robot)
    tasks = {"base": ctrl.add_task("base", [True] * 3 + [False] * 3, 1)}
    tasks["base_rot"] = ctrl.add_task("base", [False] * 3 + [True] * 3, 2)
    ctrl.set_contacts(list(robot.foot_names))
    return ProneMode(robot, ctrl, _core.Kinematics(core_model(robot)), tasks)


def test_lying_down_needs_four_feet_and_a_still_base(mode, robot):
    q, v = standing(robot)
    with pytest.raises(ProneRefused, match="four feet.*LF"):
        mode.lie_down(0.0, q, v, ["LH", "RF", "RH"])
    v[0] = 0.2
    with pytest.raises(ProneRefused, match="moving"):
        mode.lie_down(0.0, q, v, list(robot.foot_names))
    assert mode.state == "stand"


def test_a_second_request_is_refused_while_lowering(mode, robot):
    q, v = standing(robot)
    mode.lie_down(0.0, q, v, list(robot.foot_names))
    assert mode.state == "lower"
    with pytest.raises(ProneRefused, match="busy"):
        mode.lie_down(0.1, q, v, list(robot.foot_names))


def test_fore_leg_references_are_validated(mode):
    with pytest.raises(ValueError, match="prone"):
        mode.set_fore_joints("LF", np.zeros(3))
    mode.state = "prone"  # (white box: the validation alone)
    mode.joint_targets = {f: (np.array([0.0, 1.0, -2.0]), np.zeros(3), np.zeros(3)) for f in ("LF", "RF")}
    with pytest.raises(ValueError, match="unknown fore foot"):
        mode.set_fore_joints("LH", np.zeros(3))
    with pytest.raises(ValueError, match="finite"):
        mode.set_fore_joints("LF", np.array([np.nan, 1.0, -2.0]))
    with pytest.raises(ValueError, match="jumps"):
        mode.set_fore_joints("LF", np.array([0.0, 1.2, -2.0]))
    mode.set_fore_joints("LF", np.array([0.01, 1.0, -2.0]))
    np.testing.assert_allclose(mode.joint_targets["LF"][0], [0.01, 1.0, -2.0])


def test_the_filter_trusts_a_fore_foot_only_once_it_carries_the_body(mode, robot):
    # the fore feet are in the contact set from unload on, but a foot put down on 3 ticks of force
    # can bounce and slide while it takes its load back: the filter trusts it from the rise
    legs = list(robot.foot_names)
    mode.contacts = legs + list(mode.prongs)
    mode.state = "unload"  # (white box: the rule alone; the course's seed-30 draw is its scenario)
    assert mode.estimator_contacts() == [leg in robot.hind for leg in legs]
    mode.contacts, mode.state = legs, "rise"
    assert mode.estimator_contacts() == [True] * 4
    mode.contacts, mode.state = list(robot.hind) + list(mode.prongs), "prone"
    assert mode.estimator_contacts() == [leg in robot.hind for leg in legs]
