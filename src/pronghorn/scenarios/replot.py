"""``pronghorn plot FILE.mcap --out DIR``: figures redrawn from a recording alone."""

from __future__ import annotations

import numpy as np

from pronghorn.record.mcap_log import read_log
from pronghorn.scenarios.plotting import plot_series

__all__ = ["plot_recording"]


def plot_recording(path: str, out_dir: str) -> list[str]:
    """Base position, task errors (Figs. 3–5 style) and commanded vs actual contact forces."""
    log = read_log(path)
    t = log["t"]
    if len(t) == 0:
        raise ValueError(f"{path} holds no ticks")
    paths = [
        plot_series(
            out_dir, "base_position", t, log["q"][:, 0:3], ["x", "y", "z"], "position [m]", "base position"
        )
    ]
    labels = ["x [mm]", "y [mm]", "z [mm]", "roll [mrad]", "pitch [mrad]", "yaw [mrad]"]
    for name, err in log["task_error"].items():
        paths.append(
            plot_series(out_dir, f"task_{name}_error", t, err * 1000, labels, "error", f"task {name}: error")
        )
    for name, cmd in log["contact_cmd"].items():
        actual = log["contact_sim"].get(name)
        if np.all(np.isnan(cmd)) and (actual is None or np.all(np.isnan(actual))):
            continue
        series = np.c_[cmd[:, 2], actual[:, 2] if actual is not None else np.full(len(t), np.nan)]
        paths.append(
            plot_series(
                out_dir,
                f"contact_{name}_normal_force",
                t,
                series,
                ["commanded λ*_z", "simulated"],
                "force [N]",
                f"contact {name}",
            )
        )
    return paths
