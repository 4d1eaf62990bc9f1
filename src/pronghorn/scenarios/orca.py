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
4. it crosses the bridge (``bridge_length`` 2.5 m,
   ``bridge_width``, friction ``bridge_friction`` 0.2: artificial ice, found by the robot itself)
   onto an end deck;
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
from dataclasses import dataclass, field

import numpy as np

from pronghorn.robot.loop import STAGES as STAGE_NAMES
from pronghorn.robot.loop import TickTimes
from pronghorn.robot.node import PERCEPTION_DEFAULTS, NodeConfig
from pronghorn.scenarios.base import Scenario, quat_matrix
from pronghorn.scenarios.course import DEFAULTS, LATCH_M, STAGES, Course, course_mission, layout
from pronghorn.scenarios.perception_eval import DetectionTruth
from pronghorn.scenarios.report import RunResult, document, fallen
from pronghorn.scenarios.terrain import on_slab
from pronghorn.scenarios.walk import stance_slip
from pronghorn.scenarios.worlds import plant_of, simulated_node

__all__ = ["Course", "Orca", "course_mission", "STAGES", "DEFAULTS", "StageTracker"]


class StageTracker:
    """The five stages, computed from the simulation (true state), with the time each was reached."""

    def __init__(self, sim, params, robot) -> None:
        self.sim, self.g = sim, layout(params)
        m = sim.model
        self._box_q = m.jnt_qposadr[m.joint("box").id]
        self._button_q = m.jnt_qposadr[m.joint("estop_button").id]
        self.legs = robot.foot_names
        self.radius = {leg: robot.contact(leg).radius for leg in self.legs}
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
        for leg in self.legs:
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


class CourseRun:
    """What a course run leaves for its plots and tests: the parameters and per-tick series."""

    def __init__(self, params, log: dict) -> None:
        self.params, self.log = params, log

    def series(self, key: str) -> np.ndarray:
        """A recorded series as an array."""
        return np.asarray(self.log.get(key, []))


class Orca(Scenario):
    name = "orca"
    description = "the whole industrial course: box, 20° slope, turn, slippery bridge, E-stop (a mission)"

    def default_params(self):
        # the robot program's perception (``--set perception.simulated=true``: the simulated detector)
        return {**Course().default_params(), "perception": dict(PERCEPTION_DEFAULTS)}

    def scene(self, params):
        return Course().scene(params)

    def duration(self, params):
        return 400.0  # the mission ends the run; this bounds a mission that hangs

    def run_node(self, cfg, params):
        """Run the course with the robot node and its mission executor, on simulated time."""
        text = _mission_text(params)
        node = simulated_node(
            NodeConfig(
                control_rate=cfg.control_rate,
                seed=cfg.seed,
                overrides=list(cfg.overrides),
                mode="autonomous",
                robot=cfg.robot,
            ),
            world="orca",
        )
        node.load_mission(text)
        plant = plant_of(node)
        sim = plant.sim
        stages = StageTracker(sim, plant.params, node.robot)
        duration = cfg.duration if cfg.duration is not None else self.duration(params)
        if not (0.0 < duration <= 3600.0):
            raise ValueError("--duration must be in (0, 3600] s")
        n_max = int(round(duration * cfg.control_rate))
        node.loop.times = TickTimes(np.zeros((n_max, len(STAGE_NAMES))))
        seen = DetectionTruth(sim, plant.params)
        trace = _drive(node, sim, stages, n_max, cfg.progress, seen, _ice_test(stages.g, node.robot))
        metrics = _metrics(node, plant, stages, trace, cfg.control_rate)
        metrics["perception"] = seen.metrics(node.vision, plant.io)
        success = bool(all(metrics["stages"].values()) and not trace.fell and node.mission.state == "done")
        doc = document(cfg, params, sim.time, success, trace.fell, node.loop.times, trace.wall_s, metrics)
        doc["path_xyz"] = [[round(float(c), 3) for c in p] for p in trace.path]  # the base, at 10 Hz
        result = RunResult(doc, CourseRun(plant.params, {"tau": trace.taus}), self)
        self._node, self._path, self._steps = node, np.array(trace.path), trace.step_at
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


@dataclass
class _Trace:
    """What the tick loop of a course run collects for the metrics, the document and the plots."""

    peak: np.ndarray  # the largest |torque| of each joint [N m]
    path: list = field(default_factory=list)  # the base position, every 40 ticks
    step_at: list = field(default_factory=list)  # (t, the mission's step), every 40 ticks
    stance: list = field(default_factory=list)  # per tick: each leg walking and in stance
    slide: list = field(default_factory=list)  # per tick: each foot's sliding velocity (NaN: none)
    taus: list = field(default_factory=list)
    saturated: list = field(default_factory=lambda: [0.0, 0.0, ""])  # largest torque / limit, when, step
    peak_by_step: dict = field(default_factory=dict)  # the largest torque / limit in each mission step
    mu: list = field(default_factory=list)  # per tick: the robot's friction estimate
    on_ice: list = field(default_factory=list)  # per tick: a foot stands on the bridge's slab
    fell: bool = False
    end_t: float | None = None  # when the mission ended (done or aborted)
    wall_s: float = 0.0


def _ice_test(g, robot):
    """Whether a foot sphere (centres, k × 3) stands on the bridge's slab alone.

    ``terrain.on_slab``: its contact point on the slab, clear of the decks' edges. A sphere
    wholly over the slab was asked before: a fore foot 2.4 cm onto the slab touched the slab
    alone in MuJoCo (μ 0.2), slid in its probe and read 0.245, which counted as dry ground
    (course seed 8, measured).
    """
    lo, hi = sorted((g["bridge_from"], g["deck_from"]))
    radius = np.array([robot.contact(leg).radius for leg in robot.foot_names])
    y0, half, z0 = g["platform_centre"][1], 0.5 * g["bridge_width"], g["rise"]

    def on_ice(feet: np.ndarray) -> bool:
        over = on_slab(feet[:, 0] - lo, hi - lo, feet[:, 2] - z0, radius) & (np.abs(feet[:, 1] - y0) < half)
        return bool(over.any())

    return on_ice


def _drive(
    node, sim, stages: StageTracker, n_max: int, progress: bool, seen: DetectionTruth, on_ice
) -> _Trace:
    """Tick the node until it falls, 2 s after its mission ends, or ``n_max`` ticks."""
    robot = node.robot
    legs = robot.foot_names
    trace = _Trace(peak=np.zeros(len(robot.joint_names)))
    saturated = trace.saturated
    wall0, last = time.perf_counter(), time.perf_counter()
    for i in range(n_max):
        node.tick()
        t = sim.time
        trace.taus.append(node.tau)
        trace.peak = np.maximum(trace.peak, np.abs(node.tau))
        ratio = float(np.max(np.abs(node.tau) / robot.effort_limit))
        step = node.mission.step_name
        if ratio > saturated[0] + 1e-9:
            saturated[:] = [ratio, t, step]
        if ratio > trace.peak_by_step.get(step, 0.0):
            trace.peak_by_step[step] = ratio
        trace.mu.append(node.planner.grip.mu)
        trace.on_ice.append(on_ice(sim.decode_truth_centres(sim.truth_view()[None], legs)[0]))
        stages.update(t)
        seen.record(node.loop.frame)
        walking = not (node.prone.active or node.teleop.active)
        down = node.planner.stance
        trace.stance.append([walking and down[leg] for leg in legs])
        trace.slide.append([_nan3(sim.sliding_velocity(leg)) for leg in legs])
        if i % 40 == 0:
            trace.path.append(sim.state()[0][0:3].copy())
            trace.step_at.append((t, node.mission.step_name))
        if node.safety.state == "fallen" or fallen(sim):
            trace.fell = True
            break
        if node.mission.state in ("done", "aborted"):
            trace.end_t = t if trace.end_t is None else trace.end_t
            if t - trace.end_t >= 2.0:
                break
        if progress and time.perf_counter() - last > 0.5:
            last = time.perf_counter()
            print(
                f"\r  orca: t = {t:6.1f} s, {node.mission.step_name:<28} "
                f"{t / (last - wall0):5.1f}x real time",
                end="",
                file=sys.stderr,
                flush=True,
            )
    if progress:
        print("\r" + " " * 78 + "\r", end="", file=sys.stderr, flush=True)
    trace.wall_s = time.perf_counter() - wall0
    return trace


def _metrics(node, plant, stages: StageTracker, trace: _Trace, control_rate: float) -> dict:
    """The run's metrics: the stages, the mission's outcome and report, slip, torques, safety."""
    robot, sim, peak, saturated = node.robot, plant.sim, trace.peak, trace.saturated
    stance_a, slide_a = np.array(trace.stance, dtype=bool), np.array(trace.slide)
    times = stages.times
    return {
        "stages": stages.reached,
        "stage_times_s": {k: (round(v, 2) if v is not None else None) for k, v in times.items()},
        "total_time_s": round(trace.end_t if trace.end_t is not None else sim.time, 2),
        "mission_state": node.mission.state,
        "mission_log": list(node.mission.log),
        "thermal_max_c": node.mission.report.get("thermal_max_c", float("nan")),
        "hot_component_c": float(plant.params["orca.hot_c"]),
        "press": next((v for k, v in node.mission.report.items() if k.endswith("press")), {}),
        # the thermal hot spot: temperature, pixel, bearing, the target it belongs to
        "inspection": next((v for k, v in node.mission.report.items() if k.endswith("inspect")), {}),
        "max_button_travel_m": stages.button_max_m,
        "max_stance_slip_m": stance_slip(stance_a, slide_a, 1.0 / control_rate) if len(stance_a) else 0.0,
        "qp_failures": node.qp_failures,
        "peak_torque_nm": {n: round(float(x), 1) for n, x in zip(robot.joint_names, peak, strict=True)},
        "max_torque_ratio": float(np.max(peak / robot.effort_limit)),
        "max_torque_ratio_at": f"{saturated[1]:.2f} s, step {saturated[2]}",
        "torque_ratio_by_step": {k: round(v, 3) for k, v in trace.peak_by_step.items()},
        "torque_clipped_ticks": node.loop.clipped_ticks,
        "slips_off_plane": len(node.planner.grip.estimator.off_plane_events),  # not read as μ
        **_friction_metrics(np.array(trace.mu), np.array(trace.on_ice, dtype=bool), 1.0 / control_rate),
        "safety_state": node.safety.state,
    }


def _friction_metrics(mu: np.ndarray, on_ice: np.ndarray, dt: float) -> dict:
    """The robot's friction estimate over the course: on dry ground, and after the ice.

    Dry ground is before the first foot stands on the bridge's slab; after its last foot leaves
    the slab the estimate recovers as the feet's probes hold on the end deck (``mu_recovered_s``:
    how long until it is back at 0.5 or more; None: not before the run ended).
    """
    if not len(mu):
        return {}
    out = {"mu_est_min": float(mu.min()), "mu_est_final": float(mu[-1])}
    ice = np.flatnonzero(on_ice)
    if not len(ice):
        out["mu_est_min_dry"] = float(mu.min())
        return out
    out["mu_est_min_dry"] = float(mu[: ice[0]].min()) if ice[0] else float(mu[0])
    out["mu_est_on_ice_min"] = float(mu[ice[0] : ice[-1] + 1].min())
    after = np.flatnonzero(mu[ice[-1] :] >= 0.5)
    out["mu_recovered_s"] = round(float(after[0] * dt), 2) if len(after) else None
    return out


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
