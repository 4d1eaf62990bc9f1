"""Planning: gaits, footsteps, swing and base trajectories."""

from pronghorn.planning.gait import GAITS, FootPhase, Gait, GaitScheduler, swing_profile

__all__ = ["GAITS", "FootPhase", "Gait", "GaitScheduler", "swing_profile"]
