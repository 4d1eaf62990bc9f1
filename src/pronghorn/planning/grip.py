"""The locomotion planner's grip: friction found online, and what the controller does with it.

Each tick ``observe`` hands the ``FrictionEstimator`` what the robot measured: the controller's
contact forces λ* of the last solve, and each foot's contact-point velocity from the encoders and
the estimated base motion (the planner core's kinematics at this tick's (q, v)). ``apply`` then gives the
controller, per stance foot, its friction coefficient (the foot's estimate, times
``use_fraction``) and, while a foot is probed, its tangential force reference.

A static walk probes every foothold at touchdown: the foot is asked for a sideways load, outward
from the base, rising to ``probe_ratio`` of its normal force while the planner loads it. A trot
does not probe (its two-foot stance has no spare feet to take the reaction); its slips are found
as they happen.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from pronghorn.estimation.friction import FrictionEstimator, FrictionParams
from pronghorn.model.scaling import Similarity
from pronghorn.planning.footstep import VelocityLimits
from pronghorn.planning.gait import GAITS
from pronghorn.planning.tuning import gait_tuning, make_gait

__all__ = ["Grip", "scaled_friction"]

USE_FRACTION = 0.9  # the controller's μ for a foot: this fraction of its estimate
TROT_MIN_MU = 0.25  # below this estimate a trot becomes a static walk (the square mission trots at 0.3)
STOP_MU = 0.04  # below this estimate the robot stops and stands
SLIP_STOP = (3, 1.0)  # this many slips (not a probe's) within this long [s]: a controlled stop
FULL_SPEED_MU = 0.5  # a trot's velocity limits scale with the estimate over this, down to ...
MIN_SPEED_SCALE = 0.3  # ... this fraction
SQRT2 = 2.0**0.5
EVERY = 2  # the estimator runs every this many control ticks
SLOPE_MARGIN = 1.3  # a probed foot on a slope starts at this times tan θ


def scaled_friction(robot, rate_hz: float = 200.0) -> FrictionParams:
    """The estimator's thresholds for ``robot``: speeds, lengths and forces by its size and mass."""
    s = Similarity.of(robot)
    p = FrictionParams()
    return replace(
        p,
        rate_hz=rate_hz,
        slip_speed=s.scale("speed", p.slip_speed),
        hold_speed=s.scale("speed", p.hold_speed),
        agree_speed=s.scale("speed", p.agree_speed),
        slip_distance=s.scale("length", p.slip_distance),
        settle_s=s.scale("time", p.settle_s),
        min_load=s.scale("force", p.min_load),
        probe_s=s.scale("time", p.probe_s),
        ratchet_s=s.scale("time", p.ratchet_s),
        patch_radius=s.scale("length", p.patch_radius),
        clear_radius=s.scale("length", p.clear_radius),
    )


class Grip:
    """Friction estimation wired into a ``LocomotionPlanner`` (its ``ctrl``, ``kin`` and feet)."""

    def __init__(self, planner) -> None:
        self.planner = planner
        self.legs = planner.legs
        # at 400 Hz control until the first tick says otherwise (``observe``)
        self.estimator = FrictionEstimator(
            self.legs, scaled_friction(planner.robot, 400.0 / EVERY), upper=planner.ctrl.mu
        )
        self._n = 0
        self.probes = True  # static-walk touchdowns are probed
        self._applied: tuple[bool, ...] = tuple(True for _ in self.legs)  # the set λ* was solved for
        self._mu_sent: tuple | None = None
        self._key: tuple | None = None  # the estimator's state the last ``apply`` acted on
        self._probe_sent = False
        self.stopped = ""  # why the grip stopped the robot ("": it did not)
        self.downgraded = False  # it turned a trot into a static walk
        self._scale = 1.0
        self._limits = (None, None, None)  # (the planner's limits, them scaled, the scale)

    # ------------------------------------------------------------------ planner hooks
    def observe(self, t: float, dt: float) -> None:
        """The last solve's forces and this tick's contact-point velocities into the estimator.

        Every ``EVERY``-th tick (the estimator's windows and filter keep their times): it costs
        ~25 µs in Python, a third of a walk's tick (measured).
        """
        self._n += 1
        if self._n == 1 and dt > 0.0 and abs(1.0 / (EVERY * dt) - self.estimator.params.rate_hz) > 1.0:
            rate = 1.0 / (EVERY * dt)  # another control rate: the estimator's windows for it
            upper = self.estimator.upper
            self.estimator = FrictionEstimator(
                self.legs, scaled_friction(self.planner.robot, rate), upper=upper
            )
        if self._n % EVERY:
            return
        p = self.planner
        names = [leg for leg, down in zip(self.legs, self._applied, strict=True) if down]
        if not names:
            return
        lam = np.asarray(p.ctrl.contact_forces, dtype=float)
        if lam.shape != (3 * len(names),):  # no solve yet with this contact set
            return
        normals = [
            _judged_normal(p.foot_normal[leg], p.normal_pair[leg], lam[3 * i : 3 * i + 3])
            for i, leg in enumerate(names)
        ]
        # the contact points' velocities, from the planner's kinematics at this (q, v) (its core's
        # ``begin`` runs first each tick)
        self.estimator.update(t, self._applied, lam, normals, p._core.contact_velocities)

    def apply(self, t: float) -> None:
        """The controller's per-foot μ and the probes' force references, for this tick's contacts."""
        p, est = self.planner, self.estimator
        key = est.state_key()
        if key == self._key and not self._probe_sent and all(key[len(self.legs) :]):
            return  # nothing changed and nothing is probed: the controller has it all
        self._key = key
        names = [k for k, down in enumerate(self._applied) if down]
        if not names:
            return
        mu = tuple(self._contact_mu(k, t) for k in names)
        if mu != self._mu_sent:
            p.ctrl.set_contact_mu(np.array(mu))
            self._mu_sent = mu
        if any(est.probing(k) for k in names) or self._probe_sent:
            lam = np.asarray(p.ctrl.contact_forces, dtype=float)
            f = np.zeros((len(names), 3))
            if lam.shape == (3 * len(names),):
                lam = lam.reshape(-1, 3)
                for i, k in enumerate(names):
                    n = p.foot_normal[self.legs[k]]
                    ref = est.probe_force(k, t, float(n @ lam[i]))
                    if ref is not None:
                        f[i] = ref
            p.ctrl.set_contact_force_references(f)
            self._probe_sent = bool(np.any(f))

    def _contact_mu(self, k: int, t: float) -> float:
        """The controller's μ for foot k.

        ``USE_FRACTION`` of the robot's estimate (the lowest over its feet: where one foot found
        ice, the others may stand on it too). A foot being probed is
        trusted only as far as its probe has tested the ground: as much as the probe's ratio needs
        in any direction of the inscribed pyramid (√2 of it), from the floor at its touchdown (given
        the robot's μ at once, a first foot on ice slid 35 mm from its landing, measured).
        """
        est = self.estimator
        if est.probing(k):
            # from what its ground's slope asks of it (tan θ: a stance on a ramp pushes down it; a
            # 20° ramp's feet at 0.03 threw the load on the others, which slid, measured)
            n_z = float(self.planner.foot_normal[self.legs[k]][2])
            slope = math.sqrt(max(1.0 - n_z * n_z, 0.0)) / max(n_z, 0.1)
            need = max(SQRT2 * est.probe_level(k, t), SLOPE_MARGIN * slope)
            mu = max(est.params.floor, min(est.upper, need))
        else:
            mu = max(USE_FRACTION * est.estimate, est.params.floor)
        # a foot whose surface is in doubt (at a bend: ``LocomotionPlanner.normal_doubt``): the cone
        # about its bisector normal narrowed by the doubt, inside the cones of both surfaces
        doubt = self.planner.normal_doubt[self.legs[k]]
        if doubt > 0.0:
            mu = math.tan(max(math.atan(mu) - doubt, math.atan(est.params.floor)))
        return round(mu, 3)

    def contacts_applied(self) -> None:
        """The planner gave the controller a new contact set (its μ and references were reset)."""
        applied = tuple(self.planner._core.stance)
        for k, (was, now) in enumerate(zip(self._applied, applied, strict=True)):
            if now and not was:
                self.estimator.stance_begins(k, self.planner._t)
        self._applied = applied
        self._mu_sent = None
        self._key = None
        self._probe_sent = False

    def touchdown(self, k: int, t: float, p_foot: np.ndarray) -> None:
        """Foot k touched down at ``p_foot``: its estimate from the memory, and a probe in a static walk."""
        p = self.planner
        self.estimator.touchdown(k, t, p_foot)
        if self.probes and p.sched.gait.name == "static_walk":
            n = p.foot_normal[self.legs[k]]
            out = p_foot - p._core.base_position
            out = out - float(n @ out) * n
            if np.linalg.norm(out) > 1e-6:
                self.estimator.start_probe(k, t, out)

    def liftoff(self, k: int) -> None:
        """Foot k lifted off."""
        self.estimator.liftoff(k)

    # ------------------------------------------------------------------ the gait's care
    def govern(self, t: float) -> None:
        """The gait the estimate allows: a stop on sustained slip, a static walk for a trot."""
        p, mu = self.planner, self.estimator.estimate
        events = self.estimator.slip_events
        sustained = False
        if len(events) >= SLIP_STOP[0]:
            natural = [e for e in events[-SLIP_STOP[0] :] if not e[3]]
            sustained = len(natural) == SLIP_STOP[0] and t - natural[0][0] <= SLIP_STOP[1]
        if not self.stopped and (mu < STOP_MU or sustained):
            self.stopped = (
                f"friction estimate {mu:.2f} below {STOP_MU}"
                if mu < STOP_MU
                else f"{SLIP_STOP[0]} slips within {SLIP_STOP[1]:g} s"
            )
            p.sched.request(GAITS["stand"]())
        current = p.sched.pending or p.sched.gait
        if not self.stopped and current.name == "trot" and mu < TROT_MIN_MU:
            p.sched.request(make_gait("static_walk", p.robot))
            self.downgraded = True
        self._scale = min(max(mu / FULL_SPEED_MU, MIN_SPEED_SCALE), 1.0)

    def admit(self, gait):
        """The gait the planner runs for a request: a stand once stopped, no trot on low friction."""
        if self.stopped:
            return GAITS["stand"]()
        if gait.name == "trot" and self.estimator.estimate < TROT_MIN_MU:
            self.downgraded = True
            return make_gait("static_walk", self.planner.robot)
        return gait

    def gait_switched(self, name: str) -> None:
        """The schedule switched gait: a downgraded trot walks with the static walk's tuning."""
        if self.downgraded and name == "static_walk":
            p = self.planner
            g = gait_tuning(name, p.robot)
            kp, kd = np.full(6, g.swing_kp), np.full(6, g.swing_kd)
            for leg in self.legs:
                p.ctrl.set_task_gains(p.tasks[leg], kp, kd)
            p.params.horizontal_end = g.horizontal_end
            p.limits = g.limits

    def limits(self, limits: VelocityLimits) -> VelocityLimits:
        """``limits`` scaled down on low friction (zero once stopped); the same object while unchanged."""
        # a trot's limits scale with the estimate; a static walk is the careful gait already (its
        # 0.15 m/s scaled to 0.06 on the operator's μ 0.2 took the operator's walk past 120 s on
        # the course's bridge, measured)
        trot = (self.planner.sched.pending or self.planner.sched.gait).name == "trot"
        scale = 0.0 if self.stopped else (self._scale if trot else 1.0)
        if self._limits[0] is not limits or self._limits[2] != scale:
            scaled = VelocityLimits(vx=limits.vx * scale, vy=limits.vy * scale, wz=limits.wz * scale)
            self._limits = (limits, scaled, scale)
        return self._limits[1]

    # ------------------------------------------------------------------ state
    @property
    def mu(self) -> float:
        """The robot's conservative estimate (the lowest over its feet)."""
        return self.estimator.estimate

    def set_upper(self, mu: float) -> None:
        """The operator's bound (``LocomotionPlanner.set(mu=…)``)."""
        self.estimator.set_upper(mu)
        self._mu_sent = None
        self._key = None


def _judged_normal(normal: np.ndarray, pair, force: np.ndarray) -> list[float]:
    """The normal a foot's force ratio is judged about (for a foot in doubt, the larger reading).

    A foot in doubt (at a bend) is judged about the one of its two candidate surfaces that makes
    its ratio larger.

    Judged about their bisector, the front feet stepping onto a 25° ramp (step 25°, plane 7°)
    read slips low: the estimate fell to 0.12 on μ 0.8 ground, the grip stopped the robot on the
    ramp and it fell (``slope --set slope.deg=25``, seed 0; 3 of seeds 0-4). Judged this way the
    lowest estimate was 0.43 and seeds 0-4 climbed (measured). The larger reading is the one that
    cannot make dry ground look slippery.
    """
    if pair is None:
        return normal.tolist()
    best, top = normal, -1.0
    for n in pair:
        fn = float(n @ force)
        if fn <= 1e-6:
            continue
        ratio = float(np.linalg.norm(force - fn * n)) / fn
        if ratio > top:
            best, top = n, ratio
    return best.tolist()
