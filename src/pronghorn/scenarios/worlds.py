"""Simulated worlds for the robot program: a plant (``SimIO``) in a world, with its perception.

``make_plant`` builds the world's physics, puts the robot standing at the origin and starts its
seeded sensors; ``simulated_node`` runs a ``RobotNode`` on it in process. ``plant_of(node)`` is
the evaluation port of a node made here: tests and scenarios read the truth from it, the node
never does.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass

import numpy as np

from pronghorn import _core
from pronghorn.control import core_model, standing_on_ground
from pronghorn.model import load_robot
from pronghorn.params import BadParameter, Params
from pronghorn.perception.ports import Perception
from pronghorn.robot.node import NodeConfig, RobotNode
from pronghorn.scenarios.common import SIM_DEFAULTS, sim_contact
from pronghorn.scenarios.course import Course
from pronghorn.sim.cameras import CameraParams
from pronghorn.sim.io import SimIO
from pronghorn.sim.perception import SimMarkerDetector, SimThermalCamera
from pronghorn.sim.world import flat_ground

__all__ = ["Plant", "WORLDS", "make_plant", "simulated_node", "plant_of", "split_overrides"]


class Flat:
    """Flat ground, no targets."""

    markers: tuple[str, ...] = ()

    def default_params(self) -> dict:
        return {}

    def scene(self, params):
        return [lambda spec: flat_ground(spec, params["sim.friction"])]

    def marker_face(self, marker: str, params=None):
        raise ValueError(f"unknown marker '{marker}'")

    def registry(self, params) -> dict:
        return {}

    def camera_params(self, params) -> CameraParams:
        return CameraParams()


WORLDS = {"flat": Flat, "orca": Course}


@dataclass
class Plant:
    """A simulated robot in a world: its I/O, its perception and the world's parameters."""

    io: SimIO
    perception: Perception
    params: Params
    world: object

    @property
    def sim(self):
        """The simulator (the evaluation port)."""
        return self.io.sim


def split_overrides(overrides, world: str) -> tuple[list, list]:
    """``--set`` pairs split into (the robot program's ``controller.*``, the plant's ``sim.*``/world)."""
    node, plant = [], []
    groups = {"sim", *WORLDS[world]().default_params()}
    for key, value in overrides:
        group = key.split(".", 1)[0]
        if group in ("controller", "perception"):
            node.append((key, value))
        elif group in groups:
            plant.append((key, value))
        else:
            valid = ", ".join(sorted(groups | {"controller", "perception"}))
            raise BadParameter(f"unknown parameter '{key}' (groups here: {valid})")
    return node, plant


def make_plant(world: str, robot: str, control_rate: float, overrides=(), seed: int = 0) -> Plant:
    """The robot standing at the origin of ``world``, its seeded sensors started."""
    if world not in WORLDS:
        raise ValueError(f"unknown world '{world}' (valid: {', '.join(WORLDS)})")
    w = WORLDS[world]()
    params = Params({"sim": dict(SIM_DEFAULTS), **w.default_params()})
    for key, value in overrides:
        params.set(key, value)
    desc = load_robot(robot)
    io = SimIO(desc, w.scene(params), sim_contact(params, control_rate), control_rate)
    io.sim.set_state(*standing_on_ground(desc, _core.Kinematics(core_model(desc)), desc.q_stand))
    rng = np.random.default_rng(seed)
    io.start_sensors(seed=int(rng.integers(0, 2**31 - 1)))
    faces = {m: w.marker_face(m, params) for m in w.markers}
    perception = Perception(
        SimMarkerDetector(io.sim, faces, seed=seed + 7),
        SimThermalCamera(io.sim, w.camera_params(params), seed=seed),
        w.registry(params),
    )
    io.camera_params = w.camera_params(params)  # the thermal scene of the robot's own cameras
    return Plant(io, perception, params, w)


_PLANTS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def simulated_node(cfg: NodeConfig | None = None, world: str = "flat", clock=None) -> RobotNode:
    """A ``RobotNode`` on a simulated robot in ``world`` (``cfg.overrides`` may set world keys)."""
    cfg = cfg or NodeConfig()
    node_sets, plant_sets = split_overrides(cfg.overrides, world)
    plant = make_plant(world, cfg.robot, cfg.control_rate, plant_sets, cfg.seed)
    cfg.overrides = node_sets
    node = RobotNode(cfg, plant.io, plant.perception, clock=clock)
    _PLANTS[node] = plant
    return node


def plant_of(node: RobotNode) -> Plant:
    """The plant of a node made by ``simulated_node`` (its truth: for tests and metrics only)."""
    return _PLANTS[node]
