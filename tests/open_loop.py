"""The planner open-loop, shared by the planning tests: the robot held in its stand.

The lift-off balance check is off and q never moves, so each tick's references are the
locomotion core's alone (``ctrl.task_reference`` reads them).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from pronghorn import _core
from pronghorn.control import core_model, make_controller
from pronghorn.planning.gait import GAITS
from pronghorn.planning.locomotion import LocomotionPlanner

DT = 0.0025


def standing(robot, gait=None):
    """(planner, q, v): a planner over the robot standing still, ``gait`` (a stand) in effect."""
    kin = _core.Kinematics(core_model(robot))
    q = np.zeros(19)
    q[2], q[6] = 0.54, 1.0
    q[7:] = robot.q_stand
    planner = LocomotionPlanner(robot, make_controller(robot), kin, q, gait or GAITS["stand"]())
    planner.params = replace(planner.params, liftoff_margin=-1.0)  # no balance hold: q does not move
    return planner, q, np.zeros(18)


def base_references(planner, q, v, t: float, seconds: float):
    """Tick ``seconds`` from ``t``: the base task's reference heights and their rates, per tick."""
    heights, rates = [], []
    for _ in range(int(seconds / DT)):
        t += DT
        planner.update(t, DT, q, v)
        p, vel, _ = planner.ctrl.task_reference(planner.tasks["base"])
        heights.append(p[2])
        rates.append(vel[2])
    return np.array(heights), np.array(rates)
