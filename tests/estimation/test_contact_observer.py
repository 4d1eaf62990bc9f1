"""The generalized-momentum observer: against MuJoCo's contact forces, at the stretched leg where
the leg's own joints see nothing of the force along it, and with bad input.

Independent checks: MuJoCo's contact solver (its forces on the feet, the robot in its simulated
state), and the static balance of a synthetic stance built here with Pinocchio's own Jacobians.
"""

from types import SimpleNamespace

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from pronghorn.estimation.contact_observer import MomentumObserver, ObserverParams
from pronghorn.haptics import MappingParams
from pronghorn.modes.teleop import TeleopLink
from pronghorn.runner import RunConfig, run
from pronghorn.scenarios.stand import Stand

PUSH_N = np.array([-20.0, 8.0, 12.0])  # pushed on the LF foot's sphere from 1.0 s


class ObservedStand(Stand):
    """A stand, the observer fed the simulator's true state and applied torques every tick."""

    name = "stand"
    rows: list = []

    def setup(self, ctx):
        super().setup(ctx)
        self.obs = MomentumObserver(ctx.robot)

    def observe(self, ctx, t):
        super().observe(ctx, t)
        sim = ctx.sim
        sim.data.qfrc_applied[:] = 0.0
        if t > 1.0:  # a force on the LF foot's sphere (at its centre), as a panel would push
            body = sim.model.site_bodyid[sim.contact_sites["LF"]]
            mujoco.mj_applyFT(
                sim.model, sim.data, PUSH_N, np.zeros(3), sim.site_position("LF"), body, sim.data.qfrc_applied
            )
        q, v = sim.state()
        assert self.obs.update(t, q, v, sim.applied_torque(), t)
        legs = list(ctx.robot.foot_names)
        est = self.obs.estimate(legs)
        truth = {leg: sim.contact_force(leg) for leg in legs}
        ObservedStand.rows.append((t, est, truth))


@pytest.fixture(scope="module")
def observed(monkeypatch_module):
    monkeypatch_module.setattr("pronghorn.runner.get_scenario", lambda name: ObservedStand())
    ObservedStand.rows = []
    run(RunConfig("stand", duration=2.0))
    return ObservedStand.rows


@pytest.fixture(scope="module")
def monkeypatch_module():
    mp = pytest.MonkeyPatch()
    yield mp
    mp.undo()


def test_the_feet_forces_match_mujocos_contact_forces(observed):
    errors = []
    for t, est, truth in observed:
        if 0.5 < t < 1.0:
            errors += [np.linalg.norm(est.forces[leg] - truth[leg]) for leg in truth]
    print(f"standing, 4 feet: observer vs MuJoCo contact force, max {max(errors):.2f} N")
    assert max(errors) < 2.0  # of about 128 N each


def test_a_force_pushed_on_a_lifted_foot_is_recovered(observed):
    """The pushed foot still stands: the observer sees the push as a change of its contact force
    (MuJoCo's contact plus the push, which it cannot tell apart)."""
    for t, est, truth in observed:
        if t > 1.5:
            want = truth["LF"] + PUSH_N
            assert np.linalg.norm(est.forces["LF"] - want) < 3.0, (t, est.forces["LF"], want)


def _stretched_stance(robot):
    """A standing configuration with the LF leg fully stretched (its knee at the singularity)."""
    from pronghorn.scenarios.leg_ik import LegFK, full_stretch

    q = np.zeros(19)
    q[2], q[6] = 0.5, 1.0
    q[7:] = robot.q_stand
    k = [robot.joint_names.index(j) for j in robot.legs["LF"]]
    q[7 + k[2]] = full_stretch(LegFK(robot, "LF"), robot.q_stand[k])[0]
    return q, k


def test_a_force_along_a_stretched_leg_is_observed_through_the_base():
    from pronghorn.model import load_robot

    robot = load_robot("anymal_c")
    obs = MomentumObserver(robot)
    q, k = _stretched_stance(robot)
    model, data = obs.model, obs.data
    qp, vp = obs._pinocchio_state(q, np.zeros(18))
    pin.computeJointJacobians(model, data, qp)
    pin.updateFramePlacements(model, data)
    J = {
        c: pin.getFrameJacobian(model, data, obs._frames[c], pin.LOCAL_WORLD_ALIGNED)[0:3]
        for c in robot.foot_names
    }
    # the LF leg's joints feel least of a force along the leg: its Jacobian's weakest direction
    leg_v = [model.joints[model.getJointId(j)].idx_v for j in robot.legs["LF"]]
    U, sv, _ = np.linalg.svd(J["LF"][:, leg_v])
    along = U[:, -1] * np.sign(U[:, -1] @ (data.oMf[obs._frames["LF"]].translation - qp[0:3]))
    F_lf = -40.0 * along  # the panel pushes the foot back toward the body
    assert sv[-1] / sv[0] < 0.02  # singular: eq. 12 (the leg's impedance law) is blind along it
    assert np.linalg.norm(J["LF"][:, leg_v].T @ F_lf) < 0.02 * 40.0
    # the other feet hold the robot up: their forces balance gravity and the push (base rows)
    g = pin.computeGeneralizedGravity(model, data, qp)
    others = [c for c in robot.foot_names if c != "LF"]
    A_base = np.hstack([J[c][:, 0:6].T for c in others])
    F_others = np.linalg.lstsq(A_base, g[0:6] - J["LF"][:, 0:6].T @ F_lf, rcond=None)[0]
    forces = {"LF": F_lf, **{c: F_others[3 * i : 3 * i + 3] for i, c in enumerate(others)}}
    tau_ext = sum(J[c].T @ f for c, f in forces.items())
    assert np.linalg.norm((g - tau_ext)[0:6]) < 1e-6  # statically balanced
    tau_pin = (g - tau_ext)[6:]  # the joints' torques holding it still, Pinocchio's v order
    tau_j = np.array([tau_pin[model.joints[model.getJointId(j)].idx_v - 6] for j in robot.joint_names])
    for i in range(400):  # 1 s at rest: the residual converges to the external force
        obs.update(i / 400, q, np.zeros(18), tau_j, i / 400)
    est = obs.estimate(list(robot.foot_names))
    assert est.observable["LF"].all(), est.std["LF"]
    print(
        f"stretched LF leg: std of its force {np.round(est.std['LF'], 2)} N; "
        f"estimate {np.round(est.forces['LF'], 2)}"
    )
    np.testing.assert_allclose(est.forces["LF"], F_lf, atol=0.05 * 40.0)


def test_a_contact_it_cannot_tell_apart_is_reported_unobservable():
    from pronghorn.model import load_robot

    robot = load_robot("anymal_c")
    obs = MomentumObserver(robot)
    q, _ = _stretched_stance(robot)
    obs.update(0.0, q, np.zeros(18), np.zeros(12), 0.0)
    est = obs.estimate(["LF", "LF", "RH"])  # two unknowns on one point: their split is not measured
    assert est.available and not est.observable["LF"].any() and np.all(np.isinf(est.std["LF"]))
    assert np.all(est.forces["LF"] == 0.0)
    assert est.observable["RH"].all()


@pytest.mark.parametrize(
    "tau, stamp, why",
    [
        (np.full(12, np.nan), 0.0, "not finite"),
        (np.zeros(11), 0.0, "wrong size"),
        (np.zeros(12), -1.0, "old"),
    ],
)
def test_bad_or_stale_torques_make_it_unavailable(tau, stamp, why):
    from pronghorn.model import load_robot

    robot = load_robot("anymal_c")
    obs = MomentumObserver(robot, ObserverParams(torque_timeout_s=0.02))
    q, _ = _stretched_stance(robot)
    assert obs.update(0.0, q, np.zeros(18), np.zeros(12), 0.0)
    assert not obs.update(0.0025, q, np.zeros(18), tau, stamp)
    assert why in obs.reason
    est = obs.estimate(list(robot.foot_names))
    assert not est.available and all(np.all(f == 0.0) for f in est.forces.values())


def test_the_feedback_goes_to_zero_on_bad_torques_and_comes_back_without_a_spike():
    """The link's force: the observer's, zero while the torques are NaN, then back from zero with
    the observer's lag (never above the force it settles at)."""
    from pronghorn.model import load_robot

    robot = load_robot("anymal_c")
    q = np.zeros(19)
    q[2], q[6], q[7:] = 0.5, 1.0, robot.q_stand
    obs = MomentumObserver(robot)
    model, data = obs.model, obs.data
    qp, _ = obs._pinocchio_state(q, np.zeros(18))
    g = pin.computeGeneralizedGravity(model, data, qp)
    tau_j = np.array([g[model.joints[model.getJointId(j)].idx_v] for j in robot.joint_names]) * 0.7
    link = TeleopLink(
        None, MappingParams(), foot="LF", hip=robot.hip_frame("LF"), observer=obs, legs=robot.foot_names
    )
    mode = SimpleNamespace(force_estimate=lambda: np.array([1.0, 2.0, 3.0]))
    forces = []
    for i in range(800):
        t = i / 400
        bad = 200 <= i < 300
        frame = SimpleNamespace(tau_j=np.full(12, np.nan) if bad else tau_j, stamp=t)
        link.measure(mode, t, q, np.zeros(18), frame)
        forces.append((bad, link.source, np.linalg.norm(link.force)))
        if bad:
            assert link.source == "unavailable" and np.all(link.force == 0.0) and "not finite" in link.reason
    assert np.all(link.force_eq12 == [1.0, 2.0, 3.0])  # eq. 12 kept beside it
    settled = forces[199][2]
    assert settled > 10.0  # the 30 % torque deficit reads as a force on the feet
    after = np.array([f for _, _, f in forces[300:]])
    assert after[0] < 0.05 * settled and after.max() <= settled * 1.01
    assert abs(after[-1] - settled) < 0.01 * settled


def test_stance_friction_acts_at_the_spheres_surface_points():
    """Feet that squeeze the ground (friction inward, as a stance does when the base leans) apply
    it a radius below their centres: with the ground's normal given the observer recovers the
    forces; at the centres their moment is misread as a force (on the E-stop press: +5 %)."""
    from pronghorn.model import load_robot

    robot = load_robot("anymal_c")
    obs = MomentumObserver(robot)
    q = np.zeros(19)
    q[2], q[6], q[7:] = 0.5, 1.0, robot.q_stand
    model, data = obs.model, obs.data
    qp, _ = obs._pinocchio_state(q, np.zeros(18))
    feet = list(robot.foot_names)
    # each foot's contact point as a frame of its own, placed by Pinocchio a radius below the centre
    surface = {}
    pin.framesForwardKinematics(model, data, qp)
    for c in feet:
        centre = data.oMf[obs._frames[c]]
        offset = centre.rotation.T @ np.array([0.0, 0.0, -robot.contact(c).radius])
        placement = model.frames[obs._frames[c]].placement * pin.SE3(np.eye(3), offset)
        parent = model.frames[obs._frames[c]].parentJoint
        surface[c] = model.addFrame(pin.Frame(f"surface_{c}", parent, placement, pin.FrameType.OP_FRAME))
    data = obs.data = model.createData()
    pin.computeJointJacobians(model, data, qp)
    pin.updateFramePlacements(model, data)
    J = {c: pin.getFrameJacobian(model, data, surface[c], pin.LOCAL_WORLD_ALIGNED)[0:3] for c in feet}
    centres = {c: data.oMf[obs._frames[c]].translation for c in feet}
    mid = np.mean(list(centres.values()), axis=0)
    # 15 N of inward friction at every foot (they cancel), the rest balances gravity
    squeeze = {
        c: -15.0 * np.r_[(centres[c] - mid)[0:2] / np.linalg.norm((centres[c] - mid)[0:2]), 0.0] for c in feet
    }
    g = pin.computeGeneralizedGravity(model, data, qp)
    A_base = np.hstack([J[c][:, 0:6].T for c in feet])
    rest = g[0:6] - sum(J[c][:, 0:6].T @ squeeze[c] for c in feet)
    F = np.linalg.lstsq(A_base, rest, rcond=None)[0]
    forces = {c: squeeze[c] + F[3 * i : 3 * i + 3] for i, c in enumerate(feet)}
    tau_ext = sum(J[c].T @ f for c, f in forces.items())
    assert np.linalg.norm((g - tau_ext)[0:6]) < 1e-6
    tau_pin = (g - tau_ext)[6:]
    tau_j = np.array([tau_pin[model.joints[model.getJointId(j)].idx_v - 6] for j in robot.joint_names])
    for i in range(400):
        obs.update(i / 400, q, np.zeros(18), tau_j, i / 400)
    up = {c: np.array([0.0, 0.0, 1.0]) for c in feet}
    at_surface, at_centre = obs.estimate(feet, normals=up), obs.estimate(feet)
    err_surface = max(np.linalg.norm(at_surface.forces[c] - forces[c]) for c in feet)
    err_centre = max(np.linalg.norm(at_centre.forces[c] - forces[c]) for c in feet)
    print(
        f"squeezing stance: error {err_surface:.3f} N at the surface points, "
        f"{err_centre:.2f} N at the centres"
    )
    assert err_surface < 0.05
    assert err_centre > 10 * err_surface
