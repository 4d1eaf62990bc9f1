"""``make results``: the robot's friction estimate against the true μ over the bridge.

Runs ``bridge`` (seed 0) on ice at μ 0.2 and 0.1, the controller's μ never set, and plots each
run's estimate (``mu_est``: the lowest over the feet, what the controller uses) against the true μ
under the stance feet (the lowest: the ice once a standing foot stands on the slab alone,
``terrain.on_slab``, else the deck's 0.8), with the ±0.05 band of the issue's target. Writes
``docs/bridge_friction.png``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from pronghorn.runner import RunConfig, run
from pronghorn.scenarios.plotting import plt, save_figure
from pronghorn.scenarios.terrain import on_slab

ROOT = Path(__file__).resolve().parents[1]


def true_mu_under_feet(ctx, ice: float) -> np.ndarray:
    """Per tick, the lowest true μ under the stance feet (the slab's, or the decks' sim.friction)."""
    feet, stance = ctx.series("feet"), ctx.series("stance").astype(bool)
    x0 = ctx.params["bridge.start"]
    x1 = x0 + ctx.params["bridge.length"]
    r = np.array([ctx.robot.contact(leg).radius for leg in ctx.robot.foot_names])
    on = on_slab(feet[:, :, 0] - x0, x1 - x0, feet[:, :, 2], r) & stance
    dry = float(ctx.params["sim.friction"])
    return np.where(on.any(axis=1), ice, dry)


def main() -> None:
    """Run the two bridges and write the figure."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "docs" / "bridge_friction.png"))
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    fig, axes = plt.subplots(2, 1, figsize=(7.5, 5.2), sharex=True)
    for ax, ice in zip(axes, (0.2, 0.1), strict=True):
        res = run(RunConfig("bridge", seed=args.seed, overrides=[("bridge.friction", str(ice))]))
        ctx, m = res.ctx, res.document["metrics"]
        t, mu = ctx.series("time"), ctx.series("mu_est")
        truth = true_mu_under_feet(ctx, ice)
        ax.plot(t, truth, "k-", lw=1.2, label="true μ under the stance feet (lowest)")
        ax.fill_between(t, truth - 0.05, truth + 0.05, color="0.85", lw=0, label="±0.05")
        ax.plot(t, mu, "-", color="tab:blue", lw=1.2, label="estimate (lowest over the feet)")
        if "first_on_ice_s" in m:
            ax.axvline(m["first_on_ice_s"], color="tab:red", lw=0.8, ls="--")
            ax.axvline(m["first_on_ice_s"] + 1.0, color="tab:red", lw=0.8, ls=":")
        ax.set_ylim(0.0, 0.9)
        ax.set_ylabel("μ")
        ax.set_title(
            f"bridge, ice μ {ice}: estimate {m.get('mu_est_at_1s', float('nan')):.3f} 1 s after the first "
            f"foot on the ice (dashed), slip {1000 * m['max_stance_slip_m']:.1f} mm",
            fontsize=9,
        )
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, loc="upper right")
    axes[-1].set_xlabel("time [s]")
    fig.tight_layout()
    save_figure(fig, args.out)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
