"""Stage 1's lead path alone, with and without the passage probes (issue 23).

For each scene and seed, KAT's lead-path problem (``lead_setup`` with the core probe at ``core_radius``
x ``length_scale``, motions checked every half core radius) is solved by WhitelistRRT twice: with the
:class:`kat_ompl.stages.holonomic.PassageSampler` KAT gives it (``passage_probes`` and
``probe_radius`` at their defaults) and with uniform samples only (``passage_probes = 0``, as before).
A row gives the runs solved within the time limit, the median and largest solve time (unsolved runs
at the limit; the path simplifier is not run), and the median iterations and point-clearance queries,
which do not depend on the machine's load.

    python benchmarks/lead_paths.py --seeds 10 --time 20 --out lead_paths.md [--scenes a,b] [--probe-radius R]

Each run is its own process (this file with ``--worker``), with OMPL's RNG and the sampler's
generator seeded by the seed, so a row can be replayed.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_SCENES = (
    "scenes/two_walls_50.toml,scenes/two_walls_85.toml,benchmarks/scenes/off_line_side.toml,"
    "benchmarks/scenes/mesh_with_pillar.toml,benchmarks/scenes/small_quad.toml,benchmarks/scenes/tight_window.toml,"
    "benchmarks/scenes/tight_window_60.toml,benchmarks/scenes/tight_small_quad.toml"
)


def lead_problem(
    scene_file: str | Path, seed: int, probes: int, probe_radius: float
) -> tuple[Any, Any, Any, list[int]]:
    """KAT's lead-path problem of a scene: the SimpleSetup, its WhitelistRRT, the PassageSampler (given to
    the planner when ``probes`` > 0) and a one-element list counting the point-clearance queries."""
    import numpy as np

    from kat_ompl import KAT, control_setup, load_scene
    from kat_ompl.planners.kat import KATOptions
    from kat_ompl.planners.whitelist_rrt import WhitelistRRT
    from kat_ompl.stages.holonomic import PassageSampler, core_probe, lead_setup

    scene = load_scene(scene_file)
    o = KATOptions(probe_radius=probe_radius)
    o = o.scaled(KAT(control_setup(scene).getSpaceInformation(), o).length_scale())
    query = scene.collision_checker().point_clearance()
    queries = [0]

    def clearance(x: float, y: float, z: float) -> float:
        queries[0] += 1
        return query(x, y, z)

    resolution = o.core_radius / 2
    ss = lead_setup(
        core_probe(clearance, o.core_radius),
        resolution=resolution,
        low=scene.bounds_low,
        high=scene.bounds_high,
        start=scene.start.position,
        goal=scene.goal.position,
        tolerance=scene.goal_tolerance,
    )
    si = ss.getSpaceInformation()
    planner = WhitelistRRT(si)
    sampler = PassageSampler(
        si.allocStateSampler(),
        clearance,
        core_radius=o.core_radius,
        resolution=resolution,
        radius=o.probe_radius,
        low=scene.bounds_low,
        high=scene.bounds_high,
        rng=np.random.default_rng(seed),
        probes=probes,
    )
    if probes:
        planner.set_sampler(sampler)
    ss.setPlanner(planner)
    return ss, planner, sampler, queries


def worker(scene_file: str, seed: int, limit: float, probes: int, probe_radius: float) -> dict:
    """One lead-path run; its record."""
    from ompl import base as ob
    from ompl import util as ou

    ou.setLogLevel(ou.LOG_WARN)
    ou.RNG.setSeed(seed)
    ss, planner, sampler, queries = lead_problem(scene_file, seed, probes, probe_radius)
    t0 = time.perf_counter()
    solved = bool(ss.solve(ob.timedPlannerTerminationCondition(limit))) and ss.haveExactSolutionPath()
    elapsed = time.perf_counter() - t0
    return {
        "solved": solved,
        "time": elapsed if solved else limit,
        "iterations": planner.iterations,
        "queries": queries[0],
        "openings": sampler.openings,
    }


def run(scene: str, seed: int, limit: float, probes: int, probe_radius: float) -> dict:
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", scene, str(seed), str(limit), str(probes)]
    cmd.append(str(probe_radius))
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=limit + 120)
    lines = proc.stdout.strip().splitlines()
    if proc.returncode != 0 or not lines:
        raise SystemExit(f"lead_paths.py: {scene} seed {seed}: {proc.stderr.strip()[-500:]}")
    return json.loads(lines[-1])


def row(name: str, probes: int, runs: list[dict]) -> str:
    times = [r["time"] for r in runs]
    cells = [
        name,
        str(probes),
        f"{sum(r['solved'] for r in runs)}/{len(runs)}",
        f"{statistics.median(times):.2f}",
        f"{max(times):.2f}",
        f"{statistics.median(r['iterations'] for r in runs):.0f}",
        f"{statistics.median(r['queries'] for r in runs):.0f}",
    ]
    return "| " + " | ".join(cells) + " |"


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] == "--worker":
        scene, seed, limit, probes, radius = argv[1:6]
        print(json.dumps(worker(scene, int(seed), float(limit), int(probes), float(radius))))
        sys.stdout.flush()
        os._exit(0)  # skip the bindings' teardown
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seeds", type=int, default=10, help="seeds 1..N per scene, default 10")
    p.add_argument("--time", type=float, default=20.0, help="time limit of one run [s], default 20 (holonomic_time)")
    p.add_argument("--scenes", default=DEFAULT_SCENES, help="comma-separated scene files, relative to the repository")
    p.add_argument("--probe-radius", type=float, help="probe_radius [m, x length_scale], default KAT's")
    p.add_argument("--out", type=Path, default=Path("lead_paths.md"), help="Markdown table, default lead_paths.md")
    args = p.parse_args(argv)
    from kat_ompl.planners.kat import KATOptions

    default = KATOptions().passage_probes
    radius = KATOptions().probe_radius if args.probe_radius is None else args.probe_radius
    t0 = time.perf_counter()
    lines = [
        "| scene | passage_probes | solved | median time [s] | largest time [s] | median iterations | median queries |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for scene in args.scenes.split(","):
        path = str(ROOT / scene.strip())
        for probes in (0, default):
            runs = [run(path, seed, args.time, probes, radius) for seed in range(1, args.seeds + 1)]
            lines.append(row(Path(path).stem, probes, runs))
            print(lines[-1], flush=True)
    head = (
        f"{args.seeds} seed(s), time limit {args.time:g} s, probe_radius {radius:g} m x length_scale; "
        f"Python {platform.python_version()}, {os.cpu_count()} CPU(s), {(time.perf_counter() - t0) / 60:.1f} min "
        "in all.\n\n"
    )
    args.out.write_text(head + "\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
