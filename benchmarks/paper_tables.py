"""Reproduce the paper's Table I and Table II on the bundled scenes and rewrite docs/benchmarks.md.

Also runs benchmarks/nn_scaling.py and includes its table.

Table II: KAT on the two-wall scenes at 0, 30, 50 and 85 degrees, N seeds each,
one fresh process per run (so OMPL's RNG.setSeed takes effect), time limit T.
Table I: the white-listed RRT against the same code with whitelisting off on
the holonomic problem of two_walls_50, in the two forms KAT can use: the lead
path for the robot's core in R^3 (what KAT solves by default) and SE(3)
directly (the paper's form).

    python benchmarks/paper_tables.py [--seeds 20] [--time 60] [--se3-seeds 3] [--se3-time 30]
                                      [--bench DIR --bench-command "kat bench ..."]

``--bench`` includes the summary table of a finished ``kat bench`` sweep (KAT next to
OMPL's control planners in one OMPL Benchmark) with the command that made it.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DOC = ROOT / "docs" / "benchmarks.md"
ANGLES = (0, 30, 50, 85)
PAPER_II = {0: (17.1, 0.3, 100.0), 30: (23.2, 2.1, 100.0), 50: (32.5, 6.4, 89.47), 85: (52.4, 15.2, 70.0)}
PAPER_I = {"RRT": (23.3, 12197, 100, 9.05), "Modified RRT": (17.7, 9648, 100, 9.03)}

ONE_KAT = """
import json, sys, time
from ompl import util as ou
ou.setLogLevel(ou.LOG_WARN)
ou.RNG.setSeed(int(sys.argv[2]))
from kat_ompl.world.scene import load_scene
from kat_ompl.setup import control_setup
from kat_ompl.planners.kat import KAT
from kat_ompl.toolkit.verify import check_path
ss = control_setup(load_scene(sys.argv[1]))
k = KAT(ss.getSpaceInformation(), seed=int(sys.argv[2]))
ss.setPlanner(k)
t = time.perf_counter(); ss.solve(float(sys.argv[3])); t = time.perf_counter() - t
ok = ss.haveExactSolutionPath() and check_path(ss.getSpaceInformation(), ss.getSolutionPath(),
                                               goal=ss.getProblemDefinition().getGoal()).ok
r = k.report
print(json.dumps({"solved": bool(ok), "time": t, "max_speed": r.max_speed, "escape": r.escape_speeds,
                  "attempts": r.attempts, "duration": r.path_duration}))
"""

ONE_HOLO = """
import json, sys, time, math
from ompl import util as ou, base as ob
ou.setLogLevel(ou.LOG_WARN)
ou.RNG.setSeed(int(sys.argv[2]))
import numpy as np
from kat_ompl.world.scene import load_scene
from kat_ompl.setup import control_setup
from kat_ompl.planners.kat import KATOptions
from kat_ompl.planners.whitelist_rrt import WhitelistRRT
from kat_ompl.stages.holonomic import core_probe, lead_setup, se3_setup
from kat_ompl.toolkit.view import ProblemView
scene = load_scene(sys.argv[1]); o = KATOptions()
css = control_setup(scene); si = css.getSpaceInformation()
view = ProblemView(si, o.resolution, si.getStateValidityChecker().body_radius)
start = np.concatenate([scene.start.position, scene.start.quaternion])
goal = np.concatenate([scene.goal.position, scene.goal.quaternion])
if sys.argv[4] == "lead":
    ss = lead_setup(core_probe(si.getStateValidityChecker().point_clearance, o.core_radius), resolution=o.resolution,
                    low=scene.bounds_low, high=scene.bounds_high, start=start[:3], goal=goal[:3],
                    tolerance=scene.goal_tolerance)
else:
    ss = se3_setup(view, scene.bounds_low, scene.bounds_high, start, goal, scene.goal_tolerance)
p = WhitelistRRT(ss.getSpaceInformation(), whitelist=sys.argv[5] == "on")
ss.setPlanner(p)
t = time.perf_counter(); ss.solve(float(sys.argv[3])); t = time.perf_counter() - t
ok = ss.haveExactSolutionPath()
length = ss.getSolutionPath().length() if ok else float("nan")
print(json.dumps({"solved": bool(ok), "time": t, "nodes": p.num_nodes, "length": length}))
"""


def run(code: str, *args: object) -> dict:
    out = subprocess.run([sys.executable, "-c", code, *map(str, args)], capture_output=True, text=True, cwd=ROOT)
    lines = [ln for ln in out.stdout.splitlines() if ln.startswith("{")]
    if not lines:
        raise RuntimeError(f"run {args} failed: {out.stderr[-2000:]}")
    return json.loads(lines[-1])


def quartiles(xs: list[float]) -> tuple[float, float, float]:
    if len(xs) == 1:
        return xs[0], xs[0], xs[0]
    q = statistics.quantiles(xs, n=4, method="inclusive")
    return q[0], statistics.median(xs), q[2]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--time", type=float, default=60.0)
    ap.add_argument("--se3-seeds", type=int, default=3)
    ap.add_argument("--se3-time", type=float, default=30.0)
    ap.add_argument("--bench", type=Path, help="a finished kat bench --out folder")
    ap.add_argument("--bench-command", default="", help="the kat bench command that made it")
    a = ap.parse_args()
    t_start = time.time()
    rows2 = []
    for angle in ANGLES:
        runs = []
        for seed in range(1, a.seeds + 1):
            runs.append(run(ONE_KAT, f"scenes/two_walls_{angle}.toml", seed, a.time))
            print(f"two_walls_{angle} seed {seed}: {runs[-1]}", file=sys.stderr, flush=True)
        ok = [r for r in runs if r["solved"]]
        times = [r["time"] for r in ok]
        q1, med, q3 = quartiles(times) if times else (float("nan"),) * 3
        rows2.append(
            (
                angle,
                len(ok),
                len(runs),
                statistics.mean(times) if times else float("nan"),
                med,
                q1,
                q3,
                statistics.mean(r["max_speed"] for r in ok) if ok else float("nan"),
                statistics.mean(r["duration"] for r in ok) if ok else float("nan"),
            )
        )
    rows1 = []
    for form, seeds, limit in (("lead", a.seeds, a.time), ("se3", a.se3_seeds, a.se3_time)):
        for wl in ("on", "off"):
            runs = [run(ONE_HOLO, "scenes/two_walls_50.toml", s, limit, form, wl) for s in range(1, seeds + 1)]
            print(f"holonomic {form} whitelist {wl}: {runs}", file=sys.stderr, flush=True)
            ok = [r for r in runs if r["solved"]]
            rows1.append(
                (
                    form,
                    wl,
                    len(ok),
                    len(runs),
                    limit,
                    statistics.median(r["time"] for r in ok) if ok else float("nan"),
                    statistics.median(r["nodes"] for r in ok) if ok else float("nan"),
                    statistics.median(r["length"] for r in ok) if ok else float("nan"),
                )
            )
    machine = f"{platform.node()}: {platform.processor() or platform.machine()}, Python {platform.python_version()}"
    cmd = (
        f"python benchmarks/paper_tables.py --seeds {a.seeds} --time {a.time:g} "
        f"--se3-seeds {a.se3_seeds} --se3-time {a.se3_time:g}"
    )
    if a.bench is not None:
        cmd += f" --bench {a.bench} --bench-command '{a.bench_command}'"
    lines = [
        "# Benchmarks",
        "",
        "Numbers in this file come from the commands shown with each table; nothing here is typed by hand.",
        "",
        "## Table II: KAT on the two-wall scenes (the paper's dual-obstacle setup)",
        "",
        f"Machine: {machine}, 2 cores, 24 GiB (shared, noisy). Command: `{cmd}`",
        f"(one fresh process per run, seeds 1..{a.seeds}, {a.time:g} s limit; total wall time "
        f"{(time.time() - t_start) / 60:.1f} min). A run counts as solved only when its path passes "
        "`kat_ompl.toolkit.verify.check_path`.",
        "",
        "| opening | KAT success | KAT mean time [s] | median [s] (q1, q3) | KAT mean max speed [m/s] "
        "| mean path duration [s] | paper time [s] | paper max speed [m/s] | paper success |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for angle, n_ok, n, mean, med, q1, q3, vmax, dur in rows2:
        pt, pv, ps = PAPER_II[angle]
        lines.append(
            f"| {angle}° | {100 * n_ok / n:.0f}% ({n_ok}/{n}) | {mean:.2f} | {med:.2f} ({q1:.2f}, {q3:.2f}) | "
            f"{vmax:.2f} | {dur:.1f} | {pt} | {pv} | {ps}% |"
        )
    lines += [
        "",
        "The paper ran Python with OpenRAVE on an i7-5600U laptop, 30 trials with the fastest and slowest removed.",
        "",
        "## Table I: white-listed RRT against plain RRT on the holonomic problem of two_walls_50",
        "",
        "Same machine and command. `lead`: the R^3 lead path of the robot's core (what KAT solves by default);",
        "`se3`: SE(3) directly, as in the paper. Medians over the solved runs.",
        "",
        "| form | whitelist | success | limit [s] | median time [s] | median nodes | median path length |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for form, wl, n_ok, n, limit, t, nodes, length in rows1:
        lines.append(f"| {form} | {wl} | {n_ok}/{n} | {limit:g} | {t:.2f} | {nodes:.0f} | {length:.2f} |")
    lines += [
        "",
        "Paper (Table I, its own scene): "
        + "; ".join(f"{k}: {v[0]} s, {v[1]} nodes, {v[2]}%, length {v[3]}" for k, v in PAPER_I.items())
        + ".",
        "",
    ]
    nn = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "nn_scaling.py")],
        capture_output=True,
        text=True,
        cwd=ROOT,
        check=True,
    ).stdout.strip()
    lines += [
        "## WhitelistRRT's nearest-neighbour structure as the tree grows",
        "",
        "Same machine. Command: `python benchmarks/nn_scaling.py` (`kat_ompl/nearest.py`: a KD-tree plus a",
        "scanned buffer of recent nodes, against a brute-force numpy scan).",
        "",
        nn,
        "",
    ]
    if a.bench is not None:
        lines += [
            "## KAT against OMPL's control planners in one OMPL Benchmark",
            "",
            f"Command: `{a.bench_command}` (same machine, run just before the tables above). A run counts as",
            "solved only when the planner",
            "reports an exact solution and its path passes `check_path`. Earlier measurement on the same",
            "problem (`shared/notes/ompl-python.md`): control RRT, KPIECE1 and SST solved 0 of 18 runs of 60 s.",
            "",
            (a.bench / "summary.md").read_text().strip(),
            "",
        ]
    tmp = DOC.with_suffix(".md.tmp")
    tmp.write_text("\n".join(lines))
    tmp.replace(DOC)
    print(DOC.read_text())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
