"""Friction found online: per-foot bounds on μ from the forces a foot holds and where it slips.

A stance foot that holds a tangential-to-normal force ratio r shows μ ≥ r; one that starts to
slide at r shows μ ≈ r (Coulomb). Each tick the estimator reads, for every stance foot, the
controller's contact force λ* (what the robot pushes with) and the velocity of its contact point
over the ground from the joint encoders and the state estimate, and keeps:

- a **slip detector**: the contact point's tangential speed, relative to the other stance feet
  where there are at least three (what the kinematics alone say, immune to the estimator's own
  use of the feet), else over the estimated base motion, filtered, above ``slip_speed``
  once the foot has moved ``slip_distance``;
- a **probe** (``start_probe``): right after a touchdown the planner asks the foot for a
  tangential load rising to ``probe_ratio`` of its normal force over ``probe_s``; the probe stops
  at the first sign of slip;
- **patches**: each foothold's estimate is remembered where it stood; a foot landing within
  ``patch_radius`` of remembered footholds starts from the lowest of them, elsewhere from the
  prior (the operator's bound).

A slip whose contact point sinks out of its contact plane (steeper than ``off_plane``) is on
another surface than its normal assumed (a foot at a ramp's foot sliding down the ramp's face);
one that rises faster than ``off_plane_rise`` is leaving the ground: either ends the probe but is
not read as friction.

A foot's estimate is the prior until it slips; then the ratio it slipped at (the ratio
``onset_ticks`` before the detection, when it began to move). A probe that holds the full
``probe_ratio`` clears the patch back to the prior: that ground is not slippery. The robot's
estimate (what the planner adapts to) is the lowest over its feet.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from pronghorn.estimation.slip import holding_reference, reference_floats, slip_onset

__all__ = ["FrictionParams", "FrictionEstimator", "holding_reference", "slip_onset"]


@dataclass
class FrictionParams:
    """Thresholds of the slip detector and the probe (the reference robot's; scaled by size)."""

    prior: float = 0.6  # μ of untested ground, and the highest the estimate goes
    floor: float = 0.03  # the lowest estimate (a foot that slides at any load)
    slip_speed: float = 0.05  # filtered contact-point speed over the ground that is slip [m/s]
    hold_speed: float = 0.03  # ... below which the foot holds [m/s]
    slip_distance: float = 0.003  # ... and how far it must have moved since [m]
    agree_speed: float = 0.05  # feet whose filtered velocities differ less move together [m/s]
    filter_alpha: float = 0.3  # the velocity's low-pass per 400 Hz tick (0.3: ~7 ms)
    rate_hz: float = 400.0  # how often ``update`` runs (the filter and the windows keep their times)
    # nothing is learnt this soon after a foot's λ* reaches min_load: a landing foot slides to a
    # stop at up to 1.1 m/s at λ* ratios far inside the cone (measured, walk on μ 0.8) [s]
    settle_s: float = 0.05
    min_load: float = 40.0  # a foot's normal force below which nothing is learnt [N]
    probe_ratio: float = 0.4  # the probe's largest tangential-to-normal ratio
    probe_s: float = 0.3  # ... reached after this long [s]
    probe_step: float = 0.05  # on a foothold known slippery, the probe tests this above its estimate
    ratchet_s: float = 0.05  # a foot still sliding this long after its estimate was lowered ...
    ratchet: float = 0.85  # ... has it lowered again, to this fraction of its force ratio
    # a foothold this close to a remembered slippery one starts from its estimate [m] (0.6: the
    # width of the robot's stance, so the other foot of a pair lands knowing what the first found)
    patch_radius: float = 0.6
    clear_radius: float = 0.25  # a foothold that held the probe clears the memory this close [m]
    patches: int = 24  # footholds remembered
    # a slip whose contact point sinks out of its contact plane faster than this fraction of its
    # speed along it (tan 11°) slides along another surface, or off the rim of its own: its ratio
    # against the assumed normal says nothing of μ. Measured: at the course's 20° ramp a fore foot
    # landing at its foot, probed, slid down the ramp's face sinking at 0.26-0.52 of its speed,
    # read μ 0.435-0.45 on dry ground; on the bridge's ice 14 of ~1000 slips sank this steeply
    # (seeds 0-2, 4-7, 9), every one on a foothold already known slippery
    off_plane: float = 0.2
    # ... and one whose contact point rises faster than this fraction of its speed along the plane
    # (45°) is leaving the ground, not sliding on it: a trot's feet on a dry 15° ramp rose at
    # 2.1-4.5 times their tangential speed and had read μ 0.37-0.41; the ice's slips rose at 0.29
    # at most (measured; both judged on the tick a slip is detected)
    off_plane_rise: float = 1.0

    def validate(self) -> None:
        """ValueError (one line) on a threshold out of range."""
        if not (0.0 < self.floor < self.prior <= 10.0):
            raise ValueError(f"friction: need 0 < floor < prior <= 10, got {self.floor}, {self.prior}")
        if not (0.0 < self.hold_speed < self.slip_speed):
            raise ValueError("friction: need 0 < hold_speed < slip_speed")
        if not (self.slip_distance > 0.0 and 0.0 < self.filter_alpha <= 1.0 and self.patches >= 1):
            raise ValueError("friction: need slip_distance > 0, filter_alpha in (0, 1], patches >= 1")
        if not (10.0 <= self.rate_hz <= 10000.0):
            raise ValueError(f"friction: rate_hz must be in [10, 10000], got {self.rate_hz}")
        if not (0.0 < self.probe_ratio < self.prior and self.probe_s > 0.0 and self.probe_step > 0.0):
            raise ValueError("friction: need 0 < probe_ratio < prior, probe_s > 0, probe_step > 0")
        if not (self.ratchet_s > 0.0 and 0.0 < self.ratchet < 1.0):
            raise ValueError("friction: need ratchet_s > 0 and ratchet in (0, 1)")
        if not (self.patch_radius > 0.0 and self.clear_radius > 0.0):
            raise ValueError("friction: need patch_radius > 0 and clear_radius > 0")
        if not (0.0 < self.off_plane <= 10.0 and 0.0 < self.off_plane_rise <= 10.0):
            raise ValueError("friction: off_plane and off_plane_rise must be in (0, 10]")

    @property
    def alpha(self) -> float:
        """The filter's coefficient per ``update`` at ``rate_hz``."""
        return 1.0 - (1.0 - self.filter_alpha) ** (400.0 / self.rate_hz)

    def ticks(self, seconds: float) -> int:
        """``seconds`` in ``update`` calls."""
        return max(2, int(round(seconds * self.rate_hz)))


_HISTORY_S = 0.2  # force ratios and speeds kept per foot [s]
_HOLD_CONFIRM_S = 0.03  # holding this long, a ratio counts as held [s]
# updates this many periods apart are a gap: nothing integrates across it (the robot's estimator,
# at 200 Hz: 50 ms; a fixed time would be every period at a low control rate)
_GAP_PERIODS = 10


class _Foot:
    __slots__ = (
        "mu",
        "held",
        "pending",
        "ratios",
        "speeds",
        "moved",
        "t_down",
        "probe_t0",
        "probe_dir",
        "probe_top",
        "reprobe",
        "slipping",
        "t_slip",
        "v_slip",
        "xy",
        "slips",
    )

    def __init__(self, mu: float, confirm: int, history: int) -> None:
        self.mu = mu  # this foothold's estimate
        self.held = 0.0  # the largest ratio held in this stance
        # ratios of the last holding ticks, not yet counted as held: a ratio counts once the foot
        # held on for ``_HOLD_CONFIRM_S`` more (a creep starts under the filtered speed's
        # threshold, and its ratios read as held pushed a slip's μ up by 0.08, measured)
        self.pending: deque = deque(maxlen=confirm)
        self.ratios: deque = deque(maxlen=history)  # the last ticks' force ratios, newest last
        self.speeds: deque = deque(maxlen=history)  # ... and filtered speeds
        # its filtered velocity, integrated since it began to move: along its ground (x, y, z),
        # and along its normal [m]
        self.moved = [0.0, 0.0, 0.0, 0.0]
        self.t_down = np.inf  # since when it carries min_load (inf: it does not)
        self.probe_t0 = None  # the probe's start [s], None: not probing
        self.probe_top = 0.0  # the ratio it rises to
        self.reprobe = False  # probe again once it holds: the first probe's reading is checked
        self.t_slip = -np.inf  # the last time its estimate was lowered for a slip [s] ...
        self.v_slip = 0.0  # ... and its speed then [m/s]
        self.probe_dir = np.zeros(3)
        self.slipping = False
        self.xy = np.zeros(2)
        self.slips = 0  # slip detections in this stance

    def rest(self) -> None:
        """No motion since it began to move (``moved`` from zero)."""
        self.moved = [0.0, 0.0, 0.0, 0.0]


class FrictionEstimator:
    """Per-foot friction estimates, slip detection and touchdown probes (see the module doc).

    Args:
        legs: Foot names (the planner's order).
        params: Thresholds.
        upper: The operator's bound on μ (None: the prior).
    """

    def __init__(self, legs, params: FrictionParams | None = None, upper: float | None = None) -> None:
        self.params = params or FrictionParams()
        self.params.validate()
        self.legs = list(legs)
        self._upper = self.params.prior
        if upper is not None:
            self.set_upper(upper)
        p = self.params
        self._feet = [_Foot(self._upper, p.ticks(_HOLD_CONFIRM_S), p.ticks(_HISTORY_S)) for _ in self.legs]
        self._vel = [[0.0, 0.0, 0.0] for _ in self.legs]  # each foot's filtered contact-point velocity
        self._t: float | None = None
        self._patches: deque = deque(maxlen=self.params.patches)  # (x, y, μ)
        self.slip_events: list[tuple[float, str, float, bool]] = []  # (t, foot, μ read, in a probe)
        self.off_plane_events: list[tuple[float, str]] = []  # slips out of the contact plane (t, foot)
        self.t_last_slip = -np.inf
        self.slip_speed = [0.0] * len(self.legs)  # the last tick's, per foot [m/s]
        self.ratio = [0.0] * len(self.legs)  # ... tangential-to-normal ratio of λ*

    # ------------------------------------------------------------------ interface
    def set_upper(self, mu: float) -> None:
        """The operator's bound: no estimate goes above it (it replaces the prior)."""
        if not (np.isfinite(mu) and 0.0 < mu <= 10.0):
            raise ValueError(f"mu must be in (0, 10], got {mu}")
        self._upper = min(float(mu), 10.0)
        for foot in getattr(self, "_feet", ()):
            foot.mu = min(foot.mu, self._upper)

    @property
    def upper(self) -> float:
        """The operator's bound (the prior until set)."""
        return self._upper

    def foot_mu(self, k: int) -> float:
        """Foot k's estimate (its foothold's)."""
        return self._feet[k].mu

    @property
    def estimate(self) -> float:
        """The robot's conservative estimate: the lowest over its feet."""
        return min(f.mu for f in self._feet)

    def state_key(self) -> tuple:
        """What the controller's per-foot μ depends on (the feet's estimates, which are probed)."""
        return tuple(f.mu for f in self._feet) + tuple(f.probe_t0 is None for f in self._feet)

    def probing(self, k: int) -> bool:
        """Whether foot k is being probed."""
        return self._feet[k].probe_t0 is not None

    def touchdown(self, k: int, t: float, p_foot: np.ndarray) -> float:
        """Foot k stands at ``p_foot`` (world) from time t: its estimate from the patches around it."""
        foot = self._feet[k]
        foot.xy = np.asarray(p_foot[:2], dtype=float).copy()
        foot.mu = self._patch_mu(foot.xy)
        foot.held, foot.slipping, foot.slips, foot.reprobe = 0.0, False, 0, False
        foot.pending.clear()
        foot.rest()
        foot.probe_t0 = None
        return foot.mu

    def stance_begins(self, k: int, t: float) -> None:
        """Foot k joined the contact set at time t (its landing is not a slip)."""
        foot = self._feet[k]
        foot.t_down = np.inf
        foot.rest()
        self._vel[k] = [0.0, 0.0, 0.0]
        foot.slipping = False

    def liftoff(self, k: int) -> None:
        """Foot k leaves its foothold (what it found there was remembered when it slipped)."""
        self._feet[k].probe_t0 = None

    def start_probe(self, k: int, t: float, direction: np.ndarray) -> None:
        """A tangential load on foot k rising from now, along ``direction`` (world, tangent)."""
        d = np.asarray(direction, dtype=float)
        norm = float(np.linalg.norm(d))
        if not np.isfinite(norm) or norm < 1e-9:
            raise ValueError("a probe needs a finite, non-zero direction")
        foot = self._feet[k]
        p = self.params
        foot.probe_t0, foot.probe_dir = float(t), d / norm
        # untested ground: the whole probe; a foothold known slippery: a step above its estimate
        foot.probe_top = (
            p.probe_ratio if foot.mu >= self._upper else min(p.probe_ratio, foot.mu + p.probe_step)
        )

    def probe_level(self, k: int, t: float) -> float:
        """The ratio foot k's probe tests now (0: not probing), rising to its top over ``probe_s``."""
        foot = self._feet[k]
        if foot.probe_t0 is None:
            return 0.0
        return min((t - foot.probe_t0) / self.params.probe_s, 1.0) * foot.probe_top

    def probe_force(self, k: int, t: float, normal_force: float) -> np.ndarray | None:
        """The probe's tangential force reference for foot k now (None: not probing).

        The reference rises to twice the probe's top ratio of the normal force over ``probe_s``
        (the controller's cost trades it against torque, and reaches about 60 % of it,
        measured). The probe ends when the foot held its top (untested ground that held
        ``probe_ratio`` is not slippery: the memory around it is cleared; a slippery foothold
        that held a step above its estimate raises it to that), or slipped (``update``), or after
        1.5 ``probe_s`` without either (nothing learnt).
        """
        foot = self._feet[k]
        if foot.probe_t0 is None:
            return None
        p = self.params
        s = (t - foot.probe_t0) / p.probe_s
        if foot.held >= foot.probe_top:
            foot.probe_t0 = None
            self._clear_patch(foot.xy)
            foot.mu = self._upper if foot.probe_top >= p.probe_ratio else max(foot.mu, foot.probe_top)
            return None
        if s >= 1.5:
            foot.probe_t0 = None
            return None
        return 2.0 * min(s, 1.0) * foot.probe_top * max(normal_force, 0.0) * foot.probe_dir

    def update(
        self, t: float, stance, forces: np.ndarray, normals: np.ndarray, contact_vel: np.ndarray
    ) -> None:
        """One tick.

        Args:
            t: Time [s].
            stance: Which feet stand (``legs`` order), the set ``forces`` was computed for.
            forces: λ* of the standing feet (one row each, in ``legs`` order), world axes [N].
            normals: Their contact normals (rows, unit).
            contact_vel: Velocity of every foot's contact point (4 × 3, world) from the joint
                encoders and the estimated base motion [m/s].
        """
        p = self.params
        down = [k for k, s in enumerate(stance) if s]
        dt = t - self._t if self._t is not None else 0.0
        self._t = t
        if dt > _GAP_PERIODS / p.rate_hz:  # no updates meanwhile (the planner paused: teleoperation)
            self._restart()
        if not down:
            return
        # on Python floats: this runs every tick, and NumPy's calls cost more than the arithmetic
        a = p.alpha
        cv = contact_vel.tolist() if hasattr(contact_vel, "tolist") else contact_vel
        fl = np.asarray(forces, dtype=float).ravel().tolist()
        nl = normals.tolist() if hasattr(normals, "tolist") else normals
        filt = []
        for k in down:
            v, c = self._vel[k], cv[k]
            v[0] += a * (c[0] - v[0])
            v[1] += a * (c[1] - v[1])
            v[2] += a * (c[2] - v[2])
            filt.append(v)
        ref = reference_floats(filt, p.agree_speed)
        for i, k in enumerate(down):
            foot = self._feet[k]
            n, f, v = nl[i], fl[3 * i : 3 * i + 3], filt[i]
            fn = n[0] * f[0] + n[1] * f[1] + n[2] * f[2]
            t0, t1, t2 = f[0] - fn * n[0], f[1] - fn * n[1], f[2] - fn * n[2]
            ratio = math.sqrt(t0 * t0 + t1 * t1 + t2 * t2) / fn if fn > 1e-6 else 0.0
            r0, r1, r2 = v[0] - ref[0], v[1] - ref[1], v[2] - ref[2]
            rn = n[0] * r0 + n[1] * r1 + n[2] * r2
            vt = (r0 - rn * n[0], r1 - rn * n[1], r2 - rn * n[2])
            speed = math.sqrt(vt[0] * vt[0] + vt[1] * vt[1] + vt[2] * vt[2])
            self.slip_speed[k], self.ratio[k] = speed, ratio
            foot.ratios.append(ratio)
            foot.speeds.append(speed)
            if fn < p.min_load:
                foot.t_down = np.inf  # (re)loaded from the next tick on
                foot.rest()
                continue
            if foot.t_down == np.inf:
                foot.t_down = t
            if t - foot.t_down < p.settle_s:
                foot.rest()
                continue
            if speed > p.hold_speed:  # moving: how far since it began
                self._moving(t, k, foot, vt, rn, speed, dt)
            else:  # holding (a single tick under is often the filtered noise: the distance halves)
                mv = foot.moved
                mv[0], mv[1], mv[2], mv[3] = 0.5 * mv[0], 0.5 * mv[1], 0.5 * mv[2], 0.5 * mv[3]
                foot.slipping = False
                if len(foot.pending) == foot.pending.maxlen:
                    foot.held = max(foot.held, foot.pending[0])
                foot.pending.append(ratio)
                if foot.reprobe:  # from rest, up to the first reading
                    foot.reprobe, foot.held = False, 0.0
                    foot.pending.clear()
                    foot.probe_t0, foot.probe_top = t, min(p.probe_ratio, foot.mu)

    # ------------------------------------------------------------------ internals
    def _moving(self, t: float, k: int, foot: _Foot, vt, rn: float, speed: float, dt: float) -> None:
        """Foot k moves over its ground at ``speed`` (tangential ``vt``), at ``rn`` along its normal.

        A slip is judged in or out of its contact plane on the tick it is detected: the motion
        leaves the plane as the foot slides off a rim, after millimetres in it (judged over the
        whole motion since the foot began to move, the 25° climb's and the bridge's slips were read
        again: 20.1-22.8 mm of slip, estimates of 0.45, measured). On one tick the filtered noise
        (~0.01-0.02 m/s per axis) is the size of the threshold at a detection's speed: a noisy
        in-plane slide judged out of it is read once it slides on in its plane, judged over the
        motion since (``_slid_off``), as the ratchet is.
        """
        p = self.params
        foot.pending.clear()
        mv = foot.moved
        mv[0] += vt[0] * dt
        mv[1] += vt[1] * dt
        mv[2] += vt[2] * dt
        mv[3] += rn * dt
        moved = math.sqrt(mv[0] * mv[0] + mv[1] * mv[1] + mv[2] * mv[2])
        if speed <= p.slip_speed or moved <= p.slip_distance:
            return
        off = mv[3] < -p.off_plane * moved or mv[3] > p.off_plane_rise * moved  # since it began
        if not foot.slipping:
            off_now = rn < -p.off_plane * speed or rn > p.off_plane_rise * speed
            (self._slid_off if off_now else self._slipped)(t, k, foot)
        elif foot.t_slip == np.inf and not off:  # it slid out of its plane, and went on in it
            self._slipped(t, k, foot)
        elif not off and t - foot.t_slip >= p.ratchet_s:
            self._ratchet(foot, t, speed)

    def _restart(self) -> None:
        """After a gap in the updates nothing integrates across it: what the feet did is unknown.

        A foot's motion was integrated over the whole gap: after 5 s of teleoperation a 10 ms jolt
        at 0.15 m/s read as a slip at the ratio the foot had held (synthetic). The console's test
        twice saw the robot refuse a trot on an estimate of 0.05 on dry ground, after teleoperation.
        """
        for k, foot in enumerate(self._feet):
            foot.rest()
            foot.t_down = np.inf  # it settles again once it carries min_load
            foot.slipping = False
            for window in (foot.pending, foot.ratios, foot.speeds):
                window.clear()
            self._vel[k] = [0.0, 0.0, 0.0]

    def _ratchet(self, foot: _Foot, t: float, speed: float) -> None:
        """A foot still sliding ``ratchet_s`` after its μ was lowered, now at ``speed``.

        Faster than then (by ``slip_speed``), μ is lower still, below the ratio it slid at since
        (Coulomb: m Δv = ∫ (f_t − μ f_n) dt > 0): ``ratchet`` times their mean. One that does not
        speed up may be being stopped by friction above that ratio: after slips at 0.13-0.15 on ice
        at μ 0.1 the controller's λ* fell to 0.02-0.05 of the load while the foot slowed down (seed
        3: 0.20 to 0.05 m/s) or went on at about its speed (seed 8: 0.23 then, 0.30, 0.23 after
        50 ms), and taking that ratio read a μ that stopped the robot (measured, the bridge).
        """
        p = self.params
        if speed >= foot.v_slip + p.slip_speed:
            n = max(1, min(len(foot.ratios), int(round((t - foot.t_slip) * p.rate_hz))))
            since = list(foot.ratios)[-n:]
            foot.mu = max(min(foot.mu, p.ratchet * sum(since) / n), p.floor)
        foot.t_slip, foot.v_slip = t, speed

    def _slipped(self, t: float, k: int, foot: _Foot) -> None:
        """Foot k slips: μ from how its speed grew with the force ratio (``slip_onset``).

        A natural slip (not a probe's) read below a ratio the foot held in this stance is taken
        at the held ratio: the foot showed μ ≥ that (λ* is not the ground's force while a foot
        loads or the body jolts).
        """
        p = self.params
        ratios, speeds = np.array(foot.ratios), np.array(foot.speeds)
        onset = slip_onset(ratios, speeds, p.alpha, p.floor)
        if onset <= p.floor + 0.005:  # the window never saw it hold: it slid at its lowest ratio since
            run = len(speeds) - 1
            while run > 0 and speeds[run - 1] > p.hold_speed:
                run -= 1
            onset = max(float(ratios[run:].min()), foot.held, p.floor)
        if foot.probe_t0 is None:
            onset = max(onset, foot.held)
        elif foot.slips == 0:  # a foothold's first probe: once more from a hold, to read μ again
            foot.reprobe = True  # (a first reading on ice at μ 0.1 was 0.16, measured; a second 0.11)
        mu = float(np.clip(onset, p.floor, self._upper))
        probing = foot.probe_t0 is not None
        foot.mu = mu if probing else min(foot.mu, mu)
        foot.slipping, foot.probe_t0, foot.t_slip, foot.v_slip = True, None, t, speeds[-1]
        foot.slips += 1
        self.t_last_slip = t
        self.slip_events.append((t, self.legs[k], onset, probing))
        self._remember(foot)

    def _slid_off(self, t: float, k: int, foot: _Foot) -> None:
        """Foot k moves out of its contact plane: not on the surface its normal assumed, or lifting.

        Its probe ends (and a pending second probe of its first reading is dropped), but what it
        read is not friction: μ is neither raised nor lowered, nothing is remembered, and the
        ratchet does not act on it. Should it slide on in its plane (judged afresh from here, over
        ``slip_distance``) that is read as a slip. Recorded in ``off_plane_events``; it does not
        count toward the grip's sustained-slip stop (a trot's feet lifting would).
        """
        foot.slipping, foot.probe_t0, foot.t_slip = True, None, np.inf
        foot.reprobe = False
        foot.rest()
        foot.slips += 1
        self.t_last_slip = t
        self.off_plane_events.append((t, self.legs[k]))

    def _patch_mu(self, xy: np.ndarray) -> float:
        r2 = self.params.patch_radius**2
        near = [mu for x, y, mu in self._patches if (x - xy[0]) ** 2 + (y - xy[1]) ** 2 <= r2]
        return min([self._upper, *near])

    def _remember(self, foot: _Foot) -> None:
        if foot.mu < self._upper:
            self._patches.append((float(foot.xy[0]), float(foot.xy[1]), foot.mu))

    def _clear_patch(self, xy: np.ndarray) -> None:
        r2 = self.params.clear_radius**2
        keep = [(x, y, mu) for x, y, mu in self._patches if (x - xy[0]) ** 2 + (y - xy[1]) ** 2 > r2]
        self._patches.clear()
        self._patches.extend(keep)
