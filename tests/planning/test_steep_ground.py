"""Steep ground: the careful static walk going down a ramp, and the base reference's glide.

The planner runs open-loop here as in ``test_swing_retarget`` (the robot held in its stand, the
lift-off balance check off), so each tick's references are the core's alone.
"""

from types import SimpleNamespace

import numpy as np
import pytest
from tests.open_loop import DT, base_references, standing

from pronghorn.planning.gait import GAITS, GaitScheduler
from pronghorn.planning.steep import LEAN_DEG, STEEP_DEG, SteepGround, careful_walk, lean_height
from pronghorn.planning.tuning import make_gait


def _ramp_normal(deg):
    a = np.radians(deg)
    return np.array([np.sin(a), 0.0, np.cos(a)])  # falls along +x


def test_the_careful_walk_has_longer_swings_and_the_same_order():
    walk = GAITS["static_walk"](period=2.4, duty=0.9, step_height=0.06)
    careful = careful_walk(walk)
    assert careful.period == pytest.approx(3.0) and careful.swing_time == pytest.approx(0.45)
    assert careful.step_height == walk.step_height
    # each leg still lifts at the end of its quarter of the cycle, in the same order
    for o_walk, o_careful in zip(walk.offsets, careful.offsets, strict=True):
        assert (o_careful + careful.swing_time / careful.period) % 0.25 == pytest.approx(0.0, abs=1e-12)
        assert int(o_careful // 0.25) == int(o_walk // 0.25)


def _base_height(planner):
    p, _, _ = planner.ctrl.task_reference(planner.tasks["base"])
    return p[2]


@pytest.mark.parametrize("glide", [False, True])
def test_the_base_reference_glides_to_a_new_terrain_estimate_only_when_asked(robot, glide):
    planner, q, v = standing(robot)
    core = planner._core
    core.terrain_glide = glide
    t = 0.0
    for _ in range(4):
        t += DT
        planner.update(t, DT, q, v)
    z0 = _base_height(planner)
    n = _ramp_normal(20.0)
    core.set_terrain(n, 0.0, n)  # a 20° plane through the origin, the base over it
    heights, rates = base_references(planner, q, v, t, 1.5)
    if not glide:  # at once, and nothing fed forward (the walk's reference as it was)
        assert abs(heights[0] - heights[-1]) < 1e-9 and abs(heights[0] - z0) > 0.01
        assert np.all(rates == 0.0)
        return
    # continuous from where it was to the new terrain's, critically damped (no overshoot)
    assert abs(heights[0] - z0) < 1e-3
    target = heights[-1]
    assert abs(heights[int(0.25 / DT)] - z0) < 0.5 * abs(target - z0)
    assert np.all((heights - target) * np.sign(z0 - target) >= -1e-6)
    # its rate fed forward is its finite difference
    fd = np.diff(heights) / DT
    np.testing.assert_allclose(rates[1:], fd, atol=0.02 * np.abs(fd).max())


def _fake_planner(normal, stance_normal, v_world):
    legs = ("LF", "LH", "RF", "RH")
    requests = []
    p = SimpleNamespace(
        robot=None,
        legs=legs,
        stance_flags=(True, True, True, True),
        foot_normal=dict.fromkeys(legs, np.asarray(stance_normal, dtype=float)),
        normal_pair=dict.fromkeys(legs),
        terrain=SimpleNamespace(plane=SimpleNamespace(normal=np.asarray(normal, dtype=float))),
        _core=SimpleNamespace(
            command_velocity_world=np.array([*v_world, 0.0]), terrain_glide=False, height_scales=[]
        ),
        sched=GaitScheduler(legs, GAITS["static_walk"](period=2.4, duty=0.9, step_height=0.06)),
    )
    p.request_gait = lambda g: (requests.append(g), p.sched.request(g))
    p._core.set_height_scale = p._core.height_scales.append
    return p, requests


def _steep(planner, robot):
    planner.robot = robot
    return SteepGround(planner)


def test_going_down_a_steep_ramp_asks_for_the_careful_walk_and_glides(robot):
    flat = np.array([0.0, 0.0, 1.0])
    planner, requests = _fake_planner(flat, _ramp_normal(STEEP_DEG[0] + 3.0), (0.1, 0.0))
    steep = _steep(planner, robot)
    steep.judge()  # a fore foot on the 25° ramp, going down it
    assert steep.steep and planner._core.terrain_glide and steep.entries == 1
    (careful,) = requests
    assert careful.period == pytest.approx(1.25 * planner.sched.gait.period)
    limits = steep.limits(make_gait_limits())
    assert limits.vx <= 0.08 + 1e-12
    # off the ramp (all feet on the flat): the walk it replaced, at once in the speed limit
    planner.sched.gait, planner.sched._pending = careful, None
    planner.foot_normal = dict.fromkeys(planner.legs, flat)
    steep.judge()
    assert not steep.steep and not planner._core.terrain_glide
    assert requests[-1] is not careful and requests[-1].period == pytest.approx(2.4)
    assert steep.limits(make_gait_limits()).vx == pytest.approx(0.15)


def make_gait_limits():
    from pronghorn.planning.tuning import gait_tuning

    return gait_tuning("static_walk").limits


@pytest.mark.parametrize(
    ("deg", "v", "steep"),
    [
        (STEEP_DEG[0] + 3.0, (-0.1, 0.0), False),  # climbing it: the tuned walk (10/10 at 25°)
        (STEEP_DEG[0] - 1.0, (0.1, 0.0), False),  # down, but not steep enough
        (STEEP_DEG[0] + 3.0, (0.0, 0.0), False),  # standing: no judgement
        (STEEP_DEG[0] + 3.0, (0.0, 0.1), False),  # across it
    ],
)
def test_only_a_steep_descent_is_careful(robot, deg, v, steep):
    planner, requests = _fake_planner([0.0, 0.0, 1.0], _ramp_normal(deg), v)
    s = _steep(planner, robot)
    s.judge()
    assert s.steep is steep and not requests


def test_a_stopped_robot_is_not_walked_again(robot):
    """A stand (a stop, the end of a walk) pending or running is left alone."""
    planner, requests = _fake_planner([0.0, 0.0, 1.0], _ramp_normal(25.0), (0.1, 0.0))
    planner.sched.request(GAITS["stand"]())
    s = _steep(planner, robot)
    s.judge()
    assert s.steep and not requests


def _next_to_lift(core):
    """(leg index, its time to lift-off) of the stance foot due to lift next."""
    phases = [core.phase(k) for k in range(4)]  # (stance, swing phase, time to lift-off)
    k = min(range(4), key=lambda i: phases[i][2])
    return k, phases[k][2]


def test_a_walk_changed_for_the_careful_one_goes_on_with_the_leg_due_next(robot):
    """A new cycle from its start had a hind leg swing again two slots after its last swing."""
    walk = make_gait("static_walk", robot)
    planner, q, v = standing(robot)
    # mid-cycle: the third slot's shift, the right hind leg due next (the robot held, feet down)
    planner.sched.gait, planner.sched._t0 = walk, -0.52 * walk.period
    t = DT
    planner.update(t, DT, q, v)
    assert all(planner._core.stance)
    leg, wait = _next_to_lift(planner._core)
    assert planner.legs[leg] == "RH" and wait == pytest.approx(0.13 * walk.period, abs=2 * DT)
    careful = careful_walk(walk)
    planner.request_gait(careful)
    t += DT
    planner.update(t, DT, q, v)
    assert planner.sched.gait is careful  # all feet were down: it took effect
    leg_after, wait_after = _next_to_lift(planner._core)
    assert leg_after == leg
    # as far through its slot's shift: the wait scales with the time each walk leaves for it
    shift = walk.period / 4 - walk.swing_time
    shift_careful = careful.period / 4 - careful.swing_time
    assert wait_after == pytest.approx((wait - DT) * shift_careful / shift, abs=2 * DT)


def test_the_base_is_lowered_only_on_ground_steeper_than_the_lean_slope():
    """Above ``LEAN_DEG`` the CoM's downhill lean h·tan θ stays at its ``LEAN_DEG`` value."""
    assert lean_height(0.0) == lean_height(LEAN_DEG) == 1.0
    for deg in (26.0, 28.0, 30.0):
        h = lean_height(deg)
        assert h * np.tan(np.radians(deg)) == pytest.approx(np.tan(np.radians(LEAN_DEG)))
    assert lean_height(30.0) == pytest.approx(0.808, abs=1e-3)
    assert lean_height(60.0) == lean_height(89.9) == 0.75  # no lower than LEAN_MIN


@pytest.mark.parametrize("climbing", [True, False])
def test_a_foot_stepping_onto_a_steep_ramp_lowers_the_base(robot, climbing):
    """Just onto a 30° ramp the plane reads 12° and a fore foot's normal, between both sides, 21°;
    its own step measured 30°: the base's height is set for 30°, up or down."""
    planner, _ = _fake_planner(_ramp_normal(12.0), _ramp_normal(21.0), (-0.1 if climbing else 0.1, 0.0))
    s = _steep(planner, robot)
    s.judge()
    assert planner._core.height_scales == [1.0]
    planner.normal_pair["LF"] = (_ramp_normal(30.0), _ramp_normal(12.0))
    s.judge()
    assert planner._core.height_scales[-1] == pytest.approx(lean_height(30.0))
    planner.normal_pair["LF"] = None  # all four feet on 25° ground: the height comes back
    planner.foot_normal = dict.fromkeys(planner.legs, _ramp_normal(25.0))
    s.judge()
    assert planner._core.height_scales[-1] == pytest.approx(1.0)


def test_the_base_reference_moves_to_its_lowered_height_at_the_lean_speed(robot):
    planner, q, v = standing(robot)
    core, h = planner._core, planner.params.base_height
    t = 0.0
    for _ in range(4):
        t += DT
        planner.update(t, DT, q, v)
    z0 = _base_height(planner)
    for bad in (0.0, 1.5, float("nan")):
        with pytest.raises(ValueError, match="height scale"):
            core.set_height_scale(bad)
    core.set_height_scale(0.8)
    heights, rates = base_references(planner, q, v, t, 1.5)
    assert heights[-1] == pytest.approx(z0 - 0.2 * h, abs=1e-9)  # flat ground: along the vertical
    assert core.height_scale == pytest.approx(0.8)
    fd = np.diff(heights) / DT
    moving = fd < -1e-9
    np.testing.assert_allclose(fd[moving], -planner.params.lean_speed, rtol=1e-6)
    np.testing.assert_allclose(rates[1:][moving], fd[moving], rtol=1e-6)  # its rate fed forward
    assert abs(fd[-1]) < 1e-9 and rates[-1] == 0.0
