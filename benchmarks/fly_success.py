"""Executed success of KAT's plans: plan each scene with several seeds (``kat plan``), fly each plan in RotorPy.

For every scene and planner safety margin (``--margin``, default: the planner's default), ``--plans``
plans are made with ``kat plan SCENE --seed s [--set safety_margin=M]`` (s = 1, 2, ...) in a subprocess;
every solved plan is flown ``--trials`` times under each disturbance model (``kat_ompl.sim``, the same
trials as ``kat fly PLAN --trials T --seed 1 --disturbance D``) with the controller of ``kat fly``
(``--controller NAME=VALUE`` changes a ``TrackingGains`` field; ``--set NAME=VALUE`` a KAT option
of the plans), and the success per window with its 95% Wilson interval is printed and written as a
Markdown table: one row per plan, margin and disturbance, and a pooled row per scene, margin and
disturbance (the trials of all its plans).

Each plan and its trials are written as ``kat plan`` and ``kat fly`` write them, into
``OUT/<scene>/margin<M>[_<set>]/seed<s>/`` (``traj.csv``, ``traj.json``) and its
``<disturbance>[_<controller>]/`` folder. A second invocation reuses them (resume): a plan
already in its folder is not made again, and trials already flown with the same disturbance and
controller are read back (the first ``--trials`` of them when more were flown), so an interrupted
run loses nothing and a table with fewer trials per plan can be cut from a larger run.

Examples (the tables in docs/benchmarks.md)::

    python benchmarks/fly_success.py scenes/two_walls_50.toml scenes/two_walls_85.toml --plans 5 \\
        --trials 20 --workers 2 --out out/fly_success --md out/fly_success/windows.md
    python benchmarks/fly_success.py scenes/two_walls_50.toml --plans 5 --trials 10 \\
        --margin 0 0.01 0.02 0.04 --workers 2 --out out/fly_success --md out/fly_success/margins.md
    python benchmarks/fly_success.py scenes/two_walls_50.toml --plans 5 --trials 10 --set speed_max=2 \
        --controller position_filter=0.02 aero_compensation=true --workers 2 --out out/fly_success
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from kat_ompl.planners.kat import KATOptions
from kat_ompl.sim.controller import TrackingGains
from kat_ompl.sim.disturbances import Disturbance, load_disturbance
from kat_ompl.sim.execute import TrialResult, default_gains, run_trials
from kat_ompl.sim.summary import rate_text, summarize, write_outputs
from kat_ompl.world.scene import load_scene


def _row(cells: list[str], results: list[TrialResult], n_windows: int) -> str:
    s = summarize(results, n_windows)
    windows = " | ".join(rate_text(w) for w in s["windows"])
    pos, att = s["position_error"], s["attitude_error_deg"]
    return (
        f"| {' | '.join(cells)} | {s['trials']} | {windows} | {rate_text(s['all'])} | "
        f"{1000 * pos['median']:.1f} / {1000 * pos['worst']:.1f} | {att['median']:.1f} / {att['worst']:.1f} |"
    )


def _gains(disturbance: Disturbance, settings: list[str]) -> TrackingGains:
    """``kat fly``'s controller for ``disturbance`` with the ``NAME=VALUE`` changes of ``--controller``."""
    changes: dict[str, Any] = {}
    for item in settings:
        name, _, text = item.partition("=")
        default = TrackingGains().get(name)
        changes[name] = text.lower() in ("1", "true", "yes") if isinstance(default, bool) else float(text)
    return dataclasses.replace(default_gains(disturbance), **changes)


def _reuse(folder: Path, header: dict[str, Any], trials: int) -> list[TrialResult] | None:
    """The first ``trials`` trials already in ``folder/fly.json`` if it was flown with the same header."""
    try:
        doc = json.loads((folder / "fly.json").read_text())
    except (OSError, ValueError):
        return None
    if {k: doc.get(k) for k in header} != header or len(doc["trials"]) < trials:
        return None
    with np.load(folder / "paths.npz") as npz:
        paths = {name: npz[name] for name in npz.files}
    out = []
    for rec in doc["trials"][:trials]:
        fields = dict(rec, window_clearance=tuple(math.inf if c is None else c for c in rec["window_clearance"]))
        fields["windows_passed"] = tuple(rec["windows_passed"])
        fields["min_clearance"] = math.inf if rec["min_clearance"] is None else rec["min_clearance"]
        out.append(TrialResult(**fields, path=paths[f"trial{rec['trial']}"]))
    return out


def _plan(scene: Path, seed: int, margin: float, default_margin: float, sets: list[str], folder: Path) -> str | None:
    """Make (or find) the plan in ``folder``; ``None`` when solved, else why not."""
    csv_path = folder / "traj.csv"
    if csv_path.with_suffix(".json").is_file():
        return None
    folder.mkdir(parents=True, exist_ok=True)
    cmd = [sys.executable, "-m", "kat_ompl", "plan", str(scene), "--seed", str(seed), "--out", str(csv_path)]
    if margin != default_margin:
        cmd += ["--set", f"safety_margin={margin}"]
    for item in sets:
        cmd += ["--set", item]
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        lines = done.stdout.strip().splitlines() + done.stderr.strip().splitlines()
        return lines[-1] if lines else f"exit status {done.returncode}"
    return None


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scenes", nargs="+", type=Path)
    ap.add_argument("--plans", type=int, default=2, help="plans per scene and margin (seeds 1..N), default 2")
    ap.add_argument("--trials", type=int, default=20, help="trials per plan and disturbance, default 20")
    ap.add_argument("--disturbance", nargs="+", default=["indoor"], help="models or TOML files, default indoor")
    ap.add_argument("--margin", nargs="+", type=float, help="planner safety margins [m], default the planner's")
    ap.add_argument("--set", nargs="*", default=[], metavar="NAME=VALUE", help="other KAT options of the plans")
    ap.add_argument("--controller", nargs="*", default=[], metavar="NAME=VALUE", help="TrackingGains changes")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--out", type=Path, default=Path("out/fly_success"))
    ap.add_argument("--md", type=Path, help="Markdown table file (default OUT/fly_success.md)")
    a = ap.parse_args()
    models = [load_disturbance(d) for d in a.disturbance]
    default_margin = KATOptions().safety_margin
    margins = a.margin or [default_margin]
    tag = "_".join(c.replace("=", "") for c in a.controller)
    md_path = a.md or a.out / "fly_success.md"
    rows: list[str] = []
    pooled: list[str] = []
    n_windows = 0
    start = time.perf_counter()
    for scene in a.scenes:
        n_windows = len(load_scene(scene).windows)
        for margin in margins:
            per_model: dict[str, list[TrialResult]] = {name: [] for name, _ in models}
            for seed in range(1, a.plans + 1):
                variant = "_".join([f"margin{margin:g}", *(item.replace("=", "") for item in a.set)])
                folder = a.out / scene.stem / variant / f"seed{seed}"
                why = _plan(scene, seed, margin, default_margin, a.set, folder)
                if why is not None:
                    print(f"{scene.stem} margin {margin:g} seed {seed}: not solved ({why})", flush=True)
                    cells = [scene.stem, f"{1000 * margin:g}", f"seed {seed}", "not solved", "0"]
                    rows.append("| " + " | ".join(cells) + " |" + " – |" * (n_windows + 3))
                    continue
                json_path = folder / "traj.json"
                for name, model in models:
                    gains = _gains(model, a.controller)
                    header = {"plan": str(json_path), "scene": scene.stem, "seed": 1, "disturbance_name": name,
                              "disturbance": model.as_dict(), "controller": gains.as_dict()}  # fmt: skip
                    fly_folder = folder / (f"{name}_{tag}" if tag else name)
                    results = _reuse(fly_folder, header, a.trials)
                    if results is None:
                        results = run_trials(json_path, model, 1, a.trials, gains=gains, workers=a.workers)
                        write_outputs(fly_folder, results, n_windows, header)
                    per_model[name] += results
                    rows.append(_row([scene.stem, f"{1000 * margin:g}", f"seed {seed}", name], results, n_windows))
                    print(rows[-1], f"({time.perf_counter() - start:.0f} s)", flush=True)
            for name, results in per_model.items():
                if results:
                    cells = [scene.stem, f"{1000 * margin:g}", f"{a.plans} plans pooled", name]
                    pooled.append(_row(cells, results, n_windows))
    heads = " | ".join(f"window {w + 1}" for w in range(n_windows))
    controller = ", ".join(a.controller) or "kat fly's default"
    planner = ", ".join(a.set) or "KAT's defaults"
    table = [
        f"Planner options: {planner} (and the margin of each row); controller: {controller}; "
        f"{a.trials} trials per plan.",
        "",
        f"| scene | safety margin [mm] | plan | disturbance | trials | {heads} | all windows | "
        "largest position error [mm] median / worst | largest attitude error [deg] median / worst |",
        "| --- | ---: | --- | --- | ---: |" + " --- |" * n_windows + " --- | ---: | ---: |",
        *rows,
        *pooled,
    ]
    text = "\n".join(table) + "\n"
    print(text)
    md_path.parent.mkdir(parents=True, exist_ok=True)
    md_path.write_text(text)
    print(f"wrote {md_path} ({time.perf_counter() - start:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
