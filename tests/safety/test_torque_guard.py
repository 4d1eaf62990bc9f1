"""``SafetyLayer.filter`` (the C++ ``TorqueGuard``) against a plain NumPy re-derivation of its rules.

Random torques, joint states and limits, with NaNs, joints past their limits and falls mixed in;
every output and every counter must match the reference exactly.
"""

import numpy as np
import pytest

from pronghorn.safety import SafetyLayer, SafetyParams


def reference(tau, q, v, lo, hi, vlim, elim, damping, fallen, guard_joints):
    """The rules of docs/RELIABILITY.md ("Limits", "Falls") in NumPy: (torque, guarded, saturated)."""
    damp = -damping * v
    guarded = False
    if fallen or not np.all(np.isfinite(tau)):
        out = damp
    else:
        out = tau.copy()
        guard = (np.abs(v) > vlim) | ((q < lo) & (v < 0)) | ((q > hi) & (v > 0))
        guarded = bool(guard.any())
        if guard_joints:
            out[guard] = damp[guard]
    limited = np.clip(out, -elim, elim)
    return limited, guarded, bool(np.any(limited != out))


@pytest.mark.parametrize("guard_joints", [True, False])
def test_filter_matches_the_numpy_rules(guard_joints):
    rng = np.random.default_rng(7)
    n = 12
    elim, vlim = rng.uniform(20, 80, n), rng.uniform(5, 10, n)
    lo = rng.uniform(-3, -1, n)
    hi = lo + rng.uniform(1, 4, n)
    layer = SafetyLayer(elim, (lo, hi), vlim, SafetyParams(guard_joints=guard_joints))
    guarded = saturated = 0
    for i in range(2000):
        tau = rng.normal(0, 60, n)
        q = rng.uniform(lo - 0.3, hi + 0.3)
        v = rng.normal(0, 6, n)
        if i % 50 == 0:
            tau[rng.integers(n)] = np.nan
        fallen = i % 97 == 0
        layer.state = "fallen" if fallen else "ok"
        want, g, s = reference(tau, q, v, lo, hi, vlim, elim, layer.params.damping_nms, fallen, guard_joints)
        got = layer.filter(tau, q, v)
        np.testing.assert_array_equal(got, want)
        guarded += g
        saturated += s
        assert (layer.guarded_ticks, layer.saturated_ticks) == (guarded, saturated)
    assert 0 < guarded < 2000 and 0 < saturated < 2000  # both branches were exercised


def test_filter_refuses_a_wrong_size_and_keeps_its_counters():
    layer = SafetyLayer(np.full(12, 40.0), (np.full(12, -3.0), np.full(12, 3.0)), np.full(12, 7.5))
    with pytest.raises(ValueError, match="12 values"):
        layer.filter(np.zeros(11), np.zeros(12), np.zeros(12))
    assert (layer.guarded_ticks, layer.saturated_ticks) == (0, 0)
