"""Eq. 12: a known force pushed on the lifted LF foot is recovered from the impedance law alone."""

import mujoco
import numpy as np

import pronghorn.scenarios as registry
from pronghorn.runner import RunConfig, run
from pronghorn.scenarios.circle import Circle

PUSH_N = np.array([15.0, -10.0, 20.0])


class PushedFoot(Circle):
    """The circle's lifted-foot phase (radius 0) with a constant external force on the LF foot from 3 s."""

    name = "circle"
    estimates: list = []

    def observe(self, ctx, t):
        super().observe(ctx, t)
        sim = ctx.sim
        sim.data.qfrc_applied[:] = 0.0
        if t > 3.0:
            body = sim.model.site_bodyid[sim.contact_sites["LF"]]
            p = sim.site_position("LF")
            mujoco.mj_applyFT(sim.model, sim.data, PUSH_N, np.zeros(3), p, body, sim.data.qfrc_applied)
        if t > 4.5:
            self.estimates.append(ctx.ctrl.force_estimate(ctx.tasks["LF"])[:3].copy())


def test_eq12_estimate_matches_the_applied_force(monkeypatch):
    monkeypatch.setattr(registry, "get_scenario", lambda name: PushedFoot())
    monkeypatch.setattr("pronghorn.runner.get_scenario", lambda name: PushedFoot())
    PushedFoot.estimates = []
    run(RunConfig("circle", duration=5.0, overrides=[("circle.radius", "0.0")]))
    estimate = np.mean(PushedFoot.estimates, axis=0)
    assert np.linalg.norm(estimate - PUSH_N) / np.linalg.norm(PUSH_N) < 0.15
