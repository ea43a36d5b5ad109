"""KAT and OMPL's planners in indoor buildings: the generated kinds of ``kat_ompl.world.buildings`` and,
optionally, the public OMPL.app environments converted by ``benchmarks/public_buildings.py``.

For every environment and seed (a generated kind is drawn anew from each seed; a public scene is fixed and
only the planners' seeds change) it runs, each in its own process seeded with the seed:

(a) OMPL's geometric RRTConnect on SE(3) with the same robot box and the package's validity checker
    (``kat_ompl.geometric_setup``): the feasibility reference, ``--reference-time`` (10 s);
(b) KAT through ``kat_ompl.control_setup`` + ``ss.setPlanner(KAT(si))`` + ``ss.solve(time)`` (``--time``, 60 s);
    a solved path is written with ``kat_ompl.io.trajectory.write_plan`` as ``kat plan --out`` writes it,
    the obstacles are exported as ``kat scene --export`` does, and the path is re-flown independently by
    ``shared/tools/check_traj.py traj.csv --mesh obstacles.stl --margin 0.02`` (``--check-margin``);
(c) OMPL's control RRT (``oc.RRT``) on the same control setup, as a peer (``--rrt-time``, 20 s);
(d) OMPL's control SST when the bindings can construct it (OMPL 2.0.1's cannot: reported as unavailable).

Per run it records: solved (an exact solution), planning time, flight duration, route length (the path's
polyline), average speed (route over flight), smallest clearance (KAT: its report's, measured along the path
and its certification sub-states; the others: at the path's states, the geometric path interpolated to
5 cm), KAT's failure (``KAT.report.failure``) and the re-flight verdict. It prints one markdown row per
environment (``--table FILE`` writes it too, and a JSON of every run beside it)::

    python benchmarks/buildings.py [--kinds two_rooms_door,stairwell_shaft] [--seeds 5] [--time 60]
        [--rrt-time 20] [--reference-time 10] [--public benchmarks/public] [--workers 1] [--quick]
        [--table buildings.md] [--work DIR]

``--seeds N`` runs seeds 1..N (``--seeds 2,7`` the ones listed). ``--quick``: one seed, KAT 15 s,
RRTConnect and RRT 5 s. ``--workers N`` runs N processes at once (the machine of ``docs/benchmarks.md``
has 2 cores: planning times grow when they share one). Runs' files (scenes, trajectories, meshes) go to
``--work`` (default: a new folder under the system's temporary folder, printed at the start).
"""

from __future__ import annotations

import argparse
import concurrent.futures
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
import traceback
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
CHECK_TRAJ = ROOT.parent / "shared" / "tools" / "check_traj.py"
PLANNERS = ("rrtconnect", "kat", "rrt", "sst")
INTERPOLATION_STEP = 0.05
"""Spacing [m] of the states a geometric path is interpolated to for its clearance."""


# ---------------------------------------------------------------------------
# One run, in its own process (``--worker JOB.json``)
# ---------------------------------------------------------------------------


def _polyline(points: Any) -> float:
    import numpy as np

    p = np.asarray(points, float)
    return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1))) if len(p) > 1 else 0.0


def geometric_route(scene: Any, seconds: float) -> dict[str, Any]:
    """OMPL's geometric RRTConnect on SE(3) for ``scene`` (the package's checker and robot box), ``seconds`` [s].

    The record: ``solved`` (an exact solution), ``plan_time`` [s], ``status``, ``straight_blocked`` (whether
    the straight motion from start to goal is invalid, by OMPL's motion check); when solved, ``route_length``
    [m] (the polyline of the positions) and ``min_clearance`` [m] at the path interpolated to 5 cm.
    """
    import numpy as np
    from ompl import geometric as og

    from kat_ompl.dynamics.spaces import array_to_pose
    from kat_ompl.setup import geometric_setup

    ss = geometric_setup(scene)
    si = ss.getSpaceInformation()
    ss.setPlanner(og.RRTConnect(si))
    t0 = time.perf_counter()
    status = ss.solve(seconds)
    out: dict[str, Any] = {"plan_time": time.perf_counter() - t0, "status": status.asString()}
    ends = [si.allocState(), si.allocState()]
    for pose, state in zip((scene.start, scene.goal), ends, strict=True):
        array_to_pose(np.concatenate([pose.position, pose.quaternion]), state)
    out["straight_blocked"] = not si.checkMotion(*ends)
    out["solved"] = bool(status) and ss.haveExactSolutionPath()
    if out["solved"]:
        path = ss.getSolutionPath()
        out["route_length"] = path.length()  # SE(3) distance, positions dominate
        path.interpolate(max(2, math.ceil(path.length() / INTERPOLATION_STEP)))
        states = [path.getState(i) for i in range(path.getStateCount())]
        poses = [
            ((s.getX(), s.getY(), s.getZ()), (s.rotation().w, s.rotation().x, s.rotation().y, s.rotation().z))
            for s in states
        ]
        checker = scene.collision_checker()
        out["route_length"] = _polyline([p for p, _ in poses])
        out["min_clearance"] = min(checker.clearance(p, q) for p, q in poses)
    return out


def _control_peer(scene: Any, seconds: float, name: str) -> dict[str, Any]:
    from ompl import control as oc

    from kat_ompl.io.trajectory import Trajectory
    from kat_ompl.setup import control_setup

    ss = control_setup(scene)
    si = ss.getSpaceInformation()
    try:
        planner = oc.SST(si) if name == "sst" else oc.RRT(si)
    except Exception as exc:  # noqa: BLE001 - OMPL 2.0.1's bindings: "no constructor defined!"
        return {"solved": False, "unavailable": f"{type(exc).__name__}: {exc}"}
    ss.setPlanner(planner)
    t0 = time.perf_counter()
    status = ss.solve(seconds)
    out: dict[str, Any] = {"plan_time": time.perf_counter() - t0, "status": status.asString()}
    out["solved"] = bool(status) and ss.haveExactSolutionPath()
    if out["solved"]:
        traj = Trajectory.from_path(ss.getSolutionPath())
        _flight_figures(out, traj)
        checker = scene.collision_checker()
        out["min_clearance"] = min(checker.clearance(s[:3], s[3:7]) for s in traj.states)
    return out


def _flight_figures(out: dict[str, Any], traj: Any) -> None:
    out["flight_duration"] = float(traj.durations.sum())
    out["route_length"] = _polyline(traj.states[:, :3])
    out["avg_speed"] = out["route_length"] / out["flight_duration"] if out["flight_duration"] > 0 else math.nan


def _kat(scene: Any, job: dict[str, Any]) -> dict[str, Any]:
    from kat_ompl.io.trajectory import Plan, Trajectory, write_plan
    from kat_ompl.planners.kat import KAT, KATOptions
    from kat_ompl.setup import control_setup

    ss = control_setup(scene)
    planner = KAT(ss.getSpaceInformation(), KATOptions().replace(seed=job["seed"]))
    ss.setPlanner(planner)
    t0 = time.perf_counter()
    status = ss.solve(job["time"])
    out: dict[str, Any] = {"plan_time": time.perf_counter() - t0, "status": status.asString()}
    r = planner.report
    out["solved"] = bool(status) and ss.haveExactSolutionPath()
    out["failure"] = r.failure
    out["attempts"] = r.attempts
    out["stage_times"] = dict(r.stage_times)
    if not out["solved"]:
        return out
    traj = Trajectory.from_path(ss.getSolutionPath())
    _flight_figures(out, traj)
    out["min_clearance"] = r.min_clearance
    out["certified_clearance"] = r.certified_clearance
    out["max_speed"] = r.max_speed
    folder = Path(job["folder"])
    folder.mkdir(parents=True, exist_ok=True)
    csv_path = folder / "traj.csv"
    plan = Plan.from_kat(traj, planner, scene, Path(job["scene"]), job["seed"])
    write_plan(csv_path, plan)
    mesh = scene.export(folder / "obstacles.stl")
    out["traj"] = str(csv_path)
    cmd = [sys.executable, str(CHECK_TRAJ), str(csv_path), "--mesh", str(mesh), "--margin", str(job["check_margin"])]
    if not CHECK_TRAJ.exists():
        out["check"], out["check_ok"] = f"check_traj.py not found at {CHECK_TRAJ}", False
        return out
    done = subprocess.run(cmd, capture_output=True, text=True)
    lines = done.stdout.strip().splitlines()
    out["check"] = lines[-1] if lines else done.stderr.strip()[-300:]
    out["check_ok"] = done.returncode == 0 and out["check"].startswith("OK")
    return out


def run_job(job: dict[str, Any]) -> dict[str, Any]:
    """Plan one environment with one planner and seed; the run's record (without the job's fields)."""
    from ompl import util as ou

    from kat_ompl.world.scene import load_scene

    ou.setLogLevel(ou.LOG_ERROR)
    ou.RNG.setSeed(job["seed"])
    scene = load_scene(job["scene"])
    if job["planner"] == "rrtconnect":
        return geometric_route(scene, job["time"])
    if job["planner"] == "kat":
        return _kat(scene, job)
    return _control_peer(scene, job["time"], job["planner"])


def worker(job_file: Path) -> int:
    job = json.loads(job_file.read_text())
    try:
        result = run_job(job)
    except Exception as exc:  # noqa: BLE001 - a crash is a result too
        result = {"solved": False, "error": f"{type(exc).__name__}: {exc}", "traceback": traceback.format_exc()}
    Path(job["result"]).write_text(json.dumps(result, indent=1, default=float) + "\n")
    return 0


# ---------------------------------------------------------------------------
# The benchmark: scenes, jobs, processes, the table
# ---------------------------------------------------------------------------


def launch(job: dict[str, Any]) -> dict[str, Any]:
    """Run one job in a new process; its record merged with the job (a timeout or crash is recorded)."""
    job_file = Path(job["folder"]) / f"{job['planner']}.job.json"
    job_file.parent.mkdir(parents=True, exist_ok=True)
    job_file.write_text(json.dumps(job, indent=1) + "\n")
    result_file = Path(job["result"])
    result_file.unlink(missing_ok=True)
    limit = job["time"] * 2 + 180.0  # planning, then the path check and the re-flight
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", str(job_file)]
    try:
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=limit)
    except subprocess.TimeoutExpired:
        return {**job, "solved": False, "error": f"no result within {limit:.0f} s: process stopped"}
    if not result_file.exists():
        tail = done.stderr.strip().splitlines()[-3:]
        return {**job, "solved": False, "error": f"process exited {done.returncode}: " + " | ".join(tail)}
    return {**job, **json.loads(result_file.read_text())}


def _median(values: list[float]) -> float:
    return statistics.median(values) if values else math.nan


def _f(value: float, digits: int = 2) -> str:
    return "-" if value is None or not math.isfinite(value) else f"{value:.{digits}f}"


def table(results: list[dict[str, Any]], envs: list[str], args: argparse.Namespace, elapsed: float) -> str:
    """The markdown table (one row per environment) and the list of KAT's failures."""
    head = [
        "environment",
        "RRTConnect solved",
        "RRTConnect median time [s]",
        "KAT solved",
        "KAT median planning time [s]",
        "median flight [s]",
        "median route [m]",
        "median avg speed [m/s]",
        "min clearance [m]",
        "check_traj OK",
        "control RRT solved",
        "SST",
    ]
    lines = [
        f"{len(args.seed_list)} seed(s) ({', '.join(map(str, args.seed_list))}); RRTConnect {args.reference_time:g} s, "
        f"KAT {args.time:g} s, control RRT {args.rrt_time:g} s; {args.workers} worker(s); Python "
        f"{platform.python_version()}, {os.cpu_count()} CPU(s), {elapsed / 60:.1f} min in all.",
        "Times: median over solved runs. KAT's flight, route, speed: median over solved runs; clearance: the "
        f"smallest over them; check_traj: re-flights passing at a {args.check_margin:g} m margin.",
        "",
        "| " + " | ".join(head) + " |",
        "| " + " | ".join("---" for _ in head) + " |",
    ]
    failures: list[str] = []
    for env in envs:
        runs = {p: [r for r in results if r["env"] == env and r["planner"] == p] for p in PLANNERS}
        solved = {p: [r for r in rs if r.get("solved")] for p, rs in runs.items()}
        kat = solved["kat"]
        sst = runs["sst"]
        if sst and all("unavailable" in r for r in sst):
            sst_text = "unavailable"
        elif sst:
            sst_text = f"{len(solved['sst'])}/{len(sst)}"
        else:
            sst_text = "not run"
        row = [
            env,
            f"{len(solved['rrtconnect'])}/{len(runs['rrtconnect'])}",
            _f(_median([r["plan_time"] for r in solved["rrtconnect"]])),
            f"{len(kat)}/{len(runs['kat'])}",
            _f(_median([r["plan_time"] for r in kat])),
            _f(_median([r["flight_duration"] for r in kat])),
            _f(_median([r["route_length"] for r in kat])),
            _f(_median([r["avg_speed"] for r in kat])),
            _f(min((r["min_clearance"] for r in kat), default=math.nan), 3),
            f"{sum(bool(r.get('check_ok')) for r in kat)}/{len(kat)}",
            f"{len(solved['rrt'])}/{len(runs['rrt'])}",
            sst_text,
        ]
        lines.append("| " + " | ".join(row) + " |")
        for r in sorted(runs["kat"], key=lambda r: r["seed"]):
            if not r.get("solved"):
                why = r.get("error") or r.get("failure") or f"no exact solution ({r.get('status', '?')})"
                failures.append(f"- {env}, seed {r['seed']}: {why}")
            elif not r.get("check_ok"):
                failures.append(f"- {env}, seed {r['seed']}: solved, re-flight failed: {r.get('check', '')}")
        for r in runs["rrtconnect"] + runs["rrt"]:
            if r.get("error"):
                failures.append(f"- {env}, seed {r['seed']}, {r['planner']}: {r['error']}")
    unavailable = sorted({r["unavailable"] for r in results if r.get("unavailable")})
    if unavailable:
        lines += ["", "SST: " + "; ".join(unavailable)]
    if failures:
        lines += ["", "KAT failures (KAT.report.failure) and errors:", *failures]
    return "\n".join(lines) + "\n"


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    from kat_ompl.world.buildings import BUILDING_KINDS

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--kinds", help="comma-separated kinds of building, default all: " + ", ".join(BUILDING_KINDS))
    p.add_argument("--seeds", default="5", help="N for seeds 1..N, or a comma-separated list; default 5")
    p.add_argument("--time", type=float, default=60.0, help="KAT's time limit [s], default 60")
    p.add_argument("--rrt-time", type=float, default=20.0, help="control RRT's (and SST's) time limit [s], default 20")
    p.add_argument("--reference-time", type=float, default=10.0, help="RRTConnect's time limit [s], default 10")
    p.add_argument("--check-margin", type=float, default=0.02, help="check_traj.py --margin [m], default 0.02")
    p.add_argument("--public", type=Path, help="folder of scenes from benchmarks/public_buildings.py (*.toml)")
    p.add_argument("--no-generated", action="store_true", help="only the --public scenes")
    p.add_argument("--planners", default=",".join(PLANNERS), help="comma-separated subset of " + ", ".join(PLANNERS))
    p.add_argument("--workers", type=int, default=1, help="processes at once, default 1")
    p.add_argument("--quick", action="store_true", help="one seed, KAT 15 s, RRTConnect and RRT 5 s")
    p.add_argument("--table", type=Path, help="also write the table here (and every run as JSON beside it)")
    p.add_argument("--work", type=Path, help="folder for scenes, trajectories and meshes (default: a new temp folder)")
    args = p.parse_args(argv)
    if args.quick:
        args.seeds, args.time, args.rrt_time, args.reference_time = "1", 15.0, 5.0, 5.0
    if "," in args.seeds:
        args.seed_list = [int(s) for s in args.seeds.split(",") if s.strip()]
    else:
        args.seed_list = list(range(1, int(args.seeds) + 1))
    if not args.seed_list or min(args.seed_list) < 0:
        p.error(f"--seeds: expected N >= 1 or a list of seeds >= 0, got {args.seeds!r}")
    kinds = [] if args.no_generated else [k.strip() for k in (args.kinds or ",".join(BUILDING_KINDS)).split(",")]
    unknown = [k for k in kinds if k not in BUILDING_KINDS]
    if unknown:
        p.error(f"--kinds: unknown {', '.join(unknown)}; known: {', '.join(BUILDING_KINDS)}")
    args.kind_list = kinds
    args.planner_list = [x.strip() for x in args.planners.split(",") if x.strip()]
    if set(args.planner_list) - set(PLANNERS):
        p.error(f"--planners: expected some of {', '.join(PLANNERS)}, got {args.planners!r}")
    if args.workers < 1:
        p.error("--workers: must be >= 1")
    if args.public is not None and not sorted(args.public.glob("*.toml")):
        p.error(f"--public {args.public}: no scene files (*.toml) there; run benchmarks/public_buildings.py first")
    return args


def main(argv: list[str] | None = None) -> int:
    if argv is None:
        argv = sys.argv[1:]
    if argv[:1] == ["--worker"]:
        return worker(Path(argv[1]))
    args = parse_args(argv)
    from kat_ompl.world.buildings import write_building

    work = args.work or Path(tempfile.mkdtemp(prefix="kat_buildings_"))
    work.mkdir(parents=True, exist_ok=True)
    print(f"work folder: {work}", flush=True)
    times = {"rrtconnect": args.reference_time, "kat": args.time, "rrt": args.rrt_time, "sst": args.rrt_time}
    jobs: list[dict[str, Any]] = []
    envs: list[str] = []
    scenes: list[tuple[str, int, Path]] = []
    for kind in args.kind_list:
        envs.append(kind)
        for seed in args.seed_list:
            scenes.append((kind, seed, write_building(kind, seed, work / "scenes" / kind / f"seed{seed}")))
    for path in sorted(args.public.glob("*.toml")) if args.public else []:
        envs.append(path.stem)
        scenes += [(path.stem, seed, path.resolve()) for seed in args.seed_list]
    for env, seed, scene in scenes:
        for planner in args.planner_list:
            folder = work / "runs" / env / f"seed{seed}" / planner
            jobs.append(
                {
                    "env": env,
                    "seed": seed,
                    "planner": planner,
                    "scene": str(scene),
                    "time": times[planner],
                    "check_margin": args.check_margin,
                    "folder": str(folder),
                    "result": str(folder / "result.json"),
                }
            )
    t0 = time.perf_counter()
    results: list[dict[str, Any]] = []
    with concurrent.futures.ThreadPoolExecutor(max_workers=args.workers) as pool:
        for rec in pool.map(launch, jobs):
            results.append(rec)
            what = "solved" if rec.get("solved") else (rec.get("unavailable") or rec.get("error") or "not solved")
            extra = f", {rec['failure']}" if rec.get("failure") and not rec.get("solved") else ""
            check = f", re-flight {'OK' if rec.get('check_ok') else 'FAIL'}" if "check_ok" in rec else ""
            took = f" in {rec['plan_time']:.2f} s" if "plan_time" in rec else ""
            head = f"[{len(results)}/{len(jobs)}] {rec['env']} seed {rec['seed']} {rec['planner']}"
            print(f"{head}: {what}{took}{extra}{check}", flush=True)
    text = table(results, envs, args, time.perf_counter() - t0)
    print()
    print(text, end="")
    if args.table is not None:
        args.table.write_text(text)
        args.table.with_suffix(".json").write_text(json.dumps(results, indent=1, default=float) + "\n")
        print(f"wrote {args.table} and {args.table.with_suffix('.json')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
