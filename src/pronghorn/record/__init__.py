"""Recording of simulation runs: MCAP with ROS 2 message types, and reading them back."""

from pronghorn.record.mcap_log import McapRecorder, read_log

__all__ = ["McapRecorder", "read_log"]
