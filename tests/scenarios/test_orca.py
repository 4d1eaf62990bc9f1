"""The ORCA course: its geometry, its stage detection, its mission, and a shortened run."""

from __future__ import annotations

import json
import subprocess
import sys
from importlib.resources import files

import numpy as np
import pytest

from pronghorn.robot.node import NodeConfig
from pronghorn.runner import RunConfig, build_params, run
from pronghorn.scenarios.orca import STAGES, Course, Orca, StageTracker, course_mission, layout
from pronghorn.scenarios.worlds import plant_of, simulated_node

ROBOT_WIDTH = 0.56  # ANYmal C, across its feet [m]


def _params(**over):
    return build_params(Orca(), [(f"orca.{k}", str(v)) for k, v in over.items()])


def test_the_box_blocks_the_corridor_and_a_push_of_0_3_m_clears_it():
    g = layout(_params())
    lo = g["corridor_x"] - g["corridor_half_width"]
    box_near = g["box_centre"][0] - g["box_x"] / 2
    assert box_near - lo < ROBOT_WIDTH  # what the box leaves of the corridor is too narrow
    assert box_near + 0.3 > g["corridor_x"] + g["corridor_half_width"]  # push_box moves it 0.306 m


def test_the_shipped_mission_is_the_default_course_s():
    shipped = files("pronghorn").joinpath("missions", "orca.yaml").read_text()
    assert shipped == course_mission(_params())


@pytest.mark.parametrize(
    ("key", "value"),
    [("slope_deg", 40), ("turn_deg", 45), ("box_mass", 0.1), ("bridge_friction", 0), ("button_height", 0.9)],
)
def test_impossible_course_parameters_are_refused(key, value):
    with pytest.raises(ValueError, match=key):
        layout(_params(**{key: value}))


def test_a_foot_whose_contact_point_is_on_the_slab_stands_on_the_ice(robot):
    """The friction metrics' ice: a sphere touching the slab alone, not only one wholly over it."""
    from pronghorn.scenarios.orca import _ice_test

    g = layout(_params())
    on_ice = _ice_test(g, robot)
    r = robot.contact(robot.foot_names[0]).radius
    y, z = g["platform_centre"][1], g["rise"] + r
    lo, hi = g["bridge_from"], g["deck_from"]
    feet = np.array([[lo - 0.5, y, z]] * 4)
    assert not on_ice(feet)
    # course seed 8: a fore foot 2.4 cm onto the slab touched the slab alone (MuJoCo's contacts);
    # a bridge's fore foot 0.5-2.9 mm onto it touched the deck's edge too, and held
    for x, expected in (
        (lo - 0.005, False),
        (lo + 0.005, False),
        (lo + 0.024, True),
        (hi - 0.024, True),
        (hi - 0.005, False),
        (hi + 0.005, False),
    ):
        feet[0] = [x, y, z]
        assert on_ice(feet) is expected, x
    feet[0] = [lo + 0.5, y, z + 0.05]  # in the air over it
    assert not on_ice(feet)


def test_stages_follow_the_simulation():
    node = simulated_node(NodeConfig(), world="orca")
    sim = plant_of(node).sim
    tracker = StageTracker(sim, plant_of(node).params, node.robot)
    tracker.update(0.0)
    assert not any(v is not None for v in tracker.times.values())
    m = sim.model
    box = m.jnt_qposadr[m.joint("box").id]
    sim.data.qpos[box] += 0.4  # pushed 0.4 m along x: out of the corridor
    button = m.jnt_qposadr[m.joint("estop_button").id]
    sim.data.qpos[button] = 0.011  # in past its 10 mm latch
    tracker.update(1.0)
    assert tracker.times["box_cleared"] == 1.0 and tracker.times["button_pressed"] == 1.0
    assert tracker.times["slope_climbed"] is None  # the robot is still at the start


def test_the_electrical_box_is_hot_on_the_thermal_camera():
    plant = plant_of(simulated_node(NodeConfig(), world="orca"))
    assert plant.world.camera_params(plant.params).hot_c == 85.0
    assert plant.perception.thermal.params.hot_c == 85.0
    assert "hot_breaker" in [plant.sim.model.geom(i).name for i in range(plant.sim.model.ngeom)]
    assert Course().markers == ("estop_button", "electrical_box", "box", "bridge_end")
    registry = plant.perception.registry  # the tags the robot looks for, one id each
    assert sorted(s.tag_id for s in registry.values()) == [0, 1, 2, 3]


SHORT = [
    ("orca.slope_length", "0.6"),
    ("orca.bridge_length", "0.8"),
    ("orca.deck_length", "1.5"),
]


def test_a_shortened_course_completes_all_five_stages(tmp_path):
    res = run(RunConfig(scenario="orca", overrides=SHORT, seed=1))
    doc = res.document
    m = doc["metrics"]
    assert m["stages"] == dict.fromkeys(STAGES, True), m["mission_log"]
    times = [m["stage_times_s"][s] for s in STAGES]
    assert times == sorted(times)  # in the course's order
    assert doc["success"] and not doc["fell"] and m["qp_failures"] == 0
    assert m["thermal_max_c"] > 80.0  # the hot breaker (85 °C) seen by the inspection
    assert m["press"]["pressed"] and m["max_button_travel_m"] >= 0.010
    assert np.isfinite(doc["timing"]["real_time_factor"])
    # issue 17: no mu step, yet no false alarm on dry ground, and no torque clipped
    assert m["mu_est_min_dry"] >= 0.5 and m["mu_est_on_ice_min"] < 0.3
    assert m["torque_clipped_ticks"] == 0


def test_the_cli_refuses_a_bad_course_parameter_with_one_line():
    out = subprocess.run(
        [sys.executable, "-m", "pronghorn.cli", "run", "orca", "--set", "orca.turn_deg=45"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 2
    assert out.stderr.strip().splitlines()[-1].startswith("pronghorn: error:") and "turn_deg" in out.stderr
    assert "Traceback" not in out.stderr
    json.dumps(out.stderr)  # printable


def _draw(**values):
    """A course as the Monte Carlo sweep drew it (scripts/course_mc.py), the robot told the ice's μ."""
    return [("orca.tell_mu", "true")] + [(f"orca.{k}", str(v)) for k, v in values.items()]


def test_the_climb_stays_on_the_ramp_after_the_push():
    # seed 30's draw at 7efe27b: the fore feet, trusted by the state estimator while they took
    # their load back after the push, bounced and slid; its heading went 4.4° off and the climb
    # walked off the ramp's side (fell at 86 s). The estimator now trusts them from the rise on.
    over = _draw(
        box_mass=5.2452, slope_deg=16.7562, bridge_friction=0.17397, button_height=0.32473,
        box_lateral=0.012866, button_lateral=0.27564,
    )  # fmt: skip
    doc = run(RunConfig(scenario="orca", overrides=over, seed=30, duration=112.0)).document
    m = doc["metrics"]
    assert not doc["fell"] and m["stages"]["slope_climbed"], m["mission_log"]


def test_a_high_button_is_pressed_and_the_robot_stands_again():
    # seed 72's draw (a button 0.48 m up) on the shortened course: with the leg along its hip's
    # axis, the free hip whipped to its limit as the foot came back (an 18° roll on three legs,
    # fallen after the press); its motion is now damped while manipulating
    over = SHORT + _draw(
        box_mass=6.1715, slope_deg=15.8650, bridge_friction=0.18777, button_height=0.47654,
        box_lateral=-0.022546, button_lateral=0.21407,
    )  # fmt: skip
    doc = run(RunConfig(scenario="orca", overrides=over, seed=72)).document
    m = doc["metrics"]
    assert m["stages"] == dict.fromkeys(STAGES, True), m["mission_log"]
    assert doc["success"] and not doc["fell"] and m["press"]["pressed"]
