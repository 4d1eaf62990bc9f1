"""``scripts/results.py``: the table from metrics files (no simulation)."""

import importlib.util
import json
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parent.parent / "scripts" / "results.py"


def _load():
    spec = importlib.util.spec_from_file_location("pronghorn_results_script", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def _doc(seed, success, distance, slip, tick):
    return {
        "scenario": "walk",
        "robot": "anymal_c",
        "success": success,
        "fell": False,
        "sim_time_s": 43.5,
        "control_rate_hz": 400.0,
        "seed": seed,
        "timing": {"tick_us_median": tick, "tick_us_p99": 300.0, "real_time_factor": 6.0},
        "metrics": {"distance_m": distance, "max_stance_slip_m": slip, "qp_failures": 0},
    }


def test_the_row_shows_the_range_over_seeds_and_the_success_count(tmp_path):
    results = _load()
    for seed, doc in ((0, _doc(0, True, 3.029, 0.0132, 51.2)), (1, _doc(1, False, 3.036, 0.005, 96.0))):
        (tmp_path / f"walk_{seed}.json").write_text(json.dumps(doc))
    text = results.table_from_dir(tmp_path, ["walk"], [0, 1, 2])  # seed 2 has no file
    row = next(line for line in text.splitlines() if line.startswith("| `walk` |"))
    assert "| 1/3 |" in row  # one of the three seeds succeeded
    assert "`distance_m` [m] 3.029–3.036" in row
    assert "`max_stance_slip_m` [m] 0.005–0.0132" in row
    assert "`qp_failures` 0" in row
    assert "`max_base_tilt_rad` —" in row  # in no file
    assert "| 51.2–96 | 6 |" in row  # tick median [µs], real-time factor
    assert any(line.startswith("| `walk` seed 2 | error |") for line in text.splitlines())


def test_the_page_is_made_from_a_sweep_on_ray(tmp_path):
    """``make results`` runs its rows as one ``pronghorn sweep``: the row, the metrics file and the
    sweep's table agree, and a rerun starts from scratch (no row of an older run is kept)."""
    import pyarrow.parquet as pq

    results = _load()
    out, page = tmp_path / "runs", tmp_path / "results.md"
    args = ["--scenarios", "stand", "--seeds", "0", "--out-dir", str(out), "--output", str(page)]
    assert results.main(args) == 0
    doc = json.loads((out / "stand_0.json").read_text())
    (row,) = pq.read_table(out / "runs.parquet").to_pylist()
    assert row["success"] == doc["success"] and row["p.stand.push_n"] == 100
    assert row["m.recovery_time_s"] == doc["metrics"]["recovery_time_s"]
    line = next(s for s in page.read_text().splitlines() if s.startswith("| `stand --set stand.push_n=100"))
    assert f"| 1 (0) | {int(doc['success'])}/1 |" in line  # seeds run (which), succeeded
    started = row["started"]
    assert results.main(args) == 0
    (again,) = pq.read_table(out / "runs.parquet").to_pylist()
    assert again["started"] > started  # ran again
