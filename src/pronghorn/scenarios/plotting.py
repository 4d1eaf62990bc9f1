"""Matplotlib helpers for the paper-style figures (headless Agg backend)."""

from __future__ import annotations

import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def time_series(t, y, labels, ylabel, title, shade=None):
    """One axis of several series over time; ``shade`` = (t0, t1) highlights a phase."""
    fig, ax = plt.subplots(figsize=(7, 3.2))
    y = np.asarray(y)
    for i, label in enumerate(labels):
        ax.plot(t, y[:, i], label=label, lw=1.2)
    if shade is not None:
        ax.axvspan(*shade, color="0.9", zorder=0)
    ax.set_xlabel("time [s]")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    return fig


def save_figure(fig, path: str) -> None:
    """Write a PNG and close the figure."""
    os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_series(out_dir: str, name: str, t, y, labels, ylabel: str, title: str, shade=None) -> str:
    """One time-series figure written to ``out_dir/name.png``; returns its path."""
    path = os.path.join(out_dir, f"{name}.png")
    save_figure(time_series(t, y, labels, ylabel, title, shade), path)
    return path
