"""Per-contact upper bounds on the normal force in the hard contact QP (set_max_normal_force)."""

import numpy as np
import pytest

from pronghorn import _core
from pronghorn.control import core_model, make_controller

FEET = ["LF", "LH", "RF", "RH"]
BOUND = 20.0


def _state(robot):
    q = np.zeros(19)
    q[2], q[6] = 0.52, 1.0
    q[7:] = robot.q_stand
    return q, np.zeros(18)


def _controller(robot):
    c = make_controller(robot)
    i = c.add_task("base", [True] * 6, 1)
    c.set_task_reference(i, np.array([0.0, 0, 0.5]), np.array([0.0, 0, 0, 1]), np.zeros(6), np.zeros(6))
    c.set_contacts(FEET)
    return c


def _normal_forces(ctrl):
    return ctrl.contact_forces.reshape(-1, 3)[:, 2]  # flat ground: the normals are +z


def _dynamics_residual(robot, ctrl, q, v):
    """M q̈ + h − B τ − J_cᵀ λ with the core's own M, h and contact-point Jacobians."""
    kin = _core.Kinematics(core_model(robot))
    kin.compute(q, v)
    M, h = kin.mass_matrix(), kin.nonlinear_effects()
    Jc = np.vstack([kin.frame_jacobian(f)[:3] for f in FEET])
    B = np.vstack([np.zeros((6, 12)), np.eye(12)])
    return M @ ctrl.qdd + h - B @ ctrl.tau - Jc.T @ ctrl.contact_forces


def test_bound_holds_on_a_feasible_stance(robot):
    """LF bounded to 20 N: the diagonal RF–LH passes under the CoM, so the stance can hold."""
    q, v = _state(robot)
    free = _controller(robot)
    assert free.compute(q, v).name == "OK"
    f_free = _normal_forces(free)[0]
    assert f_free > BOUND + 50.0  # unbounded, LF carries about a quarter of the weight

    ctrl = _controller(robot)
    ctrl.set_max_normal_force(0, BOUND)
    status = ctrl.compute(q, v)
    assert status.name == "OK"
    fz = _normal_forces(ctrl)
    assert fz[0] <= BOUND + 1e-6
    assert np.all(fz >= -1e-6)
    # the other feet take over what LF gives up: the total vertical force is unchanged
    assert fz.sum() == pytest.approx(_normal_forces(free).sum(), rel=1e-6)
    # still inside the friction pyramid (μ = 0.6, faces at μ/√2)
    lam = ctrl.contact_forces.reshape(-1, 3)
    assert np.all(np.abs(lam[:, :2]) <= 0.6 / np.sqrt(2) * lam[:, 2:3] + 1e-6)
    assert not ctrl.saturated


def test_bound_does_not_change_the_motion_and_dynamics_close(robot):
    """The bound only redistributes λ (and τ): q̈ is that of the unbounded tick, M q̈ + h = Bτ + J_cᵀλ."""
    q, v = _state(robot)
    free = _controller(robot)
    free.compute(q, v)
    ctrl = _controller(robot)
    ctrl.set_max_normal_force(0, BOUND)
    assert ctrl.compute(q, v).name == "OK"
    assert not ctrl.saturated
    np.testing.assert_allclose(ctrl.qdd, free.qdd, atol=1e-9)
    r = _dynamics_residual(robot, ctrl, q, v)
    assert np.abs(r).max() < 1e-6
    assert not np.allclose(ctrl.tau, free.tau, atol=1e-3)  # the torques did change


def test_zero_bound_unloads_the_foot_completely(robot):
    q, v = _state(robot)
    ctrl = _controller(robot)
    ctrl.set_max_normal_force(0, 0.0)
    assert ctrl.compute(q, v).name == "OK"
    lam = ctrl.contact_forces.reshape(-1, 3)
    np.testing.assert_allclose(lam[0], 0.0, atol=1e-6)  # friction cone: no normal force, no tangential
    assert np.abs(_dynamics_residual(robot, ctrl, q, v)).max() < 1e-6


def test_infeasible_bounds_are_reported_not_hidden(robot):
    """All four feet at ≤ 20 N cannot hold a 52 kg robot: the status must not claim OK."""
    q, v = _state(robot)
    ctrl = _controller(robot)
    for k in range(4):
        ctrl.set_max_normal_force(k, BOUND)
    status = ctrl.compute(q, v)
    assert status.name in ("QP_RELAXED", "QP_FAILED")
    assert np.all(np.isfinite(ctrl.tau))
    assert np.all(np.abs(ctrl.tau) <= robot.effort_limit + 1e-9)


# On this symmetric stance the base rows fix Σ f_z, Σ x_i f_z,i and Σ y_i f_z,i (the feet are at one
# height, so the tangential forces only enter through their fixed sums): the normal forces can
# only move along the diagonal exchange f_z = f_z,free + t (1, −1, −1, 1) (LF, LH, RF, RH).
EXCHANGE = np.array([1.0, -1.0, -1.0, 1.0])


def _exchange_interval(f_free, bounds):
    """The t with 0 ≤ f_z,free + t e ≤ bounds (empty: lo > hi)."""
    lo, hi = -np.inf, np.inf
    for f, e, b in zip(f_free, EXCHANGE, bounds, strict=True):
        for limit, upper in ((b, True), (0.0, False)):
            t = (limit - f) / e
            if upper == (e > 0):
                hi = min(hi, t)
            else:
                lo = max(lo, t)
    return lo, hi


@pytest.mark.parametrize(
    "bounds",
    [
        [60.0, 250.0, 250.0, 60.0],
        [250.0, 250.0, 250.0, 30.0],
        [110.0, 110.0, 110.0, 110.0],
        [106.0, 106.0, 106.0, 106.0],  # 4 × 106 N > weight, yet infeasible: both diagonals overloaded
        [90.0, 90.0, 250.0, 250.0],
        [5.0, 200.0, 200.0, 5.0],
        [150.0, 0.0, 0.0, 150.0],
        [0.0, np.inf, np.inf, 0.0],
    ],
)
def test_status_is_ok_exactly_when_the_bounds_are_feasible(robot, bounds):
    """OK ticks respect every bound; infeasible bounds give QP_RELAXED (which ignores them), never OK."""
    q, v = _state(robot)
    free = _controller(robot)
    free.compute(q, v)
    lo, hi = _exchange_interval(_normal_forces(free), bounds)
    assert abs(hi - lo) > 1.0  # the cases are chosen away from the feasibility edge
    ctrl = _controller(robot)
    for k, b in enumerate(bounds):
        ctrl.set_max_normal_force(k, b)
    status = ctrl.compute(q, v)
    if lo < hi:
        assert status.name == "OK"
        fz = _normal_forces(ctrl)
        assert np.all(fz <= np.array(bounds) + 1e-6)
        t = (fz - _normal_forces(free)) @ EXCHANGE / 4.0
        np.testing.assert_allclose(fz, _normal_forces(free) + t * EXCHANGE, atol=1e-4)
    else:
        assert status.name == "QP_RELAXED"


def test_set_contacts_resets_the_bounds(robot):
    q, v = _state(robot)
    free = _controller(robot)
    free.compute(q, v)
    ctrl = _controller(robot)
    ctrl.set_max_normal_force(0, BOUND)
    ctrl.compute(q, v)
    assert _normal_forces(ctrl)[0] <= BOUND + 1e-6
    ctrl.set_contacts(FEET)  # same set: the bounds still go back to +inf
    assert ctrl.compute(q, v).name == "OK"
    np.testing.assert_allclose(ctrl.contact_forces, free.contact_forces, atol=1e-6)
    # a changed set (three feet, then four again) resets them too
    ctrl.set_max_normal_force(0, BOUND)
    ctrl.set_contacts(FEET[:3])
    ctrl.set_contacts(FEET)
    assert ctrl.compute(q, v).name == "OK"
    np.testing.assert_allclose(ctrl.contact_forces, free.contact_forces, atol=1e-6)


def test_infinite_bound_means_none(robot):
    q, v = _state(robot)
    free = _controller(robot)
    free.compute(q, v)
    ctrl = _controller(robot)
    ctrl.set_max_normal_force(2, np.inf)
    ctrl.set_max_normal_force(3, 1e30)
    assert ctrl.compute(q, v).name == "OK"
    np.testing.assert_allclose(ctrl.contact_forces, free.contact_forces, atol=1e-9)


def test_loosening_a_bound_gives_the_same_forces_as_a_fresh_controller(robot):
    q, v = _state(robot)
    fresh = _controller(robot)
    fresh.set_max_normal_force(0, 60.0)
    fresh.compute(q, v)
    assert _normal_forces(fresh)[0] == pytest.approx(60.0, abs=1e-5)  # the bound is active

    ctrl = _controller(robot)
    ctrl.set_max_normal_force(0, 0.0)
    ctrl.compute(q, v)
    ctrl.set_max_normal_force(0, 60.0)  # a loading ramp raises the bound tick by tick
    assert ctrl.compute(q, v).name == "OK"
    np.testing.assert_allclose(ctrl.contact_forces, fresh.contact_forces, atol=1e-5)


@pytest.mark.parametrize(
    "index, f_max, match",
    [
        (0, -1.0, "maximum normal force"),
        (0, -np.inf, "maximum normal force"),
        (0, np.nan, "maximum normal force"),
        (4, 10.0, "out of range"),
        (-1, 10.0, "out of range"),
    ],
)
def test_bad_inputs_raise_and_change_nothing(robot, index, f_max, match):
    q, v = _state(robot)
    ref = _controller(robot)
    ref.set_max_normal_force(0, BOUND)
    ref.compute(q, v)

    ctrl = _controller(robot)
    ctrl.set_max_normal_force(0, BOUND)
    with pytest.raises(ValueError, match=match):
        ctrl.set_max_normal_force(index, f_max)
    assert ctrl.compute(q, v).name == "OK"
    np.testing.assert_array_equal(ctrl.contact_forces, ref.contact_forces)
    np.testing.assert_array_equal(ctrl.tau, ref.tau)


def test_index_counts_active_contacts_only(robot):
    ctrl = _controller(robot)
    ctrl.set_contacts(["LF", "RH"])
    ctrl.set_max_normal_force(1, BOUND)  # RH
    with pytest.raises(ValueError, match="out of range"):
        ctrl.set_max_normal_force(2, BOUND)
    ctrl.set_contacts([])
    with pytest.raises(ValueError, match="out of range"):
        ctrl.set_max_normal_force(0, BOUND)
