"""The locomotion planner's tunable parameters, and the reference robot's scaled to another."""

from __future__ import annotations

from dataclasses import dataclass, replace

from pronghorn.model.scaling import Similarity
from pronghorn.planning.contact import DetectorParams

__all__ = ["LocomotionParams", "scaled_params", "CORE_PARAMS"]


@dataclass
class LocomotionParams:
    """Tunable parameters (runtime-changeable through ``LocomotionPlanner.set``)."""

    base_height: float = 0.50  # above the terrain [m]
    # natural frequency of the base shift filter [rad/s]; at 8 the walk slipped up to 24 mm
    # and had QP failures (10 seeds), at 4 it is slower (0.09 m/s average for 0.15 commanded)
    shift_omega: float = 4.0
    margin: float = 0.04  # the base shift aims the CoM this far inside the support triangle [m]
    liftoff_margin: float = 0.03  # a foot unloads only with the CoM this far inside the others [m]
    foot_kp: float = 400.0
    foot_kd: float = 40.0
    load_ramp_max: float = 0.15  # longest loading/unloading ramp of a foot [s]
    reach_speed: float = 0.15  # a late foot keeps reaching down at this speed [m/s]
    reach_depth: float = 0.08  # ... by at most this much below its planned foothold [m]
    # a static walk's stance foot this far into its ground (along its contact normal) since it came
    # to rest lost its foothold, and reaches for the ground again [m]. Not scaled with the robot: a
    # foot sinks and creeps a few mm into MuJoCo's soft ground whatever its size (solo12 at its
    # scaled 6.75 mm: 5 false losses in 2 s on flat ground, measured)
    drop_depth: float = 0.015
    block_depth: float = 0.015  # a late foot this far above its reference is on the ground [m]
    late_wait_s: float = 0.5  # longest wait for a late foot in a static walk [s]
    # ... in a trot [s], and how fast its late foot reaches down [m/s]. A trot's fore foot stepping
    # past a 15° ramp's crest aims for the ramp's plane, 7 cm above the platform: with a 0.01-s wait
    # it was declared down in the air, the QP loaded it (relaxed), it slammed down at 1.9 kN and the
    # robot fell on 10 of 10 seeds; reaching at 0.5 m/s for up to 0.2 s (past the 0.08-m reach) it
    # found the platform and 10 of 10 climbed. Waiting 0.25 s at the static walk's 0.15 m/s, it
    # stalled on three legs and fell near the ramp's foot on 4 of 4 (measured)
    late_wait_trot_s: float = 0.2
    reach_speed_trot: float = 0.5
    lean_speed: float = 0.1  # the base moves to its height on steep ground this fast [m/s] (planning.steep)
    horizontal_end: float = 0.85  # swing phase at which the foot is over its foothold
    settle_s: float = 0.08  # the estimator trusts a stance foot this long after touchdown [s]
    touchdown_depth: float = 0.005  # the swing aims this far below the expected ground [m]
    step_normal_min: float = 0.05  # shortest step that measures the slope under a foot [m]

    def __setattr__(self, name: str, value) -> None:
        # every change bumps a version, so the planner hands the C++ core its copy only then
        object.__setattr__(self, name, value)
        object.__setattr__(self, "_version", self.__dict__.get("_version", 0) + 1)


# the LocomotionParams' dimensions (``model.scaling``): the rest are ratios
_PARAM_DIMENSIONS = {
    "base_height": "length",
    "shift_omega": "rate",
    "margin": "length",
    "liftoff_margin": "length",
    "foot_kp": "stiffness",
    "foot_kd": "damping",
    "load_ramp_max": "time",
    "reach_speed": "speed",
    "reach_depth": "length",
    "block_depth": "length",
    "late_wait_s": "time",
    "late_wait_trot_s": "time",
    "reach_speed_trot": "speed",
    "lean_speed": "speed",
    "settle_s": "time",
    "touchdown_depth": "length",
    "step_normal_min": "length",
}
# arrival needs 25 N: a foot decelerating in the air read 18 N over 3 ticks, 4 cm over a platform; a late
# foot held up at the ground, sliding on ice, read 10 N on 1 tick in 2-3: 3 within 5 (measured)
_DETECTOR = DetectorParams(confirm_ticks=3, confirm_window=5, arrive_force=25.0)


def scaled_params(robot) -> tuple[LocomotionParams, DetectorParams]:
    """The planner's and the contact detector's parameters for ``robot``.

    The reference robot's, scaled by its size and mass (``model.scaling``): lengths, times,
    speeds and gains by its legs, the detector's force thresholds by its weight.
    """
    s = Similarity.of(robot)
    params = LocomotionParams()
    for name, dimension in _PARAM_DIMENSIONS.items():
        setattr(params, name, s.scale(dimension, getattr(params, name)))
    d = _DETECTOR
    detector = replace(
        d,
        force_on=s.scale("force", d.force_on),
        force_off=s.scale("force", d.force_off),
        arrive_force=s.scale("force", d.arrive_force),
        speed_max=s.scale("speed", d.speed_max),
        clearance_tol=s.scale("length", d.clearance_tol),
    )
    return params, detector


# the LocomotionParams the per-tick path reads (the rest are read here, at events)
CORE_PARAMS = (
    "base_height",
    "shift_omega",
    "margin",
    "liftoff_margin",
    "load_ramp_max",
    "reach_speed",
    "reach_depth",
    "drop_depth",
    "block_depth",
    "late_wait_s",
    "late_wait_trot_s",
    "reach_speed_trot",
    "lean_speed",
    "horizontal_end",
    "settle_s",
)
