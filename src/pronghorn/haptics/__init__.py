"""Haptic teleoperation of a foot: devices, and the bounded mapping with force feedback.

``NetworkDevice`` (Zenoh; ``pronghorn.haptics.network``) is imported from its module: it needs
``eclipse-zenoh`` and opens a session.
"""

from pronghorn.haptics.device import DeviceState, HapticDevice, KeyboardDevice, ScriptedDevice
from pronghorn.haptics.mapping import HapticMapping, MappingParams, MappingResult, filter_gain

__all__ = [
    "DeviceState",
    "HapticDevice",
    "KeyboardDevice",
    "ScriptedDevice",
    "HapticMapping",
    "MappingParams",
    "MappingResult",
    "filter_gain",
]
