"""The metrics observers' deferred series (``Scenario.finish``) against the per-tick computation.

The observers record raw snapshots each tick and derive the series after the run, vectorized;
here the per-tick forms they replaced (``robot_touches_world_except``, the push box's loop over the
floor contacts, ``rot_error``, ``foot_reference``, ``pyramid_violation``) give the same values, on
states where robot geoms other than the feet lie on the floor and on a prone run's own ticks.
"""

import numpy as np

from pronghorn.model import load_robot
from pronghorn.runner import RunConfig, build, build_params, run
from pronghorn.scenarios import get_scenario
from pronghorn.scenarios.common import contacts_now, off_limits_contacts, pyramid_violation, rot_error
from pronghorn.scenarios.prong import Prong2

ROBOT = load_robot("anymal_c")
LEGS = list(ROBOT.foot_names)
PRONGS = [c.name for c in ROBOT.prongs]


def _built(name):
    scenario = get_scenario(name)
    return scenario, build(scenario, build_params(scenario, []), "anymal_c", 400.0)


def _lowered_states(sim):
    """States from standing to lying on the floor, tilted: the thighs, shanks and body touch it."""
    q0, _ = sim.state()
    for dz in np.linspace(0.0, 0.45, 10):
        for roll in (-0.3, 0.0, 0.3):
            q = q0.copy()
            q[2] -= dz
            half = 0.5 * roll
            q[3:7] = [np.sin(half), 0.0, 0.0, np.cos(half)]  # x y z w
            sim.set_state(q)  # mj_forward: contacts and evaluation sensors of this state
            yield


def _recorded(sim, allowed):
    """What an observer records over the states, and the per-contact count of each."""
    now = contacts_now(sim)
    recorded, truth, want = [], [], []
    for _ in _lowered_states(sim):
        recorded.append(now())
        truth.append(sim.truth_contacts())
        want.append(len(sim.robot_touches_world_except(set(allowed))))
    return recorded, np.array(truth), np.array(want)


def test_off_limits_contacts_count_what_the_contact_loop_lists():
    for name, allowed in (("stand", LEGS), ("haptic", LEGS), ("prong", [PRONGS[0], *ROBOT.hind])):
        _, ctx = _built(name)
        assert ctx.sim.contacts_pair_robot_with_world()  # ncon less the spheres' found counts
        recorded, truth, want = _recorded(ctx.sim, allowed)
        assert want.max() >= 3, name  # the body lies on the floor in some of them
        np.testing.assert_array_equal(off_limits_contacts(ctx.sim, recorded, truth, allowed), want)


def test_off_limits_contacts_from_geom_pairs_with_a_free_body_in_the_scene():
    _, ctx = _built("push_box")  # the box is a body of its own: the geom pairs are recorded
    assert not ctx.sim.contacts_pair_robot_with_world()
    recorded, truth, want = _recorded(ctx.sim, LEGS)
    assert want.max() >= 3
    np.testing.assert_array_equal(off_limits_contacts(ctx.sim, recorded, truth, LEGS), want)


def _body_on_floor_by_contact(sim, allowed_names) -> int:
    """The push box's count as its observer computed it each tick."""
    m, d = sim.model, sim.data
    allowed = {sim.contact_geoms[n] for n in allowed_names}
    floor, box_body = m.geom("floor").id, m.body("box").id
    n = 0
    for i in range(d.ncon):
        c = d.contact[i]
        other = c.geom2 if c.geom1 == floor else c.geom1 if c.geom2 == floor else None
        if other is not None and other not in allowed and m.geom_bodyid[other] not in (0, box_body):
            n += 1
    return n


def test_push_box_floor_contacts_equal_the_per_contact_loop():
    from pronghorn.scenarios.common import contacts_per_tick

    scenario, ctx = _built("push_box")
    sim, pairs, want = ctx.sim, [], []
    for _ in _lowered_states(sim):
        pairs.append(sim.data.contact.geom.copy())
        want.append(_body_on_floor_by_contact(sim, (*LEGS, *PRONGS)))
    assert max(want) >= 3
    np.testing.assert_array_equal(contacts_per_tick(pairs, scenario._body_on_floor(sim)), want)


def test_prone_series_equal_the_per_tick_computation(monkeypatch):
    """A short ``prong2`` (fore feet moving): rot_err, rot_exc, fore_err, slip, λ* as each tick gave them."""
    per_tick = {k: [] for k in ("rot_err", "rot_exc", "fore_err", "slip", "lambda_z", "violation")}
    observe = Prong2.observe

    def check(self, ctx, t):
        observe(self, ctx, t)
        sim, R = ctx.sim, ctx.sim.base_rotation()
        per_tick["rot_err"].append(rot_error(R, self._R_d))
        per_tick["rot_exc"].append(rot_error(R, self.R_ref))
        per_tick["fore_err"].append([sim.site_position(f) - self.foot_reference(t, f)[0] for f in self.fore])
        per_tick["slip"].append([sim.site_position(n) - self.contact0[n] for n in self.prongs + self.hind])
        lam = ctx.ctrl.contact_forces
        per_tick["lambda_z"].append(lam.reshape(-1, 3)[:, 2])
        per_tick["violation"].append(pyramid_violation(lam, ctx.ctrl.mu))

    monkeypatch.setattr(Prong2, "observe", check)
    result = run(RunConfig("prong2", seed=0, duration=1.5))  # 0.5 s settled, 1 s of the swing
    ctx = result.ctx
    for key in ("rot_err", "rot_exc"):
        np.testing.assert_allclose(ctx.series(key), np.array(per_tick[key]), rtol=0, atol=1e-15)
    for key in ("fore_err", "slip", "lambda_z"):
        np.testing.assert_array_equal(ctx.series(key), np.array(per_tick[key]), err_msg=key)
    np.testing.assert_array_equal(result.scenario.violations, per_tick["violation"])
    assert np.abs(ctx.series("rot_exc")).max() > 0.01  # the torso did rotate
