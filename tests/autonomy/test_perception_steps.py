"""The steps that need the camera, on the robot node in the course world: they act on what the
head camera's frames show, search when the target is not in the map, and never move on a
guessed pose. ``perception.simulated=true`` keeps the simulated detector, rendering nothing.
"""

import numpy as np
import pytest

from pronghorn.robot.node import NodeConfig, RobotNode
from pronghorn.scenarios.worlds import make_plant, plant_of, simulated_node

pytest.importorskip("mujoco")


def _node(mode="autonomous", overrides=()):
    return simulated_node(NodeConfig(seed=0, mode=mode, overrides=list(overrides)), world="orca")


def _run(node, seconds: float, each=None) -> None:
    for _ in range(int(seconds * node.cfg.control_rate)):
        node.tick()
        if each is not None:
            each(node)


def _needs_rendering(node) -> None:
    io = plant_of(node).io
    if io.camera_frames == 0 and io.camera_error:
        pytest.skip(f"offscreen rendering unavailable: {io.camera_error}")


def test_an_approach_to_a_marker_out_of_sight_searches_a_full_turn_then_fails_without_moving():
    """At the course's start the E-stop panel is 6.5 m away, beyond the detector's range."""
    node = _node()
    node.load_mission(
        "name: t\nsteps:\n  - gait: static_walk\n  - approach: {marker: estop_button, standoff: 0.9}\n"
    )
    sim = plant_of(node).sim
    start = sim.state()[0][0:2].copy()
    moved = []
    _run(node, 62.0, lambda n: moved.append(float(np.linalg.norm(sim.state()[0][0:2] - start))))
    _needs_rendering(node)
    assert node.mission.state == "aborted", node.mission.log
    failure = node.mission.log[-1]
    assert "estop_button" in failure and "not found in a full turn" in failure, failure
    assert plant_of(node).io.camera_frames >= 20  # it looked, at 2 Hz
    assert max(moved) < 0.15  # it turned in place: no step towards a target it never saw
    assert node.safety.state == "ok"


def test_a_press_with_the_target_out_of_sight_fails_with_the_reason_and_never_lifts_the_foot():
    node = _node(mode="semi")
    press = node.start_press("estop_button")
    lifted = []
    _run(node, 7.0, lambda n: lifted.append(n.teleop.mode.state != "stand"))
    _needs_rendering(node)
    assert press.state == "failed" and "estop_button" in press.reason and "not seen" in press.reason
    assert not any(lifted)


BACK = 0.6  # the robot starts this far behind the course's start: the box's tag in view


def _node_behind(overrides):
    plant = make_plant("orca", "anymal_c", 400.0, seed=0)
    q, v = plant.sim.state()
    q[0] -= BACK
    plant.sim.set_state(q, v)
    plant.io.start_sensors(seed=1)
    node = RobotNode(NodeConfig(seed=0, mode="semi", overrides=list(overrides)), plant.io, plant.perception)
    return node, plant


@pytest.mark.parametrize("simulated", [False, True])
def test_the_box_ahead_is_mapped_from_the_camera_or_with_the_simulated_detector(simulated):
    node, plant = _node_behind([("perception.simulated", str(simulated).lower())])
    io = plant.io
    found = []
    _run(node, 3.0, lambda n: found.append(n.perceive("box", need_axis=False)))
    if not simulated and io.camera_frames == 0 and io.camera_error:
        pytest.skip(f"offscreen rendering unavailable: {io.camera_error}")
    assert found[-1] is not None, node.perceive_why("box")
    sim = plant.sim
    box = sim.data.xpos[sim.model.body("box").id]
    face = box - np.array([0.2 - BACK, 0.0, 0.0])  # the tag's centre, in the odometry's frame
    assert np.linalg.norm(found[-1][0] - face) < 0.05
    assert (io.camera_frames == 0) == simulated  # the simulated detector renders nothing
    if not simulated:
        assert 5 <= io.camera_frames <= 7  # 3 s at 2 Hz, asked for only while perceived


def test_perception_parameters_are_checked():
    with pytest.raises(ValueError, match="rate_hz"):
        _node(overrides=[("perception.rate_hz", "0")])
