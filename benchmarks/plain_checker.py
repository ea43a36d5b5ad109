"""The plain-checker script against `kat plan`: whole-process time on the same scenes and seeds.

For each seed and scene, `kat plan SCENE --seed N` and `python examples/plain_checker.py SCENE
--seed N` run as whole processes, one after the other (one process at a time, interleaved so that a
drift in the machine's speed hits both alike). Each run's wall time and CPU time (user + system, of
the process and its children) are measured from outside; the planning time, the stage times and the
validity calls are read from what the run prints. The table gives, per run, the plain script's time
over `kat plan`'s; the summary the median and the largest ratio and how many runs solved.

    python benchmarks/plain_checker.py --seeds 10 --scenes two_walls_50,two_walls_85 [--time 60] \\
        [--baseline COMMIT [--repo PATH]] [--json out.json]

With ``--baseline COMMIT`` the commit's tree is exported (``git archive``, from ``--repo``, by default
this checkout) into a temporary folder and its own `kat plan` and plain script run too, through
``PYTHONPATH`` in the same virtual environment, right after this version's on each scene and seed:
both versions' ratios, measured under the same load. Issue 23's target: the median wall-time ratio
at most 3, none above 10, every run solved.
"""

from __future__ import annotations

import argparse
import dataclasses
import io
import json
import math
import os
import platform
import re
import resource
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from collections.abc import Iterable
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


@dataclasses.dataclass(frozen=True)
class Run:
    """One whole-process run: wall and CPU seconds, whether it solved, and what it printed about its time."""

    wall: float
    cpu: float
    solved: bool
    planning: float
    stages: dict[str, float]
    calls: int


@dataclasses.dataclass(frozen=True)
class Pair:
    """`kat plan` and the plain script of one version on one scene and seed."""

    version: str
    scene: str
    seed: int
    kat: Run
    plain: Run


def timed(cmd: list[str], tree: Path) -> Run:
    """Run ``cmd`` with the package of ``tree`` first on the path, to its end, and measure it from outside."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=tree, env=env)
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


def run_pair(version: str, tree: Path, scene: str, seed: int, limit: float) -> Pair:
    """`kat plan` then the plain script of the version in ``tree`` on ``scene`` (bundled name or file)."""
    path = Path(scene) if scene.endswith(".toml") else ROOT / "scenes" / f"{scene}.toml"
    kat = [sys.executable, "-c", "import sys; from kat_ompl.cli import main; sys.exit(main())"]
    kat += ["plan", str(path), "--seed", str(seed), "--time", str(limit)]
    plain = [sys.executable, str(tree / "examples" / "plain_checker.py"), str(path), "--seed", str(seed)]
    plain += ["--time", str(limit)]
    return Pair(version, path.stem, seed, timed(kat, tree), timed(plain, tree))


def export(commit: str, repo: Path, into: Path) -> Path:
    """The tree of ``commit`` (of the git repository ``repo``) written into the folder ``into``."""
    archive = subprocess.run(["git", "-C", str(repo), "archive", commit], capture_output=True, check=True).stdout
    with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
        tar.extractall(into, filter="data")
    return into


def table(pairs: list[Pair]) -> list[str]:
    """The per-run table and the per-scene summary, Markdown."""
    lines = [
        "| version | scene | seed | `kat plan` wall [s] | plain wall [s] | wall ratio | `kat plan` CPU [s] "
        "| plain CPU [s] | CPU ratio | plain planning [s] | plain isStateValid calls | solved (kat, plain) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for p in pairs:
        k, q = p.kat, p.plain
        lines.append(
            f"| {p.version} | {p.scene} | {p.seed} | {k.wall:.2f} | {q.wall:.2f} | {q.wall / k.wall:.2f} | "
            f"{k.cpu:.2f} | {q.cpu:.2f} | {q.cpu / k.cpu:.2f} | {_median([q.planning])} | {q.calls or '-'} | "
            f"{'yes' if k.solved else 'no'}, {'yes' if q.solved else 'no'} |"
        )
    lines += [
        "",
        "| version | scene | plain solved | median wall ratio | largest wall ratio | median CPU ratio "
        "| largest CPU ratio | median plain planning [s] | median `kat plan` planning [s] |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for version in dict.fromkeys(p.version for p in pairs):
        mine = [p for p in pairs if p.version == version]
        for scene in [*dict.fromkeys(p.scene for p in mine), "all"]:
            sel = [p for p in mine if scene in ("all", p.scene)]
            wall = [p.plain.wall / p.kat.wall for p in sel]
            cpu = [p.plain.cpu / p.kat.cpu for p in sel]
            lines.append(
                f"| {version} | {scene} | {sum(p.plain.solved for p in sel)}/{len(sel)} | "
                f"{statistics.median(wall):.2f} | {max(wall):.2f} | {statistics.median(cpu):.2f} | {max(cpu):.2f} | "
                f"{_median(p.plain.planning for p in sel)} | {_median(p.kat.planning for p in sel)} |"
            )
    return lines


def _median(values: Iterable[float]) -> str:
    """The median to 2 decimals, or "-" when a run did not print its figure (an older script)."""
    known = list(values)
    return "-" if any(math.isnan(v) for v in known) else f"{statistics.median(known):.2f}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10, help="seeds 1..N (default 10)")
    ap.add_argument("--first-seed", type=int, default=1)
    ap.add_argument("--scenes", default="two_walls_50,two_walls_85", help="comma-separated bundled names or files")
    ap.add_argument("--time", type=float, default=60.0, help="planning time limit of each run [s]")
    ap.add_argument("--baseline", default="", help="a commit whose kat plan and plain script run interleaved too")
    ap.add_argument("--repo", type=Path, default=ROOT, help="the git repository of --baseline (default: this one)")
    ap.add_argument("--json", type=Path, help="write every run's figures here")
    args = ap.parse_args()
    load0 = os.getloadavg()
    t0 = time.perf_counter()
    pairs: list[Pair] = []
    with tempfile.TemporaryDirectory(prefix="plain_baseline_") as tmp:
        versions = [("this version", ROOT)]
        if args.baseline:
            versions.append((args.baseline, export(args.baseline, args.repo, Path(tmp))))
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            for scene in args.scenes.split(","):
                for version, tree in versions:
                    p = run_pair(version, tree, scene, seed, args.time)
                    pairs.append(p)
                    print(
                        f"{version}, {p.scene} seed {seed}: kat plan {p.kat.wall:.2f} s, plain {p.plain.wall:.2f} s "
                        f"({p.plain.wall / p.kat.wall:.2f} x), solved {p.kat.solved}/{p.plain.solved}",
                        file=sys.stderr,
                        flush=True,
                    )
    load1 = os.getloadavg()
    print(
        f"Machine: {platform.machine()}, {os.cpu_count()} CPU(s), Python {platform.python_version()}; load average "
        f"{load0[0]:.2f} at the start, {load1[0]:.2f} at the end; {(time.perf_counter() - t0) / 60:.1f} min in all."
    )
    print()
    print("\n".join(table(pairs)))
    if args.json:
        args.json.write_text(json.dumps([dataclasses.asdict(p) for p in pairs], indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
