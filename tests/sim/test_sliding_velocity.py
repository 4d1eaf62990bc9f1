"""Simulator.sliding_velocity: tangential velocity of the material point of a sphere at its contact."""

import math

import mujoco
import numpy as np
import pytest

from pronghorn import _core
from pronghorn.control import core_model
from pronghorn.model.mjcf import WORLD_CONAFFINITY, WORLD_CONTYPE
from pronghorn.sim import Simulator

FEET = ["LF", "LH", "RF", "RH"]
DEPTH = 1e-3  # the feet press this far into the ground, so MuJoCo reports the contacts


def _stance(robot, depth=DEPTH):
    """Nominal stance, level base, foot spheres `depth` into z = 0."""
    kin = _core.Kinematics(core_model(robot))
    q = np.zeros(19)
    q[6] = 1.0
    q[7:] = robot.q_stand
    kin.compute(q, np.zeros(18))
    z = [kin.frame_pose(f.name)[0][2] - f.radius for f in robot.feet]
    q[2] = -float(np.mean(z)) - depth
    return q


def _contact(sim, name):
    """MuJoCo's first contact of a sphere: (position, normal)."""
    gid = sim.contact_geoms[name]
    for i in range(sim.data.ncon):
        c = sim.data.contact[i]
        if gid in (c.geom1, c.geom2):
            return c.pos.copy(), c.frame[0:3].copy()
    raise AssertionError(f"{name} has no contact")


@pytest.fixture(scope="module")
def sim(robot):
    return Simulator(robot)


def test_none_when_the_sphere_touches_nothing(sim, robot):
    q = _stance(robot)
    q[2] += 0.2  # in the air
    sim.set_state(q, np.zeros(18))
    for name in FEET + ["prong_left", "prong_right"]:
        assert sim.sliding_velocity(name) is None
    sim.set_state(_stance(robot), np.zeros(18))
    assert sim.sliding_velocity("prong_left") is None  # standing: the prongs are off the ground
    for name in FEET:
        assert sim.sliding_velocity(name) is not None


def test_zero_for_a_robot_at_rest(sim, robot):
    sim.set_state(_stance(robot), np.zeros(18))
    for name in FEET:
        s = sim.sliding_velocity(name)
        assert s.shape == (3,)
        np.testing.assert_allclose(s, 0.0, atol=1e-12)


def test_translation_gives_its_tangential_part(sim, robot):
    """The whole robot translating: every foot slides with the horizontal part of the velocity."""
    v = np.zeros(18)
    v[0:3] = [0.3, -0.2, 0.15]  # level base: body axes are world axes
    sim.set_state(_stance(robot), v)
    for name in FEET:
        s = sim.sliding_velocity(name)
        _, n = _contact(sim, name)
        assert abs(s @ n) < 1e-12
        np.testing.assert_allclose(s, [0.3, -0.2, 0.0], atol=1e-9)


def test_material_point_not_sphere_centre(sim, robot):
    """Rotating the rigid robot about LF's contact point: LF does not slide though its centre moves."""
    q = _stance(robot)
    sim.set_state(q, np.zeros(18))
    pivot, _ = _contact(sim, "LF")
    w = np.array([0.5, 0.8, 0.3])
    v = np.zeros(18)
    v[3:6] = w
    v[0:3] = np.cross(w, q[0:3] - pivot)  # base origin velocity of a rotation about the pivot
    sim.set_state(q, v)
    np.testing.assert_allclose(sim.sliding_velocity("LF"), 0.0, atol=1e-9)
    centre_velocity = np.cross(w, sim.site_position("LF") - pivot)
    assert np.linalg.norm(centre_velocity[:2]) > 0.02  # a centre-based measure would see slip
    for name in ("LH", "RF", "RH"):
        p, n = _contact(sim, name)
        u = np.cross(w, p - pivot)
        expected = u - (u @ n) * n
        s = sim.sliding_velocity(name)
        np.testing.assert_allclose(s, expected, atol=1e-9)
        assert abs(s @ n) < 1e-12


def test_tangential_to_an_inclined_contact_normal(robot):
    """On a 20° plane the result is orthogonal to the plane's normal, not to z."""
    slope = math.radians(20.0)
    n_plane = np.array([-math.sin(slope), 0.0, math.cos(slope)])  # rises along +x
    q = _stance(robot, depth=0.0)
    kin = _core.Kinematics(core_model(robot))
    kin.compute(q, np.zeros(18))
    lf = np.asarray(kin.frame_pose("LF")[0])
    radius = robot.contact("LF").radius
    point = lf - (radius - DEPTH) * n_plane  # the plane cuts LF's sphere DEPTH deep

    def tilted_plane(spec):
        spec.worldbody.add_geom(
            name="ramp",
            type=mujoco.mjtGeom.mjGEOM_PLANE,
            size=[5, 5, 0.1],
            pos=list(point),
            quat=[math.cos(-slope / 2), 0.0, math.sin(-slope / 2), 0.0],
            contype=WORLD_CONTYPE,
            conaffinity=WORLD_CONAFFINITY,
        )

    sim = Simulator(robot, scene=[tilted_plane])
    v = np.zeros(18)
    v[0:3] = [0.3, 0.1, 0.2]
    sim.set_state(q, v)
    assert sim.in_contact("LF")
    assert sim.sliding_velocity("LH") is None  # the hind feet are above the downhill part
    _, n = _contact(sim, "LF")
    np.testing.assert_allclose(n, n_plane, atol=1e-9)
    s = sim.sliding_velocity("LF")
    expected = v[0:3] - (v[0:3] @ n_plane) * n_plane
    np.testing.assert_allclose(s, expected, atol=1e-9)
    assert abs(s @ n_plane) < 1e-12
    assert abs(s[2]) > 0.05  # not simply the horizontal part
