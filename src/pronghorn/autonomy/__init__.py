"""Autonomy: missions (YAML) and their executor."""

from pronghorn.autonomy.mission import Mission, MissionError, MissionExecutor, load_mission

__all__ = ["Mission", "MissionError", "MissionExecutor", "load_mission"]
