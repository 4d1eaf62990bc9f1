"""Haptic teleoperation of a foot: devices, and the bounded mapping with force feedback."""

from pronghorn.haptics.device import DeviceState, HapticDevice, KeyboardDevice, ScriptedDevice
from pronghorn.haptics.mapping import HapticMapping, MappingParams, MappingResult

__all__ = [
    "DeviceState",
    "HapticDevice",
    "KeyboardDevice",
    "ScriptedDevice",
    "HapticMapping",
    "MappingParams",
    "MappingResult",
]
