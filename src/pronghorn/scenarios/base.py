"""Scenario base class, parameters with dotted keys, and small trajectory helpers."""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np

from pronghorn import _core
from pronghorn.model.description import RobotDescription
from pronghorn.sim.world import SceneBuilder, Simulator, flat_ground

__all__ = [
    "Scenario",
    "Context",
    "Params",
    "min_jerk",
    "quat_xyzw",
    "rot_log",
    "rot_exp",
    "BadParameter",
]


class BadParameter(ValueError):
    """A --set key or value that the scenario does not accept."""


class Params:
    """Nested parameters addressed by dotted keys (``circle.radius``), typed by their defaults."""

    def __init__(self, defaults: dict[str, dict[str, Any]]):
        self._d = copy.deepcopy(defaults)

    def keys(self) -> list[str]:
        """All valid dotted keys."""
        return sorted(f"{g}.{k}" for g, sub in self._d.items() for k in sub)

    def __getitem__(self, key: str) -> Any:
        group, name = key.split(".", 1)
        return self._d[group][name]

    def set(self, key: str, raw: str) -> None:
        """Set ``key`` from its string form; raises BadParameter with the valid keys on error."""
        if "." not in key or key not in self.keys():
            raise BadParameter(f"unknown parameter '{key}' (valid: {', '.join(self.keys())})")
        group, name = key.split(".", 1)
        old = self._d[group][name]
        try:
            if isinstance(old, bool):
                if raw.lower() not in ("true", "false", "1", "0"):
                    raise ValueError
                value: Any = raw.lower() in ("true", "1")
            elif isinstance(old, int):
                value = int(raw)
            elif isinstance(old, float):
                value = float(raw)
                if not np.isfinite(value):
                    raise ValueError
            else:
                value = raw
        except ValueError:
            raise BadParameter(f"bad value '{raw}' for {key} (expected {type(old).__name__})") from None
        self._d[group][name] = value

    def as_dict(self) -> dict[str, Any]:
        """Flat copy {dotted key: value}."""
        return {k: self[k] for k in self.keys()}


@dataclass
class Context:
    """What a scenario sees while it runs."""

    robot: RobotDescription
    sim: Simulator
    ctrl: _core.WholeBodyController
    kin: _core.Kinematics
    params: Params
    control_rate: float
    tasks: dict[str, int] = field(default_factory=dict)
    contacts: list[str] = field(default_factory=list)
    log: dict[str, list] = field(default_factory=dict)

    def set_contacts(self, names: list[str]) -> None:
        """Change the controller's contact set (normals +z on flat ground)."""
        self.ctrl.set_contacts(names)
        self.contacts = list(names)

    def record(self, key: str, value: Any) -> None:
        """Append a value to a named series for metrics and plots."""
        self.log.setdefault(key, []).append(value)

    def series(self, key: str) -> np.ndarray:
        """A recorded series as an array."""
        return np.asarray(self.log.get(key, []))


class Scenario:
    """A runnable, self-judging experiment. Subclasses override the hooks."""

    name = "scenario"
    description = ""

    def default_params(self) -> dict[str, dict[str, Any]]:
        """Defaults by group; ``controller`` and ``sim`` groups are shared by all scenarios."""
        return {}

    def scene(self, params: Params) -> list[SceneBuilder]:
        """World geometry."""
        return [lambda spec: flat_ground(spec, params["sim.friction"])]

    def duration(self, params: Params) -> float:
        """Default duration [s]."""
        return 5.0

    def initial_state(self, ctx: Context) -> tuple[np.ndarray, np.ndarray]:
        """Initial (q, v) in Pinocchio conventions."""
        raise NotImplementedError

    def setup(self, ctx: Context) -> None:
        """Create tasks and the first contact set."""

    def state_source(self, ctx: Context):
        """What the controller reads each tick (``None``: the simulator's true state).

        Otherwise an object with ``read() -> (q, v)``, e.g. the state estimator fed by
        simulated sensors.
        """
        return None

    def update(self, ctx: Context, t: float, q: np.ndarray, v: np.ndarray) -> None:
        """Set references (and contact changes) for the tick at time t."""

    def observe(self, ctx: Context, t: float) -> None:
        """Record measurements from the simulation after the physics step."""

    def evaluate(self, ctx: Context) -> tuple[dict[str, Any], bool]:
        """Metrics and whether the scenario met its targets."""
        return {}, True

    def plots(self, ctx: Context, out_dir: str) -> list[str]:
        """Write PNG figures; returns their paths."""
        return []


# ---------------------------------------------------------------- helpers


def min_jerk(t: float, t0: float, t1: float) -> tuple[float, float, float]:
    """Min-jerk blend s(t) ∈ [0, 1] with its first two derivatives."""
    if t <= t0:
        return 0.0, 0.0, 0.0
    if t >= t1:
        return 1.0, 0.0, 0.0
    T = t1 - t0
    x = (t - t0) / T
    s = 10 * x**3 - 15 * x**4 + 6 * x**5
    ds = (30 * x**2 - 60 * x**3 + 30 * x**4) / T
    dds = (60 * x - 180 * x**2 + 120 * x**3) / T**2
    return s, ds, dds


def quat_xyzw(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (x, y, z, w) of a rotation matrix."""
    wxyz = np.empty(4)
    mujoco.mju_mat2Quat(wxyz, np.ascontiguousarray(R, dtype=float).reshape(9))
    return np.array([wxyz[1], wxyz[2], wxyz[3], wxyz[0]])


def quat_matrix(quat) -> np.ndarray:
    """Rotation matrix of a unit quaternion (x, y, z, w)."""
    x, y, z, w = (float(c) for c in quat)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def rot_log(R: np.ndarray) -> np.ndarray:
    """Rotation vector of R."""
    wxyz = np.empty(4)
    mujoco.mju_mat2Quat(wxyz, np.ascontiguousarray(R, dtype=float).reshape(9))
    if wxyz[0] < 0:
        wxyz = -wxyz
    s = np.linalg.norm(wxyz[1:])
    if s < 1e-12:
        return 2.0 * wxyz[1:]
    angle = 2.0 * np.arctan2(s, wxyz[0])
    return angle * wxyz[1:] / s


def rot_exp(w: np.ndarray) -> np.ndarray:
    """Rotation matrix of a rotation vector."""
    angle = float(np.linalg.norm(w))
    if angle < 1e-12:
        return np.eye(3)
    k = np.asarray(w) / angle
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K
