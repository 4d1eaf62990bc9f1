"""The robot side of pronghorn: ``RobotNode`` (in process) and its Zenoh server."""

from pronghorn.robot.node import NodeConfig, RobotNode

__all__ = ["NodeConfig", "RobotNode"]
