"""A sweep's tables and plots: every run as CSV, a summary per scene and planner as CSV and Markdown, PNGs.

A run counts as solved only when its path passed the re-check (``verified``);
OMPL's own ``solved`` flag is counted beside it. Times are OMPL's ``time``
run property [s] over all runs; path duration, maximum speed and maximum tilt
are medians over the verified runs.

Plots use matplotlib's ``Figure`` directly (the Agg renderer; no screen and no
pyplot state): per scene, the time distribution and the success rate per
planner; for each angle sweep (two or more scenes whose names differ only by a
trailing number, with windows at different angles), the time and the maximum
speed (path length for the geometric problem) against the window angle.
"""

from __future__ import annotations

import csv
import io
import math
import re
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..files import write_atomic

__all__ = [
    "SUMMARY_COLUMNS",
    "SUMMARY_DIGITS",
    "angle_sweeps",
    "plot_angle_sweep",
    "plot_scene",
    "summarize",
    "summary_markdown",
    "write_csv",
]


SUMMARY_COLUMNS = (
    "scene",
    "planner",
    "runs",
    "ompl_solved",
    "verified",
    "success_rate",
    "time_median",
    "time_q1",
    "time_q3",
    "path_duration_median",
    "max_speed_median",
    "max_tilt_deg_median",
    "path_length_median",
    "min_clearance_median",
    "fly_disturbance",
    "fly_trials",
    "fly_passed",
    "fly_rate",
    "fly_low",
    "fly_high",
)
"""The columns of :func:`summarize`. ``fly_*``: executed success pooled over the flown runs
(``kat bench --fly``): trials, trials with no contact, their fraction and its 95% Wilson interval."""


def write_csv(path: Path, rows: Sequence[dict[str, Any]], columns: Iterable[str] | None = None) -> None:
    """Write ``rows`` as CSV; the columns are ``columns``, else every key in first-seen order.

    ``None`` is written as an empty field, booleans as 0 and 1.
    """
    names = list(columns) if columns is not None else list(dict.fromkeys(k for row in rows for k in row))
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=names, extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: int(v) if isinstance(v, bool) else ("" if v is None else v) for k, v in row.items()})
    write_atomic(path, buf.getvalue())


SUMMARY_DIGITS = 6
"""Significant digits of the figures of :func:`summarize` (medians and quartiles of measured times)."""


def _rounded(value: float) -> float:
    """``value`` to :data:`SUMMARY_DIGITS` significant digits (6.7338450000000005 becomes 6.73385)."""
    return float(f"{value:.{SUMMARY_DIGITS}g}")


def _median(values: Sequence[float]) -> float | None:
    return _rounded(float(np.median(values))) if values else None


def summarize(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per (scene, planner), in first-seen order: the keys of :data:`SUMMARY_COLUMNS`.

    The figures are rounded to :data:`SUMMARY_DIGITS` significant digits.
    """
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for row in rows:
        groups.setdefault((row["scene"], row["planner"]), []).append(row)
    out = []
    for (scene, planner), runs in groups.items():
        times = [r["time"] for r in runs]
        good = [r for r in runs if r["verified"]]
        q1, q3 = np.percentile(times, [25, 75])
        out.append(
            {
                "scene": scene,
                "planner": planner,
                "runs": len(runs),
                "ompl_solved": sum(bool(r["ompl_solved"]) for r in runs),
                "verified": len(good),
                "success_rate": _rounded(len(good) / len(runs)),
                "time_median": _median(times),
                "time_q1": _rounded(float(q1)),
                "time_q3": _rounded(float(q3)),
                **{
                    f"{key}_median": _median([r[key] for r in good if r.get(key) is not None])
                    for key in ("path_duration", "max_speed", "max_tilt_deg", "path_length", "min_clearance")
                },
                **_pooled_fly([r for r in good if r.get("fly_trials")]),
            }
        )
    return out


def _pooled_fly(flown: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The ``fly_*`` columns of a group: trials and passes summed over its flown runs, with the Wilson interval."""
    from ..sim.summary import wilson_interval

    if not flown:
        return dict.fromkeys(("fly_disturbance", "fly_trials", "fly_passed", "fly_rate", "fly_low", "fly_high"))
    n = sum(r["fly_trials"] for r in flown)
    k = sum(r["fly_passed"] for r in flown)
    low, high = wilson_interval(k, n)
    names = sorted({r["fly_disturbance"] for r in flown})
    return {
        "fly_disturbance": ",".join(names),
        "fly_trials": n,
        "fly_passed": k,
        "fly_rate": _rounded(k / n),
        "fly_low": _rounded(low),
        "fly_high": _rounded(high),
    }


def _cell(value: float | None, fmt: str) -> str:
    return "–" if value is None else format(value, fmt)


def summary_markdown(summary: Sequence[dict[str, Any]]) -> str:
    """The summary as a Markdown table (medians; path figures over verified runs).

    With flown runs (``kat bench --fly``) a last column gives the executed success: passed / trials,
    percent and 95% Wilson interval, the disturbance in the header.
    """
    flown = sorted({s["fly_disturbance"] for s in summary if s.get("fly_trials")})
    fly_head = f" executed success ({', '.join(flown)}) |" if flown else ""
    lines = [
        "| scene | planner | runs | solved (OMPL) | verified | success | time [s] median (q1–q3) "
        "| path duration [s] | max speed [m/s] | max tilt [deg] | min clearance [mm] |" + fly_head,
        "| --- | --- | ---: | ---: | ---: | ---: | --- | ---: | ---: | ---: | ---: |" + (" --- |" if flown else ""),
    ]
    for s in summary:
        fly_cell = ""
        if flown:
            fly_cell = (
                f" {s['fly_passed']}/{s['fly_trials']} = {100 * s['fly_rate']:.0f}% "
                f"[{100 * s['fly_low']:.0f}%, {100 * s['fly_high']:.0f}%] |"
                if s.get("fly_trials")
                else " – |"
            )
        lines.append(
            f"| {s['scene']} | {s['planner']} | {s['runs']} | {s['ompl_solved']} | {s['verified']} "
            f"| {100 * s['success_rate']:.0f}% | {s['time_median']:.2f} ({s['time_q1']:.2f}–{s['time_q3']:.2f}) "
            f"| {_cell(s['path_duration_median'], '.1f')} | {_cell(s['max_speed_median'], '.2f')} "
            f"| {_cell(s['max_tilt_deg_median'], '.1f')} "
            f"| {_cell(None if s['min_clearance_median'] is None else 1000 * s['min_clearance_median'], '.1f')} |"
            + fly_cell
        )
    return "\n".join(lines) + "\n"


def _save(fig: Any, path: Path) -> None:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    write_atomic(path, buf.getvalue())


def plot_scene(path: Path, scene: str, rows: Sequence[dict[str, Any]], planners: Sequence[str]) -> None:
    """PNG of one scene: time per planner (box plot, verified runs in green) and success rate per planner."""
    from matplotlib.figure import Figure

    planners = [p for p in planners if any(r["planner"] == p for r in rows)]
    fig = Figure(figsize=(11, 4.2))
    ax_time, ax_rate = fig.subplots(1, 2)
    by_planner = [[r for r in rows if r["planner"] == p] for p in planners]
    ax_time.boxplot([[r["time"] for r in runs] for runs in by_planner])
    ax_time.set_xticks(range(1, len(planners) + 1), planners)
    for i, runs in enumerate(by_planner, start=1):
        jitter = np.linspace(-0.12, 0.12, len(runs)) if len(runs) > 1 else [0.0]
        colors = ["tab:green" if r["verified"] else "0.5" for r in runs]
        ax_time.scatter(i + np.asarray(jitter), [r["time"] for r in runs], c=colors, s=14, zorder=3)
    ax_time.set_ylabel("planning time [s]")
    ax_time.set_title(f"{scene}: time per run (green: verified)")
    x = np.arange(len(planners))
    bars = ((-0.2, "ompl_solved", "solved (OMPL)", "0.7"), (0.2, "verified", "verified", "tab:green"))
    for shift, key, label, color in bars:
        rates = [sum(bool(r[key]) for r in runs) / len(runs) for runs in by_planner]
        ax_rate.bar(x + shift, rates, 0.4, label=label, color=color)
    ax_rate.set_xticks(x, planners)
    ax_rate.set_ylim(0, 1.05)
    ax_rate.set_ylabel("fraction of runs")
    ax_rate.set_title(f"{scene}: success rate")
    ax_rate.legend()
    fig.tight_layout()
    _save(fig, path)


def angle_sweeps(scenes: Sequence[tuple[str, float | None]]) -> dict[str, list[str]]:
    """Scenes that form an angle sweep: ``stem -> [scene names]`` for stems with two or more window angles.

    Parameters
    ----------
    scenes : sequence of (name, window angle or None)
        The stem of ``two_walls_50`` is ``two_walls``.
    """
    groups: dict[str, list[tuple[str, float]]] = {}
    for name, angle in scenes:
        m = re.fullmatch(r"(.+)_-?\d+(\.\d+)?", name)
        if m is not None and angle is not None:
            groups.setdefault(m.group(1), []).append((name, angle))
    return {stem: [n for n, _ in members] for stem, members in groups.items() if len({a for _, a in members}) >= 2}


def plot_angle_sweep(
    path: Path, stem: str, rows: Sequence[dict[str, Any]], planners: Sequence[str], holonomic: bool
) -> None:
    """PNG of an angle sweep: median time (q1–q3 bars) and median maximum speed (or path length) per angle."""
    from matplotlib.figure import Figure

    metric, label = ("path_length", "path length [m]") if holonomic else ("max_speed", "maximum speed [m/s]")
    fig = Figure(figsize=(11, 4.2))
    ax_time, ax_metric = fig.subplots(1, 2)
    angles = sorted({r["window_angle_deg"] for r in rows})
    for p in planners:
        mine = [r for r in rows if r["planner"] == p]
        t_med, t_lo, t_hi, m_med = [], [], [], []
        for a in angles:
            times = [r["time"] for r in mine if r["window_angle_deg"] == a]
            q1, q2, q3 = np.percentile(times, [25, 50, 75]) if times else (math.nan,) * 3
            t_med.append(q2)
            t_lo.append(q2 - q1)
            t_hi.append(q3 - q2)
            good = [r[metric] for r in mine if r["window_angle_deg"] == a and r["verified"] and r[metric] is not None]
            m_med.append(_median(good) if good else math.nan)
        ax_time.errorbar(angles, t_med, yerr=[t_lo, t_hi], marker="o", capsize=3, label=p)
        ax_metric.plot(angles, m_med, marker="o", label=p)
    ax_time.set_xlabel("window angle [deg]")
    ax_time.set_ylabel("planning time [s]")
    ax_time.set_title(f"{stem}: time (median, q1–q3)")
    ax_metric.set_xlabel("window angle [deg]")
    ax_metric.set_ylabel(label)
    ax_metric.set_title(f"{stem}: {label.split(' [')[0]} of verified runs (median)")
    for ax in (ax_time, ax_metric):
        ax.legend()
    fig.tight_layout()
    _save(fig, path)
