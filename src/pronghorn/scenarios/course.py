"""The ORCA course as a world (``Course``): its geometry from ``orca.*`` parameters, and its mission.

See ``pronghorn.scenarios.orca`` for the course and its stages.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from pronghorn.model.mjcf import WORLD_CONAFFINITY, WORLD_CONTYPE
from pronghorn.scenarios.tags import TAG_SIZE_M, Tag, facing, tag_plate
from pronghorn.scenarios.terrain import HIND_BEHIND, _box, estop_button, pushable_box
from pronghorn.sim.world import flat_ground

__all__ = ["Course", "course_mission", "course_tags", "layout", "DEFAULTS", "STAGES", "LATCH_M"]

STAGES = ("box_cleared", "slope_climbed", "turned", "bridge_crossed", "button_pressed")
FACE_X = 0.68  # the box's near face ahead of the base when prone pushing (push_box.face_x) [m]
LATCH_M = 0.010  # the button latches pushed in this far [m]

DEFAULTS = {
    "approach": 0.6,  # trot from the start to the box's side [m]
    "box_x": 0.4,  # box size along the push [m]
    "box_y": 0.6,
    "box_z": 0.4,
    "box_mass": 5.0,
    "box_friction": 0.4,
    "box_lateral": 0.0,  # the box's centre beside the robot's start line (+y, left) [m]
    "corridor_half_width": 0.35,  # the robot's half width (feet 0.28 m) and a margin [m]
    "box_overlap": 0.25,  # how far the box reaches into the corridor [m]
    "slope_deg": 20.0,
    "slope_length": 1.5,  # along the ramp's surface [m]
    "slope_width": 1.2,
    "slope_gap": 0.9,  # the ramp's foot beyond the corridor's start (the pushing robot's base) [m]
    "platform_length": 1.6,  # along the ramp [m]
    "platform_width": 1.6,
    "turn_deg": -90.0,  # on the platform, at a trot: -90 (right) or 90 (left)
    "bridge_length": 2.5,
    "bridge_width": 1.0,
    "bridge_friction": 0.2,
    "deck_length": 1.6,
    "button_height": 0.40,  # above the deck [m]
    "button_lateral": 0.25,  # left of the bridge's centre line (where the left fore foot is) [m]
    "press_standoff": 0.72,  # the base's distance from the button's face when pressing [m]
    "hot_c": 85.0,  # the electrical box's hot component [°C]
    "tell_mu": False,  # the mission tells the robot the bridge's μ before it (a `mu` step: its bound)
    "mission": "",  # a mission file or shipped name; empty: the course's own
}


def layout(params) -> dict:
    """The course's geometry from its parameters (ValueError on impossible values)."""
    g = {k: params[f"orca.{k}"] for k in DEFAULTS if k != "mission"}
    if not (0.0 <= g["slope_deg"] <= 30.0):
        raise ValueError(f"orca.slope_deg must be in [0, 30], got {g['slope_deg']}")
    if g["turn_deg"] not in (-90.0, 90.0):
        raise ValueError(f"orca.turn_deg must be -90 or 90, got {g['turn_deg']}")
    if not (0.1 <= g["box_overlap"] <= g["box_x"] - 0.05):
        raise ValueError("orca.box_overlap must be in [0.1, box_x - 0.05] m")
    if not (0.5 <= g["box_mass"] <= 50.0):
        raise ValueError(f"orca.box_mass must be in [0.5, 50] kg, got {g['box_mass']}")
    if not (0.5 <= g["bridge_length"] <= 10.0 and 0.4 <= g["bridge_width"] <= 2.0):
        raise ValueError("orca.bridge_length must be in [0.5, 10] m and orca.bridge_width in [0.4, 2] m")
    if not (0.0 < g["bridge_friction"] <= 2.0):
        raise ValueError(f"orca.bridge_friction must be in (0, 2], got {g['bridge_friction']}")
    if not (-0.3 <= g["box_lateral"] <= 0.3):
        raise ValueError(f"orca.box_lateral must be in [-0.3, 0.3] m, got {g['box_lateral']}")
    if not (0.2 <= g["button_height"] <= 0.6):
        raise ValueError(f"orca.button_height must be in [0.2, 0.6] m, got {g['button_height']}")
    if not (0.3 <= g["slope_length"] <= 5.0 and g["platform_length"] >= 1.2 and g["platform_width"] >= 1.2):
        raise ValueError("orca.slope_length must be in [0.3, 5] m and the platform at least 1.2 × 1.2 m")
    a = math.radians(g["slope_deg"])
    g["box_centre"] = (g["approach"] + FACE_X + g["box_x"] / 2, g["box_lateral"])
    g["corridor_x"] = g["approach"] + FACE_X + g["box_overlap"] - g["corridor_half_width"]
    g["run"], g["rise"] = g["slope_length"] * math.cos(a), g["slope_length"] * math.sin(a)
    g["y_top"] = g["slope_gap"] + g["run"]  # the ramp's top edge, where the platform begins
    g["platform_centre"] = (g["corridor_x"], g["y_top"] + g["platform_length"] / 2)
    side = 1.0 if g["turn_deg"] < 0 else -1.0  # the bridge leaves along +x (right turn) or -x
    g["bridge_dir"] = side
    g["bridge_from"] = g["corridor_x"] + side * g["platform_width"] / 2
    g["deck_from"] = g["bridge_from"] + side * g["bridge_length"]
    g["panel_face"] = g["deck_from"] + side * (g["deck_length"] - 0.1)
    return g


def course_mission(params) -> str:
    """The mission (YAML) that drives the default robot through this course."""
    g = layout(params)
    lateral = g["corridor_x"] - g["approach"]  # from the pushing pose onto the corridor's line
    climb = g["platform_centre"][1]  # from the corridor's start to the platform's centre
    # across the bridge, steered by the button's marker (the estimate drifts over the course; the
    # bridge is 1 m wide): to where all four feet are on the end deck, 0.1 m past its edge, as far
    # from the box as that allows: the head camera (58° wide) sits 0.53 m ahead of the base, and
    # the hot breaker 0.2 m beside the robot's line left its view at 0.75 m (measured: 21 °C)
    standoff = g["deck_length"] - 0.1 - HIND_BEHIND - 0.1
    side = g["button_lateral"]
    told = (
        f"  - mu: {{value: {g['bridge_friction']:.3f}}}  # told (orca.tell_mu): the robot's bound\n"
        if g["tell_mu"]
        else "  # (no `mu` step before the ice: the robot finds its friction itself, estimation.friction)\n"
    )
    return f"""\
# The ORCA course (pronghorn.scenarios.orca), written by course_mission() for its parameters.
# (*) the paper's robot trotted there; after a trot the feet stand off their nominal places and
# a fore foot slid when it was put down after the push (measured: the torso yawed 13°), so the
# approach is a static walk.
# (**) 5 cm past the button's face: at 4 cm the foot stopped 9.8 mm in on seed 2, short of the
# 10 mm latch (the press force held under its 15 N threshold); at 5 cm it went 12.3 mm.
name: orca
on_failure: abort
on_link_lost: stop
steps:
  - gait: static_walk                        # to the side of the box (*), by its tag
  - approach: {{marker: box, standoff: {FACE_X:.3f}, lateral: 0.000, speed: 0.15}}
  - gait: stand
  - prone_push: {{strokes: 1}}               # lie on the prongs, push the box out of the way
  - gait: trot
  - turn: {{deg: 90, rate: 0.5}}              # to the corridor
  - gait: static_walk
  - walk: {{distance: {lateral:.3f}, speed: 0.08, direction: -90}}   # onto its centre line
  - walk: {{distance: {climb:.3f}, speed: 0.1}}   # up the slope onto the platform
  - gait: trot
  - turn: {{deg: {g["turn_deg"]:.0f}, rate: 0.5}}             # in place at a trot
  - gait: static_walk
{told}  - approach: {{marker: estop_button, standoff: {standoff:.3f}, lateral: {side:.3f}, speed: 0.1}}
  - inspect: {{}}                             # the electrical box's hot component
  - approach: {{marker: estop_button, standoff: {g["press_standoff"]:.3f}, lateral: {side:.3f}}}
  - press: {{marker: estop_button, depth: 0.05}}   # on three legs, with the left-fore foot (**)
  - stand: {{}}
"""


TAG_HEIGHT = 0.555  # the panel's tags above the deck: the head camera's height standing [m]


def course_tags(params) -> list[Tag]:
    """The course's AprilTags (tag36h11).

    On the electrical box's panel (its E-stop button, and the electrical box by its hot breaker),
    on the box to push, and on a post at the bridge's far end.
    """
    g = layout(params)
    d, py, deck_z = g["bridge_dir"], g["platform_centre"][1], g["rise"]
    x_face = g["panel_face"]
    out = facing(np.array([-d, 0.0, 0.0]))  # towards the bridge
    button_face = np.array([x_face - d * 0.02, py + d * g["button_lateral"], deck_z + g["button_height"]])
    panel_tag = np.array([x_face - d * 0.0005, py, deck_z + TAG_HEIGHT])
    box_tag = np.array([x_face - d * 0.0005, py - d * 0.23, deck_z + 0.42])  # under the hot breaker
    a, c = g["box_x"], g["box_z"]
    # the box's tag is on a mast above its near face, at the head camera's height: on the face it
    # would be 25° below the camera's axis from the start (the camera sees 20°), and further
    # nearer; the target is the face's centre (box frame: its centre, 1 mm above the floor)
    mast_tag = np.array([-a / 2 - 0.0005, 0.0, TAG_HEIGHT - (c / 2 + 0.001)])
    post = np.array(
        [g["deck_from"] + d * 0.15, py - d * (0.5 * g["bridge_width"] + 0.15), deck_z + TAG_HEIGHT]
    )
    return [
        Tag("estop_button", 0, TAG_SIZE_M, panel_tag, out, button_face),
        Tag("electrical_box", 3, TAG_SIZE_M, box_tag, out, box_tag),
        Tag(
            "box",
            1,
            TAG_SIZE_M,
            mast_tag,
            facing(np.array([-1.0, 0, 0])),
            np.array([-a / 2, 0.0, 0.0]),
            "box",
        ),
        Tag("bridge_end", 2, TAG_SIZE_M, post, out, post),
    ]


class Course:
    """The course as a world for ``RobotNode`` (scene, markers and their tags, thermal scene)."""

    markers = ("estop_button", "electrical_box", "box", "bridge_end")

    def default_params(self):
        return {"orca": dict(DEFAULTS)}

    def registry(self, params) -> dict:
        """The site's tag registry: each target's tag and where the target is on it."""
        return {t.marker: t.spec for t in course_tags(params)}

    def marker_face(self, marker: str, params=None) -> tuple[str, tuple, tuple]:
        """The marker's (body, target point, axis into it), body frame: the simulated detector's truth."""
        if marker == "estop_button":  # the button's face (it moves when pressed; x: into the panel)
            return "estop_button", (-0.02, 0.0, 0.0), (1.0, 0.0, 0.0)
        for tag in course_tags(params):
            if tag.marker == marker:
                return tag.body or "world", tuple(tag.target), tuple(-np.asarray(tag.R)[:, 2])
        raise ValueError(f"unknown marker '{marker}'")

    def camera_params(self, params):
        from pronghorn.sim.cameras import CameraParams

        return CameraParams(hot_c=float(params["orca.hot_c"]))

    def scene(self, params):
        g = layout(params)
        mu = params["sim.friction"]

        def build(spec):
            flat_ground(spec, mu)
            _add_box(spec, g)
            a = math.radians(g["slope_deg"])
            t = 0.05  # half thickness of the ramp slab
            n = np.array([0.0, -math.sin(a), math.cos(a)])
            mid = np.array([g["corridor_x"], g["slope_gap"] + 0.5 * g["run"], 0.5 * g["rise"]]) - t * n
            quat = (math.cos(a / 2), math.sin(a / 2), 0.0, 0.0)
            _box(spec, "ramp", mid, (0.5 * g["slope_width"], 0.5 * g["slope_length"], t), mu, quat)
            px, py = g["platform_centre"]
            h = g["rise"]
            _box(
                spec,
                "platform",
                (px, py, 0.5 * h),
                (0.5 * g["platform_width"], 0.5 * g["platform_length"], 0.5 * h),
                mu,
            )
            d = g["bridge_dir"]
            bx = 0.5 * (g["bridge_from"] + g["deck_from"])
            _box(
                spec,
                "bridge",
                (bx, py, h - 0.05),
                (0.5 * g["bridge_length"], 0.5 * g["bridge_width"], 0.05),
                g["bridge_friction"],
                priority=1,  # its friction wins over the feet's (MuJoCo otherwise takes the max)
                rgba=(0.7, 0.85, 0.95, 1),
            )
            dx = g["deck_from"] + d * 0.5 * g["deck_length"]
            _box(spec, "deck", (dx, py, 0.5 * h), (0.5 * g["deck_length"], 0.8, 0.5 * h), mu)
            _add_panel(spec, g, mu, h)
            for tag in course_tags(params):
                tag_plate(spec, tag)
            _add_mast(spec, g)

        return [build]


def _add_mast(spec, g) -> None:
    """The box tag's mast: a thin rod from the box's top to the tag (visual only, massless)."""
    a, c = g["box_x"], g["box_z"]
    top, tag_z = c / 2, TAG_HEIGHT - (c / 2 + 0.001)
    geom = spec.body("box").add_geom(
        name="box_mast",
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        size=[0.008, 0.5 * (tag_z - top), 0.0],
        pos=[-a / 2 + 0.01, 0.0, 0.5 * (tag_z + top)],
        contype=0,
        conaffinity=0,
        group=2,
        rgba=[0.3, 0.3, 0.3, 1],
    )
    geom.mass = 0.0
    geom.density = 0.0


def _add_box(spec, g) -> None:
    size = (g["box_x"], g["box_y"], g["box_z"])
    pushable_box(spec, g["box_centre"], size, g["box_mass"], g["box_friction"])


def _add_panel(spec, g, mu, deck_z) -> None:
    """The electrical box: a panel facing the bridge, its E-stop button and a hot component."""
    d = g["bridge_dir"]
    x_face, py = g["panel_face"], g["platform_centre"][1]
    _box(spec, "panel", (x_face + d * 0.05, py, deck_z + 0.5), (0.05, 0.5, 0.5), mu, rgba=(0.75, 0.7, 0.2, 1))
    yaw = 0.0 if d > 0 else math.pi  # the button's axis points into the panel
    qz = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
    pos = (x_face, py + d * g["button_lateral"], deck_z + g["button_height"])
    estop_button(spec, pos, mu, quat=qz)  # 16 N at the 10 mm latch, as in the estop scenario
    spec.worldbody.add_geom(  # a breaker that runs hot (the thermal camera's target)
        name="hot_breaker",
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        size=[0.06, 0.02, 0.0],
        pos=[x_face - d * 0.02, py - d * 0.2, deck_z + 0.65],
        quat=[math.cos(math.pi / 4), 0.0, math.sin(math.pi / 4), 0.0],
        contype=WORLD_CONTYPE,  # solid (MuJoCo's compiler discards visual-only geoms here)
        conaffinity=WORLD_CONAFFINITY,
        rgba=[0.35, 0.35, 0.35, 1],
    )
