"""Dynamic similarity: the tunings made on one robot, scaled to another by its size and mass.

Every default in pronghorn (gait timing, step heights, speeds, gains, scenario distances) was
tuned on the reference robot, a quadruped with legs of ``REFERENCE_LEG_M`` and a mass of
``REFERENCE_MASS_KG`` (ANYbotics' ANYmal C). Another robot runs the same motions scaled by Froude
similarity (the same ratio of inertial to gravitational forces): with λ = ℓ / ℓ_ref its lengths
scale by λ, its times by √λ, its speeds by √λ, its turning rates by 1/√λ, its
acceleration-level gains by 1/λ (stiffness) and 1/√λ (damping), and its forces by its mass ratio.
λ and the mass ratio are rounded to 1 %: a robot within 0.5 % of the reference's size runs the
reference's numbers exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["REFERENCE_LEG_M", "REFERENCE_MASS_KG", "Similarity", "DIMENSIONS"]

REFERENCE_LEG_M = 0.506  # hip flexion joint to foot at the stand, the tunings' robot [m]
REFERENCE_MASS_KG = 52.1  # ... and its mass [kg]

# what each dimension's values are multiplied by, from λ (size) and m (mass ratio)
_FACTORS = {
    "length": lambda lam, m: lam,
    "time": lambda lam, m: math.sqrt(lam),
    "speed": lambda lam, m: math.sqrt(lam),
    "rate": lambda lam, m: 1.0 / math.sqrt(lam),
    "stiffness": lambda lam, m: 1.0 / lam,
    "damping": lambda lam, m: 1.0 / math.sqrt(lam),
    "force": lambda lam, m: m,
}

# the dimension of a parameter, by its name in its group (names not listed are dimensionless or
# do not depend on the robot: angles, ratios, counts, friction, seeds, sensor noise)
DIMENSIONS = {
    # controller
    "base_kp": "stiffness",
    "base_kd": "damping",
    "base_rot_kp": "stiffness",
    "base_rot_kd": "damping",
    "foot_kp": "stiffness",
    "foot_kd": "damping",
    # gaits and walking scenarios
    "speed": "speed",
    "distance": "length",
    "period": "time",
    "step_height": "length",
    "swing_kp": "stiffness",
    "swing_kd": "damping",
    "turn_rate": "rate",
    "ramp_s": "time",
    "shift_omega": "rate",
    # terrain
    "start": "length",
    "length": "length",
    "platform": "length",
    "width": "length",
    # circle
    "radius": "length",
    "lower": "length",
    "lift": "length",
    "shift_s": "time",
    "lift_s": "time",
    # stand
    "push_n": "force",
    "recover_tol_m": "length",
}


@dataclass(frozen=True)
class Similarity:
    """How a robot compares with the reference: ``size`` λ = ℓ / ℓ_ref and ``mass`` m / m_ref."""

    size: float = 1.0
    mass: float = 1.0

    @classmethod
    def of(cls, robot) -> Similarity:
        """The similarity of ``robot`` (a ``RobotDescription``) to the reference, rounded to 1 %."""
        return cls(round(robot.leg_length / REFERENCE_LEG_M, 2), round(robot.mass / REFERENCE_MASS_KG, 2))

    def factor(self, dimension: str) -> float:
        """What a value of ``dimension`` is multiplied by."""
        if dimension not in _FACTORS:
            raise ValueError(f"unknown dimension '{dimension}' (valid: {', '.join(_FACTORS)})")
        return _FACTORS[dimension](self.size, self.mass)

    def scale(self, dimension: str, value: float) -> float:
        """``value`` (the reference robot's) for this robot."""
        f = self.factor(dimension)
        return value if f == 1.0 else value * f

    def params(self, groups: dict) -> dict:
        """Parameter groups (``{group: {name: value}}``) with every dimensioned default scaled."""
        out = {}
        for group, values in groups.items():
            out[group] = {
                k: self.scale(DIMENSIONS[k], v) if k in DIMENSIONS and isinstance(v, float) else v
                for k, v in values.items()
            }
        return out
