"""Locomotion planner: gait schedule → footholds, swing references, base reference, contact set.

Each control tick it hands the whole-body controller its contact set and task references:

- stance feet are contacts; a swinging foot is a 3D point task at the top level
  (``swing_profile`` from lift-off to a Raibert foothold on the terrain plane);
- the base position follows the command and, in a static walk, is drawn toward the
  centroid of the support triangle of the next leg to swing, so the CoM is inside it
  before that leg lifts; the base height is kept above the terrain plane;
- the base orientation follows the commanded yaw and the terrain's inclination.

The per-tick path (clock, schedule, contact detection, swing and base references, load
ramps) is the C++ ``_core.LocomotionCore``: in Python it took 75–130 µs of a 400 Hz tick,
in C++ about 5 µs (measured, walk and trot). This class is the interface (commands,
gaits, runtime parameters) and handles the core's rare events: footholds at lift-off,
terrain and contact normals at touchdown. ``GaitScheduler.phases``, ``swing_profile`` and
``ContactDetector`` are the Python references the core is tested against.
"""

from __future__ import annotations

import math

import numpy as np

from pronghorn import _core
from pronghorn.estimation.terrain import (
    TerrainEstimator,
    doubtful_normal,
    gradient_normal,
    height_gradient,
    line_fit,
)
from pronghorn.model.scaling import Similarity
from pronghorn.planning import footholds
from pronghorn.planning.contact import ContactDetector, DetectorParams
from pronghorn.planning.footstep import VelocityLimits, clamp_command
from pronghorn.planning.gait import GAITS, Gait, GaitScheduler
from pronghorn.planning.grip import Grip
from pronghorn.planning.locomotion_params import CORE_PARAMS, LocomotionParams, scaled_params
from pronghorn.planning.steep import SteepGround

__all__ = ["LocomotionPlanner", "LocomotionParams"]

_BASE_HEIGHT_RANGE = (0.25, 0.65)  # what ``set`` accepts, the reference robot's [m]
_BEND_REACH = 0.3  # a foot this close to a bend takes the normal of its side of it [m]


class LocomotionPlanner:
    """Drives ``ctrl`` (a core WholeBodyController) from a gait and a velocity command."""

    def __init__(
        self,
        robot,
        ctrl,
        kin,
        q0: np.ndarray,
        gait: Gait | None = None,
        detector: DetectorParams | None = None,
    ) -> None:
        self.robot, self.ctrl, self.kin = robot, ctrl, kin
        self.legs = robot.foot_names  # role order: the gaits' offsets and the core's feet
        self.params, detector_scaled = scaled_params(robot)
        self._size = Similarity.of(robot)
        self.sched = GaitScheduler(self.legs, gait or GAITS["stand"]())
        self.cmd = np.zeros(3)
        self.cmd_clamped = False
        self._last_raw = None
        self.limits = VelocityLimits(vx=0.2, vy=0.1, wz=0.3)
        self._radius = {leg: robot.contact(leg).radius for leg in self.legs}
        kin.compute(q0, np.zeros(kin.model.nv))
        self.base_p, yaw, self.anchor = self._stance_now()
        # nominal stance points relative to the base, in the base's yaw frame
        c, sn = math.cos(yaw), math.sin(yaw)
        R_yaw = np.array([[c, -sn, 0.0], [sn, c, 0.0], [0.0, 0.0, 1.0]])
        self.nominal_B = {leg: R_yaw.T @ (self.anchor[leg] - self.base_p) for leg in self.legs}
        self.terrain = self._terrain_under(self.anchor)
        self.detector_params = detector or detector_scaled
        ContactDetector(list(self.legs), self.detector_params)  # validates the thresholds
        self._normal = np.array([0.0, 0.0, 1.0])
        self.foot_normal = {leg: self._normal.copy() for leg in self.legs}
        self.normal_doubt, self.normal_pair = dict.fromkeys(self.legs, 0.0), dict.fromkeys(self.legs)
        self.weight = float(np.asarray(kin.mass_matrix())[0, 0]) * 9.81
        self.tasks, kp, kd = {}, np.full(6, 100.0), np.full(6, 20.0)
        # The base's orientation above its position: on a trot's two feet the constrained space
        # has one direction no joint drives (a rigid rotation about the line through the feet),
        # and the lower level takes it. With the position below, the base sways sideways like an
        # inverted pendulum over the support line and the footholds catch it; with the
        # orientation below, the base rolled ±0.1 rad (measured, 0.5 m/s, seeds 0-9).
        self.tasks["base_rot"] = ctrl.add_task("base", [False, False, False, True, True, True], 1)
        self.tasks["base"] = ctrl.add_task("base", [True, True, True, False, False, False], 2)
        for name in ("base", "base_rot"):
            ctrl.set_task_gains(self.tasks[name], kp, kd)
        for leg in self.legs:
            i = ctrl.add_task(leg, [True, True, True, False, False, False], 0)
            ctrl.set_task_gains(i, np.full(6, self.params.foot_kp), np.full(6, self.params.foot_kd))
            ctrl.set_task_active(i, False)
            self.tasks[leg] = i
        ctrl.set_contacts(list(self.legs))
        self._t, self.footholds = 0.0, {}  # the last tick's time [s]; each swing's target (centre)
        self.lost_footholds: list[tuple[float, str]] = []  # (time, leg): stance feet that lost the ground
        self.bend_moves: list[tuple[float, str, float]] = []  # (time, leg, shift [m]) off a bend
        self.retargets: list[tuple[float, str, float]] = []  # (time, leg, move [m]): swings replanned
        self._replan = False  # the command stopped: a static walk's swings may be replanned
        self.grip = Grip(self)  # friction found online: slip detection, probes, per-foot μ
        self.steep = SteepGround(self)  # a careful static walk on steep ramps
        dp = _core.ContactDetectorParams()
        for name in ("force_on", "force_off", "speed_max", "early_phase", "clearance_tol", "arrive_force"):
            setattr(dp, name, float(getattr(self.detector_params, name)))
        for name in ("off_ticks", "confirm_ticks", "confirm_window", "max_late_ticks"):
            setattr(dp, name, int(getattr(self.detector_params, name)))
        self._core = _core.LocomotionCore(
            kin.model,
            ctrl,
            list(self.legs),
            [self._radius[leg] for leg in self.legs],
            [self.tasks[leg] for leg in self.legs],
            self.tasks["base"],
            self.tasks["base_rot"],
            self.weight,
            dp,
            np.array([self.anchor[leg] for leg in self.legs]),
            yaw,
            self.base_p[:2].copy(),
        )
        self._params_pushed = self._gait_pushed = self._pending_pushed = None
        self._params_version = -1
        self._push_params()
        self._push_gait()
        self._push_terrain()

    # ---------------------------------------------------------------- interface
    def set_command(self, vx: float, vy: float, wz: float) -> bool:
        """Base velocity command (base yaw frame); returns True when it was clamped.

        Raises:
            ValueError: On NaN/Inf (the last valid command is kept).
        """
        last = self._last_raw  # validate and clamp only when the command or the limits change
        # slower on low friction, zero once it stopped, slower on steep ground
        limits = self.steep.limits(self.grip.limits(self.limits))
        if last is None or last[3] is not limits or (vx, vy, wz) != last[:3]:
            cmd = self.cmd
            self.cmd, self.cmd_clamped = clamp_command([vx, vy, wz], limits)
            self._last_raw = (vx, vy, wz, limits)
            self._core.set_command(self.cmd)
            # a stop: the swings in flight were planned for the motion it ends (``footholds``)
            self._replan = self._replan or (not self.cmd.any() and cmd.any())
        return self.cmd_clamped

    def request_gait(self, gait: Gait) -> None:
        """Change gait at the next all-feet-down instant (as the friction estimate allows: ``Grip``)."""
        self.sched.request(self.steep.admit(self.grip.admit(gait)))

    def reanchor(self, q: np.ndarray) -> None:
        """Start again from the robot's pose ``q``: standing, all four feet down where they are.

        For a robot that other means than this planner put on its feet (a stand-up after its
        torque was off): footholds, terrain, heading and the base reference are taken from ``q``,
        and the schedule forgets its swings and any gait request.
        """
        q = np.asarray(q, dtype=float)
        self.kin.compute_motion(q, np.zeros(self.kin.model.nv))
        _, yaw, feet = self._stance_now()
        self.anchor.update(feet)
        self.terrain = self._terrain_under(feet)
        self._normal = np.asarray(self.terrain.plane.normal, dtype=float)
        self.foot_normal = {leg: self._normal.copy() for leg in self.legs}
        self.normal_doubt, self.normal_pair = dict.fromkeys(self.legs, 0.0), dict.fromkeys(self.legs)
        self._core.reanchor(np.array([feet[leg] for leg in self.legs]), yaw, q[0:2].copy())
        self.sched = GaitScheduler(self.legs, GAITS["stand"](), t0=self._core.clock)
        self.cmd = np.zeros(3)
        self._core.set_command(self.cmd)
        self._push_gait()
        self._push_terrain()
        self._apply_contacts()

    def set(self, **changes) -> None:
        """The runtime-parameter interface (console, missions): one call, validated, atomic.

        Keys: ``mu`` (controller friction coefficient, applied now), ``gait`` (``stand``,
        ``static_walk``, ``trot``; at the next all-feet-down instant), ``velocity``
        ((v_x, v_y, ω_z), clamped to the gait's limits), ``step_height`` (from the next swing),
        ``base_height``. An unknown key or a bad value raises ValueError and changes nothing.
        """
        valid = {"mu", "gait", "velocity", "step_height", "base_height"}
        unknown = set(changes) - valid
        if unknown:
            raise ValueError(f"unknown parameter(s) {sorted(unknown)} (valid: {', '.join(sorted(valid))})")
        # validate everything first, then apply
        mu = changes.get("mu")
        if mu is not None and not (np.isfinite(mu) and 0.0 < mu <= 10.0):
            raise ValueError(f"mu must be in (0, 10], got {mu}")
        gait = None
        if "gait" in changes or "step_height" in changes:
            base = self.sched.pending or self.sched.gait
            name = changes.get("gait", base.name)
            if name not in GAITS:
                raise ValueError(f"unknown gait '{name}' (valid: {', '.join(GAITS)})")
            gait = GAITS[name]() if name != base.name else base
            if "step_height" in changes:
                gait = Gait(gait.name, gait.period, gait.duty, gait.offsets, float(changes["step_height"]))
        velocity = None
        if "velocity" in changes:
            velocity = np.asarray(changes["velocity"], dtype=float)
            if velocity.shape != (3,) or not np.all(np.isfinite(velocity)):
                raise ValueError("velocity must be three finite values (v_x, v_y, ω_z)")
        height = changes.get("base_height")
        lo, hi = (self._size.scale("length", h) for h in _BASE_HEIGHT_RANGE)
        if height is not None and not (np.isfinite(height) and lo <= height <= hi):
            raise ValueError(f"base_height must be in [{lo:.3g}, {hi:.3g}] m, got {height}")
        if mu is not None:  # the operator's bound: no foot's estimate goes above it
            self.ctrl.mu = float(mu)
            self.grip.set_upper(float(mu))
        if gait is not None:
            self.sched.request(self.steep.admit(self.grip.admit(gait)))
        if velocity is not None:
            self.set_command(*velocity)
        if height is not None:
            self.params.base_height = float(height)

    def _stance_now(self) -> tuple[np.ndarray, float, dict[str, np.ndarray]]:
        """Base position, yaw and foot-sphere centres (world) from the kinematics as last computed."""
        base_p, R = (np.array(x) for x in self.kin.frame_pose("base"))
        feet = {leg: np.array(self.kin.frame_pose(leg)[0]) for leg in self.legs}
        return base_p, float(np.arctan2(R[1, 0], R[0, 0])), feet

    def _terrain_under(self, feet: dict[str, np.ndarray]) -> TerrainEstimator:
        """A terrain estimate (the latest foothold of each foot) from the ground points under the spheres."""
        terrain = TerrainEstimator(history=1)
        for leg in self.legs:
            terrain.add_foothold(leg, feet[leg] - np.array([0.0, 0.0, self._radius[leg]]))
        return terrain

    # ---------------------------------------------------------------- tick
    def update(self, t: float, dt: float, q: np.ndarray, v: np.ndarray) -> None:
        """Set the controller's contacts and references for the tick at time t.

        The per-tick path runs in the C++ ``LocomotionCore`` (clock, schedule, contact
        detection, swing and base references, load ramps); this method handles its rare
        events: a lift-off gets its foothold, a touchdown updates the terrain estimate and
        the foot's friction-pyramid normal, and either changes the contact set.

        The schedule runs on the planner's own clock, which stops while a foot is late
        (scheduled down, no ground found yet): the other legs wait for it. A static walk
        waits up to ``late_wait_s`` for a late foot; a trot's timing is its balance, so a
        late foot is put down almost at once (measured: waiting 0.3 s for a late trot foot
        fell in 2.6 s; letting it reach down while the trot goes on fell in 9 of 10 seeds).
        """
        core = self._core
        p = self.params
        if p is not self._params_pushed or p._version != self._params_version:
            self._push_params()
        s = self.sched
        if s.gait is not self._gait_pushed or s.pending is not self._pending_pushed:
            self._push_gait()
        changed = False
        self._t = t
        events = core.begin(q, v, dt)
        self.grip.observe(t, dt)  # (after ``begin``: its kinematics at this (q, v))
        self.grip.govern(t)
        if events:
            if events & _GAIT_SWITCHED:  # the requested gait took effect at an all-feet-down instant
                s.gait, s._pending, s._t0 = s.pending, None, core.gait_t0
                self._gait_pushed, self._pending_pushed = s.gait, None
                self.grip.gait_switched(s.gait.name)
            for k, leg in enumerate(self.legs):
                if events & (1 << k):
                    self._lift_off(k, leg)
                    changed = True
        if self._replan:
            footholds.retarget_on_stop(self)
        down = core.track(dt)
        if down:
            for k, leg in enumerate(self.legs):
                if down & (1 << k):
                    self._touchdown(k, leg)
                if down & (_LOST << k):  # its foothold gave way: it reaches for the ground again
                    self.lost_footholds.append((t, leg))
                    self.grip.liftoff(k)
            changed = True
        if changed:
            self._apply_contacts()
        self.grip.apply(t)
        core.finish(dt)

    def estimator_contacts(self) -> list[bool]:
        """Feet the state estimator may treat as fixed, in ``legs`` order.

        A stance foot, once ``settle_s`` has passed since its touchdown: a landing sphere
        sinks into the soft ground and rises back out of it over the first ~0.1 s of stance
        (measured in MuJoCo at a trot: 5 mm down, then up again), and a filter that trusts
        the foot meanwhile reads the rise as the base sinking (its height drifted −1.3 cm/s,
        110 mm in 8 s). Until then the foot keeps its swing uncertainty and absorbs the motion.
        """
        return self._core.estimator_contacts()

    # ---------------------------------------------------------------- state
    @property
    def stance(self) -> dict[str, bool]:
        """Which feet are in the controller's contact set."""
        return dict(zip(self.legs, self._core.stance, strict=True))

    @property
    def stance_flags(self) -> tuple[bool, ...]:
        """``stance`` as flags in ``legs`` order (what a per-tick recorder keeps)."""
        return self._core.stance

    @property
    def clock(self) -> float:
        """Schedule time [s]; it stops while a foot is late or the static walk holds."""
        return self._core.clock

    @property
    def waiting(self) -> bool:
        """The schedule waits for a late foot."""
        return self._core.waiting

    @property
    def holding(self) -> bool:
        """The static walk waits for the CoM before unloading a foot."""
        return self._core.holding

    @property
    def yaw(self) -> float:
        """Commanded heading [rad]."""
        return self._core.yaw

    @property
    def t_down(self) -> dict[str, float]:
        """Schedule time of each foot's last touchdown [s]."""
        return dict(zip(self.legs, self._core.t_down, strict=True))

    # ---------------------------------------------------------------- events
    def _push_params(self) -> None:
        cp = _core.LocomotionCoreParams()
        for name in CORE_PARAMS:
            setattr(cp, name, float(getattr(self.params, name)))
        self._core.params = cp
        self._params_pushed, self._params_version = self.params, self.params._version

    def _push_gait(self) -> None:
        s, core = self.sched, self._core
        if s.gait is not self._gait_pushed:
            core.set_gait(*_gait_spec(s.gait), s._t0)
            self._gait_pushed = s.gait
        if s.pending is not self._pending_pushed:
            if s.pending is None:
                core.clear_request()
            else:
                core.request_gait(*_gait_spec(s.pending))
            self._pending_pushed = s.pending

    def _push_terrain(self) -> None:
        plane = self.terrain.plane
        self._core.set_terrain(np.asarray(plane.normal, dtype=float), float(plane.offset), self._normal)

    def _lift_off(self, k: int, leg: str) -> None:
        """A scheduled lift-off: the foothold (Raibert, on the terrain) for the core's swing."""
        p1 = footholds.plan(self, leg)
        self._core.start_swing(k, p1)
        self.footholds[leg] = p1
        self.grip.liftoff(k)

    def _touchdown(self, k: int, leg: str) -> None:
        """A confirmed touchdown (early, on time or late): terrain and the foot's normal."""
        p_foot, previous, radius = self._core.anchor(k), self.anchor[leg], self._radius[leg]
        self.anchor[leg] = p_foot
        self.footholds.pop(leg, None)
        # the terrain learns from footholds the detector confirmed (force, or arrival at the
        # expected ground); the plane through the latest foothold of each foot
        self.terrain.add_foothold(leg, p_foot - self._normal * radius)
        self._normal = np.asarray(self.terrain.plane.normal, dtype=float)
        ground = p_foot - self._normal * radius
        side = self._bend_side_normal(previous, ground)
        local = side if side is not None else self.terrain.local_normal(ground)
        step = None if local is not None else self._step_normal(previous, p_foot)
        # a foot at a bend: its normal in doubt by half the angle between its two candidates [rad]
        n, doubt = (local, 0.0) if step is None else doubtful_normal(step, self._normal)
        self.foot_normal[leg], self.normal_doubt[leg] = n, doubt
        self.normal_pair[leg] = (step, self._normal.copy()) if doubt > 0.0 else None
        self._push_terrain()
        self.grip.touchdown(k, self._t, p_foot)
        self.steep.judge()

    def _bend_side_normal(self, p_prev: np.ndarray, ground: np.ndarray) -> np.ndarray | None:
        """The normal of the ground on the side of a bend a foot stands on, if it stands near one.

        A fit through the footholds around a foot near a bend mixes both sides: a hind foot put
        down 6 cm past a 25° crest got a cone about a normal between the deck's and the ramp's,
        held 300 N there, and slid off (measured). Along the step, the side's own profile; across
        it, the plane.
        """
        step = ground[:2] - p_prev[:2]
        length = float(np.hypot(*step))
        if length < 1e-3:
            return None
        bend = self.terrain.bend_near(ground, step)
        if bend is None or abs(bend.s) > self._size.scale("length", _BEND_REACH):
            return None
        d = step / length
        slope = bend.before[1] if bend.s > 0.0 else bend.after[1]  # the foot is at s = 0
        g = height_gradient(self._normal)
        return gradient_normal(g + (slope - float(g @ d)) * d)

    def _step_normal(self, p_prev: np.ndarray, p_new: np.ndarray) -> np.ndarray:
        """Surface normal under a foot that stepped from p_prev to p_new.

        The terrain plane averages all four feet, so on the way onto a ramp it is tilted by about
        half the ramp while the front feet already stand on it, and a friction pyramid about it
        lets a front foot slide down (measured: 20° ramp, plane at 10°, the foot slid off). The
        step measures the slope along it; the plane, the slope across it.
        """
        fit = line_fit(np.array([p_prev, p_new], dtype=float), self._normal, self.params.step_normal_min)
        return self._normal.copy() if fit is None else gradient_normal(fit[1])

    def _apply_contacts(self) -> None:
        names = [leg for leg, down in zip(self.legs, self._core.stance, strict=True) if down]
        self.ctrl.set_contacts(names)
        self._core.contacts_reset()  # set_contacts lifts every normal-force bound
        if names:  # friction pyramids about each foot's surface normal
            self.ctrl.set_contact_normals(np.array([self.foot_normal[leg] for leg in names]))
        self.grip.contacts_applied()


_GAIT_SWITCHED = 1 << 4
_LOST = _core.LocomotionCore.LOST_BIT  # track(): bits 8-11, stance feet whose foothold gave way
_GAIT_KIND = {"stand": 0, "static_walk": 1, "trot": 2}


def _gait_spec(g: Gait) -> tuple:
    return _GAIT_KIND[g.name], g.period, g.duty, tuple(g.offsets), g.step_height
