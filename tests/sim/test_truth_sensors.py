"""The evaluation port's MuJoCo sensors give what the per-contact Python computation gives.

``Simulator.decode_truth_contacts`` and ``decode_truth_forces`` (MuJoCo's contact and frame
sensors, read once a tick) against ``sliding_velocity``, ``site_position`` and ``contact_force``
(mj_objectVelocity and the contact list, per foot), at many states of a trot, with feet in the
air and on the ground.
"""

import numpy as np

from pronghorn.runner import RunConfig, run
from pronghorn.scenarios.walk import Trot

LEGS = ("LF", "LH", "RF", "RH")


def test_contact_sensors_match_the_per_foot_computation(monkeypatch):
    seen = {"touching": 0, "airborne": 0}
    observe = Trot.observe

    def check(self, ctx, t):  # after each tick's physics step, on the trot's own states
        observe(self, ctx, t)
        sim = ctx.sim
        rows = sim.truth_contacts()[None, :]
        centres, slide = sim.decode_truth_contacts(rows, LEGS)
        forces = sim.decode_truth_forces(rows, LEGS)
        for k, leg in enumerate(LEGS):
            np.testing.assert_array_equal(centres[0, k], sim.site_position(leg))
            np.testing.assert_allclose(forces[0, k], sim.contact_force(leg), atol=1e-9)
            want = sim.sliding_velocity(leg)
            if want is None:
                assert np.isnan(slide[0, k]).all()
                seen["airborne"] += 1
            else:
                np.testing.assert_allclose(slide[0, k], want, atol=1e-12)
                seen["touching"] += 1

    monkeypatch.setattr(Trot, "observe", check)
    run(RunConfig("trot", seed=0, duration=1.5))
    assert seen["touching"] > 100 and seen["airborne"] > 100  # both cases were seen


def test_sensors_skipped_in_the_first_substeps_change_nothing():
    """``step(n)`` computes sensors only in its last physics step: same state, same readings."""
    a = run(RunConfig("stand", seed=0, duration=0.2)).ctx.sim
    b = run(RunConfig("stand", seed=0, duration=0.2)).ctx.sim
    a.step(5)
    for _ in range(5):
        b.step(1)
    np.testing.assert_array_equal(a.data.qpos, b.data.qpos)
    np.testing.assert_array_equal(a.data.sensordata, b.data.sensordata)
