"""A leg's kinematics for a scripted operator: the foot from the hip, the stretched leg, and IK.

Used by ``estop`` to plan a foot path whose knee crosses the fully stretched (singular)
configuration: the leg's forward kinematics from the hip (``LegFK``), the knee angle and reach
of the stretched leg (``full_stretch``), and joint solutions with the knee on either side.
"""

from __future__ import annotations

import numpy as np

__all__ = ["LegFK", "full_stretch", "leg_ik", "leg_sigma_ratio", "other_knee_ik", "press_stance"]


def full_stretch(fk: LegFK, j_stand: np.ndarray) -> tuple[float, float]:
    """(knee angle, hip-to-foot distance) of the fully stretched leg, from the model."""
    best = (0.0, 0.0)
    j = np.array(j_stand, dtype=float)
    for kfe in np.linspace(-0.5, 0.7, 1201):
        j[2] = kfe
        d = float(np.linalg.norm(fk(j)))
        if d > best[1]:
            best = (float(kfe), d)
    return best


class LegFK:
    """Foot-sphere centre from the hip (``hip_frame``), base frame, as a function of a leg's joints."""

    def __init__(self, robot, leg: str) -> None:
        from pronghorn import _core
        from pronghorn.control import core_model

        self._kin = _core.Kinematics(core_model(robot))
        self._q = np.zeros(robot.nq)
        self._q[6], self._q[7:] = 1.0, robot.q_stand
        self._k = 7 + np.array(robot.leg_joints(leg))
        self._leg, self._hip, self._v = leg, robot.hip_frame(leg), np.zeros(robot.nq - 1)

    def __call__(self, j: np.ndarray) -> np.ndarray:
        self._q[self._k] = j
        self._kin.compute_motion(self._q, self._v)  # placements only
        foot = np.asarray(self._kin.frame_pose(self._leg)[0])
        return foot - np.asarray(self._kin.frame_pose(self._hip)[0])


def other_knee_ik(fk, target: np.ndarray, j_from: np.ndarray, straight: float) -> np.ndarray:
    """Joints that put the foot at ``target`` with the knee on the other side of ``straight``.

    The knee is bent to the other side than in ``j_from`` (within π of straight); of the
    solutions found from a grid of starts, the one nearest ``j_from``.
    """
    side = -np.sign(j_from[2] - straight)
    best = None
    for hfe in np.linspace(-np.pi, np.pi, 13):
        for bend in (0.3, 0.8, 1.5):
            try:
                j = leg_ik(fk, target, np.array([j_from[0], j_from[1] + hfe, straight + side * bend]))
            except RuntimeError:
                continue
            if not (0.0 < side * (j[2] - straight) < np.pi):
                continue
            if best is None or np.linalg.norm(j - j_from) < np.linalg.norm(best - j_from):
                best = j
    if best is None:
        raise RuntimeError("no leg configuration reaches the target with the knee on its other side")
    return best


def leg_ik(fk, target: np.ndarray, j0: np.ndarray, iters: int = 50) -> np.ndarray:
    """Joints of one leg that put its foot at ``target`` (from ``fk``'s frame), from ``j0``.

    Damped Gauss-Newton on a finite-difference Jacobian; raises if it does not converge to 1 mm.
    """
    j = np.asarray(j0, dtype=float).copy()
    for _ in range(iters):
        e = target - fk(j)
        if np.linalg.norm(e) < 1e-6:
            break
        J = np.column_stack([(fk(j + 1e-6 * np.eye(3)[i]) - fk(j)) / 1e-6 for i in range(3)])
        j += np.linalg.solve(J.T @ J + 1e-4 * np.eye(3), J.T @ e)
    if np.linalg.norm(target - fk(j)) > 1e-3:
        raise RuntimeError(f"leg IK did not converge ({np.linalg.norm(target - fk(j)):.4f} m off)")
    return j


def press_stance(
    fk,
    hip: np.ndarray,
    target: np.ndarray,
    j_from: np.ndarray,
    straight: float,
    limits: tuple[np.ndarray, np.ndarray],
    margin: float = 0.1,
    lateral: float = 0.05,
    rises: tuple[float, ...] = (0.0, 0.03, 0.06),
    step: float = 0.01,
) -> tuple[np.ndarray, np.ndarray]:
    """The smallest move of the hip (base frame, level base) that brings a press inside the leg's joint range.

    A leg without a hip-yaw joint reaches sideways only by abduction, and near its full stretch
    forward the abduction a lateral offset needs grows steeply (the E-stop at 0.50 m needed
    LF_HAA at 0.77-0.79 rad from the default stance, beyond its 0.49 rad limit). Candidates
    ``(dx, dy, dz)``: ``dy`` in steps of ``step`` up to ``lateral`` either way, ``dz`` one of
    ``rises`` up; ``dx`` keeps the hip's distance to ``target`` (the leg as stretched at the press
    as planned). Tried smallest first (``|dy| + |dz|``); the first whose joints at ``target``
    (a point just short of the press, reached with the knee on the other side of ``straight``
    from ``j_from``) are ``margin`` inside ``limits``, and that still reaches within the limits
    a ``step`` to either side, is returned with those joints. Raises RuntimeError if none does.
    """
    lo, hi = (np.asarray(x, dtype=float) for x in limits)
    d0 = np.asarray(target, dtype=float) - np.asarray(hip, dtype=float)
    dist = float(np.linalg.norm(d0))

    def ahead(dy: float, dz: float) -> float | None:  # the target's x from the moved hip, as far away
        rest = dist**2 - (d0[1] - dy) ** 2 - (d0[2] - dz) ** 2
        return float(np.sqrt(rest)) if rest > 0.0 else None

    def joints(dy: float, dz: float, m: float):
        x = ahead(dy, dz)
        if x is None:
            return None
        try:
            j = other_knee_ik(fk, np.array([x, d0[1] - dy, d0[2] - dz]), j_from, straight)
        except RuntimeError:
            return None
        return j if np.all(j >= lo + m) and np.all(j <= hi - m) else None

    n = int(round(lateral / step))
    candidates = [(i * step, dz) for i in range(-n, n + 1) for dz in rises]
    # (rounded: 0.01 + 0.06 must tie with 0.04 + 0.03, and the tie go to the smaller rise)
    for dy, dz in sorted(candidates, key=lambda c: (round(abs(c[0]) + abs(c[1]), 9), c[1], abs(c[0]))):
        j = joints(dy, dz, margin)
        if j is not None and all(joints(dy + s, dz, 0.0) is not None for s in (-step, step)):
            moved = dy != 0.0 or dz != 0.0  # (unmoved: exactly 0, not a rounding of it)
            dx = d0[0] - ahead(dy, dz) if moved else 0.0
            return np.array([dx, dy, dz]), j
    raise RuntimeError(
        f"no stance within {lateral:.2f} m sideways and {max(rises):.2f} m up "
        "puts the press in the leg's joint range"
    )


def leg_sigma_ratio(robot, kin, foot: str, joints: np.ndarray) -> np.ndarray:
    """σ_min of the foot's leg Jacobian at each joint triple, over its value in the stand (0: stretched)."""
    k = np.array(robot.leg_joints(foot))
    q = np.zeros(robot.nq)
    q[6], q[7:] = 1.0, robot.q_stand

    def sigma(j):
        q[7 + k] = j
        kin.compute(q, np.zeros(robot.nq - 1))
        J = np.asarray(kin.frame_jacobian(foot))[:3, 6 + k]
        return float(np.linalg.svd(J, compute_uv=False)[-1])

    stand = sigma(robot.q_stand[k])
    return np.array([sigma(j) for j in joints]) / stand
