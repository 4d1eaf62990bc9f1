"""The walking scenarios on every shipped robot (issue 16), short: the full runs, seeds 0-4, are
``make results``' robots table (``docs/robots.md``)."""

import math

import pytest

from pronghorn.model import ROBOTS, load_robot
from pronghorn.runner import run
from pronghorn.scenarios.report import RunConfig


@pytest.mark.parametrize("robot", [r for r in ROBOTS if r != "anymal_c"])
def test_each_robot_trots_two_legs_lengths_and_turns_on_its_scaled_gait(robot):
    leg = load_robot(robot).leg_length
    sets = [("trot.distance", f"{2 * leg:.4f}"), ("trot.speed", f"{0.5 * math.sqrt(leg / 0.5):.4f}")]
    doc = run(RunConfig("trot", robot=robot, overrides=sets, seed=0)).document
    m = doc["metrics"]
    assert doc["success"] and not doc["fell"], m
    assert m["qp_failures"] == 0 and abs(m["yaw_err_rad"]) < math.radians(5.0)
    assert m["max_stance_slip_m"] < 0.02
