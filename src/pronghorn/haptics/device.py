"""Haptic devices: a pose and buttons in, a force out.

``HapticDevice`` is the interface a driver implements (Force Dimension sigma.7, 3D Systems
Touch, or any): ``read()`` returns the latest ``DeviceState`` (or ``None`` when nothing
new arrived), ``send_force()`` renders a force, and ``max_force_n`` is what the device can
render. Implementations here:

- ``ScriptedDevice``: a pose trajectory given as a function of time (tests and demos);
  it keeps every force it was sent, for the metrics.
- ``KeyboardDevice``: the fallback without a device: keys step the device position and
  toggle the engage button (the console's foot widget drives it).

Device frame: x forward, y left, z up, as the robot's base; positions in metres. Button 0
is *engage*: the foot follows the device only while it is held, and each new engagement
re-anchors the mapping (a clutch), see ``pronghorn.haptics.mapping``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

__all__ = ["DeviceState", "HapticDevice", "ScriptedDevice", "KeyboardDevice"]


@dataclass(frozen=True)
class DeviceState:
    """One sample of a haptic device.

    Attributes:
        t: Device time of the sample [s].
        position: Handle position in the device frame (3,) [m].
        quat_xyzw: Handle orientation (4,), unit quaternion (x, y, z, w).
        buttons: Button states; button 0 is engage.
    """

    t: float
    position: np.ndarray
    quat_xyzw: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 0.0, 1.0]))
    buttons: tuple[bool, ...] = (True,)

    @property
    def engaged(self) -> bool:
        """Button 0 (engage) is held."""
        return bool(self.buttons) and bool(self.buttons[0])


class HapticDevice(Protocol):
    """What pronghorn needs of a haptic device."""

    max_force_n: float

    def read(self) -> DeviceState | None:
        """The latest sample, or ``None`` when no new one arrived."""
        ...

    def send_force(self, force_n: np.ndarray) -> None:
        """Render a force (3,) [N] on the handle (device frame)."""
        ...


class ScriptedDevice:
    """A simulated device whose handle follows ``script(t) -> (position, quat_xyzw, engaged)``.

    Args:
        script: Handle trajectory; ``quat_xyzw`` may be ``None`` (identity).
        clock: Returns the current time [s] (the simulation's).
        max_force_n: The force it can render; a larger one is an error of the caller.
    """

    def __init__(
        self,
        script: Callable[[float], tuple[np.ndarray, np.ndarray | None, bool]],
        clock: Callable[[], float],
        max_force_n: float = 12.0,
    ) -> None:
        if not (np.isfinite(max_force_n) and max_force_n > 0.0):
            raise ValueError("max_force_n must be > 0")
        self.script, self.clock, self.max_force_n = script, clock, float(max_force_n)
        self.forces: list[tuple[float, np.ndarray]] = []  # (time, force) of every send_force

    def read(self) -> DeviceState:
        """The handle at the current time."""
        t = float(self.clock())
        pos, quat, engaged = self.script(t)
        quat = np.array([0.0, 0.0, 0.0, 1.0]) if quat is None else np.asarray(quat, dtype=float)
        return DeviceState(t, np.asarray(pos, dtype=float), quat, (bool(engaged),))

    def send_force(self, force_n: np.ndarray) -> None:
        """Keep the force (a non-finite or mis-shaped one is an error)."""
        f = np.asarray(force_n, dtype=float)
        if f.shape != (3,) or not np.all(np.isfinite(f)):
            raise ValueError("force must be three finite values")
        self.forces.append((float(self.clock()), f.copy()))


class KeyboardDevice:
    """Keys move a virtual handle: the fallback when no haptic device is connected.

    ``press(key)`` with ``w``/``s`` (±x), ``a``/``d`` (±y), ``r``/``f`` (±z) moves the handle
    by ``step_m``; ``space`` toggles engage. The force is kept for display (``last_force``).
    """

    KEYS = {
        "w": (0, 1.0),
        "s": (0, -1.0),
        "a": (1, 1.0),
        "d": (1, -1.0),
        "r": (2, 1.0),
        "f": (2, -1.0),
    }

    def __init__(self, clock: Callable[[], float], step_m: float = 0.005, max_force_n: float = 10.0) -> None:
        if not (0.0 < step_m <= 0.05):
            raise ValueError("step_m must be in (0, 0.05] m")
        self.clock, self.step_m, self.max_force_n = clock, float(step_m), float(max_force_n)
        self.position = np.zeros(3)
        self.engaged = False
        self.last_force = np.zeros(3)
        self._fresh = True

    def press(self, key: str) -> None:
        """Apply one key press; an unknown key raises ValueError and changes nothing."""
        if key == "space":
            self.engaged = not self.engaged
        elif key in self.KEYS:
            axis, sign = self.KEYS[key]
            self.position[axis] += sign * self.step_m
        else:
            raise ValueError(f"unknown key '{key}' (valid: {', '.join([*self.KEYS, 'space'])})")
        self._fresh = True

    def read(self) -> DeviceState | None:
        """The handle after the last key press, or ``None`` when no key was pressed since."""
        if not self._fresh:
            return None
        self._fresh = False
        return DeviceState(
            float(self.clock()), self.position.copy(), np.array([0.0, 0.0, 0.0, 1.0]), (self.engaged,)
        )

    def send_force(self, force_n: np.ndarray) -> None:
        """Keep the force for display."""
        self.last_force = np.asarray(force_n, dtype=float).copy()
