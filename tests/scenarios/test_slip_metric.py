"""``stance_slip`` and ``centre_travel`` (per stance phase, vectorized) against a tick-by-tick loop.

The loop is the metric as docs/SCENARIOS.md words it: integrate the sliding velocity over each
planned stance phase (ticks without contact add nothing), restart at every lift-off, keep the
largest distance; the centre travel is the largest horizontal distance from the phase's start.
"""

import numpy as np

from pronghorn.scenarios.walk import centre_travel, stance_slip


def slip_by_tick(stance, slide_vel, dt):
    worst = 0.0
    for k in range(stance.shape[1]):
        disp = np.zeros(3)
        for i in range(len(stance)):
            if not stance[i, k]:
                disp[:] = 0.0
                continue
            if np.all(np.isfinite(slide_vel[i, k])):
                disp += slide_vel[i, k] * dt
                worst = max(worst, float(np.linalg.norm(disp)))
    return worst


def travel_by_tick(stance, feet):
    worst = 0.0
    for k in range(stance.shape[1]):
        start = None
        for i in range(len(stance)):
            if not stance[i, k]:
                start = None
            elif start is None:
                start = feet[i, k, :2]
            else:
                worst = max(worst, float(np.linalg.norm(feet[i, k, :2] - start)))
    return worst


def test_per_phase_metrics_equal_the_tick_by_tick_loop():
    rng = np.random.default_rng(3)
    for _ in range(10):
        n = 2000
        stance = np.cumsum(rng.uniform(size=(n, 4)) > 0.97, axis=0) % 2 == 0
        stance[0] = [True, False, True, False]
        stance[-1] = True  # a phase that runs to the end
        slide = rng.normal(size=(n, 4, 3)) * 0.01
        slide[rng.uniform(size=(n, 4)) < 0.05] = np.nan  # no contact on those ticks
        feet = np.cumsum(rng.normal(size=(n, 4, 3)) * 0.001, axis=0)
        assert np.isclose(stance_slip(stance, slide, 0.0025), slip_by_tick(stance, slide, 0.0025), rtol=1e-14)
        assert np.isclose(centre_travel(stance, feet), travel_by_tick(stance, feet), rtol=1e-14)
