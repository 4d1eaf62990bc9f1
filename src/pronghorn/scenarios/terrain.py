"""``slope`` and ``bridge``: static walks over the paper's course elements (§IV-C).

* ``slope``: flat ground, a ramp rising at ``slope.deg`` (20° by default, up to 30°) over
  ``slope.length`` along its surface, then a flat platform. ``climbed`` is true when all
  four feet stand on the platform at the end. ``slope.descend=true``: the same ramp going
  down from a start deck, ``climbed`` when all four feet stand on the ground below it.
* ``bridge``: a start deck, a slab ``bridge.length`` long and ``bridge.width`` wide over
  a 0.5 m deep ditch, with friction ``bridge.friction`` (0.2: artificial ice), and an end
  deck. The robot finds the ice's friction itself (``estimation.friction``); the operator's
  bound ``bridge.controller_mu`` is left at the controller's default (0.6), as if never set
  (the paper's operator set it to 0.2 by hand). ``crossed`` is true when all four feet stand
  on the end deck.

Both reuse the ``walk`` machinery (planner, EKF in the loop, metrics); the distance to
walk follows from the geometry.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from pronghorn.model.mjcf import WORLD_CONAFFINITY, WORLD_CONTYPE
from pronghorn.scenarios.base import Context
from pronghorn.scenarios.walk import Walk
from pronghorn.sim.world import flat_ground

__all__ = ["Slope", "Bridge", "pushable_box", "estop_button"]

HIND_BEHIND = 0.45  # the hind feet are about this far behind the base origin [m]


def _box(spec, name, centre, half, friction, quat=(1, 0, 0, 0), priority=0, rgba=(0.55, 0.55, 0.6, 1)):
    spec.worldbody.add_geom(
        name=name,
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=list(half),
        pos=list(centre),
        quat=list(quat),
        contype=WORLD_CONTYPE,
        conaffinity=WORLD_CONAFFINITY,
        friction=[friction, 0.005, 0.0001],
        priority=priority,
        rgba=list(rgba),
    )


def pushable_box(spec, centre_xy, size, mass: float, friction: float, name: str = "box") -> None:
    """A free box standing on the floor (``size``: x, y, z [m]), to be pushed by the robot.

    It stands on four small spheres at its bottom corners: MuJoCo's box-plane contact gave a box
    two contact points, and it sank 2.6 cm and tipped over at rest.
    """
    a, b, c = size
    inertia = [mass * (b * b + c * c) / 12, mass * (a * a + c * c) / 12, mass * (a * a + b * b) / 12]
    body = spec.worldbody.add_body(
        name=name, pos=[centre_xy[0], centre_xy[1], c / 2 + 0.001], mass=mass, inertia=inertia
    )
    body.explicitinertial = True
    body.ipos = [0.0, 0.0, 0.0]  # (add_body copies pos into the centre of mass offset)
    body.add_freejoint(name=name)
    body.add_geom(
        name=name,
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[a / 2, b / 2, c / 2],
        contype=WORLD_CONTYPE,  # touches the robot only
        conaffinity=WORLD_CONAFFINITY,
        friction=[friction, 0.005, 0.0001],
        rgba=[0.6, 0.45, 0.25, 1],
    )
    for sx in (-1, 1):
        for sy in (-1, 1):
            body.add_geom(
                type=mujoco.mjtGeom.mjGEOM_SPHERE,
                size=[0.01, 0.0, 0.0],
                pos=[sx * (a / 2 - 0.01), sy * (b / 2 - 0.01), -c / 2 + 0.01],
                contype=WORLD_CONTYPE,
                conaffinity=WORLD_CONAFFINITY | WORLD_CONTYPE,  # the floor
                friction=[friction, 0.005, 0.0001],
                priority=1,  # its friction, not the floor's
                rgba=[0.3, 0.3, 0.3, 1],
            )


BUTTON_SOLREF_S = 0.004  # the cap's contact time constant [s] (at least 2 physics steps)


def estop_button(
    spec, pos, friction: float, stiffness: float = 1600.0, travel: float = 0.03, quat=(1, 0, 0, 0)
):
    """A spring-loaded E-stop button whose face is 2 cm proud of a panel face at ``pos``.

    Body ``estop_button`` with a slide joint of the same name along its x axis (into the panel),
    ``stiffness`` [N/m], stopped at ``travel``; a 4 cm radius cap that touches only the robot.
    """
    body = spec.worldbody.add_body(
        name="estop_button", pos=list(pos), quat=list(quat), mass=0.05, inertia=[2e-5, 2e-5, 2e-5]
    )
    body.explicitinertial = True
    body.ipos = [0.0, 0.0, 0.0]  # (add_body copies pos into the centre of mass offset)
    body.add_joint(
        name="estop_button",
        type=mujoco.mjtJoint.mjJNT_SLIDE,
        axis=[1.0, 0.0, 0.0],  # pushed into the panel
        stiffness=stiffness,
        damping=3.0,
        range=[0.0, travel],
        limited=mujoco.mjtLimited.mjLIMITED_TRUE,
    )
    body.add_geom(
        name="estop_button",
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        size=[0.04, 0.01, 0.0],
        pos=[-0.01, 0.0, 0.0],
        quat=[np.cos(np.pi / 4), 0.0, np.sin(np.pi / 4), 0.0],
        contype=WORLD_CONTYPE,
        conaffinity=WORLD_CONAFFINITY,
        friction=[friction, 0.005, 0.0001],
        rgba=[0.85, 0.1, 0.1, 1],
        # a rigid cap: MuJoCo's soft contact is stiff in proportion to the bodies' effective mass,
        # so with the defaults this 50 g cap took 2 kN/m (the foot sank 8.7 mm into it at 18 N
        # and reached the panel through it); these give ~60 kN/m (0.4 mm at 25 N)
        priority=1,
        solref=[BUTTON_SOLREF_S, 1.0],
        solimp=[0.95, 0.99, 0.001, 0.5, 2.0],
    )


def _feet_stand_beyond(ctx: Context, x: float, height: float) -> bool:
    """Whether all four feet stand, at the end of the run, past x on ground at ``height``."""
    feet = ctx.series("feet")[-1]
    radius = [ctx.robot.contact(leg).radius for leg in ctx.robot.foot_names]
    return bool(
        all(f[0] > x + 0.02 and abs(f[2] - height - r) < 0.02 for f, r in zip(feet, radius, strict=True))
    )


class Slope(Walk):
    name = "slope"
    description = "static walk up a 20° slope (slope.deg) onto a platform"
    group = "slope"

    def default_params(self):
        d = super().default_params()
        d[self.group].update(
            {
                "deg": 20.0,
                "start": 0.8,  # ramp foot, ahead of the base's start [m]
                "length": 1.5,  # along the ramp surface [m]
                "platform": 2.0,
                "width": 1.6,
                "speed": 0.1,
                "descend": False,  # start on a deck at the ramp's top and walk down it
            }
        )
        d[self.group].pop("distance")
        return d

    def _geometry(self, params):
        a = math.radians(self._p(params, "deg"))
        if not (0.0 <= self._p(params, "deg") <= 30.0):
            raise ValueError(f"{self.group}.deg must be in [0, 30], got {self._p(params, 'deg')}")
        x0 = self._p(params, "start")
        run = self._p(params, "length") * math.cos(a)
        rise = self._p(params, "length") * math.sin(a)
        return a, x0, x0 + run, rise

    def target_distance(self, params) -> float:
        _, _, x1, _ = self._geometry(params)
        size = self.similarity
        return x1 + size.scale("length", HIND_BEHIND) + size.scale("length", 0.15)

    def scene(self, params):
        a, x0, x1, rise = self._geometry(params)
        mu = params["sim.friction"]
        width = self._p(params, "width")
        length = self._p(params, "length")
        t = 0.05  # half thickness of the ramp slab
        if self._p(params, "descend"):
            return [lambda spec: self._descent(spec, a, x0, x1, rise, mu, width, length, t)]

        def build(spec):
            flat_ground(spec, mu)
            n = np.array([-math.sin(a), 0.0, math.cos(a)])
            mid = np.array([0.5 * (x0 + x1), 0.0, 0.5 * rise]) - t * n
            quat = (math.cos(-a / 2), 0.0, math.sin(-a / 2), 0.0)
            _box(spec, "ramp", mid, (0.5 * length, 0.5 * width, t), mu, quat)
            plat = self._p(params, "platform")
            centre = (x1 + 0.5 * plat, 0.0, 0.5 * rise)
            _box(spec, "platform", centre, (0.5 * plat, 0.5 * width, 0.5 * rise), mu)

        return [build]

    def _descent(self, spec, a, x0, x1, rise, mu, width, length, t) -> None:
        """The same ramp going down.

        A start deck at z = 0 (where the robot stands), the ramp from its edge at x0 down to the
        ground at x1, ``rise`` below it.
        """
        flat_ground(spec, mu, z=-rise)
        deck = 3.0
        _box(spec, "deck", (x0 - 0.5 * deck, 0.0, -0.5 * rise), (0.5 * deck, 0.5 * width, 0.5 * rise), mu)
        n = np.array([math.sin(a), 0.0, math.cos(a)])
        mid = np.array([0.5 * (x0 + x1), 0.0, -0.5 * rise]) - t * n
        quat = (math.cos(a / 2), 0.0, math.sin(a / 2), 0.0)
        _box(spec, "ramp", mid, (0.5 * length, 0.5 * width, t), mu, quat)

    def duration(self, params):
        return super().duration(params) + 1.0

    def evaluate(self, ctx: Context):
        metrics, ok = super().evaluate(ctx)
        _, _, x1, rise = self._geometry(ctx.params)
        down = bool(self._p(ctx.params, "descend"))
        metrics["climbed"] = _feet_stand_beyond(ctx, x1, -rise if down else rise)  # (descended, going down)
        metrics["slope_deg"] = float(self._p(ctx.params, "deg"))
        metrics["terrain_slope_est_deg"] = float(np.degrees(np.max(ctx.series("terrain_slope"))))
        metrics["terrain_slope_err_deg"] = abs(metrics["terrain_slope_est_deg"] - metrics["slope_deg"])
        return metrics, bool(ok and metrics["climbed"])


class SlopeTrot(Slope):
    name = "slope_trot"
    description = "trot up a 15° slope (slope_trot.deg) onto a platform"
    group = "slope_trot"
    gait = "trot"

    def default_params(self):
        d = super().default_params()
        d[self.group].update({"deg": 15.0, "speed": 0.3, "ramp_s": 1.0})
        return d


class Bridge(Walk):
    name = "bridge"
    description = "static walk across a slippery bridge (bridge.friction, μ 0.2), its friction found online"
    group = "bridge"

    def default_params(self):
        d = super().default_params()
        d["bridge"].update(
            {
                "friction": 0.2,
                "controller_mu": 0.6,  # the operator's bound (0.6: the controller's default, not set)
                "speed": 0.1,
                "shift_omega": 4.0,  # a gentler base shift on ice
                "start": 0.6,  # bridge start, ahead of the base's start [m]
                "length": 3.0,
                "width": 1.0,
            }
        )
        d["bridge"].pop("distance")
        return d

    def _span(self, params):
        x0 = self._p(params, "start")
        length = self._p(params, "length")
        if not (0.5 <= length <= 10.0):
            raise ValueError(f"bridge.length must be in [0.5, 10] m, got {length}")
        if not (0.0 < self._p(params, "friction") <= 2.0):
            raise ValueError(f"bridge.friction must be in (0, 2], got {self._p(params, 'friction')}")
        return x0, x0 + length

    def target_distance(self, params) -> float:
        _, x1 = self._span(params)
        size = self.similarity
        return x1 + size.scale("length", HIND_BEHIND) + size.scale("length", 0.15)

    def scene(self, params):
        x0, x1 = self._span(params)
        mu = params["sim.friction"]
        ice = self._p(params, "friction")
        width = self._p(params, "width")
        depth = 0.5

        def build(spec):
            flat_ground(spec, mu, z=-depth, name="ditch", rgba=(0.35, 0.35, 0.4, 1))
            _box(spec, "deck_start", (x0 - 1.5, 0.0, -0.5 * depth), (1.5, 1.0, 0.5 * depth), mu)
            _box(
                spec,
                "bridge",
                (0.5 * (x0 + x1), 0.0, -0.05),
                (0.5 * (x1 - x0), 0.5 * width, 0.05),
                ice,
                priority=1,  # its friction wins over the feet's (MuJoCo otherwise takes the max)
                rgba=(0.7, 0.85, 0.95, 1),
            )
            _box(spec, "deck_end", (x1 + 1.5, 0.0, -0.5 * depth), (1.5, 1.0, 0.5 * depth), mu)

        return [build]

    def setup(self, ctx: Context) -> None:
        super().setup(ctx)
        self.planner.set(mu=self._p(ctx.params, "controller_mu"))
        self.planner.params.shift_omega = float(self._p(ctx.params, "shift_omega"))

    def evaluate(self, ctx: Context):
        metrics, ok = super().evaluate(ctx)
        x0, x1 = self._span(ctx.params)
        metrics["crossed"] = _feet_stand_beyond(ctx, x1, 0.0)
        metrics["bridge_friction"] = float(self._p(ctx.params, "friction"))
        metrics["controller_mu"] = float(self._p(ctx.params, "controller_mu"))
        metrics.update(friction_metrics(ctx, x0, x1, metrics["bridge_friction"]))
        return metrics, bool(ok and metrics["crossed"])


# how deep a resting foot sphere sinks into MuJoCo's ground at the most [m] (contact distances of
# -0.2 to -0.9 mm measured on ANYmal's standing feet)
REST_SINK = 0.0015


def on_slab(x, length: float, z, radius):
    """Whether foot spheres stand on a slab alone, not also on a deck's edge beside it.

    ``x``: the centres along the slab from its start; ``z``: their height above its surface. The
    contact point under the centre on the slab, and the centre a resting sphere's reach of
    an edge, √(2 r · ``REST_SINK``), past it (9.5 mm for a 3 cm foot): nearer, MuJoCo gives the
    sphere a contact with the deck's edge as well as the slab's (a bridge's fore foot 0.5-2.9 mm
    onto the slab touched both, at μ 0.8 and 0.2, and held). The centre within a centimetre of
    the slab's surface: standing.
    """
    edge = np.sqrt(2.0 * radius * REST_SINK)
    return (x > edge) & (x < length - edge) & (np.abs(z - radius) < 0.01)


def friction_metrics(ctx: Context, x0: float, x1: float, mu_true: float) -> dict:
    """How the robot's friction estimate (``mu_est``, recorded per tick) met the ice.

    The first foot on the ice is the first tick a foot sphere stands on the slab alone
    (``on_slab``): before that the robot is on the start deck (as the course's
    ``orca._ice_test``). ``mu_est_at_1s`` is the estimate 1 s later.
    """
    t, mu, feet = ctx.series("time"), ctx.series("mu_est"), ctx.series("feet")
    radius = np.array([ctx.robot.contact(leg).radius for leg in ctx.robot.foot_names])
    on = on_slab(feet[:, :, 0] - x0, x1 - x0, feet[:, :, 2], radius)
    first = np.flatnonzero(on.any(axis=1))
    out = {"mu_est_min": float(mu.min()), "mu_est_final": float(mu[-1])}
    if len(first):
        i0 = int(first[0])
        i1 = min(int(np.searchsorted(t, t[i0] + 1.0)), len(t) - 1)
        out["first_on_ice_s"] = float(t[i0])
        out["mu_est_at_1s"] = float(mu[i1])
        out["mu_est_err_at_1s"] = float(abs(mu[i1] - mu_true))
        out["mu_est_min_before_ice"] = float(mu[: i0 + 1].min())
    return out
