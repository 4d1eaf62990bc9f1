"""``push_box``: lie on the prongs and rear feet and push a box away with both fore legs, then stand.

The paper's box clearing (§IV-C): a box (``push_box.mass`` 5 kg, 0.4 × 0.6 × 0.4 m, μ
``push_box.friction`` 0.4 on the floor) stands ``push_box.gap`` ahead of the standing robot's front.
``ProneMode`` lowers the torso onto the prongs and frees the fore legs. Lying down the hips are
0.25 m up: with the knees behind the hips (as standing) a fore foot reaches only ~0.13 m ahead of
its hip, so each fore leg swings over the top in joint space (hip flexion +3.5 rad, through a singular leg
a foot task could not follow) to a knees-in-front posture, comes down in front of the box at 0.37 m,
pushes out to ~0.97 m, and swings back; then the feet go down and the robot stands up. The EKF is
the state source.

Metrics: ``box_displacement_m`` (target ≥ 0.3 m), ``lay_down`` and ``stood_up`` (the phases
reached), ``prong_slip_max_m`` (the prongs' travel while loaded), ``body_contacts`` (robot geoms
other than the feet and prongs touching the world), ``max_torque_step_nm``.
"""

from __future__ import annotations

import numpy as np

from pronghorn.planning.prone import ProneMode, ProneParams, ProneRefused, PushStroke, prone_refusal
from pronghorn.scenarios.base import Context
from pronghorn.scenarios.common import contacts_per_tick, hold_stand, stack_rows, standing_state, torque_steps
from pronghorn.scenarios.tags import TAG_SIZE_M, Tag, facing, tag_plate
from pronghorn.scenarios.terrain import pushable_box
from pronghorn.scenarios.walk import EstimatedScenario
from pronghorn.sim.world import flat_ground

BOX = (0.4, 0.6, 0.4)  # x, y, z size [m]


class PushBox(EstimatedScenario):
    name = "push_box"
    description = "lie on the prongs and rear feet, push a box away with both fore legs, stand up"

    def default_params(self):
        return {
            "push_box": {
                "mass": 5.0,
                "friction": 0.4,
                "face_x": 0.68,  # the box's near face ahead of the base origin [m]
                "strokes": 1,  # one reaches the box's new place only if it moved less than ~0.3 m
                "start_s": 0.5,
            }
        }

    def duration(self, params):
        p = ProneParams()
        stroke = PushStroke.DURATION_S + 0.2
        down = 1.0 + p.lower_s + 2.5 + p.load_s  # until prone (the last descent is by contact)
        up = p.place_s + 3.0 + p.load_s + p.rise_s + 2.0  # until standing again
        return down + int(params["push_box.strokes"]) * stroke + up

    def scene(self, params):
        mass, mu, x0 = (
            float(params["push_box.mass"]),
            float(params["push_box.friction"]),
            params["push_box.face_x"],
        )
        if not (0.5 <= mass <= 50.0):
            raise ValueError(f"push_box.mass must be in [0.5, 50] kg, got {mass}")

        def build(spec):
            flat_ground(spec, params["sim.friction"])
            pushable_box(spec, (x0 + BOX[0] / 2, 0.0), BOX, mass, mu)
            face = np.array([-BOX[0] / 2, 0.0, 0.0])  # its tag (as the course's box), visual only
            tag_plate(spec, Tag("box", 1, TAG_SIZE_M, face, facing(np.array([-1.0, 0.0, 0.0])), face, "box"))

        return [build]

    def initial_state(self, ctx: Context):
        if prone_refusal(ctx.robot):
            raise ValueError(prone_refusal(ctx.robot))
        self.q0, v0 = standing_state(ctx)
        return self.q0, v0

    def setup(self, ctx: Context) -> None:
        hold_stand(ctx, self.q0)
        self.mode = ProneMode(ctx.robot, ctx.ctrl, ctx.kin, ctx.tasks)
        self.start_estimator(ctx)
        m = ctx.sim.model
        self._box_q = m.jnt_qposadr[m.joint("box").id]
        self._box0 = ctx.sim.data.qpos[self._box_q : self._box_q + 3].copy()
        self._phase_seen: set[str] = set()
        self._strokes_done = 0
        self._stroke = None
        self._asked_up = False
        self.refusal = ""
        self._started = False
        # what observe appends to, and views of MuJoCo's buffers (they stay where they are)
        d, site = ctx.sim.data, ctx.sim.contact_sites
        views = (d.qpos[self._box_q : self._box_q + 3],) + tuple(
            d.site_xpos[site[n]] for n in self.mode.prongs
        )
        series = tuple(ctx.log.setdefault(k, []) for k in ("push_box_raw", "push_box_ticks"))
        self._series = series + (views, d)

    def estimator_contacts(self):
        return self.mode.estimator_contacts()

    def update(self, ctx: Context, t, q, v) -> None:
        p = ctx.params
        mode = self.mode
        if not self._started and t >= p["push_box.start_s"]:
            try:
                mode.lie_down(t, q, v, list(mode.legs))
                self._started = True
            except ProneRefused as refused:
                self.refusal = str(refused)
        mode.update(t, self._dt, q, v)
        self._phase_seen.add(mode.state)
        if mode.state == "prone":
            if self._strokes_done < int(p["push_box.strokes"]):
                self._stroke = self._stroke or PushStroke(mode)
                if self._stroke.step(t):
                    self._strokes_done += 1
                    self._stroke = None
            elif not self._asked_up:
                mode.stand_up()
                self._asked_up = True

    def observe(self, ctx: Context, t) -> None:
        # raw snapshots only (``finish`` derives the series): one row of MuJoCo's buffers (the
        # box's position, the prongs' sites), the contacts' geoms, the time and the mode's state
        rows, ticks, views, data = self._series
        rows.append(np.concatenate(views))
        ticks.append((t, self.mode.state, data.contact.geom.copy()))

    def finish(self, ctx: Context) -> None:
        """The series the metrics read, from the raw snapshots (vectorized, once)."""
        log = ctx.log
        rows = log.get("push_box_raw", [])
        if not rows:
            return
        raw = stack_rows(rows, -1)
        t, state, pairs = zip(*log["push_box_ticks"], strict=True)
        log["time"], log["state"] = np.array(t), np.array(state)
        log["box"], log["prongs"] = raw[:, 0:3], raw[:, 3:].reshape(len(raw), len(self.mode.prongs), 3)
        log["prong_loaded"] = np.isin(log["state"], ("prone", "reach_down"))
        log["other_contacts"] = contacts_per_tick(list(pairs), self._body_on_floor(ctx.sim))
        log["tau_step"] = torque_steps(ctx.series("tau"))  # the controller's torques (the runner's series)

    def _body_on_floor(self, sim):
        """Robot geoms other than the feet and prongs touching the floor, per contact.

        A function of the recorded geom pairs (M × 2 → M flags), which ``contacts_per_tick`` counts.
        """
        m = sim.model
        allowed = [sim.contact_geoms[n] for n in (*self.mode.legs, *self.mode.prongs)]
        floor = m.geom("floor").id
        counted = ~np.isin(m.geom_bodyid, (0, m.body("box").id))
        counted[allowed] = False

        def on_floor(pairs: np.ndarray) -> np.ndarray:
            g1, g2 = pairs[:, 0], pairs[:, 1]
            return np.where(g1 == floor, counted[g2], (g2 == floor) & counted[g1])

        return on_floor

    def evaluate(self, ctx: Context):
        box = ctx.series("box")
        state = ctx.series("state")
        loaded = ctx.series("prong_loaded").astype(bool)
        prongs = ctx.series("prongs")
        slip = 0.0
        if loaded.any():
            pr = prongs[loaded]
            slip = float(np.linalg.norm(pr[:, :, :2] - pr[0, :, :2], axis=2).max())
        metrics = {
            "box_displacement_m": float(np.linalg.norm(box[-1, :2] - self._box0[:2])),
            "lay_down": "prone" in self._phase_seen,
            "stood_up": bool("rise" in self._phase_seen and state[-1] == "stand"),
            "prong_slip_max_m": slip,
            "body_contacts": int(ctx.series("other_contacts").max()),
            "max_torque_step_nm": float(ctx.series("tau_step").max()),
            "refusal": self.refusal,
        }
        ok = metrics["box_displacement_m"] >= 0.3 and metrics["lay_down"] and metrics["stood_up"]
        return metrics, bool(ok)
