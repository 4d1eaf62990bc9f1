"""Two diagonal feet down (a trot's stance): the constrained space has exactly one passive direction.

With point feet at LF and RH, no joint torque can rotate the body about the line through the two
feet, so G Gᵀ (the joint torques' map onto the constrained coordinates) is singular in exact
arithmetic, and in floating point only by rounding. The controller must find that direction
every time (``passive_dim == 1``): it once passed such a G Gᵀ as full rank on ~9 % of the trot's
two-foot ticks (its Cholesky pivot ratio of 5e-7 ... 2e-6 was read against 1e-6), and inverting
it turned rounding into motor torques of thousands of N m (trot seed 1: a failed QP, the LF foot
kicked off the ground, 26.5 mm of slip).
"""

import numpy as np
import pytest

from pronghorn.control import make_controller


@pytest.mark.parametrize("pair", [("LF", "RH"), ("RF", "LH")])
def test_every_diagonal_pair_state_has_one_passive_direction(robot, pair):
    ctrl = make_controller(robot)
    i = ctrl.add_task("base", [True] * 6, 1)
    ctrl.set_task_reference(i, np.array([0.0, 0, 0.5]), np.array([0.0, 0, 0, 1]), np.zeros(6), np.zeros(6))
    ctrl.set_contacts(list(pair))
    rng = np.random.default_rng(1)
    misjudged, worst = 0, 0.0
    n = 400
    for _ in range(n):
        q = np.zeros(19)
        q[2] = 0.5
        axis = rng.normal(size=3)
        angle = rng.uniform(0.0, 0.15)
        q[3:6] = np.sin(angle / 2) * axis / np.linalg.norm(axis)
        q[6] = np.cos(angle / 2)
        q[7:] = robot.q_stand + rng.uniform(-0.3, 0.3, 12)
        v = rng.normal(0.0, 0.3, 18)
        ctrl.compute(q, v)
        if ctrl.passive_dim != 1:
            misjudged += 1
            worst = max(worst, float(np.abs(ctrl.tau_m).max()))
    assert misjudged == 0, f"{misjudged} of {n} states judged fully actuated (|tau_m| up to {worst:.0f} N m)"
