"""A trot's late foot reaches down for the ground, and its gait waits for it.

A trot's fore foot stepping past a ramp's crest aims for the ramp's plane, centimetres above the
platform. Declared down after 0.01 s there, in the air, it was loaded by the QP and slammed down;
the 15° trot fell on every seed. The planner runs open-loop here (the robot held in its stand, the
lift-off balance check off), so the foot never touches anything: each tick's references are the
core's alone.
"""

import numpy as np
import pytest
from tests.open_loop import DT, standing

from pronghorn.planning.tuning import make_gait


def test_a_trots_late_foot_reaches_down_and_the_others_wait(robot):
    planner, q, v = standing(robot, make_gait("trot", robot))
    p = planner.params
    planner.set_command(0.3, 0.0, 0.0)
    t = 0.0
    while not planner.footholds:
        t += DT
        planner.update(t, DT, q, v)
    leg = next(iter(planner.footholds))
    k = planner.legs.index(leg)
    target_z = planner.footholds[leg][2]
    late, heights, others_down = [], [], []
    for _ in range(int(1.0 / DT)):
        t += DT
        planner.update(t, DT, q, v)
        stance = dict(zip(planner.legs, planner.stance_flags, strict=True))
        if planner._core.contact_state(k) == 2:  # LATE: its swing over, no ground found
            late.append(t)
            heights.append(planner.ctrl.task_reference(planner.tasks[leg])[0][2])
            others_down.append([stance[o] for o in planner.legs if o != leg])
        elif late:
            break
    assert late, "the foot never went late"
    # it reached down at the trot's speed, by at most reach_depth below its foothold
    z = np.array(heights)
    speed = -np.diff(z[: int(0.5 * p.reach_depth / p.reach_speed_trot / DT)]) / DT
    assert speed == pytest.approx(p.reach_speed_trot, rel=1e-6)
    assert z.min() == pytest.approx(target_z - p.reach_depth, abs=1e-6)
    # put down without evidence only after the trot's wait, long enough for the whole reach
    assert late[-1] - late[0] == pytest.approx(p.late_wait_trot_s, abs=2 * DT)
    assert p.late_wait_trot_s >= p.reach_depth / p.reach_speed_trot
    # meanwhile the schedule waited: the other pair did not lift off
    assert all(sum(d) >= 2 for d in others_down)
    assert planner.stance_flags[k]
