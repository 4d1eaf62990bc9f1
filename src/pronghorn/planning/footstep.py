"""One-step-ahead footstep planning from a base velocity command (Raibert heuristic).

For a leg about to swing, the foothold is its nominal stance point (under the hip,
rotated with the base), moved by where the hip will be at mid-stance and corrected
by the velocity error:

    p = p_nom + (R_z(ω_z T) − I) r + v_cmd T + k_v (v − v_cmd),   T = T_sw + T_st/2,

with r the nominal point relative to the base (the yaw turns it about the base),

clamped to a kinematic reach around the nominal point and projected onto the
estimated terrain plane. Commands beyond the gait's limits are clamped and the
clamp is reported.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pronghorn.geometry import TerrainPlane

__all__ = ["TerrainPlane", "VelocityLimits", "clamp_command", "raibert_foothold"]


def _finite(name: str, x, shape) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} contains NaN or Inf")
    return a


@dataclass(frozen=True)
class VelocityLimits:
    """Largest base velocity command a gait accepts [m/s, m/s, rad/s]."""

    vx: float = 0.5
    vy: float = 0.2
    wz: float = 0.6


def clamp_command(cmd, limits: VelocityLimits) -> tuple[np.ndarray, bool]:
    """Clamp (v_x, v_y, ω_z) to the limits; returns the command and whether it was clamped."""
    c = _finite("velocity command", cmd, (3,))
    lim = np.array([limits.vx, limits.vy, limits.wz])
    out = np.clip(c, -lim, lim)
    return out, bool(np.any(out != c))


def raibert_foothold(
    p_nominal_W,
    base_pos_W,
    v_base_W,
    cmd_W,
    stance_time: float,
    swing_time: float,
    terrain: TerrainPlane | None = None,
    k_v: float = 0.03,
    reach: float = 0.15,
) -> np.ndarray:
    """Foothold for a leg that lifts now.

    Args:
        p_nominal_W: Nominal stance point of the leg now (under its hip), world (3,).
        base_pos_W: Base position now (3,) (the yaw rotation is about it).
        v_base_W: Measured (estimated) base linear velocity, world (3,).
        cmd_W: Command (v_x, v_y, ω_z) with the linear part in world axes (3,).
        stance_time: Stance duration of the gait [s].
        swing_time: Swing duration [s].
        terrain: Plane the foothold is projected on (flat ground at z = 0 by default).
        k_v: Velocity feedback gain [s].
        reach: Largest horizontal distance from the nominal point [m].
    """
    p_nom = _finite("nominal foothold", p_nominal_W, (3,))
    base = _finite("base position", base_pos_W, (3,))
    v = _finite("base velocity", v_base_W, (3,))
    cmd = _finite("velocity command", cmd_W, (3,))
    if not (stance_time > 0 and swing_time > 0 and reach > 0 and k_v >= 0):
        raise ValueError("stance/swing times and reach must be > 0, k_v >= 0")
    horizon = swing_time + 0.5 * stance_time
    v_cmd = np.array([cmd[0], cmd[1], 0.0])
    yaw = cmd[2] * horizon
    c, s = np.cos(yaw), np.sin(yaw)
    r = p_nom[:2] - base[:2]
    rotated = np.array([c * r[0] - s * r[1], s * r[0] + c * r[1]])
    step = (rotated - r) + v_cmd[:2] * horizon + k_v * (v[:2] - v_cmd[:2])
    norm = np.linalg.norm(step)
    if norm > reach:
        step *= reach / norm
    xy = p_nom[:2] + step
    plane = terrain or TerrainPlane()
    return np.array([xy[0], xy[1], plane.height(xy[0], xy[1])])
