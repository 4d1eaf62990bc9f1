"""``pronghorn sweep``'s plan: what runs, and the arguments it refuses before anything starts."""

import subprocess
import sys

import numpy as np
import pytest

from pronghorn.cli import main
from pronghorn.sweep.plan import SweepError, SweepPlan, parse_distribution, parse_grid, parse_seeds
from pronghorn.sweep.report import wilson


def test_seeds_ranges_and_lists():
    assert parse_seeds("0-3") == [0, 1, 2, 3]
    assert parse_seeds("5,1,1,0-2") == [5, 1, 0, 2]
    for bad in ("", "a", "3-1", "1-", "-2", "0-3,x"):
        with pytest.raises(SweepError, match="--seeds"):
            parse_seeds(bad)


def test_distributions_parse_and_draw_inside_their_bounds():
    rng = np.random.default_rng(0)
    u = parse_distribution("k", "uniform(3, 8)")
    assert all(3.0 <= float(u.draw(rng)) <= 8.0 for _ in range(200))
    r = parse_distribution("k", "randint(1,3)")
    assert {int(r.draw(rng)) for _ in range(200)} == {1, 2, 3}
    c = parse_distribution("k", "choice(static_walk, trot)")
    assert {c.draw(rng) for _ in range(100)} == {"static_walk", "trot"}
    for bad in (
        "normal(0,1)",
        "uniform(1)",
        "uniform(2,1)",
        "uniform(a,b)",
        "choice()",
        "uniform(0,inf)",
        "3",
    ):
        with pytest.raises(SweepError, match="--random k"):
            parse_distribution("k", bad)


def test_an_empty_or_repeated_grid_is_refused():
    assert parse_grid(["a=1,2", "b=x"]) == {"a": ["1", "2"], "b": ["x"]}
    for bad in (["a="], ["a=1,,2"], ["a=1", "a=2"], ["=1"], ["a"]):
        with pytest.raises(SweepError):
            parse_grid(bad)


def test_runs_are_the_grid_times_the_samples_times_the_seeds():
    plan = SweepPlan("stand", "anymal_c", [0, 1, 2], grid={"stand.push_n": ["50", "100"]})
    runs = plan.runs()
    assert len(runs) == 6
    assert {r.variant for r in runs} == {"stand.push_n=50", "stand.push_n=100"}
    assert len({r.run_id for r in runs}) == 6


def test_a_runs_draw_and_id_do_not_depend_on_the_other_runs_of_the_sweep():
    """A widened or resumed sweep draws the same values for the runs it shares."""
    dist = {"stand.push_n": parse_distribution("stand.push_n", "uniform(10, 90)")}
    small = SweepPlan("stand", "anymal_c", [3], random=dist, samples=2).runs()
    wide = SweepPlan("stand", "anymal_c", [0, 1, 2, 3, 4], random=dist, samples=2).runs()
    by_id = {r.run_id: r for r in wide}
    for r in small:
        assert r.run_id in by_id and by_id[r.run_id].overrides == r.overrides
    # and the draws differ between seeds and between samples
    assert len({r.overrides for r in wide}) == 10
    # nor on the other random keys or their order
    two = {"stand.push_s": parse_distribution("stand.push_s", "uniform(0.1, 0.3)"), **dist}
    for r, r2 in zip(small, SweepPlan("stand", "anymal_c", [3], random=two, samples=2).runs(), strict=True):
        assert dict(r2.overrides)["stand.push_n"] == dict(r.overrides)["stand.push_n"]
    other = SweepPlan("stand", "anymal_c", [3], random=dist, samples=2, sample_seed=1).runs()
    assert {r.run_id for r in other}.isdisjoint(r.run_id for r in small)


@pytest.mark.parametrize(
    "args, message",
    [
        (["stand", "--grid", "stand.nosuch=1,2"], "unknown parameter 'stand.nosuch'"),
        (["stand", "--random", "stand.push_n=gauss(1,2)"], "is not uniform"),
        (["stand", "--grid", "stand.push_n="], "empty value"),
        (["stand", "--grid", "stand.push_n=50,abc"], "stand.push_n"),
        (["stand", "--seeds", "4-2"], "runs backwards"),
        (["nosuch"], "unknown scenario 'nosuch'"),
        (["stand", "--robot", "nosuch"], "unknown robot 'nosuch'"),
        (["stand", "--samples", "3"], "--samples needs --random"),
        (["stand", "--workers", "0"], "--workers must be at least 1"),
        (["stand", "--timeout", "-1"], "--timeout must be positive"),
    ],
)
def test_bad_arguments_are_refused_in_one_line_before_anything_starts(tmp_path, capsys, args, message):
    out = tmp_path / "out"
    assert main(["sweep", *args, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    errors = [line for line in err.splitlines() if line.startswith("pronghorn: error:")]
    assert len(errors) == 1 and message in errors[0], err
    assert not out.exists()  # nothing started, nothing written


def test_the_command_line_refuses_in_its_own_process_too(tmp_path):
    p = subprocess.run(
        [sys.executable, "-m", "pronghorn.cli", "sweep", "stand", "--random", "stand.push_n=uniform(5)"]
        + ["--out", str(tmp_path / "out")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 2 and "Traceback" not in p.stderr
    assert p.stderr.strip().splitlines()[-1].startswith("pronghorn: error: --random stand.push_n")


def test_wilson_interval_matches_its_closed_form():
    # Wilson (1927) for 95/100 at z = 1.96: (0.888, 0.978); 0/10: (0, 0.278); 10/10: (0.722, 1)
    lo, hi = wilson(95, 100)
    assert lo == pytest.approx(0.8882, abs=1e-4) and hi == pytest.approx(0.9785, abs=1e-4)
    assert wilson(0, 10) == pytest.approx((0.0, 0.2775), abs=1e-4)
    assert wilson(10, 10) == pytest.approx((0.7225, 1.0), abs=1e-4)
    # the bounds hold p itself exactly at the extremes (error bars from p must not be negative)
    for n in (1, 3, 7, 10, 49, 100):
        assert wilson(n, n)[1] == 1.0 and wilson(0, n)[0] == 0.0
        assert all(wilson(k, n)[0] <= k / n <= wilson(k, n)[1] for k in range(n + 1))


def test_the_summary_lists_rates_with_intervals_and_every_failed_run(tmp_path):
    from pronghorn.sweep.report import main_metrics, write_plots, write_summary

    rows = []
    for i in range(40):  # success falls with the drawn mass: the binned table must show it
        mass = 3.0 + 5.0 * i / 39
        ok = mass < 6.0
        rows.append(
            {
                "run_id": f"r{i}",
                "seed": i,
                "variant": "",
                "success": ok,
                "failure": "" if ok else "stage box_cleared not reached",
                "p.orca.box_mass": mass,
                "m.max_button_travel_m": 0.01 + 0.001 * i,
                "wall_s": 2.0,
                "latency_s": 2.1 if i < 20 else 2.3,
            }
        )
    meta = {"scenario": "orca", "robot": "r", "random_keys": ["orca.box_mass"], "runs": 50}
    text = write_summary(tmp_path, rows, meta).read_text()
    lo, hi = wilson(24, 40)
    assert f"**24/40 succeeded (60.0 %, 95 % Wilson interval {100 * lo:.1f}–{100 * hi:.1f} %).**" in text
    bins = [line for line in text.splitlines() if line.startswith("| [")]
    assert len(bins) == 5 and "| 8 | 8 | 100.0 % |" in bins[0] and "| 8 | 0 | 0.0 % |" in bins[-1]
    assert text.count("stage box_cleared not reached") == 16
    assert "40 runs): mean 0.200 s, max 0.300 s" in text
    assert "**Partial: 40 of the sweep's 50 runs are in the table**" in text
    paths = write_plots(tmp_path, rows, ["orca.box_mass"], main_metrics(rows))
    assert [p.name for p in paths] == ["success_vs_orca_box_mass.png", "metrics.png"]
