"""The world geometry the robot serves on ``scene`` for the console's 3D view."""

import numpy as np

from pronghorn.runner import build, build_params
from pronghorn.scenarios import get_scenario
from pronghorn.sim.world import scene_geometry


def test_the_estop_panel_and_button_are_described_where_the_scene_puts_them():
    scenario = get_scenario("estop")
    params = build_params(scenario, [])
    ctx = build(scenario, params, "anymal_c", 400.0)
    geoms = {g["name"]: g for g in scene_geometry(ctx.sim)}
    # the floor and the robot are left out; the panel's tag (a visual plate) is described too
    assert set(geoms) == {"panel", "estop_button", "tag_estop_button"}
    tag = geoms["tag_estop_button"]
    # the 2 mm plate behind its printed face, which stands 0.5 mm proud of the panel's
    x_tag = params["estop.distance"] + params["estop.standoff"] - 0.0005 + 0.001
    assert tag["type"] == "box" and np.allclose(tag["pos"], [x_tag, 0.0, 0.555])
    x_face = params["estop.distance"] + params["estop.standoff"]
    panel = geoms["panel"]
    assert panel["type"] == "box" and np.allclose(panel["size"], [0.05, 0.5, 0.5])
    assert np.allclose(panel["pos"], [x_face + 0.05, 0.1, 0.5])
    button = geoms["estop_button"]
    assert button["type"] == "cylinder" and np.isclose(button["pos"][2], params["estop.height"])
    assert abs(np.linalg.norm(button["quat"]) - 1.0) < 1e-9
