"""Semi-autonomous high-level actions on the node: lie down and push, stand up, press a target."""

import sys
from pathlib import Path

import numpy as np

from pronghorn.robot.node import NodeConfig
from pronghorn.scenarios.worlds import plant_of, simulated_node

sys.path.insert(0, str(Path(__file__).parents[1] / "safety"))
from test_safety import Operator, run, tilt  # noqa: E402


def test_push_then_stand_up_lies_down_pushes_and_stands_again():
    node = simulated_node(NodeConfig(seed=0))
    op = Operator(node)
    op.acquire()
    op.send("action", name="push", value=1.0)  # lie down (standing still), push once
    op.send("action", name="stand_up")  # ... then stand up again
    heights = []
    run(node, 32.0, op, record=lambda n: heights.append(plant_of(n).sim.state()[0][2]))
    assert node.prone.strokes_done == 1 and not node.prone.active
    assert min(heights) < 0.33  # it lay on its prongs
    assert heights[-1] > 0.48 and tilt(node) < 0.05 and node.safety.state == "ok"
    assert node.qp_failures == 0


def test_lie_down_stays_down_until_stand_up():
    node = simulated_node(NodeConfig(seed=1))
    op = Operator(node)
    op.acquire()
    op.send("action", name="lie_down")
    run(node, 10.0, op)
    assert node.prone.mode.state == "prone" and plant_of(node).sim.state()[0][2] < 0.33
    op.send("action", name="stand_up")
    run(node, 12.0, op)
    assert node.prone.mode.state == "stand" and plant_of(node).sim.state()[0][2] > 0.48


def test_press_needs_a_marker_the_world_has():
    node = simulated_node(NodeConfig(seed=0))  # flat ground: no E-stop button anywhere
    op = Operator(node)
    op.acquire()
    op.send("action", name="press", argument="estop_button")
    node.tick()
    assert node.press is None
    assert any("unknown marker 'estop_button'" in w for w in node.warnings)
    assert np.isfinite(node.tau).all()


def test_a_trot_the_friction_estimate_refuses_is_reported_to_the_operator():
    node = simulated_node(NodeConfig(seed=0))
    op = Operator(node)
    op.acquire()
    op.send("action", name="mu", value=0.2)  # the operator's bound: the estimate stays under it
    op.send("action", name="gait", argument="trot")
    run(node, 1.5, op, every={"velocity": dict(velocity=[0.2, 0.0, 0.0], expiry_s=0.5)})
    status = node.status()
    assert status["walk_gait"] == "trot" and status["gait"] == "static_walk"
    assert status["mu_estimate"] <= 0.2
    assert any(w.startswith("trot refused on the friction estimate 0.20") for w in status["warnings"])
