"""Where the ground bends along a foot's step: a ramp's crest or foot, from the recent footholds.

A foot put down on a bend stands on an edge it cannot see: on a 25° descent a hind foot landed on
the crest's edge, slid off it, and the robot fell (seed 0, measured). The feet that went before
have stood on both sides of the bend: their footholds in a corridor along the step, as height
against distance along it, lie on two lines, and the bend is where the lines meet. The first foot
to reach a bend has none beyond it (at the course's ramp foot such a foot's probe slid down the
ramp's face, which ``estimation.friction`` tells from its motion out of its plane).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Bend", "find_bend"]


@dataclass(frozen=True)
class Bend:
    """A bend at distance ``s`` along the step from its foothold, between two straight profiles.

    ``before`` and ``after``: (height at s, slope dz/ds) of the ground on either side.
    """

    s: float
    before: tuple[float, float]
    after: tuple[float, float]
    angle: float  # between the two profiles [rad]

    def height(self, s: float) -> float:
        """Ground height at distance s along the step, on the side of the bend s lies on."""
        z, g = self.before if s <= self.s else self.after
        return z + g * (s - self.s)


def _line(s: np.ndarray, z: np.ndarray) -> tuple[float, float, float]:
    """(intercept at 0, slope, rms residual) of the least-squares line z(s)."""
    A = np.stack([np.ones_like(s), s], axis=1)
    coef, *_ = np.linalg.lstsq(A, z, rcond=None)
    rms = float(np.sqrt(np.mean((A @ coef - z) ** 2)))
    return float(coef[0]), float(coef[1]), rms


def find_bend(
    points,
    p,
    direction,
    half_width: float = 0.1,
    reach: float = 0.6,
    min_angle: float = math.radians(8.0),
    max_rms: float = 0.006,
    min_spread: float = 0.04,
) -> Bend | None:
    """The bend in the ground nearest the foothold ``p`` along ``direction``, or None.

    Args:
        points: Recent footholds (ground points under the feet, world) [m].
        p: The foothold (world) [m]; only its x, y are used.
        direction: The step's horizontal direction (world, need not be unit).
        half_width: The corridor's half width across the step [m].
        reach: How far along the step, either way, footholds count [m].
        min_angle: The least change of slope that is a bend [rad].
        max_rms: Each side's footholds must lie this close to its line [m].
        min_spread: ... and spread at least this much along the step [m].

    The footholds in the corridor are split, in every way that leaves two on each side, into
    those before and after; the split whose two lines fit best, if they fit within ``max_rms``,
    meet at ``min_angle`` or more, and meet between the two groups, is the bend.
    """
    d = np.asarray(direction, dtype=float)[:2]
    norm = float(np.linalg.norm(d))
    if not (np.isfinite(norm) and norm > 1e-9):
        return None
    d = d / norm
    across = np.array([-d[1], d[0]])
    q = np.asarray(points, dtype=float).reshape(-1, 3)
    rel = q[:, :2] - np.asarray(p, dtype=float)[:2]
    s, w = rel @ d, rel @ across
    keep = (np.abs(w) <= half_width) & (np.abs(s) <= reach)
    s, z = s[keep], q[keep, 2]
    order = np.argsort(s)
    s, z = s[order], z[order]
    best = None
    for k in range(2, len(s) - 1):
        a, b = slice(0, k), slice(k, len(s))
        if s[k - 1] - s[0] < min_spread or s[-1] - s[k] < min_spread:
            continue
        za, ga, ra = _line(s[a], z[a])
        zb, gb, rb = _line(s[b], z[b])
        if max(ra, rb) > max_rms or abs(ga - gb) < 1e-9:
            continue
        angle = abs(math.atan(ga) - math.atan(gb))
        sc = (zb - za) / (ga - gb)
        if angle < min_angle or not (s[k - 1] - 0.02 <= sc <= s[k] + 0.02):
            continue
        cost = ra + rb
        if best is None or cost < best[0]:
            best = (cost, Bend(sc, (za + ga * sc, ga), (zb + gb * sc, gb), angle))
    return None if best is None else best[1]
