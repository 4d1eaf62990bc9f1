"""``scripts/robots.py``: the runs' sizes and the targets it judges (no simulation)."""

import importlib.util
import math
import sys
from pathlib import Path

SCRIPTS = Path(__file__).resolve().parent.parent / "scripts"


def _load():
    sys.path.insert(0, str(SCRIPTS))
    spec = importlib.util.spec_from_file_location("pronghorn_robots_script", SCRIPTS / "robots.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


R = _load()
GO2 = {"leg": 0.285, "mass": 16.1}


def _walk(slip, drift, distance=1.71, success=True):
    metrics = {"max_stance_slip_m": slip, "est_pos_drift_m": drift, "distance_m": distance, "qp_failures": 0}
    return {"success": success, "fell": False, "metrics": metrics}


def test_the_runs_are_sized_by_the_robots_legs_and_mass():
    args = R.scenario_args("trot", GO2)
    assert "trot.distance=2.85" in args and f"trot.speed={0.5 * math.sqrt(0.285 / 0.5):.6g}" in args
    assert "stand.push_n=32.2" in R.scenario_args("stand", GO2)
    assert "circle.radius=0.0285" in R.scenario_args("circle", GO2)
    assert "walk.distance=1.71" in R.scenario_args("walk", GO2)


def test_the_walk_target_is_judged_on_slip_drift_and_every_seed():
    assert R.cell("walk", [_walk(0.019, 0.05)], GO2)[1]  # 19 mm, 2.9 %
    assert not R.cell("walk", [_walk(0.021, 0.05)], GO2)[1]  # 21 mm of slip
    assert not R.cell("walk", [_walk(0.005, 0.06)], GO2)[1]  # 3.5 % drift
    assert not R.cell("walk", [_walk(0.005, 0.01), _walk(0.005, 0.01, success=False)], GO2)[1]
    light = {"leg": 0.227, "mass": 2.5}
    assert not R.cell("walk", [_walk(0.012, 0.01)], light)[1]  # a 1 cm target under 5 kg
    text, met = R.cell("walk", [{"error": "exit 2: bad"}], GO2)
    assert not met and "error" in text


def test_the_trot_target_is_the_yaw_error_and_no_fall():
    doc = {"success": True, "fell": False, "metrics": {"yaw_err_rad": -math.radians(4.9), "qp_failures": 0}}
    assert R.cell("trot", [doc], GO2)[1]
    doc["metrics"]["yaw_err_rad"] = math.radians(5.1)
    assert not R.cell("trot", [doc], GO2)[1]


def test_the_bench_target_is_three_times_the_floor():
    doc = {"cases": {"a_4feet_base": {"median_us": 12.0, "ratio_to_floor": 2.9}}}
    doc["cases"]["floor_pinocchio_dynamics"] = {"median_us": 4.1}
    assert R.bench_cell(doc)[1]
    doc["cases"]["a_4feet_base"]["ratio_to_floor"] = 3.1
    assert not R.bench_cell(doc)[1]


def test_the_table_goes_between_the_readmes_markers_and_nowhere_else(tmp_path):
    start, end = R.README_MARKERS
    readme = tmp_path / "README.md"
    readme.write_text(f"intro\n{start}\nold table\n{end}\noutro\n")
    R._into_readme(readme, "# title\n\nnew table\n")
    assert readme.read_text() == f"intro\n{start}\nnew table\n{end}\noutro\n"
    plain = tmp_path / "plain.md"
    plain.write_text("no markers\n")
    R._into_readme(plain, "# title\n\nnew table\n")
    assert plain.read_text() == "no markers\n"
