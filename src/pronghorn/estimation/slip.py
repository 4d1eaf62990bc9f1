"""What a slipping foot's kinematics and forces say: the holding feet's reference, and Coulomb's onset.

Pure functions of a foot's recent history, used each tick by ``friction.FrictionEstimator``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["holding_reference", "reference_floats", "slip_onset"]


def holding_reference(vel: np.ndarray, tol: float) -> np.ndarray:
    """The velocity the standing feet would have if only they stood still (n × 3 → 3).

    Feet on the ground do not move; all of them but at most one agreeing (within ``tol`` of
    one another) are taken to hold, and their mean velocity is the estimated base motion's error,
    which every foot's is measured against: what the kinematics alone say, immune to a slipping
    foot dragging the estimate. With two feet, or no such majority, zero: the estimated base motion.
    """
    return np.array(reference_floats([list(map(float, v)) for v in np.asarray(vel, dtype=float)], tol))


def reference_floats(vel: list, tol: float) -> list:
    """``holding_reference`` on Python floats (it runs every tick: NumPy's calls cost more on 4 × 3)."""
    n = len(vel)
    if n < 3:
        return [0.0, 0.0, 0.0]
    tol2 = tol * tol
    near = [[(a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2 + (a[2] - b[2]) ** 2 < tol2 for b in vel] for a in vel]
    counts = [sum(row) for row in near]
    best = max(counts)
    if best < n - 1:
        return [0.0, 0.0, 0.0]
    if best == n:
        group = vel
    else:
        tied = [i for i, c in enumerate(counts) if c == best]
        i = min(tied, key=lambda j: vel[j][0] ** 2 + vel[j][1] ** 2 + vel[j][2] ** 2)  # nearest rest
        group = [v for v, close in zip(vel, near[i], strict=True) if close]
    m = len(group)
    return [sum(v[0] for v in group) / m, sum(v[1] for v in group) / m, sum(v[2] for v in group) / m]


def slip_onset(
    ratios: np.ndarray, speeds: np.ndarray, alpha: float, floor: float, step: float = 0.0025
) -> float:
    """The friction coefficient that best explains a foot's speed growing with its force ratio.

    Coulomb: a foot slides once its force ratio r exceeds μ, and the excess accelerates it, so
    its speed is v_k = c + β Σ_{j ≤ k} max(r_j − μ, 0) (β: the unknown inverse mass over the
    tick; c: the noise's floor, a speed being a norm), seen through the same low-pass filter as
    the measured speeds. For each μ on a grid from ``floor`` to the largest ratio, (c, β) is the
    least-squares fit; the μ with the smallest residual wins. Ticks oldest first.
    """
    ratios, speeds = np.asarray(ratios, dtype=float), np.asarray(speeds, dtype=float)
    hi = float(ratios.max()) if len(ratios) else floor
    if len(ratios) < 4 or hi <= floor:
        return max(floor, hi)
    grid = np.arange(floor, hi, step)
    excess = np.maximum(ratios[None, :] - grid[:, None], 0.0)  # (grid, ticks)
    drive = np.cumsum(excess, axis=1)
    model = np.empty_like(drive)  # the filter's output for each candidate
    acc = np.zeros(len(grid))
    for j in range(drive.shape[1]):
        acc += alpha * (drive[:, j] - acc)
        model[:, j] = acc
    # v ≈ c + β m for each candidate (c: the noise's floor, a speed being a norm), least squares
    n = model.shape[1]
    m1, mm, mv = model.sum(axis=1), np.einsum("gt,gt->g", model, model), model @ speeds
    v1 = speeds.sum()
    det = n * mm - m1 * m1
    ok = det > 1e-12
    beta = np.where(ok, (n * mv - m1 * v1) / np.where(ok, det, 1.0), 0.0)
    beta = np.maximum(beta, 0.0)
    c = (v1 - beta * m1) / n
    fit = c[:, None] + beta[:, None] * model
    residual = np.einsum("gt,gt->g", speeds[None, :] - fit, speeds[None, :] - fit)
    return float(grid[int(np.argmin(residual))])
