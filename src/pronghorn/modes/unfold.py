"""``Unfold``: back onto the feet after the torque was off, in joint space."""

from __future__ import annotations

import numpy as np

from pronghorn.geometry import min_jerk

__all__ = ["Unfold"]


class Unfold:
    """The joints to the sit posture on a min-jerk reference, by a joint PD.

    Limp, the robot slumps onto its prongs and knees with its feet in the air (measured after a
    category 1 sit: pitched 0.25 rad, resting on six points, none of them a foot), where the
    whole-body controller's four stance feet are not. A joint PD on a min-jerk reference folds the
    legs back under the body to the posture it sat with; the planner then starts again from
    where the feet are, and the base rises from there.
    """

    KP, KD = 200.0, 5.0  # [N m/rad], [N m s/rad]
    MOVE_S, HOLD_S = 1.0, 0.3

    def __init__(self, t0: float, q_from: np.ndarray, q_to: np.ndarray) -> None:
        self.t0, self.q_from, self.q_to = t0, np.array(q_from, dtype=float), np.array(q_to, dtype=float)

    def torque(self, t: float, qj: np.ndarray, vj: np.ndarray) -> np.ndarray:
        """The PD torque toward the reference at time t."""
        s, ds, _ = min_jerk(t, self.t0, self.t0 + self.MOVE_S)
        ref = self.q_from + s * (self.q_to - self.q_from)
        vref = ds * (self.q_to - self.q_from)
        return self.KP * (ref - qj) + self.KD * (vref - vj)

    def done(self, t: float) -> bool:
        """Whether the legs are folded and held."""
        return t - self.t0 >= self.MOVE_S + self.HOLD_S
