"""The figures of ``estop``: the pressing foot's force (simulated, eq. 12, fed back) and the knee."""

from __future__ import annotations

import os

import numpy as np

from pronghorn.scenarios.base import Context
from pronghorn.scenarios.teleop import force_plots, lowpass

__all__ = ["estop_plots"]


def estop_plots(self, ctx: Context, out_dir: str) -> list[str]:
    """The scenario's figures: eq. 12 and the device (``force_plots``), the fed-back force, the knee."""
    from pronghorn.scenarios.plotting import plt, save_figure

    paths = force_plots(ctx, out_dir, self.name, self.device.max_force_n)
    t = ctx.series("time")
    manip = np.isin(ctx.series("state"), ["lift", "manipulate", "place"])
    if not manip.any():
        return paths
    paths.append(_feedback_plot(self, ctx, out_dir, ctx.series("state") == "manipulate"))
    fig, axes = plt.subplots(2, 1, figsize=(7, 4.6), sharex=True)
    dev = ctx.series("leg_joints")[:, 2] - self._kfe_straight
    axes[0].plot(t[manip], dev[manip], lw=1.2)
    axes[0].axhline(0.0, color="k", lw=0.8, ls=":")
    axes[0].set_ylabel("knee − stretched [rad]")
    axes[0].set_title(
        f"estop: the {self.mode.foot} knee through its fully stretched (singular) configuration"
    )
    axes[0].grid(alpha=0.3)
    axes[1].plot(t[manip], ctx.series("tau_step")[manip], lw=0.8, label="largest torque change in a tick")
    axes[1].axhline(0.25 * np.min(ctx.robot.effort_limit), color="r", ls=":", label="limit")
    axes[1].set_ylabel("[N m]")
    axes[1].set_xlabel("time [s]")
    axes[1].legend(fontsize=7)
    axes[1].grid(alpha=0.3)
    fig.tight_layout()
    path = os.path.join(out_dir, "estop_knee.png")
    save_figure(fig, path)
    return paths + [path]


def _feedback_plot(self, ctx: Context, out_dir: str, window: np.ndarray) -> str:
    """Simulated, eq. 12 and fed-back (observer) force over the manipulation, after the filter."""
    from pronghorn.scenarios.plotting import plt, save_figure

    t, dt = ctx.series("time")[window], 1.0 / ctx.control_rate
    hz = self.link.params.force_filter_hz
    f_sim = ctx.series("f_sim")[window]
    f_eq12 = lowpass(ctx.series("f_est")[window], hz, dt)
    f_fed = lowpass(ctx.series("f_fed")[window], hz, dt)
    fig, axes = plt.subplots(2, 1, figsize=(7.5, 5.2), sharex=True)

    def norm(f):
        return np.linalg.norm(f, axis=1)

    def along_x(f):
        return f[:, 0]

    for ax, get, label in ((axes[0], norm, "|F| [N]"), (axes[1], along_x, "F_x [N]")):
        ax.plot(t, get(f_sim), color="k", lw=1.4, label="simulated contact force")
        ax.plot(t, get(f_eq12), color="tab:red", lw=0.8, alpha=0.8, label="eq. 12 (the paper's)")
        ax.plot(t, get(f_fed), color="tab:blue", lw=1.0, label="momentum observer (fed back)")
        for tc in self._crossings:
            ax.axvline(tc, color="tab:gray", ls=":", lw=1.0)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].set_title(
        f"estop at {ctx.params['estop.height']:.2f} m: the pressing foot's force; dotted: knee crossings"
    )
    axes[0].legend(fontsize=7)
    axes[1].set_xlabel("time [s]")
    fig.tight_layout()
    path = os.path.join(out_dir, "estop_feedback.png")
    save_figure(fig, path)
    return path
