"""The ``kat fly`` figure: executed paths over the plan (top and side views) and a clearance histogram per window."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..io.trajectory import Plan
from ..viz.plot import plt, save
from ..world.obstacles import Window
from .execute import TrialResult

__all__ = ["plot_trials"]


def _window_outline(w: Window) -> np.ndarray:
    corners = ((-1, -1), (1, -1), (1, 1), (-1, 1), (-1, -1))
    return np.array([w.center + a * w.width / 2 * w.long_axis + b * w.height / 2 * w.short_axis for a, b in corners])


def plot_trials(plan: Plan, results: Sequence[TrialResult], out: Path, title: str) -> None:
    """Write a PNG of a set of trials.

    Top (x-y) and side (x-z) views of every executed path (green passed, red
    failed, a cross at the contact) over the plan (black, dashed) and the
    window outlines; then per window a histogram of the smallest clearance
    [mm] of the trials that came within reach of it, stacked passed / touched.
    """
    windows = plan.scene.windows
    cols = max(1, len(windows))
    fig = plt.figure(figsize=(max(12.0, 5.0 * cols), 10.0), constrained_layout=True)
    grid = fig.add_gridspec(3, cols)
    views = [fig.add_subplot(grid[0, :]), fig.add_subplot(grid[1, :])]
    hists = [fig.add_subplot(grid[2, w]) for w in range(cols)]
    planned = plan.trajectory.states[:, 0:3]
    for ax, (a, b), name in zip(views, ((0, 1), (0, 2)), ("top view", "side view"), strict=True):
        for window in windows:
            o = _window_outline(window)
            ax.plot(o[:, a], o[:, b], color="0.4", lw=1.2)
        for r in results:
            color = "tab:green" if r.passed else "tab:red"
            ax.plot(r.path[:, a], r.path[:, b], color=color, lw=0.7, alpha=0.5)
            if not r.passed:
                ax.plot(r.path[-1, a], r.path[-1, b], "x", color="tab:red", ms=6)
        ax.plot(planned[:, a], planned[:, b], color="k", lw=1.0, ls="--", label="plan")
        ax.set(xlabel="xyz"[a] + " [m]", ylabel="xyz"[b] + " [m]", title=name)
        ax.legend(loc="best", fontsize=8)
    if not windows:
        hists[0].set_axis_off()
    for w, ax in enumerate(hists[: len(windows)]):
        reached = [r for r in results if math.isfinite(r.window_clearance[w])]
        passed = [1000 * r.window_clearance[w] for r in reached if r.windows_passed[w]]
        touched = [1000 * r.window_clearance[w] for r in reached if not r.windows_passed[w]]
        bins = np.linspace(0.0, max([1.0, *passed, *touched]), 21)
        ax.hist(
            [passed, touched],
            bins=list(bins),
            stacked=True,
            color=["tab:green", "tab:red"],
            label=["passed", "touched"],
        )
        angle = windows[w].angle_deg
        title_w = f"window {w + 1} ({angle:g} deg): {len(reached)} trials came near"
        ax.set(xlabel="smallest clearance [mm]", ylabel="trials", title=title_w)
        ax.legend(fontsize=8)
    fig.suptitle(title)
    save(fig, out)
