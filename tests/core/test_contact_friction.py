"""Per-contact friction in the hard contact QP: set_contact_mu, force references, slope tangents."""

import numpy as np
import pytest

from pronghorn.control import make_controller

FEET = ["LF", "LH", "RF", "RH"]
MU = 0.6  # the controller's global μ (make_controller's default)
INF = np.inf


def _state(robot):
    q = np.zeros(19)
    q[2], q[6] = 0.52, 1.0
    q[7:] = robot.q_stand
    return q, np.zeros(18)


def _controller(robot, w=0.0):
    c = make_controller(robot)
    i = c.add_task("base", [True] * 6, 1)
    c.set_task_reference(i, np.array([0.0, 0, 0.5]), np.array([0.0, 0, 0, 1]), np.zeros(6), np.zeros(6))
    c.set_contacts(FEET)
    c.tangential_weight = w
    return c


def _forces(ctrl):
    return ctrl.contact_forces.reshape(-1, 3)


def _tangents(n):
    """NumPy copy of contact_tangents(n): faces at 45° to the uphill direction on a slope."""
    up = np.array([0.0, 0, 1]) - n[2] * n
    if np.linalg.norm(up) > 0.05:
        d = up / np.linalg.norm(up)
        t1 = d + np.cross(n, d)
    else:
        ref = np.array([1.0, 0, 0]) if abs(n[0]) < 0.9 else np.array([0.0, 1, 0])
        t1 = ref - n.dot(ref) * n
    t1 = t1 / np.linalg.norm(t1)
    return t1, np.cross(n, t1)


def _pyramid_slack(lam, n, mu):
    """μ/√2 nᵀλ − max(|t1ᵀλ|, |t2ᵀλ|) per foot (≥ 0: inside the inscribed pyramid)."""
    t1, t2 = _tangents(n)
    fn = lam @ n
    return np.asarray(mu) / np.sqrt(2.0) * fn - np.maximum(np.abs(lam @ t1), np.abs(lam @ t2))


def test_contact_mu_bounds_only_its_contact(robot):
    """μ_0 = 0.1 puts foot 0 in the 0.1 pyramid; the others keep 0.6; set_contacts resets μ_0."""
    q, v = _state(robot)
    free = _controller(robot)
    assert free.compute(q, v).name == "OK"
    lam_free = _forces(free)
    ratio_free = np.abs(lam_free[:, :2]).max(axis=1) / lam_free[:, 2]
    assert ratio_free[0] > 0.2  # w = 0: the internal forces sit near the 0.6 pyramid's edges

    ctrl = _controller(robot)
    ctrl.set_contact_mu(np.array([0.1, INF, INF, INF]))
    status = ctrl.compute(q, v)
    assert status.name in ("OK", "QP_RELAXED")
    lam = _forces(ctrl)
    mu = np.array([0.1, MU, MU, MU])
    assert np.all(np.abs(lam[:, :2]) <= mu[:, None] / np.sqrt(2.0) * lam[:, 2:3] + 1e-6)
    assert np.all(lam[:, 2] >= -1e-6)
    np.testing.assert_allclose(lam.sum(axis=0), lam_free.sum(axis=0), rtol=1e-6, atol=1e-6)

    ctrl.set_contacts(FEET)  # same set: per-contact μ goes back to +inf (the global 0.6)
    assert ctrl.compute(q, v).name == "OK"
    lam = _forces(ctrl)
    assert np.abs(lam[0, :2]).max() > 0.1 / np.sqrt(2.0) * lam[0, 2] + 1.0
    np.testing.assert_allclose(lam, lam_free, atol=1e-5)


def test_global_mu_still_bounds_a_larger_contact_mu(robot):
    """The pyramid uses min(ctrl.mu, μ_c): μ_c = 5 on a μ = 0.3 controller is a 0.3 pyramid."""
    q, v = _state(robot)
    ctrl = _controller(robot)
    ctrl.mu = 0.3
    ctrl.set_contact_mu(np.array([5.0, 5.0, 5.0, 5.0]))
    assert ctrl.compute(q, v).name == "OK"
    assert np.all(_pyramid_slack(_forces(ctrl), np.array([0.0, 0, 1]), 0.3) >= -1e-6)


def _baseline(robot):
    """w = 2, μ_0 = 0.2 and a 30 N reference on foot 0: both per-contact settings shape λ*."""
    ctrl = _controller(robot, w=2.0)
    ctrl.set_contact_mu(np.array([0.2, INF, INF, INF]))
    f = np.zeros((4, 3))
    f[0, 0] = 30.0
    ctrl.set_contact_force_references(f)
    return ctrl


BAD_CALLS = [
    ("set_contact_mu", np.full(3, 0.3), "4 values"),
    ("set_contact_mu", np.full(5, 0.3), "5 values"),
    ("set_contact_mu", np.array([np.nan, INF, INF, INF]), "NaN"),
    ("set_contact_mu", np.array([0.0, INF, INF, INF]), "zero"),
    ("set_contact_mu", np.array([-0.2, INF, INF, INF]), "negative"),
    ("set_contact_mu", np.array([-INF, INF, INF, INF]), "-inf"),
    ("set_contact_mu", np.array([0.5, 0.5, np.nan, 0.5]), "NaN after valid values"),
    ("set_contact_force_references", np.zeros((3, 3)), "3 rows"),
    ("set_contact_force_references", np.zeros((4, 2)), "2 columns"),
    ("set_contact_force_references", np.array([[0.0, 0, 0]] * 3 + [[np.nan, 0, 0]]), "NaN"),
    ("set_contact_force_references", np.array([[5.0, 0, 0]] * 3 + [[INF, 0, 0]]), "inf"),
]


@pytest.mark.parametrize("method, arg, _what", BAD_CALLS, ids=[f"{m[12:]}-{w}" for m, _, w in BAD_CALLS])
def test_bad_inputs_raise_and_change_nothing(robot, method, arg, _what):
    """A refused call raises ValueError and leaves every per-contact μ and reference as it was."""
    q, v = _state(robot)
    ctrl = _baseline(robot)
    assert ctrl.compute(q, v).name == "OK"
    before = ctrl.contact_forces
    with pytest.raises(ValueError):
        getattr(ctrl, method)(arg)
    assert ctrl.compute(q, v).name == "OK"
    np.testing.assert_allclose(ctrl.contact_forces, before, atol=1e-6)


def test_baseline_settings_are_active(robot):
    """The bad-input baseline is sensitive: dropping μ_0 or the reference changes λ* (so a partial
    application of a refused call would show)."""
    q, v = _state(robot)
    base = _baseline(robot)
    base.compute(q, v)
    plain = _controller(robot, w=2.0)
    plain.compute(q, v)
    loose = _baseline(robot)
    loose.set_contact_mu(np.array([0.5, 0.5, INF, INF]))
    loose.compute(q, v)
    assert np.abs(base.contact_forces - plain.contact_forces).max() > 1.0
    assert np.abs(base.contact_forces - loose.contact_forces).max() > 1.0


def test_force_reference_pulls_the_tangential_force(robot):
    """A +30 N x reference on foot 0 moves its λx at least halfway there, inside every pyramid,
    with the net contact force (the base dynamics) unchanged: the probe is an internal force."""
    q, v = _state(robot)
    free = _controller(robot, w=2.0)
    assert free.compute(q, v).name == "OK"
    ctrl = _controller(robot, w=2.0)
    f = np.zeros((4, 3))
    f[0, 0] = 30.0
    ctrl.set_contact_force_references(f)
    assert ctrl.compute(q, v).name == "OK"
    lam, lam_free = _forces(ctrl), _forces(free)
    assert lam[0, 0] - lam_free[0, 0] >= 0.5 * (30.0 - lam_free[0, 0])
    assert np.all(_pyramid_slack(lam, np.array([0.0, 0, 1]), MU) >= -1e-6)
    net, net_free = lam.sum(axis=0), lam_free.sum(axis=0)
    assert np.linalg.norm(net - net_free) < 1e-6 * np.linalg.norm(net_free)
    np.testing.assert_allclose(ctrl.qdd, free.qdd, atol=1e-9)


@pytest.mark.parametrize("w", [0.0, 2.0])
def test_slope_pyramid_faces_are_at_45_degrees_to_the_gradient(robot, w):
    """25° slope rising along +x: λ* lies in the pyramid whose faces are at 45° to the gradient.
    Holding the weight needs tan 25° = 0.47 along the gradient, past the 0.42 of gradient-aligned
    faces: the stance is only OK with the 45° faces."""
    q, v = _state(robot)
    th = np.radians(25.0)
    n = np.array([-np.sin(th), 0.0, np.cos(th)])
    ctrl = _controller(robot, w=w)
    ctrl.set_contact_normals(np.tile(n, (4, 1)))
    assert ctrl.compute(q, v).name == "OK"
    lam = _forces(ctrl)
    assert np.all(lam @ n >= -1e-6)
    assert np.all(_pyramid_slack(lam, n, MU) >= -1e-6)
    # the basis really is the rotated one: t1 ⟂ n, at 45° to the uphill direction
    t1, t2 = _tangents(n)
    uphill = np.array([np.cos(th), 0.0, np.sin(th)])
    assert t1 @ n == pytest.approx(0.0, abs=1e-12) and t2 @ n == pytest.approx(0.0, abs=1e-12)
    assert t1 @ uphill == pytest.approx(np.cos(np.pi / 4), abs=1e-12)
    # some foot pushes past μ/√2 along the gradient: gradient-aligned faces would not hold it
    along = np.abs(lam @ uphill) / (lam @ n)
    assert along.max() > MU / np.sqrt(2.0) + 1e-3
