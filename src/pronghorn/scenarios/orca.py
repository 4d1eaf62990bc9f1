"""``orca``: the paper's industrial course end to end (§IV-C, Fig. 8), run by the mission executor.

The course (``Course``; every size an ``orca.*`` parameter), in the world frame with the robot
starting at the origin facing +x:

1. a box (``box_*``: 0.4 × 0.6 × 0.4 m, 5 kg) reaches ``box_overlap`` into the corridor that
   leads to the foot of the slope: the corridor (``corridor_half_width`` either side of its
   centre line, the robot's half width and a margin) runs along +y, and what the box leaves of
   it is narrower than the robot. The robot trots ``approach`` to the box's side, lies on its
   prongs and rear feet and pushes the box out of the corridor with its fore legs;
2. it turns to the corridor (+y), steps sideways onto its centre line and climbs the ramp
   (``slope_deg`` 20°, ``slope_length`` along its surface) onto a platform with a static walk;
3. on the platform it turns ``turn_deg`` (-90°) in place at a trot;
4. it lowers the controller's μ to 0.2 and crosses the bridge (``bridge_length`` 2.5 m,
   ``bridge_width``, friction ``bridge_friction`` 0.2: artificial ice) onto an end deck;
5. it inspects the electrical box with the thermal camera (a component at ``hot_c``), walks up to
   it from the button's marker and presses its E-stop button with the left-fore foot.

Stages are computed from the simulation, never from the mission's view: ``box_cleared`` (the
box's footprint out of the corridor), ``slope_climbed`` (four feet on the platform),
``turned`` (on the platform, heading within 10° of the bridge), ``bridge_crossed`` (four feet on
the end deck), ``button_pressed`` (the button in past its latch). The mission is the course's
own (``course_mission``: the shipped ``missions/orca.yaml`` is the one for the default course) or
``orca.mission`` (a file or a shipped name).
"""

from __future__ import annotations

import math
import sys
import time

import mujoco
import numpy as np

from pronghorn.model.mjcf import WORLD_CONAFFINITY, WORLD_CONTYPE
from pronghorn.scenarios.base import Scenario, quat_matrix
from pronghorn.scenarios.terrain import HIND_BEHIND, _box, estop_button, pushable_box
from pronghorn.scenarios.walk import LEGS
from pronghorn.sim.world import flat_ground

__all__ = ["Course", "Orca", "course_mission", "STAGES"]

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
    "controller_mu": 0.2,  # what the mission sets before the bridge
    "deck_length": 1.6,
    "button_height": 0.40,  # above the deck [m]
    "button_lateral": 0.25,  # left of the bridge's centre line (where the LF foot is) [m]
    "press_standoff": 0.72,  # the base's distance from the button's face when pressing [m]
    "hot_c": 85.0,  # the electrical box's hot component [°C]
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
    if not (0.2 <= g["button_height"] <= 0.6):
        raise ValueError(f"orca.button_height must be in [0.2, 0.6] m, got {g['button_height']}")
    if not (0.3 <= g["slope_length"] <= 5.0 and g["platform_length"] >= 1.2 and g["platform_width"] >= 1.2):
        raise ValueError("orca.slope_length must be in [0.3, 5] m and the platform at least 1.2 × 1.2 m")
    a = math.radians(g["slope_deg"])
    g["box_centre"] = (g["approach"] + FACE_X + g["box_x"] / 2, 0.0)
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
    return f"""\
# The ORCA course (pronghorn.scenarios.orca), written by course_mission() for its parameters.
# (*) the paper's robot trotted there; after a trot the feet stand off their nominal places and
# a fore foot slid when it was put down after the push (measured: the torso yawed 13°), so the
# approach is a static walk.
name: orca
on_failure: abort
on_link_lost: stop
steps:
  - gait: static_walk                        # to the side of the box (*)
  - walk: {{distance: {g["approach"]:.3f}, speed: 0.15}}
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
  - mu: {{value: {g["controller_mu"]:.2f}, shift_omega: 4.0}}   # before the ice
  - approach: {{marker: estop_button, standoff: {standoff:.3f}, lateral: {side:.3f}, speed: 0.1}}
  - inspect: {{}}                             # the electrical box's hot component
  - approach: {{marker: estop_button, standoff: {g["press_standoff"]:.3f}, lateral: {side:.3f}}}
  - press: {{marker: estop_button}}           # on three legs, with the left-fore foot
  - stand: {{}}
"""


class Course:
    """The course as a world for ``RobotNode`` (scene, markers, thermal scene)."""

    markers = ("estop_button",)

    def default_params(self):
        return {"orca": dict(DEFAULTS)}

    def marker_face(self, marker: str) -> tuple[float, float, float]:
        """The marker's target point in its body frame (the button's face; x: into the panel)."""
        return (-0.02, 0.0, 0.0)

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

        return [build]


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


class StageTracker:
    """The five stages, computed from the simulation (true state), with the time each was reached."""

    def __init__(self, sim, params, robot) -> None:
        self.sim, self.g = sim, layout(params)
        m = sim.model
        self._box_q = m.jnt_qposadr[m.joint("box").id]
        self._button_q = m.jnt_qposadr[m.joint("estop_button").id]
        self.radius = {leg: robot.contact(leg).radius for leg in LEGS}
        self.times: dict[str, float | None] = dict.fromkeys(STAGES)
        self.button_max_m = 0.0

    @property
    def reached(self) -> dict[str, bool]:
        """Whether each stage has been reached."""
        return {k: v is not None for k, v in self.times.items()}

    def box_position(self) -> np.ndarray:
        """The box's centre now (world) [m]."""
        return self.sim.data.qpos[self._box_q : self._box_q + 3].copy()

    def _feet_on(self, x_range, y_range, z) -> bool:
        for leg in LEGS:
            p = self.sim.site_position(leg)
            if not (x_range[0] <= p[0] <= x_range[1] and y_range[0] <= p[1] <= y_range[1]):
                return False
            if abs(p[2] - z - self.radius[leg]) > 0.03:
                return False
        return True

    def update(self, t: float) -> None:
        g, sim, T = self.g, self.sim, self.times
        qpos = sim.data.qpos
        if T["box_cleared"] is None:
            box = qpos[self._box_q : self._box_q + 7]
            R = quat_matrix(np.r_[box[4:7], box[3]])  # MuJoCo's (w, x, y, z) → (x, y, z, w)
            corners = [
                box[0:2] + (R @ np.array([sx * g["box_x"] / 2, sy * g["box_y"] / 2, 0.0]))[0:2]
                for sx in (-1, 1)
                for sy in (-1, 1)
            ]
            xs = [c[0] for c in corners]
            lo, hi = g["corridor_x"] - g["corridor_half_width"], g["corridor_x"] + g["corridor_half_width"]
            if min(xs) > hi or max(xs) < lo:
                T["box_cleared"] = t
        px, py = g["platform_centre"]
        plat_x = (px - g["platform_width"] / 2, px + g["platform_width"] / 2)
        plat_y = (g["y_top"], g["y_top"] + g["platform_length"])
        if T["slope_climbed"] is None:
            if self._feet_on(plat_x, plat_y, g["rise"]):
                T["slope_climbed"] = t
        elif T["turned"] is None:
            R = sim.base_rotation()
            yaw = math.atan2(R[1, 0], R[0, 0])
            want = 0.0 if g["bridge_dir"] > 0 else math.pi
            err = abs((yaw - want + math.pi) % (2 * math.pi) - math.pi)
            if err <= math.radians(10.0) and self._feet_on(plat_x, plat_y, g["rise"]):
                T["turned"] = t
        elif T["bridge_crossed"] is None:
            lo, hi = sorted((g["deck_from"], g["deck_from"] + g["bridge_dir"] * g["deck_length"]))
            if self._feet_on((lo, hi), (py - 0.8, py + 0.8), g["rise"]):
                T["bridge_crossed"] = t
        self.button_max_m = max(self.button_max_m, float(qpos[self._button_q]))
        if T["button_pressed"] is None and self.button_max_m >= LATCH_M:
            T["button_pressed"] = t


class Orca(Scenario):
    name = "orca"
    description = "the whole industrial course: box, 20° slope, turn, slippery bridge, E-stop (a mission)"

    def default_params(self):
        return Course().default_params()

    def scene(self, params):
        return Course().scene(params)

    def duration(self, params):
        return 400.0  # the mission ends the run; this bounds a mission that hangs

    def run_node(self, cfg, params):
        """Run the course with the robot node and its mission executor, on simulated time."""
        from pronghorn.robot.node import NodeConfig, RobotNode
        from pronghorn.runner import RunResult, document, fallen
        from pronghorn.scenarios.walk import stance_slip

        text = _mission_text(params)
        node = RobotNode(
            NodeConfig(
                control_rate=cfg.control_rate,
                seed=cfg.seed,
                overrides=list(cfg.overrides),
                mode="autonomous",
                world="orca",
                robot=cfg.robot,
            )
        )
        node.load_mission(text)
        sim, robot = node.ctx.sim, node.ctx.robot
        stages = StageTracker(sim, node.ctx.params, robot)
        duration = cfg.duration if cfg.duration is not None else self.duration(params)
        if not (0.0 < duration <= 3600.0):
            raise ValueError("--duration must be in (0, 3600] s")
        n_max = int(round(duration * cfg.control_rate))
        tick_us, path, stance, slide, step_at = [], [], [], [], []
        peak = np.zeros(len(robot.joint_names))
        saturated = [0.0, 0.0, ""]  # the largest torque / effort limit, when, in which step
        fell, end_t, wall0, last = False, None, time.perf_counter(), time.perf_counter()
        for i in range(n_max):
            node.tick()
            tick_us.append(node.last_tick_s * 1e6)
            t = sim.time
            peak = np.maximum(peak, np.abs(node.tau))
            ratio = float(np.max(np.abs(node.tau) / robot.effort_limit))
            if ratio > saturated[0] + 1e-9:
                saturated[:] = [ratio, t, node.mission.step_name]
            stages.update(t)
            walking = not (node.prone.active or node.teleop.active)
            down = node.planner.stance
            stance.append([walking and down[leg] for leg in LEGS])
            slide.append([_nan3(sim.sliding_velocity(leg)) for leg in LEGS])
            if i % 40 == 0:
                path.append(sim.state()[0][0:3].copy())
                step_at.append((t, node.mission.step_name))
            if node.safety.state == "fallen" or fallen(sim):
                fell = True
                break
            if node.mission.state in ("done", "aborted"):
                end_t = t if end_t is None else end_t
                if t - end_t >= 2.0:
                    break
            if cfg.progress and time.perf_counter() - last > 0.5:
                last = time.perf_counter()
                print(
                    f"\r  orca: t = {t:6.1f} s, {node.mission.step_name:<28} "
                    f"{t / (last - wall0):5.1f}x real time",
                    end="",
                    file=sys.stderr,
                    flush=True,
                )
        if cfg.progress:
            print("\r" + " " * 78 + "\r", end="", file=sys.stderr, flush=True)
        wall = time.perf_counter() - wall0
        stance_a, slide_a = np.array(stance, dtype=bool), np.array(slide)
        times = stages.times
        metrics = {
            "stages": stages.reached,
            "stage_times_s": {k: (round(v, 2) if v is not None else None) for k, v in times.items()},
            "total_time_s": round(end_t if end_t is not None else sim.time, 2),
            "mission_state": node.mission.state,
            "mission_log": list(node.mission.log),
            "thermal_max_c": node.mission.report.get("thermal_max_c", float("nan")),
            "hot_component_c": float(node.ctx.params["orca.hot_c"]),
            "press": next((v for k, v in node.mission.report.items() if k.endswith("press")), {}),
            "max_button_travel_m": stages.button_max_m,
            "max_stance_slip_m": stance_slip(stance_a, slide_a, 1.0 / cfg.control_rate)
            if len(stance_a)
            else 0.0,
            "qp_failures": node.qp_failures,
            "peak_torque_nm": {n: round(float(x), 1) for n, x in zip(robot.joint_names, peak, strict=True)},
            "max_torque_ratio": float(np.max(peak / robot.effort_limit)),
            "max_torque_ratio_at": f"{saturated[1]:.2f} s, step {saturated[2]}",
            "safety_state": node.safety.state,
        }
        success = bool(all(metrics["stages"].values()) and not fell and node.mission.state == "done")
        ticks = np.array(tick_us)
        doc = document(cfg, params, sim.time, success, fell, ticks, None, wall, metrics)
        doc["path_xyz"] = [[round(float(c), 3) for c in p] for p in path]  # the base, at 10 Hz
        result = RunResult(doc, node.ctx, self)
        self._node, self._path, self._steps = node, np.array(path), step_at
        return result

    def plots(self, ctx, out_dir: str):
        import os

        from pronghorn.scenarios.plotting import plt, save_figure

        g = layout(ctx.params)
        fig, ax = plt.subplots(figsize=(7, 6))
        _draw_course(ax, g)
        p = self._path
        if len(p):
            ax.plot(p[:, 0], p[:, 1], "b-", lw=1.2, label="base path")
            ax.plot(p[0, 0], p[0, 1], "go", label="start")
            ax.plot(p[-1, 0], p[-1, 1], "rs", label="end")
        ax.set(xlabel="x [m]", ylabel="y [m]", title="orca: the base's path over the course", aspect="equal")
        ax.legend(fontsize=8, loc="lower right")
        ax.grid(alpha=0.3)
        fig.tight_layout()
        path = os.path.join(out_dir, "orca_path.png")
        save_figure(fig, path)
        return [path]


def _draw_course(ax, g) -> None:
    from matplotlib.patches import Rectangle

    def rect(x0, x1, y0, y1, color, label):
        ax.add_patch(
            Rectangle(
                (min(x0, x1), min(y0, y1)), abs(x1 - x0), abs(y1 - y0), color=color, alpha=0.5, label=label
            )
        )

    bx, by = g["box_centre"]
    rect(
        bx - g["box_x"] / 2,
        bx + g["box_x"] / 2,
        by - g["box_y"] / 2,
        by + g["box_y"] / 2,
        "tab:brown",
        "box (start)",
    )
    cx, hw = g["corridor_x"], g["corridor_half_width"]
    ax.axvline(cx - hw, color="0.5", ls=":", lw=1)
    ax.axvline(cx + hw, color="0.5", ls=":", lw=1, label="corridor")
    w = g["slope_width"] / 2
    rect(cx - w, cx + w, g["slope_gap"], g["y_top"], "tab:olive", f"ramp {g['slope_deg']:.0f}°")
    px, py = g["platform_centre"]
    rect(
        px - g["platform_width"] / 2,
        px + g["platform_width"] / 2,
        g["y_top"],
        g["y_top"] + g["platform_length"],
        "0.6",
        "platform",
    )
    rect(
        g["bridge_from"],
        g["deck_from"],
        py - g["bridge_width"] / 2,
        py + g["bridge_width"] / 2,
        "tab:cyan",
        f"bridge μ {g['bridge_friction']:.2f}",
    )
    rect(
        g["deck_from"],
        g["deck_from"] + g["bridge_dir"] * g["deck_length"],
        py - 0.8,
        py + 0.8,
        "0.75",
        "deck",
    )
    ax.plot([g["panel_face"]], [py + g["bridge_dir"] * g["button_lateral"]], "r*", ms=12, label="E-stop")
    ax.set_xlim(-0.5, max(g["deck_from"] + g["deck_length"], 5.0) + 0.3)
    ax.set_ylim(-1.0, py + 1.2)


def _mission_text(params) -> str:
    from pronghorn.autonomy.mission import mission_text

    name = str(params["orca.mission"])
    return mission_text(name) if name else course_mission(params)


def _nan3(v):
    return v if v is not None else np.full(3, np.nan)
