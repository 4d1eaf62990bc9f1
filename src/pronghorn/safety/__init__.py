"""Safety layer: limits, E-stops, lost link, falls, deadlines (``SafetyLayer``)."""

from pronghorn.safety.layer import SafetyEvent, SafetyLayer, SafetyParams

__all__ = ["SafetyEvent", "SafetyLayer", "SafetyParams"]
