"""``pronghorn bench loop`` splits each tick into the plant, the C++ core and the Python rest."""

import json

from pronghorn.bench import bench_loop


def test_bench_loop_reports_every_part_and_they_add_up(tmp_path, capsys):
    out = tmp_path / "loop.json"
    assert bench_loop(str(out), cases=["walk", "node_orca"], seconds=0.25) == 0
    cases = json.loads(out.read_text())["cases"]
    for name in ("walk", "node_orca"):
        c = cases[name]
        assert all(c[k] > 0.0 for k in ("physics", "sensors", "core", "python", "tick", "real_time_factor"))
        assert abs(c["plant"] - c["physics"] - c["sensors"]) < 1e-9
        assert c["tick"] <= c["tick_p99"] <= c["tick_max"] and 0 <= c["over_period"] <= 100
    assert "node_orca" in capsys.readouterr().out
