"""When does it fail: executed success against one disturbance intensity at a time, from ``indoor``, per controller.

The default plans of each scene (``kat plan SCENE --seed s``, s = 1 .. ``--plans``, made as
``benchmarks/fly_success.py`` makes them) are flown ``--trials`` times (trials ``--seed 1`` of
``kat fly``, so trial ``i`` is the same draw everywhere) by each controller of
``kat fly --controller`` under ``indoor`` with one field changed at a time:

* ``wind_speed`` (mean horizontal wind, m/s; ``indoor``: 0), ``--wind``;
* ``gust_std`` (gust standard deviation per axis, m/s; ``indoor``: 0.5), ``--gust``;
* ``motor_time_constant`` (s; ``indoor``: 0.02), ``--lag`` (the ``kat`` and ``se3`` controllers
  feed the planned thrusts that far ahead, as ``kat fly`` does).

It writes a Markdown table (success of both windows with its 95% Wilson interval, the plans of a
scene pooled, per intensity and controller), the largest intensity at which at least 90% of the
trials passed (the largest tested value up to which every tested value passed at least 90%), and a
figure (one panel per field). ``--table`` adds a table of every controller on the same plans under
whole named models (``--table-trials`` trials per plan). ``--gains NAME=VALUE`` changes a field of
the ``kat`` controller's ``TrackingGains`` (as ``fly_success.py --controller`` does).

Plans and trials are written under ``OUT`` as ``fly_success.py`` writes them
(``OUT/plans/<scene>/seed<s>/`` and one folder per disturbance and controller beside the plan), and a
second invocation reuses them (the first trials of a folder flown with the same header).

Example (the tables and figure in docs/benchmarks.md)::

    python benchmarks/fly_sweep.py scenes/two_walls_50.toml scenes/two_walls_85.toml --plans 2 --trials 5 \\
        --table indoor outdoor --table-trials 10 --out out/fly_sweep --md out/fly_sweep/sweep.md \\
        --figure docs/img/fly_sweep.png
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path
from typing import Any

from fly_success import _gains, _plan, _reuse, _row

from kat_ompl.dynamics.model import QuadrotorModel
from kat_ompl.io.trajectory import read_plan
from kat_ompl.planners.kat import KATOptions
from kat_ompl.sim.disturbances import NAMED, Disturbance
from kat_ompl.sim.execute import TrialResult, run_trials
from kat_ompl.sim.summary import rate_text, summarize, wilson_interval, write_outputs
from kat_ompl.sim.trackers import CONTROLLERS, controller_record
from kat_ompl.viz.plot import plt, save
from kat_ompl.world.scene import Scene, load_scene

AXES = {
    "wind_speed": "mean wind [m/s]",
    "gust_std": "gust standard deviation [m/s]",
    "motor_time_constant": "motor time constant [ms]",
}
"""The fields swept, with their axis labels."""

PASS = 0.9
"""The success rate the "largest intensity" column asks for."""


class Flights:
    """Plans made once and trials flown once (or read back) per plan, disturbance and controller."""

    def __init__(self, out: Path, plans: int, gains: list[str]) -> None:
        self.out = out
        self.plans = plans
        self.gains = gains
        self.margin = KATOptions().safety_margin
        self.models: dict[Path, QuadrotorModel] = {}

    def plan_paths(self, scene: Path) -> list[Path]:
        """The solved plans of ``scene`` (``traj.json``), made if missing."""
        found = []
        for seed in range(1, self.plans + 1):
            folder = self.out / "plans" / scene.stem / f"seed{seed}"
            why = _plan(scene, seed, self.margin, self.margin, [], folder)
            if why is None:
                found.append(folder / "traj.json")
            else:
                print(f"{scene.stem} seed {seed}: not solved ({why})", flush=True)
        return found

    def fly(
        self, plan: Path, scene: Scene, tag: str, disturbance: Disturbance, controller: str, trials: int
    ) -> list[TrialResult]:
        """The first ``trials`` trials of ``plan`` under ``disturbance`` (called ``tag``) with ``controller``."""
        gains = _gains(disturbance, self.gains)
        if plan not in self.models:
            self.models[plan] = read_plan(plan).model
        record = controller_record(controller, self.models[plan], gains)
        header: dict[str, Any] = {"plan": str(plan), "scene": scene.name, "seed": 1, "disturbance_name": tag,
                                  "disturbance": disturbance.as_dict(), "controller": record}  # fmt: skip
        suffix = "_".join([controller, *(g.replace("=", "") for g in self.gains)])
        folder = plan.parent / f"{tag}_{suffix}"
        results = _reuse(folder, header, trials)
        if results is None:
            results = run_trials(plan, disturbance, 1, trials, gains=gains, controller=controller)
            write_outputs(folder, results, len(scene.windows), header)
        return results


def sweep_points(a: argparse.Namespace) -> list[tuple[str, float, str, Disturbance]]:
    """``(field, value, tag, disturbance)`` for every tested intensity; ``indoor``'s own value is tagged ``indoor``."""
    indoor = NAMED["indoor"]
    values = {"wind_speed": a.wind, "gust_std": a.gust, "motor_time_constant": a.lag}
    points = []
    for field, vals in values.items():
        for v in vals:
            model = dataclasses.replace(indoor, **{field: v})
            tag = "indoor" if model == indoor else f"indoor_{field}{v:g}"
            points.append((field, v, tag, model))
    return points


def largest_passing(rows: list[tuple[float, int, int]]) -> str:
    """The largest value of ``(value, passed, trials)`` up to which every value passed at least :data:`PASS`."""
    best = "none"
    for value, passed, n in sorted(rows):
        if n == 0 or passed < PASS * n:
            break
        best = f"{value:g}"
    return best


def figure(points: dict[tuple[str, str, str], list[tuple[float, int, int]]], path: Path, title: str) -> None:
    """One panel per field: success of both windows (Wilson interval) against intensity, per scene and controller.

    Each curve's label gives its largest intensity with at least :data:`PASS` (:func:`largest_passing`).
    """
    fig, axes = plt.subplots(1, len(AXES), figsize=(5 * len(AXES), 4), sharey=True)
    series = sorted({(scene, controller) for _, scene, controller in points})
    colours = {key: f"C{i}" for i, key in enumerate(series)}
    for ax, (field, label) in zip(axes, AXES.items(), strict=True):
        scale = 1000.0 if field == "motor_time_constant" else 1.0
        for (f, scene, controller), rows in sorted(points.items()):
            if f != field:
                continue
            rows = sorted(rows)
            x = [scale * v for v, _, _ in rows]
            rate = [k / n for _, k, n in rows]
            intervals = [wilson_interval(k, n) for _, k, n in rows]
            err = [[r - lo for r, (lo, _) in zip(rate, intervals, strict=True)],
                   [hi - r for r, (_, hi) in zip(rate, intervals, strict=True)]]  # fmt: skip
            best = largest_passing([(scale * v, k, n) for v, k, n in rows])
            style = "-o" if controller == CONTROLLERS[0] else "--s"
            text = f"{scene}, {controller}: >= 90% up to {best}"
            ax.errorbar(x, rate, yerr=err, fmt=style, capsize=3, color=colours[(scene, controller)], label=text)
        ax.axhline(PASS, color="grey", lw=0.8, ls=":")
        ax.set_xlabel(label)
        ax.set_ylim(-0.05, 1.05)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="lower left")
    axes[0].set_ylabel("both windows passed")
    fig.suptitle(title)
    fig.tight_layout()
    save(fig, path)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scenes", nargs="+", type=Path)
    ap.add_argument("--plans", type=int, default=2, help="plans per scene (seeds 1..N), default 2")
    ap.add_argument("--trials", type=int, default=5, help="trials per plan and sweep point, default 5")
    ap.add_argument("--controllers", nargs="+", default=list(CONTROLLERS), choices=CONTROLLERS)
    ap.add_argument("--wind", nargs="*", type=float, default=[0.0, 2.0, 4.0, 6.0], help="mean winds [m/s]")
    ap.add_argument("--gust", nargs="*", type=float, default=[0.0, 0.5, 1.5, 3.0], help="gust std [m/s]")
    ap.add_argument("--lag", nargs="*", type=float, default=[0.0, 0.02, 0.04, 0.06], help="motor lags [s]")
    ap.add_argument("--table", nargs="*", default=[], help="named models for the controller table")
    ap.add_argument("--table-trials", type=int, default=10, help="trials per plan in the controller table")
    ap.add_argument("--gains", nargs="*", default=[], metavar="NAME=VALUE", help="TrackingGains changes (kat)")
    ap.add_argument("--out", type=Path, default=Path("out/fly_sweep"))
    ap.add_argument("--md", type=Path, help="Markdown file (default OUT/fly_sweep.md)")
    ap.add_argument("--figure", type=Path, help="PNG file (default OUT/fly_sweep.png)")
    a = ap.parse_args()
    flights = Flights(a.out, a.plans, a.gains)
    start = time.perf_counter()
    plans = {scene: flights.plan_paths(scene) for scene in a.scenes}
    scenes = {scene: load_scene(scene) for scene in a.scenes}
    n_windows = {scene: len(s.windows) for scene, s in scenes.items()}
    gains = ", ".join(a.gains) or "defaults"
    lines = [
        f"{a.plans} plan(s) per scene (seeds 1..{a.plans}), {a.trials} trials per plan and point, pooled; "
        f"`kat` gains: {gains}.",
        "",
        "| field | value | scene | controller | trials | both windows |",
        "| --- | ---: | --- | --- | ---: | --- |",
    ]
    curves: dict[tuple[str, str, str], list[tuple[float, int, int]]] = {}
    for field, value, tag, model in sweep_points(a):
        for scene, paths in plans.items():
            for controller in a.controllers:
                results = [r for p in paths for r in flights.fly(p, scenes[scene], tag, model, controller, a.trials)]
                s = summarize(results, n_windows[scene])["all"]
                curves.setdefault((field, scene.stem, controller), []).append((value, s["passed"], s["attempted"]))
                lines.append(f"| {field} | {value:g} | {scene.stem} | {controller} | {len(results)} | {rate_text(s)} |")
                print(lines[-1], f"({time.perf_counter() - start:.0f} s)", flush=True)
    lines += ["", f"Largest intensity at which at least {100 * PASS:.0f}% passed both windows:", ""]
    lines += ["| field | scene | controller | largest value |", "| --- | --- | --- | ---: |"]
    for (field, scene_name, controller), rows in sorted(curves.items()):
        lines.append(f"| {field} | {scene_name} | {controller} | {largest_passing(rows)} |")
    if a.table:
        heads = " | ".join(f"window {w + 1}" for w in range(max(n_windows.values())))
        lines += [
            "",
            f"Every controller on the same plans, {a.table_trials} trials per plan, pooled:",
            "",
            f"| scene | disturbance | controller | trials | {heads} | all windows | largest position error [mm] "
            "median / worst | largest attitude error [deg] median / worst |",
            "| --- | --- | --- | ---: |" + " --- |" * max(n_windows.values()) + " --- | ---: | ---: |",
        ]
        for name in a.table:
            for scene, paths in plans.items():
                for controller in a.controllers:
                    results = [
                        r
                        for p in paths
                        for r in flights.fly(p, scenes[scene], name, NAMED[name], controller, a.table_trials)
                    ]
                    lines.append(_row([scene.stem, name, controller], results, n_windows[scene]))
                    print(lines[-1], f"({time.perf_counter() - start:.0f} s)", flush=True)
    text = "\n".join(lines) + "\n"
    print(text)
    md_path = a.md or a.out / "fly_sweep.md"
    md_path.parent.mkdir(parents=True, exist_ok=True)
    md_path.write_text(text)
    wrote = [md_path]
    if curves:  # with --wind, --gust and --lag all empty only the controller table is made
        wrote.append(a.figure or a.out / "fly_sweep.png")
        title = f"Executed success from indoor, one field at a time ({a.plans} plan(s) per scene x {a.trials} trials)"
        figure(curves, wrote[-1], title)
    print(f"wrote {', '.join(map(str, wrote))} ({time.perf_counter() - start:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
