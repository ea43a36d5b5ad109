"""The plain-checker script against `kat plan`: whole-process time on the same scenes and seeds.

For each scene and seed, `kat plan SCENE --seed N` and `python examples/plain_checker.py SCENE
--seed N` run as whole processes, one after the other (one process at a time, interleaved so that a
drift in the machine's speed hits both alike). Each run's wall time and CPU time (user + system, of
the process and its children) are measured from outside; the planning time and the stage times are
read from what the run prints. The table gives, per run, the plain script's time over `kat plan`'s;
the summary the median and the largest ratio and how many runs solved.

    python benchmarks/plain_checker.py --seeds 10 --scenes two_walls_50,two_walls_85 [--time 60] [--json out.json]

Issue 23's target: the median wall-time ratio at most 3, none above 10, every run solved.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import re
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
EXAMPLE = ROOT / "examples" / "plain_checker.py"


@dataclasses.dataclass(frozen=True)
class Run:
    """One whole-process run: wall and CPU seconds, whether it solved, and what it printed about its time."""

    wall: float
    cpu: float
    solved: bool
    planning: float
    stages: dict[str, float]
    calls: int


def timed(cmd: list[str]) -> Run:
    """Run ``cmd`` to its end and measure it (wall clock and the children's CPU time)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    out = proc.stdout
    planning = re.search(r"planning time: ([0-9.]+) s", out)
    stages = re.search(r"stage times \[s\]: (.*)", out)
    calls = re.search(r"(\d+) isStateValid calls", out)
    return Run(
        wall=wall,
        cpu=cpu,
        solved=proc.returncode == 0,
        planning=float(planning.group(1)) if planning else float("nan"),
        stages={k: float(v) for k, v in (item.rsplit(" ", 1) for item in stages.group(1).split(", "))}
        if stages
        else {},
        calls=int(calls.group(1)) if calls else 0,
    )


def commands(scene: str, seed: int, limit: float) -> tuple[list[str], list[str]]:
    """`kat plan` and the plain-checker script on ``scene`` (a bundled name or a file) with ``seed``."""
    path = ROOT / "scenes" / f"{scene}.toml" if not scene.endswith(".toml") else Path(scene)
    kat = [sys.executable, "-c", "import sys; from kat_ompl.cli import main; sys.exit(main())"]
    kat += ["plan", str(path), "--seed", str(seed), "--time", str(limit)]
    plain = [sys.executable, str(EXAMPLE), str(path), "--seed", str(seed), "--time", str(limit)]
    return kat, plain


def table(rows: list[tuple[str, int, Run, Run]]) -> list[str]:
    """The per-run table and the per-scene summary, Markdown."""
    lines = [
        "| scene | seed | `kat plan` wall [s] | plain wall [s] | wall ratio | `kat plan` CPU [s] | plain CPU [s] "
        "| CPU ratio | plain planning [s] | plain isStateValid calls | solved (kat, plain) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for scene, seed, kat, plain in rows:
        lines.append(
            f"| {scene} | {seed} | {kat.wall:.2f} | {plain.wall:.2f} | {plain.wall / kat.wall:.2f} | {kat.cpu:.2f} | "
            f"{plain.cpu:.2f} | {plain.cpu / kat.cpu:.2f} | {plain.planning:.2f} | {plain.calls} | "
            f"{'yes' if kat.solved else 'no'}, {'yes' if plain.solved else 'no'} |"
        )
    lines += [
        "",
        "| scene | plain solved | median wall ratio | largest wall ratio | median CPU ratio | largest CPU ratio "
        "| median plain planning [s] | median `kat plan` planning [s] |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    scenes = list(dict.fromkeys(r[0] for r in rows))
    for name in [*scenes, "all"]:
        sel = [r for r in rows if name in ("all", r[0])]
        wall = [p.wall / k.wall for _, _, k, p in sel]
        cpu = [p.cpu / k.cpu for _, _, k, p in sel]
        plain_planning = statistics.median(p.planning for *_, p in sel)
        kat_planning = statistics.median(k.planning for _, _, k, _ in sel)
        lines.append(
            f"| {name} | {sum(p.solved for *_, p in sel)}/{len(sel)} | {statistics.median(wall):.2f} | "
            f"{max(wall):.2f} | {statistics.median(cpu):.2f} | {max(cpu):.2f} | {plain_planning:.2f} | "
            f"{kat_planning:.2f} |"
        )
    return lines


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10, help="seeds 1..N (default 10)")
    ap.add_argument("--first-seed", type=int, default=1)
    ap.add_argument("--scenes", default="two_walls_50,two_walls_85", help="comma-separated bundled names or files")
    ap.add_argument("--time", type=float, default=60.0, help="planning time limit of each run [s]")
    ap.add_argument("--json", type=Path, help="write every run's figures here")
    args = ap.parse_args()
    load0 = os.getloadavg()
    t0 = time.perf_counter()
    rows: list[tuple[str, int, Run, Run]] = []
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        for scene in args.scenes.split(","):
            kat_cmd, plain_cmd = commands(scene, seed, args.time)
            kat, plain = timed(kat_cmd), timed(plain_cmd)
            rows.append((Path(scene).stem, seed, kat, plain))
            print(
                f"{Path(scene).stem} seed {seed}: kat plan {kat.wall:.2f} s, plain {plain.wall:.2f} s "
                f"({plain.wall / kat.wall:.2f} x), solved {kat.solved}/{plain.solved}",
                file=sys.stderr,
                flush=True,
            )
    load1 = os.getloadavg()
    print(
        f"Machine: {platform.machine()}, {os.cpu_count()} CPU(s), Python {platform.python_version()}; load average "
        f"{load0[0]:.2f} at the start, {load1[0]:.2f} at the end; {(time.perf_counter() - t0) / 60:.1f} min in all."
    )
    print()
    print("\n".join(table(rows)))
    if args.json:
        args.json.write_text(
            json.dumps(
                [
                    {"scene": s, "seed": n, "kat_plan": dataclasses.asdict(k), "plain": dataclasses.asdict(p)}
                    for s, n, k, p in rows
                ],
                indent=1,
            )
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
