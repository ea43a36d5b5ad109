"""Executed success of KAT's plans: plan each scene with several seeds (``kat plan``), fly each plan in RotorPy.

For every scene, ``--plans`` plans are made with ``kat plan SCENE --seed s`` (s = 1, 2, ...) in a
subprocess; every solved plan is flown ``--trials`` times under each disturbance model
(``kat_ompl.sim``, the same trials as ``kat fly PLAN --trials T --seed 1 --disturbance D``), and the
success per window with its 95% Wilson interval is printed and written as a Markdown table
(one row per plan and disturbance, and a pooled row per scene and disturbance). Each plan's
trials are also written as ``kat fly`` writes them, into ``OUT/<scene>/seed<s>/<disturbance>/``.

Example (the table in docs/benchmarks.md)::

    python benchmarks/fly_success.py scenes/two_walls_50.toml --plans 2 --trials 20 \\
        --disturbance nominal indoor --workers 2 --out out/fly_success
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

from kat_ompl.sim.disturbances import load_disturbance
from kat_ompl.sim.execute import TrialResult, default_gains, run_trials
from kat_ompl.sim.summary import rate_text, summarize, write_outputs
from kat_ompl.world.scene import load_scene


def _row(scene: str, plan: str, dist: str, results: list[TrialResult], n_windows: int) -> str:
    s = summarize(results, n_windows)
    windows = " | ".join(rate_text(w) for w in s["windows"])
    pos, att = s["position_error"], s["attitude_error_deg"]
    return (
        f"| {scene} | {plan} | {dist} | {s['trials']} | {windows} | {rate_text(s['all'])} | "
        f"{1000 * pos['median']:.1f} / {1000 * pos['worst']:.1f} | {att['median']:.1f} / {att['worst']:.1f} |"
    )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scenes", nargs="+", type=Path)
    ap.add_argument("--plans", type=int, default=2, help="plans per scene (seeds 1..N), default 2")
    ap.add_argument("--trials", type=int, default=20, help="trials per plan and disturbance, default 20")
    ap.add_argument("--disturbance", nargs="+", default=["indoor"], help="models or TOML files, default indoor")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--out", type=Path, default=Path("out/fly_success"))
    ap.add_argument("--md", type=Path, help="Markdown table file (default OUT/fly_success.md)")
    a = ap.parse_args()
    models = [load_disturbance(d) for d in a.disturbance]
    md_path = a.md or a.out / "fly_success.md"
    rows: list[str] = []
    pooled: list[str] = []
    n_windows = 0
    start = time.perf_counter()
    for scene in a.scenes:
        n_windows = len(load_scene(scene).windows)
        per_model: dict[str, list[TrialResult]] = {name: [] for name, _ in models}
        for seed in range(1, a.plans + 1):
            folder = a.out / scene.stem / f"seed{seed}"
            folder.mkdir(parents=True, exist_ok=True)
            csv_path = folder / "traj.csv"
            cmd = [sys.executable, "-m", "kat_ompl", "plan", str(scene), "--seed", str(seed), "--out", str(csv_path)]
            done = subprocess.run(cmd, capture_output=True, text=True)
            if done.returncode != 0:
                print(f"{scene.stem} seed {seed}: not solved ({done.stdout.strip().splitlines()[:1]})", flush=True)
                rows.append(f"| {scene.stem} | seed {seed} | not solved | 0 |" + " – |" * (n_windows + 3))
                continue
            for name, model in models:
                gains = default_gains(model)
                results = run_trials(
                    csv_path.with_suffix(".json"), model, 1, a.trials, scene_path=scene, gains=gains, workers=a.workers
                )
                header = {"plan": str(csv_path), "scene": scene.stem, "seed": 1, "disturbance_name": name,
                          "disturbance": model.as_dict(), "controller": gains.as_dict()}  # fmt: skip
                write_outputs(folder / name, results, n_windows, header)
                per_model[name] += results
                rows.append(_row(scene.stem, f"seed {seed}", name, results, n_windows))
                print(rows[-1], f"({time.perf_counter() - start:.0f} s)", flush=True)
        for name, results in per_model.items():
            if results:
                pooled.append(_row(scene.stem, f"{a.plans} plans pooled", name, results, n_windows))
    heads = " | ".join(f"window {w + 1}" for w in range(n_windows))
    table = [
        f"| scene | plan | disturbance | trials | {heads} | all windows | "
        "largest position error [mm] median / worst | largest attitude error [deg] median / worst |",
        "| --- | --- | --- | ---: |" + " --- |" * n_windows + " --- | ---: | ---: |",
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
