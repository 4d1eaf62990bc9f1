"""Every registered scenario starts, steps and stays finite; the paper's evaluations meet their targets."""

import json
import subprocess
import sys

import numpy as np
import pytest

from pronghorn.runner import RunConfig, run
from pronghorn.scenarios import scenario_names


@pytest.mark.parametrize("name", scenario_names())
def test_every_scenario_starts_and_stays_finite(name):
    result = run(RunConfig(name, duration=0.1))
    assert np.all(np.isfinite(result.ctx.series("tau")))
    assert result.document["timing"]["tick_us_median"] > 0


def test_stand_recovers_from_a_100n_push():
    doc = run(RunConfig("stand", overrides=[("stand.push_n", "100"), ("stand.push_s", "0.2")])).document
    assert doc["success"] and not doc["fell"]
    assert doc["metrics"]["recovery_time_s"] <= 2.0


def test_circle_shortened_meets_the_paper_targets():
    doc = run(RunConfig("circle", overrides=[("circle.laps", "1")])).document
    m = doc["metrics"]
    assert doc["success"], m
    assert max(m["foot_pos_err_max_m"].values()) <= 0.005
    assert m["foot_rot_err_max_rad"]["roll"] <= 0.02 and m["foot_rot_err_max_rad"]["pitch"] <= 0.02
    assert m["foot_rot_err_max_rad"]["yaw"] > max(
        m["foot_rot_err_max_rad"]["roll"], m["foot_rot_err_max_rad"]["pitch"]
    )
    assert m["base_pos_err_rms_m"] <= 0.010
    assert m["qp_failures"] == 0


def test_circle_at_1khz():
    doc = run(RunConfig("circle", control_rate=1000.0, overrides=[("circle.laps", "1")])).document
    assert doc["success"], doc["metrics"]


def test_prong_rank9_rotations_about_one_prong():
    doc = run(RunConfig("prong")).document
    m = doc["metrics"]
    assert doc["success"], m
    assert m["contact_rank"] == 9
    assert max(m["base_rot_err_rms_rad"].values()) <= 0.02
    assert m["fore_feet_pos_err_max_m"] <= 0.010 and m["prong_slip_max_m"] <= 0.005
    assert m["qp_failures"] == 0 and m["pyramid_violation_max_n"] <= 1e-6
    assert min(m["base_rot_excursion_rad"].values()) >= 0.1


def test_prong2_rank11_pitch_about_the_prong_axis():
    doc = run(RunConfig("prong2", overrides=[("prong2.cycles", "1")])).document
    m = doc["metrics"]
    assert doc["success"], m
    assert m["contact_rank"] == 11
    assert max(m["base_rot_err_rms_rad"].values()) <= 0.02
    assert m["fore_feet_pos_err_max_m"] <= 0.010 and m["prong_slip_max_m"] <= 0.005
    assert m["qp_failures"] == 0
    assert m["base_rot_excursion_rad"]["pitch"] >= 0.1


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "pronghorn.cli", *args], capture_output=True, text=True)


def test_cli_bad_usage_exits_2_with_one_line():
    p = _cli("run", "nope")
    assert p.returncode == 2 and "unknown scenario 'nope'" in p.stderr and "Traceback" not in p.stderr
    p = _cli("run", "stand", "--set", "stand.bogus=1")
    assert p.returncode == 2 and "valid:" in p.stderr and "stand.push_n" in p.stderr
    p = _cli("run", "stand", "--set", "stand.push_n=abc")
    assert p.returncode == 2 and "bad value" in p.stderr
    p = _cli("run", "trot", "--set", "trot.speed=0")  # was a ZeroDivisionError's traceback
    assert p.returncode == 2 and "trot.speed must be > 0" in p.stderr and "Traceback" not in p.stderr


def test_cli_metrics_file_contract(tmp_path):
    out = tmp_path / "m.json"
    p = _cli("run", "stand", "--duration", "3.5", "--metrics", str(out))
    assert p.returncode == 0, p.stderr
    doc = json.loads(out.read_text())
    for key in ("scenario", "robot", "success", "fell", "sim_time_s", "control_rate_hz", "timing", "metrics"):
        assert key in doc
    assert set(doc["timing"]) >= {"tick_us_median", "tick_us_p99", "real_time_factor"}


def _locomotion_targets(doc, distance):
    """Issue 3's targets, computed from the run (EKF in the loop; the true state for metrics)."""
    m = doc["metrics"]
    assert doc["success"] and not doc["fell"], m
    assert m["estimator_in_loop"]
    assert m["distance_m"] >= distance - max(0.05, 0.05 * distance)
    assert m["max_stance_slip_m"] <= 0.02
    assert m["est_pos_drift_m"] <= 0.05 * m["distance_m"]
    assert m["est_rot_err_max_rad"] <= np.deg2rad(2.0)
    assert m["qp_failures"] == 0
    return m


def test_walk_shortened_meets_the_locomotion_targets():
    doc = run(RunConfig("walk", overrides=[("walk.distance", "0.6")])).document
    m = _locomotion_targets(doc, 0.6)
    assert m["mu_est_min"] >= 0.5  # dry ground (μ 0.8): no false alarm of slippery ground
    assert m["footholds_lost"] == 0 and m["footholds_off_bends"] == 0  # flat: no foothold gives way


def test_trot_shortened_and_turn_in_place_with_the_estimator_in_the_loop():
    doc = run(RunConfig("trot", overrides=[("trot.distance", "1.5")])).document
    m = _locomotion_targets(doc, 1.5)
    assert m["mu_est_min"] >= 0.5  # dry ground (μ 0.8): no false alarm of slippery ground
    assert abs(m["yaw_err_rad"]) <= np.deg2rad(5.0)
    # the torso stays level: on two feet the hierarchy runs on what the joints can produce (the
    # least-squares torque before rolled it 0.61 rad at 0.5 m/s)
    assert m["max_base_tilt_rad"] <= 0.1


def test_slope_shortened_climbs_onto_the_platform():
    # a 20° ramp 0.6 m long (0.21 m rise) from 0.5 m ahead
    overrides = [("slope.start", "0.5"), ("slope.length", "0.6")]
    doc = run(RunConfig("slope", overrides=overrides)).document
    m = _locomotion_targets(doc, 0.5 + 0.6 * np.cos(np.deg2rad(20)) + 0.6)
    assert m["climbed"]
    # the hind feet had the fore feet's footholds beyond the crest: one kept off it
    assert m["footholds_off_bends"] >= 1 and m["footholds_lost"] == 0


def test_haptic_shortened_meets_the_issue_targets():
    doc = run(
        RunConfig("haptic", overrides=[("haptic.hold_s", "1.6"), ("haptic.approach_s", "1.2")])
    ).document
    m = doc["metrics"]
    assert doc["success"] and not doc["fell"], m
    # the force the operator feels (the momentum observer's since issue 20), per sample over the
    # steady contact; eq. 12's own figure is reported beside it (force_est_err_rel)
    assert m["force_fed_err_rel"] <= 0.15 and m["steady_contact_s"] >= 1.0
    assert m["device_saturated_below_limit_ticks"] == 0
    assert m["max_device_force_n"] <= m["device_limit_n"]
    assert m["back_to_stand"] and m["qp_failures"] == 0 and m["body_contacts"] == 0


# issue 20's button heights (0.35 m in make results' grid: docs/results_estop.md), and at 0.30 m
# the seeds that stopped the approach walk as no other did: seed 1's last foot touched down on
# the tick before the stand, whose bound on its load stayed at 0 N (the robot slid 5 cm on three
# legs), and seed 7's hind foot lifted one tick before the stop, for a foothold 19 cm ahead
@pytest.mark.parametrize(
    ("height", "seed"), [("0.30", 0), ("0.40", 0), ("0.45", 0), ("0.50", 0), ("0.30", 1), ("0.30", 7)]
)
def test_estop_crosses_the_stretched_knee_and_presses_the_button(height, seed):
    doc = run(RunConfig("estop", overrides=[("estop.height", height)], seed=seed)).document
    m = doc["metrics"]
    assert doc["success"] and not doc["fell"], m
    assert m["button_pressed"] and m["max_button_travel_m"] >= 0.010
    # through the singular leg to the knee's other side and back, with bounded torque steps
    assert m["knee_crossings"] == 2 and m["leg_sigma_min_ratio"] <= 0.02
    assert m["crossing_torque_step_nm"] <= m["torque_step_limit_nm"] == 20.0
    assert m["qp_failures"] == 0 and m["back_to_stand"]
    assert m["max_device_force_n"] <= m["device_limit_n"]
    # issue 20: the force fed back is the momentum observer's, against the simulated contact force
    # over every sample above 5 N, after the feedback's filter; eq. 12 beside it
    assert m["force_samples"] >= 800
    assert m["feedback_err_rel"] <= 0.15 and m["feedback_err_mean_rel"] <= 0.05, m
    assert m["feedback_err_rel"] < m["eq12_err_rel"]
    assert m["device_saturated_below_limit_ticks"] == 0
    # the force-limited press: at most 40 N on the panel for a button that latches at 16 N
    assert m["max_foot_force_n"] <= 40.0
    # the stance chosen for the press (a move only where the default leaves the leg's range)
    assert m["press_stance_note"] == ""
    moved = [m[f"press_stance_{k}_m"] for k in "xyz"]
    assert (moved == [0.0, 0.0, 0.0]) == (height in ("0.30", "0.40")), moved


def test_push_box_lies_down_pushes_the_box_away_and_stands_up():
    doc = run(RunConfig("push_box")).document
    m = doc["metrics"]
    assert doc["success"] and not doc["fell"], m
    assert m["box_displacement_m"] >= 0.3 and m["lay_down"] and m["stood_up"]
    assert m["qp_failures"] == 0 and m["body_contacts"] == 0 and m["prong_slip_max_m"] <= 0.005
