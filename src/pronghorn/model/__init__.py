"""Robot descriptions and simulator model generation."""

from pronghorn.model.description import DEFAULT_ROBOT, ROBOTS, ContactPoint, RobotDescription, load_robot

__all__ = ["ContactPoint", "RobotDescription", "load_robot", "ROBOTS", "DEFAULT_ROBOT"]
