"""Where a static walk's and a trot's feet go: a swing's foothold, off bends, and again on a stop.

Functions of a ``LocomotionPlanner`` (its core's base state and command at this tick, its terrain
estimate and nominal stance); the planner calls ``plan`` at each lift-off and ``retarget_on_stop``
when its command becomes zero.
"""

from __future__ import annotations

import math

import numpy as np

from pronghorn.planning.footstep import raibert_foothold

__all__ = ["plan", "off_bends", "retarget_on_stop"]

FOOTHOLD_REACH = 0.2  # the farthest a foothold moves from its nominal point [m]
VELOCITY_GAIN_S = 0.03  # the footholds' velocity feedback (Raibert's k_v) [s]
# a static walk's foothold keeps this far from a bend in the ground along its step: the foot
# sphere's radius (3 cm) and its landing error [m]
BEND_CLEARANCE = 0.06
# on a stop, a static walk's swing whose foothold, planned again, moves this far is retargeted [m]
RETARGET = 0.02


def plan(planner, leg: str) -> np.ndarray:
    """The foothold (sphere centre) for a swing of ``leg`` that starts now."""
    core = planner._core
    g = planner.sched.gait
    base_W = core.base_position
    v_cmd_W = core.command_velocity_world
    c, sn = math.cos(core.tick_yaw), math.sin(core.tick_yaw)
    Ryaw = np.array([[c, -sn, 0.0], [sn, c, 0.0], [0.0, 0.0, 1.0]])
    nominal = base_W + Ryaw @ planner.nominal_B[leg]
    nominal[2] = planner.terrain.plane.height(nominal[0], nominal[1])
    cmd_W = np.array([v_cmd_W[0], v_cmd_W[1], planner.cmd[2]])
    p1 = raibert_foothold(
        nominal,
        base_W,
        core.base_velocity_world,
        cmd_W,
        g.duty * g.period,
        g.swing_time,
        planner.terrain.plane,
        k_v=planner._size.scale("time", VELOCITY_GAIN_S),
        reach=planner._size.scale("length", FOOTHOLD_REACH),
    )
    local = planner.terrain.local_height(p1[0], p1[1])
    if local is not None:  # where the ground bends the footholds know better than the plane
        p1[2] = local
    p1 = off_bends(planner, leg, p1)
    # sphere centre above the ground, aimed slightly into it so that a foot arriving
    # on time presses with a few newtons and the detector sees the contact at once
    return p1 + planner._normal * (planner._radius[leg] - planner.params.touchdown_depth)


def off_bends(planner, leg: str, p1: np.ndarray) -> np.ndarray:
    """The foothold moved along its step off a crest in the ground (``estimation.bends``).

    To the nearer side, ``BEND_CLEARANCE`` from the bend, at that side's height.
    """
    if planner.sched.gait.name != "static_walk":
        return p1
    p0 = planner.anchor[leg] - np.array([0.0, 0.0, planner._radius[leg]])
    step = p1[:2] - p0[:2]
    length = float(np.hypot(*step))
    clear = planner._size.scale("length", BEND_CLEARANCE)
    if length < clear:
        return p1
    bend = planner.terrain.bend_near(p1, step)
    # convex bends only (the ground bends down along the step: a crest), whose edge a foot
    # slides off; a foot at a ramp's foot is held in the corner, and moving it there made the
    # 25° climb fall on 1 of 10 seeds (10/10 climbed without, measured)
    if bend is None or abs(bend.s) >= clear or bend.after[1] >= bend.before[1]:
        return p1
    s = bend.s - clear if bend.s > 0.0 else bend.s + clear
    out = p1.copy()
    out[:2] += s * step / length
    out[2] = bend.height(s)
    planner.bend_moves.append((planner._t, leg, float(s)))
    return out


def retarget_on_stop(planner) -> None:
    """On a stop, a static walk's swings take the footholds of the zero command.

    A foothold is planned a swing and half a stance ahead (1.3 s in ANYmal's static walk): a
    foot that lifted at 0.15 m/s one tick before a stop landed 19 cm ahead of its hip, and the
    three-legged stance over it put an E-stop press 6 cm closer to the button than it was
    planned for (seed 7, measured). The core blends the new foothold in over the rest of the
    swing's motion, in the first half of it only, once per swing (``retarget_swing``).
    Only a stop: a swing retargeted at the walk's start (19 cm forward) changed every stance
    after it, and left the 0.50 m press 1.8 cm further from its button (seed 0, measured);
    other changes of speed are left to the next footholds' velocity feedback.
    """
    planner._replan = False
    if planner.sched.gait.name != "static_walk":
        return
    core, reach = planner._core, planner._size.scale("length", RETARGET)
    for k, leg in enumerate(planner.legs):
        old = planner.footholds.get(leg)  # (a swing's, until its touchdown)
        if old is None:
            continue
        bends = len(planner.bend_moves)
        p1 = plan(planner, leg)
        moved = float(np.linalg.norm(p1 - old))
        # the core refuses a swing past the first half of its motion, or retargeted already
        if moved > reach and core.retarget_swing(k, p1):
            planner.footholds[leg] = p1
            planner.retargets.append((planner._t, leg, moved))
        else:  # the foothold stays: so does the record of its moves off bends
            del planner.bend_moves[bends:]
