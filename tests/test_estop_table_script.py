"""``scripts/estop_table.py``: the README's E-stop table from a runs' table."""

import importlib.util
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parent.parent / "scripts" / "estop_table.py"
spec = importlib.util.spec_from_file_location("pronghorn_estop_table_script", SCRIPT)
T = importlib.util.module_from_spec(spec)
spec.loader.exec_module(T)


def _row(seed, height=None, fed=0.06, pressed=True, **extra):
    r = {
        "scenario": "estop",
        "robot": "anymal_c",
        "seed": seed,
        "code": "abc1234",
        "m.button_pressed": pressed,
        "m.knee_crossings": 2,
        "m.press_stance_y_m": 0.02 if height == 0.5 else 0.0,
        "m.press_stance_z_m": 0.06 if height == 0.5 else 0.0,
        "m.max_foot_force_n": 30.0 + seed,
        "m.feedback_err_rel": fed,
        "m.feedback_err_mean_rel": 0.02,
        "m.eq12_err_rel": 0.14,
        "m.eq12_err_mean_rel": 0.04,
        "m.max_device_force_n": 6.0,
        "m.device_saturated_below_limit_ticks": 0,
    }
    if height is not None:
        r["p.estop.height"] = height
    return {**r, **extra}


def test_a_row_per_height_the_default_height_where_none_was_set():
    rows = [_row(s) for s in (0, 1)] + [_row(s, 0.5, fed=0.05 + 0.01 * s, pressed=s == 0) for s in (0, 1)]
    rows.append({"scenario": "haptic", "seed": 0, "p.haptic.hold_s": 1.0})  # not an estop run
    lines = T.table(rows, "out/x").splitlines()
    assert lines[0].startswith("Seeds 0–1 at each height, commit abc1234 (the runs in `out/x`)")
    body = [x for x in lines if x.startswith("| 0.")]
    assert body[0].startswith("| 0.40 m | 2/2 | 2 | 0 / 0 cm | 30.0–31.0 N | 6.0 % / 2.0 %")
    assert body[1].startswith("| 0.50 m | 1/2 | 2 | 2 / 6 cm | 30.0–31.0 N | 5.0–6.0 % / 2.0 %")
    assert body[1].endswith("6.0 N, never saturated |")


def test_runs_that_differ_in_anything_but_the_height_are_refused():
    rows = [_row(0), _row(1, **{"p.estop.feedback": "eq12"})]
    with pytest.raises(SystemExit, match="differ in p.estop.feedback"):
        T.table(rows, "out/x")
    with pytest.raises(SystemExit, match="no estop runs"):
        T.table([{"scenario": "walk", "seed": 0}], "out/x")
