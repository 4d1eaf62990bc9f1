"""The robot program on robots other than the reference (issue 16): it stands and walks on its
own description, refuses what the robot cannot do with the reason, and names no robot in code."""

import sys
from pathlib import Path

import numpy as np
import pytest

from pronghorn.robot.node import NodeConfig
from pronghorn.scenarios.worlds import plant_of, simulated_node

sys.path.insert(0, str(Path(__file__).parents[1] / "safety"))
from test_safety import Operator, run, tilt  # noqa: E402


@pytest.mark.parametrize("robot", ["go2", "solo12"])
def test_the_robot_program_walks_a_robot_of_another_size_and_refuses_the_prone_mode(robot):
    node = simulated_node(NodeConfig(robot=robot, seed=0))
    op = Operator(node)
    op.acquire()
    x0 = plant_of(node).sim.state()[0][0]
    run(node, 8.0, op, {"velocity": dict(velocity=(0.1, 0.0, 0.0), expiry_s=0.5)})
    run(node, 3.0, op)  # the command stops: it stands again
    q = plant_of(node).sim.state()[0]
    assert q[0] - x0 > 0.3, q[0] - x0  # walked on its own legs, gaits scaled to its size
    assert node.planner.lost_footholds == []  # flat ground: no foothold gave way (solo12 had 5)
    assert tilt(node) < 0.1 and node.safety.state == "ok" and node.qp_failures == 0
    assert abs(q[2] - node.body.robot.standing_height) < 0.1 * node.body.robot.standing_height
    op.send("action", name="push", value=1.0)
    node.tick()
    assert any(f"{robot} has no prongs" in w for w in node.warnings), node.warnings
    assert not node.prone.active and np.isfinite(node.tau).all()


def test_a_press_target_beyond_the_legs_reach_is_refused_with_the_figures():
    from pronghorn.modes.press import Press

    node = simulated_node(NodeConfig(robot="go2", seed=0))
    node.tick()
    robot, q, v = node.body.robot, node.loop.q, node.loop.v
    foot = robot.manipulator
    node.body.kin.compute(q, v)
    hip = np.array(node.body.kin.frame_pose(robot.hip_frame(foot))[0])
    press = Press(node.body, node.teleop.mode, lambda marker: None, "button")
    near = hip + np.array([0.3, 0.0, 0.0])  # a face 0.3 m ahead of the hip: the 0.43 m leg reaches it
    assert press._out_of_reach(q, v, near) == ""
    far = hip + np.array([0.6, 0.0, 0.2])
    why = press._out_of_reach(q, v, far)
    assert why.startswith("the target is out of reach: 0.60 m from the LF foot's hip") and "0.43 m" in why


def test_the_teleoperation_workspace_is_scaled_inside_each_robots_reach():
    from pronghorn.haptics.mapping import MappingParams
    from pronghorn.model import ROBOTS, load_robot
    from pronghorn.modes.teleop import scaled_mapping

    assert scaled_mapping(load_robot("anymal_c")) == MappingParams(force_scale=0.2)  # the reference's
    for name in ROBOTS:
        robot = load_robot(name)
        m = scaled_mapping(robot)
        m.validate()
        assert m.reach_max_m <= robot.leg_reach[robot.manipulator], name
