"""swing_profile(horizontal_end=...): the foot is over its foothold early and comes down vertically."""

import numpy as np
import pytest

from pronghorn.planning import swing_profile

P0, P1, H, T = np.array([0.3, 0.2, 0.03]), np.array([0.48, 0.14, 0.09]), 0.08, 0.5
HE = 0.85


def test_horizontal_travel_is_done_at_horizontal_end_and_stays():
    pos, vel, acc = swing_profile(P0, P1, H, HE, T, horizontal_end=HE)
    np.testing.assert_allclose(pos[:2], P1[:2], atol=1e-12)
    np.testing.assert_allclose(vel[:2], 0.0, atol=1e-12)
    np.testing.assert_allclose(acc[:2], 0.0, atol=1e-9)
    for s in np.linspace(HE, 1.0, 7):
        pos, vel, acc = swing_profile(P0, P1, H, s, T, horizontal_end=HE)
        np.testing.assert_allclose(pos[:2], P1[:2], atol=1e-12)
        np.testing.assert_allclose(vel[:2], 0.0, atol=1e-12)
        np.testing.assert_allclose(acc[:2], 0.0, atol=1e-9)
    # ... and not before: at s < horizontal_end the foot is still short of it, moving toward it
    pos, vel, _ = swing_profile(P0, P1, H, 0.7, T, horizontal_end=HE)
    d = (P1 - P0)[:2]
    assert 0.0 < (pos[:2] - P0[:2]) @ d < d @ d
    assert vel[:2] @ d > 0.0


def test_horizontal_is_the_min_jerk_in_rescaled_phase():
    """x(s; he) = x(s / he; 1): the same blend, run faster."""
    for s in np.linspace(0.0, HE, 9):
        fast, vf, af = swing_profile(P0, P1, H, s, T, horizontal_end=HE)
        slow, vs, as_ = swing_profile(P0, P1, H, s / HE, T)
        np.testing.assert_allclose(fast[:2], slow[:2], atol=1e-12)
        np.testing.assert_allclose(vf[:2], vs[:2] / HE, atol=1e-12)
        np.testing.assert_allclose(af[:2], as_[:2] / HE**2, atol=1e-9)


def test_vertical_still_lands_at_one_and_is_unchanged():
    pos, vel, acc = swing_profile(P0, P1, H, 1.0, T, horizontal_end=HE)
    np.testing.assert_allclose(pos, P1, atol=1e-12)
    np.testing.assert_allclose(vel, 0.0, atol=1e-12)
    np.testing.assert_allclose(acc, 0.0, atol=1e-9)
    start, v0, a0 = swing_profile(P0, P1, H, 0.0, T, horizontal_end=HE)
    np.testing.assert_allclose(start, P0, atol=1e-12)
    np.testing.assert_allclose(v0, 0.0, atol=1e-12)
    np.testing.assert_allclose(a0, 0.0, atol=1e-9)
    for s in np.linspace(0.0, 1.0, 11):  # z does not depend on horizontal_end
        a = swing_profile(P0, P1, H, s, T, horizontal_end=HE)
        b = swing_profile(P0, P1, H, s, T)
        for x, y in zip(a, b, strict=True):
            assert x[2] == pytest.approx(y[2], abs=1e-12)
    # after the horizontal end the foot is still above the foothold and descending
    pos, vel, _ = swing_profile(P0, P1, H, 0.9, T, horizontal_end=HE)
    assert pos[2] > P1[2] and vel[2] < 0.0


@pytest.mark.parametrize("he", [0.85, 0.5, 1.0])
def test_derivatives_match_finite_differences(he):
    ds = 1e-6
    for s in np.r_[np.linspace(0.03, 0.97, 12), he - 0.01, he + 0.01]:
        if not 0.0 < s < 1.0 - ds:
            continue
        pos0, vel0, acc0 = swing_profile(P0, P1, H, s, T, horizontal_end=he)
        pos1, vel1, _ = swing_profile(P0, P1, H, s + ds, T, horizontal_end=he)
        np.testing.assert_allclose(vel0, (pos1 - pos0) / (ds * T), atol=1e-4)
        np.testing.assert_allclose(acc0, (vel1 - vel0) / (ds * T), atol=1e-2 / he**2)


def test_velocity_and_acceleration_are_continuous_at_horizontal_end():
    eps = 1e-7
    before = swing_profile(P0, P1, H, HE - eps, T, horizontal_end=HE)
    after = swing_profile(P0, P1, H, HE + eps, T, horizontal_end=HE)
    np.testing.assert_allclose(before[1], after[1], atol=1e-5)
    np.testing.assert_allclose(before[2], after[2], atol=1e-4)


@pytest.mark.parametrize("he", [0.0, -0.2, 1.0001, 2.0, float("nan")])
def test_horizontal_end_outside_zero_one_is_rejected(he):
    with pytest.raises(ValueError, match="horizontal_end"):
        swing_profile(P0, P1, H, 0.5, T, horizontal_end=he)
