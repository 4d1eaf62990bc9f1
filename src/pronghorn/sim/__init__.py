"""MuJoCo simulation: world, scenes and the state-source interface."""

from pronghorn.sim.world import Simulator, flat_ground

__all__ = ["Simulator", "flat_ground"]
