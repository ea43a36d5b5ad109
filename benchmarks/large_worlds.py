"""Planning time, peak memory and deadline overshoot of `kat scene` and `kat plan` against the obstacle count.

The scenes are ``scenes/two_walls_50.toml`` with 10^0 ... 10^5 extra 5 cm boxes beside the corridor
(``2 <= |y| <= 2.95`` m, anywhere in x and z; seeded), and the same scene with a closed floor mesh of
196,608 triangles (an 18 x 6 x 0.2 m slab subdivided 7 times) under the corridor. Each command runs in
its own process; its wall time and peak resident memory come from ``os.wait4``.

    python benchmarks/large_worlds.py --out docs/large_worlds.md [--counts 0,1,2,3,4,5] [--seeds 3]
        [--time 5] [--deadline 1]
    python benchmarks/large_worlds.py --tables queries --counts 0,1,2,3,4 --out queries.md
    python benchmarks/large_worlds.py --tables versions --counts 5 --seeds 5 --baseline 9ebdf82 --out v.md
    python benchmarks/large_worlds.py --tables maps --seeds 3 [--baseline ce0efe9] --out maps.md

Columns: `kat scene` (load, validate, summary); `kat plan --time T` (default 5 s: whether it solved,
the median planning time, that is the time of ``ss.solve(T)`` as `kat plan` prints it, the median
wall time of the whole process with the scene loading, the largest peak memory); `kat plan --time D`
(default 1 s, which no seed meets): the largest overshoot of the planning time over ``D``.

``--tables maps`` (issue 21) runs the same columns on voxel worlds, each beside the box-list version of
the same obstacles: the dense block (10^5 boxes of 1 cm, centres uniform in a 20 x 20 x 4 cm block in a
corner of ``two_walls_50``, far from the path) as ``[[obstacles]]`` boxes and, its centres as a point
cloud, as a ``type = "points"`` obstacle with 1 cm voxels; and an OctoMap of 10^5 occupied 5 cm leaves
(seeded cells of the 5 cm grid in the side strips, written by pyoctomap) as a ``type = "octomap"``
obstacle and as 10^5 boxes; ``two_walls_50`` alone comes first, for the machine's speed at the time. A
second table gives ``load_scene``'s CPU time and the CPU time of each query on the OctoMap and on its
boxes, in this process, and with ``--baseline COMMIT`` on the boxes at that commit too (random poses
and points; the answers are compared). A third runs ``solve`` in this process with deadlines on the
process's CPU time instead of the clock (``--time`` and ``--deadline`` of CPU), which a shared machine's
load does not stretch: solved or not, and the CPU time spent past the deadline before ``solve`` returns.

Every command is the ``kat`` program as a user runs it (``python -m kat_ompl``, which is what the
console script runs). ``--tables versions --baseline COMMIT`` checks the old version out with ``git
worktree`` into a temporary folder and runs its ``kat scene`` and ``kat plan --time T`` (through
``PYTHONPATH``, in the same virtual environment) in turn with this version's, seed by seed, so that
both meet the same machine: the median wall time of each whole command, the median planning time,
the largest peak memory.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

ROOT = Path(__file__).resolve().parent.parent
BASE = ROOT / "scenes" / "two_walls_50.toml"
KAT = [sys.executable, "-m", "kat_ompl"]


def box_scene(count: int, folder: Path) -> Path:
    """``two_walls_50`` plus ``count`` 5 cm boxes beside the corridor, written to ``folder``."""
    rng = np.random.default_rng(count)
    y = rng.choice([-1.0, 1.0], count) * rng.uniform(2.0, 2.95, count)
    points = np.column_stack([rng.uniform(-1, 17, count), y, rng.uniform(0.1, 4.9, count)])
    path = folder / f"boxes_{count}.toml"
    path.write_text(BASE.read_text() + "\n" + boxes_toml(0.05, points, places=4))
    return path


def boxes_toml(size: float, centres: np.ndarray, places: int | None = None) -> str:
    """``[[obstacles]]`` boxes of one size at these centres (with ``places`` decimals, else in full)."""
    text = (lambda v: f"{v:.{places}f}") if places is not None else repr
    return "\n".join(
        f'[[obstacles]]\ntype = "box"\nsize = [{size}, {size}, {size}]\nposition = [{text(x)}, {text(y)}, {text(z)}]\n'
        for x, y, z in centres.tolist()
    )


def mesh_scene(folder: Path) -> Path:
    """``two_walls_50`` plus a closed floor slab of 196,608 triangles (``floor.stl`` beside the scene)."""
    slab = trimesh.creation.box(extents=(18.0, 6.0, 0.2))
    for _ in range(7):
        slab = slab.subdivide()
    slab.apply_translation((8.0, 0.0, 0.1))
    slab.export(folder / "floor.stl")
    path = folder / "floor_mesh.toml"
    path.write_text(BASE.read_text() + '\n[[obstacles]]\ntype = "mesh"\nfile = "floor.stl"\n')
    return path


DENSE_COUNT = 100_000
DENSE_LOW, DENSE_HIGH = (16.8, 2.8, 0.0), (17.0, 3.0, 0.04)
"""The dense block: 10^5 boxes of 1 cm whose centres are uniform in this 20 x 20 x 4 cm block [m]."""
LEAF = 0.05
"""Edge of the OctoMap's leaves [m]."""


def dense_centres() -> np.ndarray:
    rng = np.random.default_rng(21)
    return rng.uniform(np.add(DENSE_LOW, 0.005), np.subtract(DENSE_HIGH, 0.005), (DENSE_COUNT, 3))


def dense_scenes(folder: Path) -> list[tuple[Path, str]]:
    """The dense block as boxes, and its centres as a point cloud of 1 cm voxels."""
    centres = dense_centres()
    boxes = folder / "dense_boxes.toml"
    boxes.write_text(BASE.read_text() + "\n" + boxes_toml(0.01, centres))
    np.save(folder / "dense.npy", centres)
    points = folder / "dense_points.toml"
    points.write_text(BASE.read_text() + '\n[[obstacles]]\ntype = "points"\nfile = "dense.npy"\nvoxel = 0.01\n')
    return [(boxes, "dense block, 10^5 boxes of 1 cm"), (points, "dense block centres as points, 1 cm voxels")]


def strip_cells(count: int) -> np.ndarray:
    """Centres of ``count`` distinct cells of the 5 cm grid beside the corridor (``2 <= |y| <= 2.95``), seeded."""
    rng = np.random.default_rng(5)
    cells = np.zeros((0, 3), dtype=np.int64)
    while len(cells) < count:
        y = rng.choice([-1.0, 1.0], count) * rng.uniform(2.0, 2.95 - LEAF, count)
        p = np.column_stack([rng.uniform(-1, 17 - LEAF, count), y, rng.uniform(0.1, 4.9 - LEAF, count)])
        cells = np.unique(np.vstack([cells, np.floor(p / LEAF).astype(np.int64)]), axis=0)
    return (cells[rng.permutation(len(cells))[:count]] + 0.5) * LEAF


def octomap_scenes(folder: Path, count: int = 100_000) -> list[tuple[Path, str]]:
    """An OctoMap of ``count`` occupied 5 cm leaves (``strips.bt``, by pyoctomap), and the same cells as boxes."""
    import pyoctomap

    centres = strip_cells(count)
    tree = pyoctomap.OcTree(LEAF)
    tree.updateNodes(centres.tolist(), True)
    tree.updateInnerOccupancy()
    tree.writeBinary(str(folder / "strips.bt"))
    octomap = folder / "strips_octomap.toml"
    octomap.write_text(BASE.read_text() + '\n[[obstacles]]\ntype = "octomap"\nfile = "strips.bt"\n')
    boxes = folder / "strips_boxes.toml"
    boxes.write_text(BASE.read_text() + "\n" + boxes_toml(LEAF, centres))
    size = (folder / "strips.bt").stat().st_size / 1e6
    return [
        (octomap, f"OctoMap, {count:,} leaves of 5 cm ({size:.2f} MB .bt)"),
        (boxes, f"the same {count:,} cells as boxes"),
    ]


def scene_costs(path: Path, repeats: int = 2000) -> dict[str, Any]:
    """``load_scene``'s CPU time [s], and the CPU time [us] and answers of each query, on seeded random poses."""
    from kat_ompl.world.geometry import quaternion_from_rpy_deg
    from kat_ompl.world.scene import load_scene

    t0 = time.process_time()
    scene = load_scene(path)
    load = time.process_time() - t0
    checker = scene.collision_checker()
    point = checker.point_clearance()
    rng = np.random.default_rng(0)
    poses = [
        (tuple(rng.uniform(scene.bounds_low, scene.bounds_high)), tuple(quaternion_from_rpy_deg(*q)))
        for q in rng.uniform(-60, 60, (repeats, 3))
    ]
    costs, answers = [], []
    for query in (checker.in_collision, checker.clearance, lambda p, q: point(*p)):
        t0 = time.process_time()
        answers.append([query(p, q) for p, q in poses])
        costs.append(1e6 * (time.process_time() - t0) / repeats)
    return {"load": load, "costs": costs, "answers": answers}


def map_query_costs(octomap: Path, boxes: Path, baseline: str, work: Path) -> list[str]:
    """``--tables maps``' second table: the OctoMap and its boxes in this version, and the boxes at ``baseline``.

    The baseline runs ``--costs-of`` of this script in a process of its own, with its checkout on
    ``PYTHONPATH``. Collisions must agree exactly, distances within the pruning tolerance (1 %).
    """
    results = [("OctoMap, this version", scene_costs(octomap))]
    results.append(("the same cells as boxes, this version", scene_costs(boxes)))
    if baseline:
        with checked_out(baseline, work) as old:
            out = work / "costs.json"
            env = {**os.environ, "PYTHONPATH": str(old)}
            command = [sys.executable, str(Path(__file__).resolve()), "--costs-of", str(boxes), "--out", str(out)]
            subprocess.run(command, check=True, env=env)
            results.append((f"the same cells as boxes, {baseline}", json.loads(out.read_text())))
    hits, clear, point = results[0][1]["answers"]
    for _, other in results[1:]:
        assert other["answers"][0] == hits, "a collision answer differs"
        for mine, theirs in ((clear, other["answers"][1]), (point, other["answers"][2])):
            assert all(abs(u - v) <= 0.011 * max(u, v) + 2e-9 for u, v in zip(mine, theirs, strict=True))
    rows = [
        "| obstacles | load_scene CPU [s] | in_collision [us] | clearance [us] | point clearance [us] |",
        "| --- | --- | --- | --- | --- |",
    ]
    for label, r in results:
        rows.append(f"| {label} | {r['load']:.2f} | " + " | ".join(f"{c:.1f}" for c in r["costs"]) + " |")
    return rows


def cpu_deadlines(scenes: list[tuple[Path, str]], seeds: int, limit: float, deadline: float) -> list[str]:
    """``--tables maps``' third table: ``solve`` in this process under a deadline on the process's CPU time.

    The machine is shared, so a wall-clock deadline is overrun by whatever else runs; a termination
    condition on ``time.process_time()`` measures the planner's own response: solved within ``limit`` s
    of CPU (and the CPU time it took), and the CPU time from a ``deadline`` to the return of ``solve``.
    """
    from ompl import base as ob

    from kat_ompl.planners.kat import KAT
    from kat_ompl.setup.setups import control_setup
    from kat_ompl.world.scene import load_scene

    rows = [
        f"| obstacles | solved in {limit:g} s of CPU | largest CPU time to solve [s] "
        f"| largest CPU time past a deadline of {deadline:g} s [s] |",
        "| --- | --- | --- | --- |",
    ]
    for path, label in scenes:
        scene = load_scene(path)
        solved, spent, over = 0, [], []
        for seed in range(1, seeds + 1):
            for budget in (limit, deadline):
                ss = control_setup(scene)
                planner = KAT(ss.getSpaceInformation(), seed=seed)
                ss.setPlanner(planner)
                ss.setup()
                t0 = time.process_time()
                status = planner.solve(
                    ob.PlannerTerminationCondition(lambda t0=t0, b=budget: time.process_time() - t0 > b)
                )
                used = time.process_time() - t0
                if budget == limit:
                    solved += status.asString() == "Exact solution"
                    spent.append(used)
                else:
                    over.append(used - deadline)
        rows.append(f"| {label} | {solved}/{seeds} | {max(spent):.2f} | {max(over):+.3f} |")
        print(rows[-1], flush=True)
    return rows


@contextlib.contextmanager
def checked_out(commit: str, work: Path) -> Iterator[Path]:
    """The repository at ``commit`` in a temporary ``git worktree`` under ``work``, removed at the end."""
    old = work / "baseline"
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(old), commit],
                   check=True, capture_output=True)  # fmt: skip
    try:
        yield old
    finally:
        subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(old)], check=False)


def run(args: list[str], cwd: Path, pythonpath: Path | None = None) -> tuple[int, str, float, float]:
    """One command (of the version in ``pythonpath``, default this one): (exit status, stdout, wall time [s], peak
    resident memory [MB])."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}  # buffered output, as for a user
    if pythonpath is not None:
        env["PYTHONPATH"] = str(pythonpath)
    t0 = time.perf_counter()
    with tempfile.TemporaryFile("w+") as out:
        proc = subprocess.Popen(args, stdout=out, stderr=subprocess.DEVNULL, cwd=cwd, env=env)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t0
        proc.returncode = os.waitstatus_to_exitcode(status)
        out.seek(0)
        text = out.read()
    return proc.returncode, text, wall, usage.ru_maxrss / 1024.0


def planning_time(stdout: str) -> float:
    """The ``planning time: X s`` figure `kat plan` prints [s] (nan when missing)."""
    for line in stdout.splitlines():
        if line.startswith("planning time: "):
            return float(line.split()[2])
    return float("nan")


def measure(scene: Path, label: str, seeds: int, limit: float, deadline: float, work: Path) -> str:
    """One table row for one scene."""
    status, _, scene_wall, scene_rss = run([*KAT, "scene", str(scene)], work)
    if status != 0:
        return f"| {label} | kat scene failed (exit {status}) |"
    solved, plan_t, plan_wall, rss = 0, [], [], [scene_rss]
    over = []
    for seed in range(1, seeds + 1):
        out = work / f"{scene.stem}_{seed}.csv"
        cmd = [*KAT, "plan", str(scene), "--seed", str(seed), "--out", str(out)]
        status, text, wall, peak = run([*cmd, "--time", str(limit)], work)
        solved += status == 0
        plan_t.append(planning_time(text))
        plan_wall.append(wall)
        rss.append(peak)
        _, text, _, peak = run([*cmd, "--time", str(deadline)], work)
        over.append(planning_time(text) - deadline)
        rss.append(peak)
    size = scene.stat().st_size / 1e6
    return (
        f"| {label} | {size:.2f} | {scene_wall:.1f} | {scene_rss:.0f} | {solved}/{seeds} | "
        f"{statistics.median(plan_t):.2f} | {max(plan_t):.2f} | {statistics.median(plan_wall):.1f} | "
        f"{max(rss):.0f} | {max(over):+.3f} |"
    )


def versions(scenes: list[tuple[Path, str]], baseline: str, seeds: int, limit: float, work: Path) -> list[str]:
    """Rows of ``--tables versions``: the version at ``baseline`` and this one, in turn on each seed."""
    rows = []
    with checked_out(baseline, work) as old:
        for scene, label in scenes:
            result: dict[str, dict[str, list[float]]] = {
                v: {"scene": [], "solved": [], "plan": [], "wall": [], "rss": []} for v in (baseline, "this version")
            }
            for seed in range(1, seeds + 1):
                for version, path in ((baseline, old), ("this version", None)):
                    r = result[version]
                    status, _, wall, peak = run([*KAT, "scene", str(scene)], work, path)
                    r["scene"].append(wall if status == 0 else math.nan)
                    r["rss"].append(peak)
                    out = work / f"{scene.stem}_{seed}.csv"
                    cmd = [*KAT, "plan", str(scene), "--seed", str(seed), "--time", str(limit), "--out", str(out)]
                    status, text, wall, peak = run(cmd, work, path)
                    r["solved"].append(status == 0)
                    r["plan"].append(planning_time(text))
                    r["wall"].append(wall)
                    r["rss"].append(peak)
            for version, r in result.items():
                solved_walls = [w for w, ok in zip(r["wall"], r["solved"], strict=True) if ok]
                rows.append(
                    f"| {label} | {version} | {statistics.median(r['scene']):.2f} | {sum(r['solved']):.0f}/{seeds} | "
                    f"{statistics.median(r['plan']):.2f} | {max(r['plan']):.2f} | {statistics.median(r['wall']):.2f} | "
                    f"{max(solved_walls, default=math.nan):.2f} | {max(r['wall']):.2f} | {max(r['rss']):.0f} |"
                )
                print(rows[-1], flush=True)
    return rows


def query_costs(counts: list[int], repeats: int = 2000) -> list[str]:
    """Per-query cost [us] of the loop and of the broad phase, in this process (``--tables queries``).

    Random robot poses and points in the bounds of ``two_walls_50`` with ``count`` extra boxes; the
    answers of the two are compared on every query as well (they must be equal).
    """
    from kat_ompl.world.collision import CollisionChecker, PointClearance
    from kat_ompl.world.geometry import quaternion_from_rpy_deg
    from kat_ompl.world.scene import load_scene

    rows = [
        "| extra boxes | in_collision loop [us] | in_collision tree [us] | clearance loop [us] | clearance tree [us] "
        "| point clearance loop [us] | point clearance tree [us] |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    with tempfile.TemporaryDirectory() as tmp:
        for count in counts:
            scene = load_scene(box_scene(count, Path(tmp)))
            rng = np.random.default_rng(0)
            n = repeats if count <= 1000 else repeats // 10
            poses = [
                (tuple(rng.uniform(scene.bounds_low, scene.bounds_high)), tuple(quaternion_from_rpy_deg(*q)))
                for q in rng.uniform(-60, 60, (n, 3))
            ]
            cells = []
            for name in ("in_collision", "clearance", "point"):
                answers = []
                for broad in (False, True):
                    if name == "point":
                        query = PointClearance(scene.obstacles, broad_phase=broad)
                        call = [(query, p) for p, _ in poses]
                    else:
                        method = getattr(CollisionChecker(scene.obstacles, scene.robot, broad_phase=broad), name)
                        call = [(method, (p, q)) for p, q in poses]
                    t0 = time.perf_counter()
                    answers.append([f(*args) for f, args in call])
                    cells.append(f"{1e6 * (time.perf_counter() - t0) / n:.1f}")
                assert answers[0] == answers[1], f"{name}: the broad phase differs from the loop at {count} boxes"
            rows.append(f"| {count:,} | " + " | ".join(cells) + " |")
            print(rows[-1], flush=True)
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--counts", default="0,1,2,3,4,5", help="powers of ten of the extra boxes")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--time", type=float, default=5.0, help="planning time limit of the main runs [s]")
    ap.add_argument("--deadline", type=float, default=1.0, help="time limit of the overshoot runs [s]")
    ap.add_argument("--no-mesh", action="store_true", help="leave out the floor-mesh scene")
    ap.add_argument(
        "--tables",
        default="commands",
        choices=("commands", "queries", "versions", "maps"),
        help="commands (the table above), queries (per-query costs), versions (against --baseline) or maps",
    )
    ap.add_argument("--baseline", default="", help="the old commit of --tables versions (and of maps' boxes)")
    ap.add_argument("--costs-of", type=Path, help=argparse.SUPPRESS)  # one scene's scene_costs, as JSON, to --out
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args()
    if a.tables == "versions" and not a.baseline:
        ap.error("--tables versions needs --baseline COMMIT")
    if a.costs_of is not None:
        a.out.write_text(json.dumps(scene_costs(a.costs_of)))
        return 0
    load = ", ".join(f"{v:.1f}" for v in os.getloadavg())
    if a.tables == "queries":
        counts = [0] + [10 ** int(p) for p in a.counts.split(",")]
        rows = query_costs(counts)
        head = f"Machine: {platform.machine()}, {os.cpu_count()} cores; load average at the start {load}."
        command = f"Command: `python benchmarks/large_worlds.py --tables queries --counts {a.counts} --out {a.out}`"
        a.out.write_text("\n".join([head, command, "", *rows]) + "\n")
        return 0
    if a.tables == "versions":
        with tempfile.TemporaryDirectory() as tmp:
            work = Path(tmp)
            scenes = [(box_scene(10 ** int(p), work), f"{10 ** int(p):,} boxes") for p in a.counts.split(",")]
            rows = versions(scenes, a.baseline, a.seeds, a.time, work)
        lines = [
            f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}; "
            f"load average at the start {load}.",
            f"Command: `python benchmarks/large_worlds.py --tables versions --counts {a.counts} --seeds {a.seeds} "
            f"--time {a.time:g} --baseline {a.baseline} --out {a.out}`",
            "",
            f"| extra obstacles | version | median kat scene [s] | solved in {a.time:g} s | median planning time [s] "
            f"| largest planning time [s] | median kat plan wall time [s] | largest wall time of a solved run [s] "
            f"| largest kat plan wall time [s] | largest peak memory [MB] |",
            "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
            *rows,
        ]
        a.out.write_text("\n".join(lines) + "\n")
        print(f"wrote {a.out}")
        return 0
    command = (
        f"--tables maps --seeds {a.seeds} --time {a.time:g} --deadline {a.deadline:g}"
        f"{' --baseline ' + a.baseline if a.baseline else ''}"
        if a.tables == "maps"
        else f"--counts {a.counts} --seeds {a.seeds} --time {a.time:g} --deadline {a.deadline:g}"
        f"{' --no-mesh' if a.no_mesh else ''}"
    )
    lines = [
        f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}; "
        f"load average at the start {load}.",
        f"Command: `python benchmarks/large_worlds.py {command} --out {a.out}`",
        "",
        f"| extra obstacles | scene file [MB] | kat scene [s] | kat scene peak memory [MB] "
        f"| solved in {a.time:g} s | median planning time [s] | largest planning time [s] "
        f"| median kat plan wall time [s] | largest peak memory [MB] "
        f"| largest overshoot of --time {a.deadline:g} [s] |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        if a.tables == "maps":
            scenes = [(BASE, "two_walls_50 alone"), *dense_scenes(work), *octomap_scenes(work)]
        else:
            scenes = [(box_scene(10 ** int(p), work), f"{10 ** int(p):,} boxes") for p in a.counts.split(",")]
            if not a.no_mesh:
                scenes.append((mesh_scene(work), "floor mesh, 196,608 triangles"))
        for scene, label in scenes:
            lines.append(measure(scene, label, a.seeds, a.time, a.deadline, work))
            print(lines[-1], flush=True)
        if a.tables == "maps":
            lines += ["", *map_query_costs(scenes[3][0], scenes[4][0], a.baseline, work)]
            lines += ["", *cpu_deadlines(scenes, a.seeds, a.time, a.deadline)]
    a.out.write_text("\n".join(lines) + "\n")
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
