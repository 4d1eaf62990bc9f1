"""Robot descriptions and simulator model generation."""

from pronghorn.model.description import ContactPoint, RobotDescription, load_robot

__all__ = ["ContactPoint", "RobotDescription", "load_robot"]
