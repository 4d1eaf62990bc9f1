"""Online friction estimation (pronghorn.estimation.friction) on synthetic NumPy data, no simulator."""

import numpy as np
import pytest

from pronghorn.estimation.friction import FrictionEstimator, FrictionParams, holding_reference, slip_onset

RATE = 400.0
DT = 1.0 / RATE
LEGS = ["LF", "RF", "LH", "RH"]
FEET_XY = np.array([[0.3, 0.2, 0.0], [0.3, -0.2, 0.0], [-0.3, 0.2, 0.0], [-0.3, -0.2, 0.0]])
NORMAL_N = 120.0


def _forces(ratios):
    """λ* rows: NORMAL_N along +z, a tangential ratio·NORMAL_N along +x per foot."""
    f = np.zeros((len(ratios), 3))
    f[:, 2] = NORMAL_N
    f[:, 0] = np.asarray(ratios) * NORMAL_N
    return f


def _stand(est, t0=0.0):
    """All four feet touch down at t0."""
    for k in range(len(LEGS)):
        est.touchdown(k, t0, FEET_XY[k])


def _tick(est, t, ratios, vel):
    est.update(t, [True] * 4, _forces(ratios), np.tile([0.0, 0.0, 1.0], (4, 1)), vel)


def test_holding_reference_majority_and_fallbacks():
    """The mean of the agreeing majority (one outlier ignored); zeros with 2 feet or a 2/2 split."""
    rng = np.random.default_rng(1)
    v0 = np.array([0.12, -0.05, 0.02])
    vel = v0 + rng.normal(0.0, 0.005, (4, 3))
    vel[2] = v0 + [0.3, 0.0, 0.0]  # one foot slides along x
    np.testing.assert_allclose(holding_reference(vel, 0.05), v0, atol=1e-2)
    # the outlier must not be averaged in (it would move x by ~0.075)
    assert abs(holding_reference(vel, 0.05)[0] - v0[0]) < 1e-2
    np.testing.assert_array_equal(holding_reference(vel[:2], 0.05), np.zeros(3))
    split = np.array([[0.0, 0, 0], [0.001, 0, 0], [0.5, 0, 0], [0.501, 0, 0]])
    np.testing.assert_array_equal(holding_reference(split, 0.05), np.zeros(3))


@pytest.mark.parametrize("mu", [0.1, 0.2, 0.3])
def test_slip_onset_recovers_mu_from_model_data(mu):
    """Speeds made by the Coulomb model itself (+0.015 floor, σ 0.005 noise) give μ within 0.02."""
    alpha, ticks = 0.3, 80
    ratios = np.linspace(0.05, 0.35, ticks)
    drive = np.cumsum(np.maximum(ratios - mu, 0.0))
    ema, acc = np.empty(ticks), 0.0
    for j in range(ticks):
        acc += alpha * (drive[j] - acc)
        ema[j] = acc
    beta = 0.3 / ema[-1]  # the foot reaches 0.3 m/s at the window's end
    rng = np.random.default_rng(int(mu * 100))
    speeds = beta * ema + 0.015 + rng.normal(0.0, 0.005, ticks)
    est = slip_onset(ratios, speeds, alpha, floor=0.03)
    assert abs(est - mu) < 0.02, f"slip_onset {est:.4f} vs true μ {mu}"


def test_slip_onset_below_floor_returns_floor():
    """Ratios that never reach the floor: the floor (no fit, no error)."""
    ratios = np.linspace(0.005, 0.02, 40)
    speeds = np.linspace(0.0, 0.2, 40)
    est = slip_onset(ratios, speeds, 0.3, floor=0.03)
    assert np.isfinite(est) and est >= 0.03
    assert est == pytest.approx(0.03)


def test_estimator_detects_one_slip_and_reads_mu():
    """A foot loaded past μ = 0.2 slides: one event on it, soon after, reading ≈ 0.2; others at the prior.

    Foot 0's ratio ramps 0 → 0.4 over 0.1–0.4 s; once it exceeds μ its true velocity along x is
    GAIN·∫(r − μ)dt (≈ 0.3 m/s at 0.4 s). Slip start: the first tick its true speed exceeds the
    module's own ``slip_speed`` (0.05 m/s); detection must follow within 0.05 s.
    """
    mu_true, gain = 0.2, 20.0
    params = FrictionParams()
    est = FrictionEstimator(LEGS, params)
    _stand(est)
    rng = np.random.default_rng(7)
    v0, t_start, t_cross = 0.0, None, None
    for i in range(int(round(0.4 * RATE)) + 1):
        t = i * DT
        r0 = float(np.clip((t - 0.1) / 0.3, 0.0, 1.0) * 0.4)
        ratios = [r0, 0.05, 0.05, 0.05]
        vel = np.zeros((4, 3))
        vel[1:] = rng.normal(0.0, 0.01, (3, 3))
        v0 += gain * max(r0 - mu_true, 0.0) * DT
        vel[0, 0] = v0
        if t_start is None and v0 > 0.01:
            t_start = t
        if t_cross is None and v0 > params.slip_speed:
            t_cross = t
        _tick(est, t, ratios, vel)
    assert 0.25 < v0 < 0.35  # the synthetic slide is as intended
    events = est.slip_events
    assert len(events) == 1, events
    t_det, foot, mu_read, probing = events[0]
    assert foot == "LF" and not probing
    assert t_cross <= t_det <= t_cross + 0.05, (t_start, t_cross, t_det)
    assert abs(est.estimate - mu_true) < 0.05, (est.estimate, mu_read, t_start, t_cross, t_det)
    assert est.estimate == est.foot_mu(0)
    for k in (1, 2, 3):
        assert est.foot_mu(k) == params.prior


def _slide(est, sink_deg, until=0.5, flat_after=None):
    """Foot 0 loaded past μ 0.2 by a ratio ramping 0 → 0.4 over 0.1-0.4 s, probed from 0.05 s.

    It slides at ``sink_deg`` down out of its contact plane (GAIN·∫(r − μ)dt), flat from
    ``flat_after`` on; the other feet hold.
    """
    est.start_probe(0, 0.05, np.array([1.0, 0.0, 0.0]))
    v0 = 0.0
    for i in range(int(round(until * RATE)) + 1):
        t = i * DT
        r0 = float(np.clip((t - 0.1) / 0.3, 0.0, 1.0) * 0.4)
        v0 += 20.0 * max(r0 - 0.2, 0.0) * DT
        deg = 0.0 if flat_after is not None and t >= flat_after else sink_deg
        vel = np.zeros((4, 3))
        vel[0] = v0 * np.array([np.cos(np.radians(deg)), 0.0, -np.sin(np.radians(deg))])
        _tick(est, t, [r0, 0.05, 0.05, 0.05], vel)


@pytest.mark.parametrize("sink_deg", [0.0, 5.0, 9.0, 14.0, 20.0, 30.0, -30.0, -40.0, -50.0, -60.0])
def test_a_slide_out_of_its_plane_is_not_read_as_friction(sink_deg):
    """The ramped load past μ = 0.2, the foot moving at ``sink_deg`` down out of its contact plane.

    Sinking up to 11° (``off_plane``: tan 11° = 0.2), or rising up to 45° (``off_plane_rise``), it
    is a slip on its surface and reads μ; sinking steeper it slides along another surface (off
    the rim of its own), rising steeper it leaves the ground: the slip is recorded, its probe
    ends, and the estimate stays at the prior, also 0.1 s on, when a ratchet would have acted.
    """
    params = FrictionParams()
    est = FrictionEstimator(LEGS, params)
    _stand(est)
    _slide(est, sink_deg)
    assert not est.probing(0)
    slope = np.tan(np.radians(sink_deg))
    if -params.off_plane_rise < slope < params.off_plane:
        assert [e[1] for e in est.slip_events][:1] == ["LF"] and not est.off_plane_events
        assert abs(est.slip_events[0][2] - 0.2) < 0.05, est.slip_events
    else:
        assert not est.slip_events and [e[1] for e in est.off_plane_events] == ["LF"]
        assert est.estimate == params.prior  # nothing learnt, and no ratchet on the sliding foot


def test_a_slide_back_in_its_plane_after_sliding_out_of_it_is_read():
    """Sinking at 30° until 0.42 s, then sliding on flat without stopping: read as a slip then."""
    est = FrictionEstimator(LEGS, FrictionParams())
    _stand(est)
    _slide(est, 30.0, flat_after=0.42)
    assert [e[1] for e in est.off_plane_events] == ["LF"] and est.off_plane_events[0][0] < 0.42
    assert [e[1] for e in est.slip_events][:1] == ["LF"] and est.slip_events[0][0] > 0.42
    assert est.estimate < FrictionParams().prior


def test_an_in_plane_slide_is_read_through_the_noise():
    """σ 0.03 m/s of velocity noise per axis (the no-false-alarm test's) on a flat slide: it is read
    as a slip on 50 of 50 trials (within 0.06 of μ: the onset fit's spread under this noise).
    Judged on its detection's tick, a few go out of the plane first (10 of 200, measured); those
    are read once they slide on in it."""
    rng = np.random.default_rng(11)
    params = FrictionParams()
    for _ in range(50):
        est = FrictionEstimator(LEGS, params)
        _stand(est)
        v0 = 0.0
        for i in range(int(round(0.45 * RATE)) + 1):
            t = i * DT
            r0 = float(np.clip((t - 0.1) / 0.3, 0.0, 1.0) * 0.4)
            v0 += 20.0 * max(r0 - 0.2, 0.0) * DT
            vel = rng.normal(0.0, 0.03, (4, 3))
            vel[0, 0] += v0
            _tick(est, t, [r0, 0.05, 0.05, 0.05], vel)
        assert est.slip_events and abs(est.slip_events[0][2] - 0.2) <= 0.06, est.slip_events
        assert len(est.off_plane_events) <= 1


def test_no_false_alarm_on_encoder_noise():
    """20 s of four holding feet with σ 0.03 m/s velocity noise per axis: no slip, estimate = prior."""
    params = FrictionParams()
    est = FrictionEstimator(LEGS, params)
    _stand(est)
    rng = np.random.default_rng(3)
    ratios = [0.1] * 4
    for i in range(int(20.0 * RATE)):
        _tick(est, i * DT, ratios, rng.normal(0.0, 0.03, (4, 3)))
    assert len(est.slip_events) == 0, f"{len(est.slip_events)} false alarms: {est.slip_events[:5]}"
    assert est.estimate == params.prior


def test_bad_input_rejected():
    """Inconsistent params, a non-finite bound and a zero probe direction raise ValueError."""
    with pytest.raises(ValueError):
        FrictionParams(floor=0.7).validate()
    bad_params = (dict(probe_ratio=0.7), dict(ratchet=1.0), dict(clear_radius=0.0), dict(rate_hz=5.0))
    for bad in (*bad_params, dict(off_plane=0.0)):
        with pytest.raises(ValueError, match="friction: "):
            FrictionParams(**bad).validate()
    est = FrictionEstimator(LEGS, upper=0.5)
    with pytest.raises(ValueError):
        est.set_upper(float("nan"))
    assert est.upper == 0.5
    _stand(est)
    with pytest.raises(ValueError):
        est.start_probe(0, 0.0, np.zeros(3))
    assert not est.probing(0)


def test_probe_ramp_force_and_hold_ends_it():
    """The probe's level rises linearly to probe_ratio; its force is 2·level·N along the direction;
    a foot holding the full probe_ratio at rest ends the probe and keeps the prior."""
    params = FrictionParams()
    est = FrictionEstimator(LEGS, params)
    _stand(est)
    still = np.zeros((4, 3))
    t = 0.0
    while t < 2 * params.settle_s:  # past settle, holding a small ratio
        _tick(est, t, [0.05] * 4, still)
        t += DT
    t0 = t
    est.start_probe(0, t0, [1.0, 0.0, 0.0])
    assert est.probing(0)
    half = t0 + params.probe_s / 2
    assert est.probe_level(0, half) == pytest.approx(params.probe_ratio / 2)
    f = est.probe_force(0, half, NORMAL_N)
    np.testing.assert_allclose(f, [2.0 * params.probe_ratio / 2 * NORMAL_N, 0.0, 0.0])
    # holding less than the top does not end it
    for _ in range(10):
        _tick(est, t, [0.1, 0.05, 0.05, 0.05], still)
        assert est.probe_force(0, t, NORMAL_N) is not None
        t += DT
    assert est.probing(0)
    for _ in range(30):  # the controller calls probe_force every tick (a hold counts after 30 ms)
        _tick(est, t, [params.probe_ratio + 0.02, 0.05, 0.05, 0.05], still)
        est.probe_force(0, t, NORMAL_N)
        t += DT
    assert not est.probing(0)
    assert t - t0 < params.probe_s  # ended by the hold, not the 1.5·probe_s timeout
    assert est.foot_mu(0) == params.prior
    assert est.slip_events == []


@pytest.mark.parametrize("slide", ["slowing", "steady", "speeding"])
def test_only_a_slide_that_speeds_up_lowers_the_estimate_again(slide):
    """After a slip read at ≈ 0.2, λ*'s ratio drops to 0.02 while the foot still slides.

    Slowing down or going on at its speed (friction may be stopping it: μ above the ratio), the
    estimate stays at the slip's reading; speeding up (2 m/s², Coulomb: μ below the ratio), it goes
    down to the ratchet's fraction of the ratio.
    """
    mu_true, gain = 0.2, 20.0
    params = FrictionParams()
    est = FrictionEstimator(LEGS, params)
    _stand(est)
    v0, t = 0.0, 0.0
    for i in range(int(round(0.4 * RATE)) + 1):  # the slip of test_estimator_detects_one_slip_and_reads_mu
        t = i * DT
        r0 = float(np.clip((t - 0.1) / 0.3, 0.0, 1.0) * 0.4)
        v0 += gain * max(r0 - mu_true, 0.0) * DT
        vel = np.zeros((4, 3))
        vel[0, 0] = v0
        _tick(est, t, [r0, 0.05, 0.05, 0.05], vel)
    assert len(est.slip_events) == 1
    read = est.foot_mu(0)
    assert abs(read - mu_true) < 0.05
    for i in range(1, int(round(0.3 * RATE))):  # λ* ratio 0.02, the foot still sliding
        s = i * DT
        v = {"slowing": v0 * np.exp(-s / 0.1), "steady": v0, "speeding": v0 + 2.0 * s}[slide]
        vel = np.zeros((4, 3))
        vel[0, 0] = v
        _tick(est, t + s, [0.02, 0.05, 0.05, 0.05], vel)
    if slide == "speeding":
        assert est.foot_mu(0) <= params.ratchet * 0.02 + params.floor
    else:
        assert est.foot_mu(0) == pytest.approx(read)


@pytest.mark.parametrize("gap_s", [0.0025, 5.0])
def test_no_slip_is_read_across_a_gap_in_the_updates(gap_s):
    """Four feet hold, the updates stop for ``gap_s`` (the planner paused for teleoperation), then
    a 10 ms jolt at 0.15 m/s: no slip, whatever the gap (integrated over 5 s it read as one at the
    ratio held). A real slide afterwards is still found."""
    est = FrictionEstimator(LEGS, FrictionParams())
    _stand(est)
    rng = np.random.default_rng(0)
    t = 0.0
    for i in range(int(RATE)):
        t = i * DT
        _tick(est, t, [0.1] * 4, rng.normal(0.0, 0.005, (4, 3)))
    t += gap_s
    for i in range(40):
        vel = rng.normal(0.0, 0.005, (4, 3))
        if i < 4:
            vel[0] = [0.15, 0.0, 0.0]
        _tick(est, t + i * DT, [0.1] * 4, vel)
    assert est.slip_events == [] and est.estimate == FrictionParams().prior
    t += 40 * DT
    for i in range(40):  # then the foot slides on at 0.2 m/s
        vel = rng.normal(0.0, 0.005, (4, 3))
        vel[0] = [0.2, 0.0, 0.0]
        _tick(est, t + i * DT, [0.1] * 4, vel)
    assert [e[1] for e in est.slip_events] == ["LF"]
