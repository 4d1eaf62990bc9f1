"""The slope and bridge scenes are built as their parameters say (ray casts against MuJoCo)."""

import math

import mujoco
import numpy as np
import pytest

from pronghorn.model import load_robot
from pronghorn.runner import build_params
from pronghorn.scenarios import get_scenario
from pronghorn.sim.world import Simulator


def _surface(sim, x, y=0.0):
    """(height, geom name) of the world surface under (x, y), by a downward ray."""
    sim.data.qpos[0:3] = [-8.0, 5.0, 1.0]  # the robot out of the way of the rays
    mujoco.mj_forward(sim.model, sim.data)
    geomid = np.zeros(1, dtype=np.int32)
    start = np.array([x, y, 3.0])
    d = mujoco.mj_ray(sim.model, sim.data, start, np.array([0.0, 0.0, -1.0]), None, 1, -1, geomid)
    return 3.0 - d, sim.model.geom(int(geomid[0])).name


@pytest.fixture(scope="module")
def robot():
    return load_robot("anymal_c")


def test_slope_scene_rises_at_the_angle_onto_a_platform(robot):
    scenario = get_scenario("slope")
    params = build_params(scenario, [("slope.deg", "20")])
    sim = Simulator(robot, scenario.scene(params))
    x0, length = params["slope.start"], params["slope.length"]
    a = math.radians(20.0)
    run, rise = length * math.cos(a), length * math.sin(a)
    assert _surface(sim, x0 - 0.3)[0] == pytest.approx(0.0, abs=1e-6)
    for f in (0.2, 0.5, 0.8):  # on the ramp the height grows at tan(20°)
        z, name = _surface(sim, x0 + f * run)
        assert name == "ramp"
        assert z == pytest.approx(f * rise, abs=1e-6)
    z, name = _surface(sim, x0 + run + 0.5)
    assert name == "platform" and z == pytest.approx(rise, abs=1e-6)


def test_bridge_scene_is_a_slippery_slab_over_a_ditch(robot):
    scenario = get_scenario("bridge")
    params = build_params(scenario, [("bridge.friction", "0.2"), ("bridge.length", "3.0")])
    sim = Simulator(robot, scenario.scene(params))
    x0 = params["bridge.start"]
    z, name = _surface(sim, x0 + 1.5)
    assert name == "bridge" and z == pytest.approx(0.0, abs=1e-6)
    assert sim.model.geom("bridge").friction[0] == pytest.approx(0.2)
    assert sim.model.geom("bridge").priority > 0  # its friction wins over the feet's
    z, name = _surface(sim, x0 + 1.5, y=0.8)  # beside the bridge: the ditch
    assert name == "ditch" and z == pytest.approx(-0.5, abs=1e-6)
    assert _surface(sim, x0 + 3.5)[1] == "deck_end"


def test_bad_geometry_is_rejected(robot):
    with pytest.raises(ValueError, match="slope.deg"):
        scenario = get_scenario("slope")
        scenario.scene(build_params(scenario, [("slope.deg", "45")]))
    with pytest.raises(ValueError, match="bridge.friction"):
        scenario = get_scenario("bridge")
        scenario.scene(build_params(scenario, [("bridge.friction", "0")]))


def test_estop_button_cap_is_rigid_and_its_spring_takes_the_push():
    """A sphere pushed into the cap with 25 N moves the button, not into the cap.

    With MuJoCo's default contact softness the 50 g cap took 2 kN/m (a foot sank 8.7 mm into it
    at 18 N); the cap's own solref/solimp make the travel the spring's alone.
    """
    from pronghorn.model.mjcf import ROBOT_CONAFFINITY, ROBOT_CONTYPE
    from pronghorn.scenarios.terrain import estop_button

    spec = mujoco.MjSpec()
    spec.option.gravity = [0.0, 0.0, 0.0]
    spec.option.timestep = 0.0005
    estop_button(spec, (0.0, 0.0, 0.5), 0.8, stiffness=1600.0, travel=0.03)
    probe = spec.worldbody.add_body(name="probe", pos=[-0.02 - 0.03, 0.0, 0.5])
    probe.add_freejoint()
    probe.add_geom(
        type=mujoco.mjtGeom.mjGEOM_SPHERE,
        size=[0.03, 0, 0],
        mass=1.0,
        contype=ROBOT_CONTYPE,
        conaffinity=ROBOT_CONAFFINITY,
    )
    model = spec.compile()
    data = mujoco.MjData(model)
    body = model.body("probe").id
    data.xfrc_applied[body, 0] = 25.0
    for _ in range(4000):  # 2 s: settled (the button's damping and the probe's mass)
        mujoco.mj_step(model, data)
    travel = data.qpos[model.jnt_qposadr[model.joint("estop_button").id]]
    tip = data.xpos[body][0] + 0.03  # the probe's front
    face = -0.02 + travel  # the cap's face, pushed in
    assert travel == pytest.approx(25.0 / 1600.0, abs=0.001)
    assert tip - face < 0.001  # into the cap by less than 1 mm


def test_a_fall_is_judged_above_the_ground_under_the_base_not_above_z_0(robot):
    """Walking down a 20° ramp takes the base below z = 0.08 m while it stands 0.5 m above the ramp."""
    from pronghorn.scenarios.report import fallen

    scenario = get_scenario("slope")
    params = build_params(scenario, [("slope.deg", "20"), ("slope.descend", "true")])
    sim = Simulator(robot, scenario.scene(params))
    x0, a = params["slope.start"], math.radians(20.0)
    x = x0 + 1.3  # over the ramp, 0.47 m below the deck
    ramp = -(x - x0) * math.tan(a)
    sim.data.qpos[0:3] = [x, 0.0, ramp + 0.5]
    sim.data.qpos[3:7] = [1.0, 0.0, 0.0, 0.0]
    mujoco.mj_forward(sim.model, sim.data)
    # the ray passes through the robot's own base and legs to the ramp under them
    assert sim.ground_below(sim.data.qpos[0:3]) == pytest.approx(ramp, abs=1e-6)
    assert sim.data.qpos[2] < 0.08 and not fallen(sim)
    sim.data.qpos[2] = ramp + 0.05  # the base 5 cm above the ramp: down
    mujoco.mj_forward(sim.model, sim.data)
    assert fallen(sim)
