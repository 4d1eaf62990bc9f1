"""Issue 17's friction targets, shortened: the robot finds the ice's friction itself.

The controller's μ is never set (the bridge's ``controller_mu``, the operator's bound, stays at the
controller's default 0.6). Full figures (seeds 0-9, the whole bridge) are ``make results``'.
"""

from __future__ import annotations

import numpy as np
import pytest

from pronghorn.runner import RunConfig, run

SHORT_BRIDGE = [("bridge.start", "0.5"), ("bridge.length", "0.8")]


def _crossed_finding_the_ice(doc, ice: float) -> dict:
    m = doc["metrics"]
    assert doc["success"] and not doc["fell"] and m["crossed"], m
    assert m["controller_mu"] == pytest.approx(0.6)  # never set: the controller's default
    assert m["max_stance_slip_m"] <= 0.02
    assert m["mu_est_min_before_ice"] >= 0.5
    assert m["mu_est_min"] < ice + 0.05  # it did find the ice
    assert m["qp_failures"] == 0
    return m


def test_bridge_shortened_finds_the_ice_and_crosses():
    """Ice at μ 0.2: crossed, no fall, stance slip ≤ 2 cm, the estimate within ±0.05 of the ice's
    μ 1 s after the first foot stands on it, and never under 0.5 on the start deck before."""
    doc = run(RunConfig("bridge", overrides=SHORT_BRIDGE)).document
    m = _crossed_finding_the_ice(doc, 0.2)
    assert m["mu_est_err_at_1s"] <= 0.05, m["mu_est_at_1s"]


def test_bridge_at_mu_0_1_crosses():
    """Ice at μ 0.1, the whole bridge: crossed, no fall, stance slip ≤ 2 cm, the ice found, the
    estimate within ±0.05 of 0.1 1 s after the first foot stands on it.

    Seed 0 read 0.1775 there until its sliding first foot on the ice was confirmed down on 3 ticks
    of evidence within 5 (``DetectorParams.confirm_window``), not only 3 in a row. (The shortened
    0.8 m bridge at μ 0.1 stops on its slips: ``grip_stop``.)
    """
    doc = run(RunConfig("bridge", overrides=[("bridge.friction", "0.1")])).document
    m = _crossed_finding_the_ice(doc, 0.1)
    assert m["mu_est_err_at_1s"] <= 0.05, m["mu_est_at_1s"]


def test_trot_on_ice_stops_upright():
    """On ground at μ 0.05 a trot cannot go on: the robot stops, standing upright, never falls."""
    doc = run(RunConfig("trot", duration=6.0, overrides=[("sim.friction", "0.05")])).document
    m = doc["metrics"]
    assert not doc["fell"]
    assert m["grip_stop"], m
    assert m["stopped_upright"]
    assert m["mu_est_final"] <= 0.1
    assert m["max_base_tilt_rad"] <= np.deg2rad(20.0)


def test_the_25_degree_ramp_is_climbed_within_2_cm_of_slip():
    """The whole 25° climb (seed 7; seeds 0-9 in ``make results``): onto the platform, the slip
    within 2 cm, the ramp's slope estimated within 1°, no clipped torque, and no false alarm of
    the friction estimate on its dry μ 0.8. Seed 7 has a slip off its plane: read as μ, it took
    the estimate to 0.4675 and the controller's cone with it, and the slip to 20.8 mm (measured)."""
    doc = run(RunConfig("slope", overrides=[("slope.deg", "25")], seed=7)).document
    m = doc["metrics"]
    assert doc["success"] and not doc["fell"] and m["climbed"], m
    assert m["max_stance_slip_m"] <= 0.02
    assert m["terrain_slope_err_deg"] <= 1.0
    assert m["torque_clipped_ticks"] == 0 and m["qp_failures"] == 0
    assert m["mu_est_min"] >= 0.5
    assert m["slips_off_plane"] >= 1  # the case the rule is for


def test_the_25_degree_ramp_is_descended_within_2_cm_of_slip():
    """The whole 25° descent (seed 3, the most slip of seeds 0-9; all ten in ``make results``): down
    onto the ground with the careful walk (``planning.steep``), the slip within 2 cm, the ramp's
    slope within 1°, no clipped torque. Before it, every seed fell just past the crest."""
    doc = run(RunConfig("slope", overrides=[("slope.deg", "25"), ("slope.descend", "true")], seed=3)).document
    m = doc["metrics"]
    assert doc["success"] and not doc["fell"] and m["climbed"], m
    assert m["careful_descents"] == 1
    assert m["max_stance_slip_m"] <= 0.02
    assert m["terrain_slope_err_deg"] <= 1.0
    assert m["torque_clipped_ticks"] == 0 and m["qp_failures"] == 0
    assert m["mu_est_min"] >= 0.5


def test_the_15_degree_ramp_is_trotted_up_onto_the_platform():
    """The whole 15° trot (seed 0; seeds 0-9 in ``make results``): onto the platform, no fall, no QP
    failure or clipped torque, the slope within 1°, no false alarm of the friction estimate. The
    first fore foot past the crest aims for the ramp's plane, 7 cm above the platform; put down
    there in the air, it was loaded and slammed down, and every seed fell (measured)."""
    doc = run(RunConfig("slope_trot", seed=0)).document
    m = doc["metrics"]
    assert doc["success"] and not doc["fell"] and m["climbed"], m
    assert m["terrain_slope_err_deg"] <= 1.0
    assert m["torque_clipped_ticks"] == 0 and m["qp_failures"] == 0
    assert m["mu_est_min"] >= 0.5


def test_the_30_degree_ramp_is_climbed_with_the_base_lowered():
    """The whole 30° climb (seed 0; 7 of seeds 0-9 in ``make results``), the operator's friction
    bound raised to the ground's 0.8 (a 30° stance needs 0.577, past the 0.54 the default allows):
    onto the platform within 2 cm of slip, the slope within 1°, no clipped torque. With the base at
    its flat-ground height it fell at the ramp's foot (measured: 14.3 s)."""
    doc = run(RunConfig("slope", overrides=[("slope.deg", "30"), ("controller.mu", "0.8")], seed=0)).document
    m = doc["metrics"]
    assert doc["success"] and not doc["fell"] and m["climbed"], m
    assert m["max_stance_slip_m"] <= 0.02
    assert m["terrain_slope_err_deg"] <= 1.0
    assert m["torque_clipped_ticks"] == 0 and m["qp_failures"] == 0
