"""Bad input gets a clear one-line error and never a non-finite torque."""

import numpy as np
import pytest

from pronghorn.control import make_controller


@pytest.fixture
def ctrl(robot):
    c = make_controller(robot)
    i = c.add_task("base", [True] * 6, 1)
    c.set_task_reference(i, np.array([0.0, 0, 0.5]), np.array([0.0, 0, 0, 1]), np.zeros(6), np.zeros(6))
    c.set_contacts(["LF", "LH", "RF", "RH"])
    return c


def _state(robot):
    q = np.zeros(19)
    q[2], q[6] = 0.52, 1.0
    q[7:] = robot.q_stand
    return q, np.zeros(18)


def test_wrong_sizes(ctrl, robot):
    q, v = _state(robot)
    with pytest.raises(ValueError, match="wrong size"):
        ctrl.compute(q[:10], v)
    with pytest.raises(ValueError, match="wrong size"):
        ctrl.compute(q, v[:3])


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_state(ctrl, robot, bad):
    q, v = _state(robot)
    v[7] = bad
    with pytest.raises(ValueError, match="NaN or Inf"):
        ctrl.compute(q, v)
    assert np.all(np.isfinite(ctrl.tau))


def test_non_unit_quaternion(ctrl, robot):
    q, v = _state(robot)
    q[3:7] = [0, 0, 0, 2]
    with pytest.raises(ValueError, match="unit norm"):
        ctrl.compute(q, v)


def test_bad_references(ctrl):
    with pytest.raises(ValueError, match="NaN or Inf"):
        ctrl.set_task_reference(
            0, np.array([np.nan, 0, 0]), np.array([0.0, 0, 0, 1]), np.zeros(6), np.zeros(6)
        )
    with pytest.raises(ValueError, match="unit norm"):
        ctrl.set_task_reference(0, np.zeros(3), np.array([0.0, 0, 0, 3]), np.zeros(6), np.zeros(6))
    with pytest.raises(ValueError, match="expected 6"):
        ctrl.set_task_reference(0, np.zeros(3), np.array([0.0, 0, 0, 1]), np.zeros(5), np.zeros(6))
    with pytest.raises(ValueError, match="out of range"):
        ctrl.set_task_reference(7, np.zeros(3), np.array([0.0, 0, 0, 1]), np.zeros(6), np.zeros(6))


def test_unknown_names_and_contact_sets(ctrl):
    with pytest.raises(ValueError, match="unknown frame 'nose'"):
        ctrl.add_task("nose", [True] * 6, 0)
    with pytest.raises(ValueError, match="unknown contact point 'tail'"):
        ctrl.set_contacts(["LF", "tail"])
    with pytest.raises(ValueError, match="duplicate contact point 'LF'"):
        ctrl.set_contacts(["LF", "LF"])
    with pytest.raises(ValueError, match="mask"):
        ctrl.add_task("base", [False] * 6, 1)


@pytest.mark.parametrize("mu", [0.0, -0.3, np.nan])
def test_mu_must_be_positive(ctrl, mu):
    with pytest.raises(ValueError, match="mu"):
        ctrl.mu = mu
    assert ctrl.mu == 0.6


def test_empty_contact_set_is_flight(ctrl, robot):
    ctrl.set_contacts([])
    q, v = _state(robot)
    status = ctrl.compute(q, v)
    assert status.name == "OK"
    np.testing.assert_allclose(ctrl.projector(), np.eye(18), atol=1e-12)
    assert np.all(np.isfinite(ctrl.tau))


def test_infeasible_friction_is_reported_not_hidden(ctrl, robot):
    """μ → 0.01 with a lateral base acceleration: the hard QP cannot hold; the status says so."""
    q, v = _state(robot)
    ctrl.mu = 0.01
    ctrl.set_task_reference(0, np.array([0.3, 0, 0.5]), np.array([0.0, 0, 0, 1]), np.zeros(6), np.zeros(6))
    status = ctrl.compute(q, v)
    assert status.name in ("QP_RELAXED", "QP_FAILED")
    assert np.all(np.abs(ctrl.tau) <= robot.effort_limit + 1e-9)


def test_too_many_rows_in_one_level_is_reported(ctrl, robot):
    for frame in ("LF_FOOT", "LH_FOOT", "RF_FOOT", "RH_FOOT"):
        ctrl.add_task(frame, [True] * 6, 1)  # with the 6D base: 30 rows at level 1
    q, v = _state(robot)
    with pytest.raises(ValueError, match="more than 24 task rows"):
        ctrl.compute(q, v)
    assert np.all(np.isfinite(ctrl.tau))
