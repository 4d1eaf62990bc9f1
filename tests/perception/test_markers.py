"""The target map (``perception.markers``): fusion, confirmation, the axis, staleness, the gate,
the wrong-intrinsics drop and the block it leaves (until ``forget``), ``why`` with and without
the axis, carrying a track while walking, bad input, and a tag's sighting.

Sightings are generated here from a known world target through known base poses (no detector):
the true point into the base frame plus Gaussian noise of the stated covariance.
"""

import dataclasses
import math

import numpy as np
import pytest

from pronghorn.geometry import quat_matrix
from pronghorn.perception.apriltag import TagDetection
from pronghorn.perception.markers import (
    CHI2_3DOF_999,
    FLOOR_M,
    FLOOR_PER_M,
    MarkerMap,
    MarkerSpec,
    Sighting,
    sighting_of_tag,
)

SPECS = {"estop": MarkerSpec(7, 0.16, (0.1, 0.0, 0.0)), "valve": MarkerSpec(8, 0.10)}


def skew(v) -> np.ndarray:
    x, y, z = v
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def rotvec_matrix(v) -> np.ndarray:
    """exp([v]×) by Rodrigues' formula."""
    v = np.asarray(v, dtype=float)
    th = float(np.linalg.norm(v))
    if th < 1e-12:
        return np.eye(3) + skew(v)
    K = skew(v / th)
    return np.eye(3) + math.sin(th) * K + (1.0 - math.cos(th)) * K @ K


def rotvec_matrices(V: np.ndarray) -> np.ndarray:
    """exp([v]×) of each row of V (N × 3) → N × 3 × 3."""
    th = np.linalg.norm(V, axis=1)
    a = V / np.where(th > 0, th, 1.0)[:, None]
    K = np.zeros((len(V), 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -a[:, 2], a[:, 1], -a[:, 0]
    K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = a[:, 2], -a[:, 1], a[:, 0]
    s, c = np.sin(th)[:, None, None], np.cos(th)[:, None, None]
    return np.eye(3) + s * K + (1.0 - c) * K @ K


def pose(position, yaw=0.0, roll=0.0, pitch=0.0) -> np.ndarray:
    """A 19-long q: base position, unit quaternion (x, y, z, w) of Rz(yaw) Ry(pitch) Rx(roll), zero joints."""

    def q_axis(axis, angle):
        return np.r_[np.asarray(axis, float) * math.sin(angle / 2), math.cos(angle / 2)]

    def q_mul(a, b):  # (x, y, z, w) Hamilton product
        av, aw, bv, bw = a[:3], a[3], b[:3], b[3]
        return np.r_[aw * bv + bw * av + np.cross(av, bv), aw * bw - av @ bv]

    quat = q_mul(q_mul(q_axis([0, 0, 1], yaw), q_axis([0, 1, 0], pitch)), q_axis([1, 0, 0], roll))
    q = np.zeros(19)
    q[0:3] = position
    q[3:7] = quat / np.linalg.norm(quat)
    return q


def to_base(q, p_W) -> np.ndarray:
    return quat_matrix(q[3:7]).T @ (np.asarray(p_W, float) - q[0:3])


def noisy_sighting(rng, q, p_W, sigma_of_range, axis_W=None, axis_sigma=math.inf) -> Sighting:
    """The world point seen from base pose q: its base-frame point with isotropic noise σ(range)."""
    p_B = to_base(q, p_W)
    r = float(np.linalg.norm(p_B))
    s = sigma_of_range(r)
    axis_B = None
    if axis_W is not None:
        R = quat_matrix(q[3:7])
        tilt = rng.normal(0.0, axis_sigma, 3) if math.isfinite(axis_sigma) else np.zeros(3)
        axis_B = R.T @ rotvec_matrix(tilt) @ np.asarray(axis_W, float)
    return Sighting(p_B + rng.normal(0.0, s, 3), s * s * np.eye(3), axis_B, axis_sigma, r)


def exact_sighting(q, p_W, sigma) -> Sighting:
    p_B = to_base(q, p_W)
    return Sighting(p_B, sigma**2 * np.eye(3), None, math.inf, float(np.linalg.norm(p_B)))


TARGET = np.array([3.0, 1.0, 0.6])
AXIS = np.array([1.0, 0.0, 0.0])  # into the target's face


def poses_around(rng, target, n, r_lo=1.0, r_hi=4.0):
    """n base poses at ranges r_lo-r_hi from the target, various bearings and yaws."""
    out = []
    for _ in range(n):
        r = rng.uniform(r_lo, r_hi)
        bearing = rng.uniform(-2.0, 2.0)
        pos = target - r * np.array([math.cos(bearing), math.sin(bearing), 0.0])
        pos[2] = 0.55
        out.append(
            pose(
                pos, yaw=bearing + rng.uniform(-0.5, 0.5), roll=rng.normal(0, 0.05), pitch=rng.normal(0, 0.05)
            )
        )
    return out


def sig_fusion(r):
    return 0.005 + 0.005 * r


# 1. fusion accuracy ---------------------------------------------------------------------------


def test_fusion_is_within_its_covariance_and_beats_single_sightings():
    rng = np.random.default_rng(1)
    m = MarkerMap(SPECS, drift=0.0)  # perfect odometry: the sightings' own noise only
    stations = poses_around(rng, TARGET, 5)
    traces, single_errors = [], []
    for i in range(50):
        q = stations[i % len(stations)]
        seen = noisy_sighting(rng, q, TARGET, sig_fusion)
        single_errors.append(np.linalg.norm(q[0:3] + quat_matrix(q[3:7]) @ seen.point_B - TARGET))
        assert 1.0 <= seen.range_m <= 4.0
        if m.add("estop", seen, q, float(i)):
            traces.append(np.trace(m.tracks["estop"].cov_W))
    assert m.refused <= 1 and m.fused + m.refused == 50  # a 99.9 % gate: good sightings pass
    point, _ = m.locate("estop", 50.0, need_axis=False)
    cov = m.tracks["estop"].cov_W
    err = point - TARGET
    assert np.all(np.abs(err) < 3.0 * np.sqrt(np.diag(cov))), (err, np.sqrt(np.diag(cov)))
    assert float(err @ np.linalg.solve(cov, err)) < CHI2_3DOF_999
    assert np.linalg.norm(err) < np.median(single_errors)
    assert np.linalg.norm(err) < 0.5 * np.median(single_errors)  # 50 sightings: ~7× better expected
    # the covariance shrinks with every sighting (no walking between them counts: drift 0)
    assert np.all(np.diff(traces) < 0)
    assert traces[-1] < traces[0] / 20
    # one range recorded per fused sighting
    assert len(m.tracks["estop"].ranges) == m.fused


def test_views_from_two_sides_triangulate_elongated_covariances():
    """Sightings long along their line of sight (3 cm) and tight across it (3 mm), from two bases
    at right angles: each view's covariance turns with its base into the world, and together they
    pin the point in both directions."""
    rng = np.random.default_rng(11)
    m = MarkerMap(SPECS, drift=0.0)
    views = [
        pose(TARGET - np.array([2.0, 0.0, 0.0]), yaw=0.0),
        pose(TARGET - np.array([0.0, 2.0, 0.0]), yaw=math.pi / 2),
    ]
    cov_B = np.diag([0.03, 0.003, 0.003]) ** 2  # base x: the line of sight
    first = None
    for i in range(40):
        q = views[i % 2]
        p_B = to_base(q, TARGET)
        seen = Sighting(p_B + rng.multivariate_normal(np.zeros(3), cov_B), cov_B, None, math.inf, 2.0)
        m.add("estop", seen, q, float(i))
        if first is None:
            first = m.tracks["estop"]
            R = quat_matrix(q[3:7])
            np.testing.assert_allclose(first.point_W, q[0:3] + R @ seen.point_B, atol=1e-12)
            np.testing.assert_allclose(first.cov_W, R @ cov_B @ R.T, atol=1e-15)
            np.testing.assert_allclose(first.base_at_fusion, q[0:3])
    assert m.refused <= 1  # the 99.9 % gate's own false refusals
    track = m.tracks["estop"]
    sd = np.sqrt(np.diag(track.cov_W))
    assert sd[0] < 0.001 and sd[1] < 0.001  # each view's tight direction pins the other's long one
    err = track.point_W - TARGET
    assert float(err @ np.linalg.solve(track.cov_W, err)) < CHI2_3DOF_999


# 2. confirmation ------------------------------------------------------------------------------


@pytest.mark.parametrize("confirm", [1, 3, 5])
def test_locate_waits_for_confirmation(confirm):
    rng = np.random.default_rng(2)
    m = MarkerMap(SPECS, confirm=confirm)
    q = pose([1.0, 1.0, 0.55])
    assert m.locate("estop", 0.0) is None
    assert "not seen" in m.why("estop", 0.0)
    for k in range(1, confirm + 1):
        assert m.add("estop", noisy_sighting(rng, q, TARGET, sig_fusion, AXIS, 0.03), q, float(k))
        got = m.locate("estop", float(k))
        if k < confirm:
            assert got is None
            why = m.why("estop", float(k))
            assert f"seen {k} of the {confirm}" in why
        else:
            assert got is not None
            point, axis = got
            assert np.linalg.norm(point - TARGET) < 0.1
            assert np.linalg.norm(axis - AXIS) < 0.2
            assert m.why("estop", float(k)) == ""
    # a confirmed track is only the one marker's
    assert m.locate("valve", float(confirm)) is None


# 3. the axis ----------------------------------------------------------------------------------


def test_axis_only_from_sightings_that_know_it():
    rng = np.random.default_rng(3)
    m = MarkerMap(SPECS, drift=0.0)
    stations = poses_around(rng, TARGET, 6, 1.0, 3.0)
    for i in range(4):
        q = stations[i]
        assert m.add("estop", noisy_sighting(rng, q, TARGET, sig_fusion), q, float(i))
    assert m.tracks["estop"].axis_W is None
    assert m.locate("estop", 4.0) is None
    assert m.locate("estop", 4.0, need_axis=True) is None
    assert "face's direction" in m.why("estop", 4.0)
    point, axis = m.locate("estop", 4.0, need_axis=False)
    assert axis.shape == (3,) and np.isnan(axis).all()
    assert np.linalg.norm(point - TARGET) < 0.05

    sigma = math.radians(3.0)
    accepted = 0
    for i in range(4, 154):
        q = stations[i % len(stations)]
        accepted += m.add("estop", noisy_sighting(rng, q, TARGET, sig_fusion, AXIS, sigma), q, float(i))
    assert accepted >= 145  # the 99.9 % gate refuses about 1 in 1000 good sightings
    point, axis = m.locate("estop", 154.0)
    assert abs(np.linalg.norm(axis) - 1.0) < 1e-9
    assert math.degrees(math.acos(min(1.0, float(axis @ AXIS)))) < 1.0
    assert m.why("estop", 154.0) == ""


def test_axis_weighting_follows_sigma():
    """A precise axis outweighs a vague one: the fused axis lies near the precise one."""
    m = MarkerMap(SPECS)
    q = pose([0.0, 1.0, 0.6])  # base at the target's side: the axis in base = world axis
    a_precise = AXIS
    a_vague = rotvec_matrix([0.0, 0.0, math.radians(20.0)]) @ AXIS
    p_B = to_base(q, TARGET)
    m.add("estop", Sighting(p_B, 1e-4 * np.eye(3), a_vague, math.radians(20.0), 3.0), q, 0.0)
    m.add("estop", Sighting(p_B, 1e-4 * np.eye(3), a_precise, math.radians(2.0), 3.0), q, 1.0)
    axis = m.tracks["estop"].axis_W
    angle = math.degrees(math.acos(min(1.0, float(axis @ AXIS))))
    assert angle < 1.0  # weights 1/σ²: 100 : 1 → about 0.2°


# 4. stale -------------------------------------------------------------------------------------


def test_stale_track():
    rng = np.random.default_rng(4)
    m = MarkerMap(SPECS, max_age_s=60.0)
    q = pose([1.0, 1.0, 0.55])
    for t in (0.0, 1.0, 2.0):
        m.add("estop", noisy_sighting(rng, q, TARGET, sig_fusion, AXIS, 0.03), q, t)
    assert m.locate("estop", 61.9) is not None
    assert m.locate("estop", 62.0) is not None  # exactly max_age_s old: still usable
    assert m.locate("estop", 62.5) is None
    assert m.locate("estop", 62.5, need_axis=False) is None
    assert "stale" in m.why("estop", 62.5)
    # a new sighting refreshes it
    m.add("estop", noisy_sighting(rng, q, TARGET, sig_fusion, AXIS, 0.03), q, 63.0)
    assert m.locate("estop", 63.0) is not None


# 5. the gate ----------------------------------------------------------------------------------


def test_gate_refuses_an_outlier_and_leaves_the_track():
    rng = np.random.default_rng(5)
    m = MarkerMap(SPECS)
    stations = poses_around(rng, TARGET, 4, 1.0, 3.0)
    for i in range(6):
        q = stations[i % 4]
        m.add("estop", noisy_sighting(rng, q, TARGET, sig_fusion, AXIS, 0.03), q, float(i))
    track = m.tracks["estop"]
    before = (track.point_W.copy(), track.cov_W.copy(), track.axis_W.copy(), track.sightings, track.last_seen)
    fused = m.fused
    q = stations[1]
    off = TARGET + np.array([0.0, 0.5, 0.0])
    assert not m.add("estop", noisy_sighting(rng, q, off, sig_fusion, AXIS, 0.03), q, 6.0)
    assert m.refused == 1 and m.fused == fused
    track = m.tracks["estop"]
    np.testing.assert_array_equal(track.point_W, before[0])
    np.testing.assert_array_equal(track.cov_W, before[1])
    np.testing.assert_array_equal(track.axis_W, before[2])
    assert (track.sightings, track.last_seen) == before[3:]
    assert track.refused_in_a_row == 1
    # a good sighting after it is fused and clears the run of refusals
    assert m.add("estop", noisy_sighting(rng, q, TARGET, sig_fusion, AXIS, 0.03), q, 7.0)
    assert m.tracks["estop"].refused_in_a_row == 0 and m.refused == 1
    # another marker's track is independent
    assert "valve" not in m.tracks


def test_refusals_below_the_limit_keep_the_track():
    m = MarkerMap(SPECS, inconsistent_limit=4)
    q = pose([1.0, 1.0, 0.55])
    for t in range(3):
        m.add("estop", exact_sighting(q, TARGET, 0.005), q, float(t))
    off = TARGET + np.array([0.0, 0.0, 0.3])
    for k in range(3):
        assert not m.add("estop", exact_sighting(q, off, 0.005), q, 3.0 + k)
    assert "estop" in m.tracks and m.refused == 3
    assert not m.add("estop", exact_sighting(q, off, 0.005), q, 6.0)
    assert "estop" not in m.tracks and m.refused == 4
    assert m.locate("estop", 6.0, need_axis=False) is None
    assert "track dropped" in m.why("estop", 6.0)


# 6. wrong intrinsics --------------------------------------------------------------------------


def _wrongly_scaled_sighting(rng, q, target, scale=1.15) -> Sighting:
    """The target seen by a camera at the base origin whose focal length is ``scale`` too long:
    the reported point (and range) is the true one times ``scale``."""
    reported = scale * to_base(q, target)
    r = float(np.linalg.norm(reported))
    s = 0.002 + 0.004 * r
    return Sighting(reported + rng.normal(0.0, s, 3), s * s * np.eye(3), None, math.inf, r)


def test_wrong_focal_length_drops_the_track_with_the_reason():
    """A focal length 15 % too long: ranges 15 % too long. From 4 m to 0.6 m the sightings' world
    position moves with the range; the map refuses them and drops the track, saying why. The
    target then stays blocked: every later sighting, all the way in to 0.6 m, is refused, no
    track is started again and ``locate`` gives nothing, with the same reason."""
    rng = np.random.default_rng(6)
    limit = 4
    m = MarkerMap(SPECS, inconsistent_limit=limit)
    target = np.array([5.0, 0.3, 0.5])
    distances = np.arange(4.0, 0.6 - 1e-9, -0.05)
    assert distances[-1] == pytest.approx(0.6)
    dropped_at, why_at_drop, refused_at_drop, fused_at_drop = None, "", 0, 0
    located_before, located_after, after = [], [], 0
    for i, d in enumerate(distances):
        q = pose([target[0] - d, target[1] + 0.05 * math.sin(i), 0.5], yaw=0.1 * math.cos(i))
        had_track = "estop" in m.tracks
        accepted = m.add("estop", _wrongly_scaled_sighting(rng, q, target), q, float(i))
        got = m.locate("estop", float(i), need_axis=False)
        if dropped_at is None:
            if had_track and "estop" not in m.tracks:  # this sighting dropped the track
                assert not accepted and got is None
                dropped_at, why_at_drop = d, m.why("estop", float(i))
                refused_at_drop, fused_at_drop = m.refused, m.fused
                assert "estop" in m.blocked
            elif got is not None:
                located_before.append(got[0])
            continue
        # after the drop: blocked
        after += 1
        assert not accepted, f"a sighting at {d:.2f} m was fused after the drop"
        assert "estop" not in m.tracks and "estop" in m.blocked
        if got is not None:
            located_after.append((d, got[0]))
        assert m.why("estop", float(i), need_axis=False) == why_at_drop
    assert dropped_at is not None, "the track was never dropped"
    assert after >= 10, f"dropped at {dropped_at:.2f} m: too few sightings after it to test the block"
    assert "intrinsics" in why_at_drop and "tag size" in why_at_drop and "dropped" in why_at_drop
    # every sighting after the drop was refused and counted, none fused
    assert m.refused == refused_at_drop + after and m.fused == fused_at_drop
    assert refused_at_drop >= limit
    # after the drop no locate gave a point
    assert located_after == []
    # at the end (0.6 m): no track, nothing located, the intrinsics reason
    end = float(len(distances) - 1)
    assert "estop" not in m.tracks
    assert m.locate("estop", end, need_axis=False) is None
    assert m.locate("estop", end) is None
    assert m.locate("estop", 1e3, need_axis=False) is None
    for need_axis in (True, False):
        assert "intrinsics" in m.why("estop", end, need_axis=need_axis)
    # before the drop the map did serve the (wrongly scaled) track: one view cannot tell
    assert located_before
    # another target is not blocked
    q = pose([1.0, 1.0, 0.55])
    assert m.add("valve", exact_sighting(q, TARGET, 0.005), q, end)
    assert m.blocked == {"estop"}


def _blocked_map() -> tuple[MarkerMap, np.ndarray, np.ndarray]:
    """A map whose 'estop' track was dropped for 4 inconsistent sightings in a row (blocked)."""
    m = MarkerMap(SPECS, inconsistent_limit=4)
    q = pose([1.0, 1.0, 0.55])
    for t in range(3):
        assert m.add("estop", exact_sighting(q, TARGET, 0.005), q, float(t))
    off = TARGET + np.array([0.0, 0.0, 0.3])
    for k in range(4):
        assert not m.add("estop", exact_sighting(q, off, 0.005), q, 3.0 + k)
    assert "estop" not in m.tracks and "estop" in m.blocked
    return m, q, off


def test_a_blocked_target_refuses_even_consistent_sightings():
    m, q, off = _blocked_map()
    refused, fused = m.refused, m.fused
    # neither the old position nor the new one starts a track: a new track would be as wrong
    for k, p in enumerate((TARGET, off, TARGET)):
        assert not m.add("estop", exact_sighting(q, p, 0.005), q, 7.0 + k)
    assert m.refused == refused + 3 and m.fused == fused
    assert "estop" not in m.tracks
    assert m.locate("estop", 10.0, need_axis=False) is None
    assert "intrinsics" in m.why("estop", 10.0)


def test_forget_clears_the_block():
    m, q, off = _blocked_map()
    assert not m.add("estop", exact_sighting(q, off, 0.005), q, 7.0)  # still blocked
    m.forget("estop")
    assert "estop" not in m.blocked and "estop" not in m.tracks
    assert "not seen" in m.why("estop", 8.0)  # the intrinsics reason went with the block
    refused = m.refused
    # a consistent sighting afterwards starts a new track, at the new sighting
    seen = exact_sighting(q, off, 0.005)
    assert m.add("estop", seen, q, 8.0)
    track = m.tracks["estop"]
    assert track.sightings == 1 and track.refused_in_a_row == 0 and track.ranges == [seen.range_m]
    R = quat_matrix(q[3:7])
    np.testing.assert_allclose(track.point_W, q[0:3] + R @ seen.point_B, atol=1e-12)
    np.testing.assert_allclose(track.point_W, off, atol=1e-12)
    assert "seen 1 of the 3" in m.why("estop", 8.0, need_axis=False)
    for t in (9.0, 10.0):
        assert m.add("estop", exact_sighting(q, off, 0.005), q, t)
    assert m.refused == refused
    point, _ = m.locate("estop", 10.0, need_axis=False)
    np.testing.assert_allclose(point, off, atol=1e-9)
    assert m.why("estop", 10.0, need_axis=False) == ""
    # forgetting a target that has no track, or is not blocked, is harmless
    m.forget("valve")
    m.forget("valve")
    assert "estop" in m.tracks


def test_why_without_the_axis():
    """``why(..., need_axis=False)`` answers for ``locate(..., need_axis=False)``: a confirmed track
    with no axis is usable for its position, so there is nothing to explain."""
    m = MarkerMap(SPECS, confirm=3)
    q = pose([1.0, 1.0, 0.55])
    for t in range(2):
        assert m.add("estop", exact_sighting(q, TARGET, 0.005), q, float(t))
    # not confirmed yet: the same reason either way
    for need_axis in (True, False):
        assert "seen 2 of the 3" in m.why("estop", 1.0, need_axis=need_axis)
    assert m.add("estop", exact_sighting(q, TARGET, 0.005), q, 2.0)
    assert m.tracks["estop"].axis_W is None
    assert m.why("estop", 2.0, need_axis=False) == ""
    assert m.locate("estop", 2.0, need_axis=False) is not None
    assert "face's direction" in m.why("estop", 2.0)  # need_axis defaults to True
    assert "face's direction" in m.why("estop", 2.0, need_axis=True)
    assert m.locate("estop", 2.0) is None
    # stale: a reason with or without the axis
    assert "stale" in m.why("estop", 100.0, need_axis=False)
    assert m.locate("estop", 100.0, need_axis=False) is None
    # and a target never seen
    assert "not seen" in m.why("valve", 2.0, need_axis=False)


# 7. carried while walking ---------------------------------------------------------------------


def _confirmed_tight_track(drift=0.02):
    m = MarkerMap(SPECS, drift=drift)
    q0 = pose([1.0, 1.0, 0.55])
    for t in range(10):
        assert m.add("estop", exact_sighting(q0, TARGET, 0.003), q0, float(t))
    return m, q0


def test_drift_lets_a_carried_track_accept_a_shifted_sighting():
    off = TARGET + np.array([0.0, 0.04, 0.0])  # 4 cm: within 2 % of 3 m (6 cm)
    # walked 3 m since the last fusion: accepted
    m, q0 = _confirmed_tight_track()
    q1 = pose(q0[0:3] + np.array([0.0, -3.0, 0.0]), yaw=0.7)
    assert m.add("estop", exact_sighting(q1, off, 0.003), q1, 10.0)
    assert m.refused == 0
    # the fused point moved most of the way to the new sighting: the carried track was the vaguer
    assert m.tracks["estop"].point_W[1] - TARGET[1] > 0.03
    # not walked: the same 4 cm is refused
    m, q0 = _confirmed_tight_track()
    assert not m.add("estop", exact_sighting(q0, off, 0.003), q0, 10.0)
    assert m.refused == 1
    # and walked 3 m with perfect odometry (drift 0): refused too
    m, q0 = _confirmed_tight_track(drift=0.0)
    q1 = pose(q0[0:3] + np.array([0.0, -3.0, 0.0]), yaw=0.7)
    assert not m.add("estop", exact_sighting(q1, off, 0.003), q1, 10.0)


def test_a_carried_track_still_refuses_beyond_its_drift():
    m, q0 = _confirmed_tight_track()
    q1 = pose(q0[0:3] + np.array([0.0, -3.0, 0.0]))
    far = TARGET + np.array([0.0, 0.3, 0.0])  # 30 cm: 5σ of a 6 cm drift
    assert not m.add("estop", exact_sighting(q1, far, 0.003), q1, 10.0)


# 8. bad input ---------------------------------------------------------------------------------


def test_unknown_marker_is_named():
    m = MarkerMap(SPECS)
    q = pose([0.0, 0.0, 0.5])
    with pytest.raises(ValueError, match="door_handle"):
        m.add("door_handle", exact_sighting(q, TARGET, 0.01), q, 0.0)
    assert m.tracks == {} and m.fused == 0


def test_shared_tag_id_is_refused():
    with pytest.raises(ValueError, match="tag id"):
        MarkerMap({"a": MarkerSpec(3, 0.1), "b": MarkerSpec(3, 0.2)})


@pytest.mark.parametrize(
    "args",
    [
        (600, 0.16),
        (587, 0.16),
        (-1, 0.16),
        (3, 0.0),
        (3, 5.0),
        (3, float("nan")),
        (3, 0.16, (0.0, float("nan"), 0.0)),
        (3, 0.16, (0.0, float("inf"), 0.0)),
        (3, 0.16, (0.0, 0.0)),
    ],
)
def test_bad_marker_spec(args):
    with pytest.raises(ValueError):
        MarkerSpec(*args)


def test_good_marker_spec_edges():
    MarkerSpec(0, 0.01)
    MarkerSpec(586, 2.0, (0.1, -0.2, 0.0))


# 9. a tag's sighting --------------------------------------------------------------------------


def _detection(normal_known: bool, rng) -> TagDetection:
    R_B = rotvec_matrix(rng.normal(0.0, 1.5, 3))
    A = rng.normal(size=(6, 6))
    scale = np.diag([0.003, 0.002, 0.004, 0.04, 0.06, 0.02])  # [m], [rad]
    cov = scale @ (A @ A.T / 6 + 0.3 * np.eye(6)) @ scale  # SPD, with position-rotation cross terms
    return TagDetection(
        tag_id=7,
        p_B=np.array([1.8, -0.3, 0.2]),
        R_B=R_B,
        covariance=cov,
        range_m=1.84,
        reprojection_px=0.1,
        corners_px=np.array([[300.0, 200.0], [340.0, 200.0], [340.0, 240.0], [300.0, 240.0]]),
        normal_sigma_rad=0.05,
        normal_known=normal_known,
    )


def _floor(det) -> float:
    """The sighting's variance floor [m²] (each axis) at the detection's range."""
    return (FLOOR_M + FLOOR_PER_M * det.range_m) ** 2


def test_sighting_of_tag_point_and_axis():
    rng = np.random.default_rng(9)
    spec = MarkerSpec(7, 0.16, (0.12, -0.05, 0.02))
    det = _detection(True, rng)
    s = sighting_of_tag(spec, det)
    np.testing.assert_allclose(s.point_B, det.p_B + det.R_B @ np.array(spec.target_T), atol=1e-12)
    np.testing.assert_allclose(s.axis_B, -det.R_B[:, 2], atol=1e-12)
    assert s.axis_sigma_rad == 0.05 and s.range_m == 1.84
    det_u = dataclasses.replace(det, normal_known=False)
    s_u = sighting_of_tag(spec, det_u)
    assert s_u.axis_B is None and s_u.axis_sigma_rad == math.inf
    np.testing.assert_allclose(s_u.point_B, s.point_B)
    # a target at the tag's centre: the point is the tag's, its covariance the position block
    # plus the floor
    s0 = sighting_of_tag(MarkerSpec(7, 0.16), det)
    np.testing.assert_allclose(s0.point_B, det.p_B)
    np.testing.assert_allclose(s0.cov_B, det.covariance[0:3, 0:3] + _floor(det) * np.eye(3))
    # a floor σ of FLOOR_M + FLOOR_PER_M · range on each axis: it grows with the range
    far_det = dataclasses.replace(det, range_m=4.0)
    far = sighting_of_tag(MarkerSpec(7, 0.16), far_det)
    assert far.range_m == 4.0
    np.testing.assert_allclose(far.cov_B - s0.cov_B, (_floor(far_det) - _floor(det)) * np.eye(3), atol=1e-15)
    assert _floor(far_det) > _floor(det) > 0.0


def test_sighting_of_tag_covariance_matches_monte_carlo():
    """The detection's covariance is over (position, rotation vector in base axes): a pose
    perturbation (dp, dθ) is p_B + dp, exp([dθ]×) R_B. The target's point under it has the
    sighting's covariance (less the sighting's floor, checked above)."""
    rng = np.random.default_rng(10)
    spec = MarkerSpec(7, 0.16, (0.15, -0.06, 0.03))
    det = _detection(True, rng)
    s = sighting_of_tag(spec, det)
    propagated = s.cov_B - _floor(det) * np.eye(3)
    n = 20000
    X = rng.multivariate_normal(np.zeros(6), det.covariance, size=n)
    T = np.asarray(spec.target_T)
    dR = rotvec_matrices(X[:, 3:6])
    pts = det.p_B + X[:, 0:3] + np.einsum("nij,j->ni", dR @ det.R_B, T)
    emp = np.cov(pts.T)
    rel = np.linalg.norm(emp - propagated) / np.linalg.norm(propagated)
    assert rel < 0.15, rel
    np.testing.assert_allclose(np.diag(emp), np.diag(propagated), rtol=0.15)
    # the mean: the point, up to the rotation's second-order shift (|offset| E[dθ²]/2 < 1 mm)
    np.testing.assert_allclose(pts.mean(axis=0), s.point_B, atol=1e-3)
    # the test can tell the conventions apart: the perturbation in the tag's axes, R_B exp([dθ]×),
    # gives another covariance
    pts_tag = det.p_B + X[:, 0:3] + np.einsum("nij,j->ni", det.R_B @ dR, T)
    rel_tag = np.linalg.norm(np.cov(pts_tag.T) - propagated) / np.linalg.norm(propagated)
    assert rel_tag > 0.2, rel_tag
    # and the rotation part matters here (not just the position block)
    assert np.linalg.norm(propagated - det.covariance[0:3, 0:3]) / np.linalg.norm(propagated) > 0.3
