"""Scenario base class, parameters with dotted keys, and small trajectory helpers."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pronghorn import _core
from pronghorn.geometry import min_jerk, quat_matrix, quat_xyzw, rot_exp, rot_log
from pronghorn.model.description import RobotDescription
from pronghorn.params import BadParameter, Params
from pronghorn.sim.io import SimIO
from pronghorn.sim.world import SceneBuilder, Simulator, flat_ground

__all__ = [
    "Scenario",
    "Context",
    "Params",
    "min_jerk",
    "quat_xyzw",
    "rot_log",
    "rot_exp",
    "quat_matrix",
    "BadParameter",
]


@dataclass
class Context:
    """What a scenario sees while it runs."""

    robot: RobotDescription
    io: SimIO  # the plant: its ``sim`` and ``truth()`` are the evaluation port
    ctrl: _core.WholeBodyController
    kin: _core.Kinematics
    params: Params
    control_rate: float
    estimator: Any = None  # what the controller acts on (EkfEstimator or MocapEstimator)
    tasks: dict[str, int] = field(default_factory=dict)
    contacts: list[str] = field(default_factory=list)
    log: dict[str, list] = field(default_factory=dict)
    frame: Any = None  # this tick's ``SensorFrame`` (its measured torques), set by the loop

    @property
    def sim(self) -> Simulator:
        """The simulator (ground truth, for the scenario's metrics and disturbances)."""
        return self.io.sim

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

    def update(self, ctx: Context, t: float, q: np.ndarray, v: np.ndarray) -> None:
        """Set references (and contact changes) for the tick at time t."""

    def observe(self, ctx: Context, t: float) -> None:
        """Record measurements from the simulation after the physics step."""

    def finish(self, ctx: Context) -> None:
        """After the last tick (or a fall), before ``evaluate``: derive series from raw snapshots."""

    def evaluate(self, ctx: Context) -> tuple[dict[str, Any], bool]:
        """Metrics and whether the scenario met its targets."""
        return {}, True

    def plots(self, ctx: Context, out_dir: str) -> list[str]:
        """Write PNG figures; returns their paths."""
        return []
