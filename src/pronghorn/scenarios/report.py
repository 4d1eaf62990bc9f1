"""What a run reports: its configuration, the metrics document of docs/SCENARIOS.md, the fall test."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pronghorn.model.description import DEFAULT_ROBOT
from pronghorn.params import Params
from pronghorn.robot.loop import TickTimes
from pronghorn.sim.world import Simulator

__all__ = ["RunConfig", "RunResult", "document", "fallen"]


@dataclass
class RunConfig:
    """What ``pronghorn run`` was asked to do."""

    scenario: str
    robot: str = DEFAULT_ROBOT
    duration: float | None = None
    control_rate: float = 400.0
    overrides: list[tuple[str, str]] = field(default_factory=list)
    seed: int = 0
    record: str | None = None
    progress: bool = False
    keep_trajectory: bool = False  # keep MuJoCo qpos per tick (for --viewer replays)


@dataclass
class RunResult:
    """Outcome of a run: the metrics document of docs/SCENARIOS.md and the context for plots."""

    document: dict[str, Any]
    ctx: Any  # the scenario's Context (or the course's Plant)
    scenario: Any = None


def document(
    cfg: RunConfig, params: Params, sim_time, success, fell, times: TickTimes, wall, metrics
) -> dict:
    """The metrics document of docs/SCENARIOS.md.

    ``timing.tick_us_*`` is the control tick, estimate to safety (the loop's I/O with the
    plant, sensor sampling and physics, is the robot's, not the tick's); ``*_us_median`` its
    stages.
    """
    done = times.n
    rows = times.rows[:done]
    ticks = rows[:, 1:5].sum(axis=1) * 1e6  # estimate, plan, control, safety
    parts = {f"{stage}_us_median": us for stage, us in times.medians_us().items()}
    return {
        "scenario": cfg.scenario,
        "robot": cfg.robot,
        "success": bool(success),
        "fell": bool(fell),
        "sim_time_s": round(sim_time, 6),
        "control_rate_hz": cfg.control_rate,
        "seed": cfg.seed,
        "params": params.as_dict(),
        "timing": {
            "tick_us_median": float(np.median(ticks)) if done else 0.0,
            "tick_us_p99": float(np.percentile(ticks, 99)) if done else 0.0,
            **parts,
            "real_time_factor": float(sim_time / wall) if wall > 0 else 0.0,
        },
        "metrics": metrics,
    }


def fallen(sim: Simulator) -> bool:
    """The base is down (below 8 cm above the ground under it) or tipped past 72° (the run ends as fallen).

    Above the ground under it, not above z = 0: walking down a 20° ramp (``slope.descend``) took the
    base below z = 0.08 m with 0.56 m to the ramp under it, which ended the run as fallen (measured).
    """
    R = sim.base_rotation()
    return bool(sim.base_clearance() < 0.08 or R[2, 2] < 0.3)
