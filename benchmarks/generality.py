"""Generality of KAT on scenes that are not the bundled two-wall ones (issue 11): success, planning time,
flight duration, clearance and the failure messages, per scene of ``benchmarks/scenes``.

Each run is `kat plan SCENE --seed S --time T --out RUN/traj.csv` in its own process (seeded, so a row
can be replayed with the same command); the figures come from its stdout ("planning time: X s",
"last failure: ...") and from the traj.json it writes when solved (path_duration, min_clearance).
``impossible_window.toml`` is left out (it is for the fail-fast check, not the success table), and
``tight_small_quad.toml`` is planned with ``safety_margin=0.005`` (``SCENE_SETS``: at the default 2 cm
its windows are impassable).

    python benchmarks/generality.py --seeds 5 --time 60 --out generality.md \\
        [--scenes off_line_up_down,yaws] [--set NAME=VALUE ...] [--work DIR] [--recheck]

With ``--plain-checker`` each run is instead an OMPL-demo-style script: ``control_setup(scene)`` for the
spaces, propagator, start and goal, then the validity checker replaced by a plain Python function
``isStateValid(state)`` (bounds and the scene's collision checker, nothing else: no ``point_clearance``),
and ``KAT(si, options)``; it runs in its own process too (this file with ``--worker``).

With ``--recheck`` every solved path is re-flown independently by ``shared/tools/check_traj.py`` (beside
the repository, as in ``flight_and_margin.py``) against the scene's exported mesh, at the path's margin.

Beside the table (``--out``) a JSON file of every run (same name, ``.json``) keeps the full failure lines.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import platform
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SCENES = Path(__file__).resolve().parent / "scenes"
EXCLUDED = ("impossible_window",)
SCENE_SETS = {"tight_small_quad": ("safety_margin=0.005",)}
"""Options a scene is planned with, before the command's ``--set`` (its windows need a smaller margin)."""
CHECK_TRAJ = ROOT.parent / "shared" / "tools" / "check_traj.py"
KAT_MAIN = "import sys; from kat_ompl.cli import main; sys.exit(main())"
PLANNING_TIME = re.compile(r"^planning time: ([0-9.]+) s", re.MULTILINE)
LAST_FAILURE = re.compile(r"^last failure: (.*?)(?:; no files written)?$", re.MULTILINE)
DECIMAL = re.compile(r"-?\d+\.\d+")
ATTEMPT_FAILED = re.compile(r"KAT: attempt \d+(?: failed:|: the path failed its check:) (.*)$", re.MULTILINE)


def scene_files(names: str | None) -> list[Path]:
    """The suite's scene files (all but the excluded ones), or the named subset (names or file stems)."""
    if names is None:
        return sorted(p for p in SCENES.glob("*.toml") if p.stem not in EXCLUDED)
    out = []
    for name in names.split(","):
        name = name.strip().removesuffix(".toml")
        path = SCENES / f"{name}.toml"
        if not path.exists():
            path = Path(name if name.endswith(".toml") else f"{name}.toml")
        if not path.exists():
            raise SystemExit(f"generality.py: --scenes: no scene {name!r} in {SCENES}")
        out.append(path)
    return out


def _tail(text: str, lines: int = 3) -> str:
    return " / ".join(text.strip().splitlines()[-lines:])


def run_kat_plan(scene: Path, seed: int, limit: float, run_dir: Path, sets: list[str]) -> dict:
    """One `kat plan` run in a subprocess; its record (solved, times, failure)."""
    run_dir.mkdir(parents=True, exist_ok=True)
    cmd = [sys.executable, "-c", KAT_MAIN, "plan", str(scene.resolve()), "--seed", str(seed), "--time", str(limit)]
    cmd += ["--out", str(run_dir / "traj.csv"), "-v"]  # -v: KAT's "attempt N failed: ..." lines
    for s in sets:
        cmd += ["--set", s]
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, cwd=run_dir, timeout=2 * limit + 120)
    except subprocess.TimeoutExpired:
        return {"solved": False, "planning_time": None, "failure": f"no answer within {2 * limit + 120:.0f} s"}
    wall = time.perf_counter() - t0
    rec: dict = {"returncode": proc.returncode, "wall_time": wall}
    m = PLANNING_TIME.search(proc.stdout)
    rec["planning_time"] = float(m.group(1)) if m else None
    meta_path = run_dir / "traj.json"
    rec["solved"] = proc.returncode == 0 and meta_path.exists()
    rec["attempt_failures"] = [m.strip() for m in ATTEMPT_FAILED.findall(proc.stderr + proc.stdout)]
    if rec["solved"]:
        meta = json.loads(meta_path.read_text())
        rec["path_duration"] = meta.get("path_duration")
        rec["min_clearance"] = meta.get("min_clearance")
        rec["safety_margin"] = meta.get("safety_margin", 0.0)
        rec["traj"] = str(run_dir / "traj.csv")
    else:
        failures = LAST_FAILURE.findall(proc.stdout)
        if failures:
            rec["failure"] = failures[-1].strip()
        else:  # bad input, a crash: what the process said last
            rec["failure"] = f"exit status {proc.returncode}: {_tail(proc.stderr or proc.stdout)}"
    return rec


def run_plain(scene: Path, seed: int, limit: float, run_dir: Path, sets: list[str]) -> dict:
    """One plain-validity-checker run (this file with ``--worker``) in a subprocess; its record."""
    run_dir.mkdir(parents=True, exist_ok=True)
    result = run_dir / "result.json"
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", str(scene.resolve()), str(seed), str(limit)]
    cmd += [str(result)] + sets
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, cwd=run_dir, timeout=2 * limit + 120)
    except subprocess.TimeoutExpired:
        return {"solved": False, "planning_time": None, "failure": f"no answer within {2 * limit + 120:.0f} s"}
    if not result.exists():
        return {
            "solved": False,
            "planning_time": None,
            "failure": f"exit status {proc.returncode}: {_tail(proc.stderr or proc.stdout)}",
        }
    rec = json.loads(result.read_text())
    rec["attempt_failures"] = [m.strip() for m in ATTEMPT_FAILED.findall(proc.stderr + proc.stdout)]
    return rec


def worker(scene_file: str, seed: int, limit: float, result: str, sets: list[str]) -> None:
    """The examples-style script: plain ``isStateValid`` and ``KAT(si)``; writes its record to ``result``."""
    from ompl import util as ou

    from kat_ompl import KAT, control_setup, load_scene
    from kat_ompl.planners.kat import KATOptions

    changes = dict(pair.split("=", 1) for pair in sets)
    options = KATOptions().replace(**changes).replace(seed=seed)
    scene = load_scene(scene_file)
    checker = scene.collision_checker()
    ou.setLogLevel(ou.LOG_INFO)  # KAT's "attempt N failed: ..." lines, for the parent
    ou.RNG.setSeed(seed)
    ss = control_setup(scene)
    si = ss.getSpaceInformation()

    def isStateValid(state) -> bool:  # noqa: N802 (OMPL demos' name)
        if not si.satisfiesBounds(state):
            return False
        pose = state[0]
        r = pose.rotation()
        return not checker.in_collision((pose.getX(), pose.getY(), pose.getZ()), (r.w, r.x, r.y, r.z))

    ss.setStateValidityChecker(isStateValid)
    planner = KAT(si, options)
    ss.setPlanner(planner)
    t0 = time.perf_counter()
    status = ss.solve(limit)
    elapsed = time.perf_counter() - t0
    r = planner.report
    solved = bool(status) and ss.haveExactSolutionPath()
    rec = {"solved": solved, "planning_time": elapsed, "status": status.asString(), "attempts": r.attempts}
    if solved:
        rec["path_duration"] = r.path_duration
        rec["min_clearance"] = r.min_clearance if r.certified else None
    else:
        rec["failure"] = r.failure or f"none (status {status.asString()})"
    Path(result).write_text(json.dumps(rec))
    sys.stdout.flush()
    os._exit(0)  # skip the bindings' teardown


def recheck(rec: dict, mesh: Path) -> None:
    """``check_traj.py`` on a solved run's trajectory: adds ``recheck`` (its last line) and ``recheck_ok``."""
    cmd = [sys.executable, str(CHECK_TRAJ), rec["traj"], "--mesh", str(mesh)]
    cmd += ["--margin", str(rec.get("safety_margin") or 0.0)]
    out = subprocess.run(cmd, capture_output=True, text=True).stdout.strip().splitlines()
    rec["recheck"] = out[-1] if out else ""
    rec["recheck_ok"] = rec["recheck"].startswith("OK")


def export_mesh(scene: Path, target: Path) -> Path:
    target.parent.mkdir(parents=True, exist_ok=True)
    cmd = [sys.executable, "-c", KAT_MAIN, "scene", str(scene), "--export", str(target)]
    subprocess.run(cmd, check=True, capture_output=True)
    return target


def _median(values: list[float], scale: float = 1.0, fmt: str = ".2f") -> str:
    values = [v for v in values if v is not None]
    return format(scale * statistics.median(values), fmt) if values else "-"


def _short(text: str, limit: int = 200) -> str:
    text = text.replace("|", "\\|")
    return text if len(text) <= limit else text[: limit - 3] + "..."


def row(name: str, runs: list[dict], rechecked: bool) -> str:
    ok = [r for r in runs if r["solved"]]
    failures = collections.Counter(r.get("failure", "?") for r in runs if not r["solved"])
    seen = "; ".join(f"{n} x {_short(msg)}" for msg, n in failures.most_common()) or "-"
    cells = [
        " ".join([name, *SCENE_SETS.get(name, ())]),
        f"{len(ok)}/{len(runs)}",
        _median([r["planning_time"] for r in runs]),
        _median([r.get("path_duration") for r in ok]),
        _median([r.get("min_clearance") for r in ok], 1000.0, ".1f"),
    ]
    if rechecked:
        cells.append(f"{sum(bool(r.get('recheck_ok')) for r in ok)}/{len(ok)}")
    cells.append(seen)
    return "| " + " | ".join(cells) + " |"


def table(results: dict[str, list[dict]], args: argparse.Namespace, elapsed: float) -> str:
    mode = "plain validity checker (isStateValid, KAT(si))" if args.plain_checker else "`kat plan`"
    head = ["scene", "solved", "median planning time [s]", "median flight [s]", "median clearance [mm]"]
    if args.recheck:
        head.append("check_traj OK")
    head.append("failures seen")
    lines = [
        f"Mode: {mode}; {args.seeds} seed(s) from {args.first_seed}, time limit {args.time:g} s"
        + (f", options {' '.join(args.set)}" if args.set else "")
        + f"; Python {platform.python_version()}, {os.cpu_count()} CPU(s), {elapsed / 60:.1f} min in all.",
        "Median planning time over all runs (unsolved ones at their time); flight and clearance over solved runs.",
        "",
        "| " + " | ".join(head) + " |",
        "| " + " | ".join("---" for _ in head) + " |",
    ]
    lines += [row(name, runs, args.recheck) for name, runs in results.items()]
    attempts = {
        name: collections.Counter(DECIMAL.sub("#", m) for r in runs for m in r.get("attempt_failures", []))
        for name, runs in results.items()
    }
    if any(attempts.values()):
        lines += [
            "",
            "Failed attempts (KAT retries within the time limit; solved runs included; decimals shown as #, "
            "the full lines are in the JSON), per scene:",
            "",
        ]
        for name, counts in attempts.items():
            if counts:
                lines.append(f"- {name}: " + "; ".join(f"{n} x {_short(m)}" for m, n in counts.most_common()))
    return "\n".join(lines) + "\n"


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seeds", type=int, default=5, help="seeds per scene, default 5")
    p.add_argument("--first-seed", type=int, default=1, help="first seed, default 1")
    p.add_argument("--time", type=float, default=60.0, help="planning time limit per run [s], default 60")
    p.add_argument("--scenes", help="comma-separated subset (stems of benchmarks/scenes/*.toml), default all")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="a KAT option, repeatable")
    p.add_argument("--out", type=Path, default=Path("generality.md"), help="Markdown table, default generality.md")
    p.add_argument("--work", type=Path, help="folder for the runs' files, default a temporary folder")
    p.add_argument("--plain-checker", action="store_true", help="examples-style plain isStateValid runs")
    p.add_argument("--recheck", action="store_true", help="re-fly each solved path with check_traj.py")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] == "--worker":
        scene_file, seed, limit, result, *sets = argv[1:]
        worker(scene_file, int(seed), float(limit), result, sets)
        return 0
    args = parse_args(argv)
    if args.recheck and args.plain_checker:
        raise SystemExit("generality.py: --recheck needs `kat plan`'s trajectory files, not --plain-checker")
    if args.recheck and not CHECK_TRAJ.exists():
        raise SystemExit(f"generality.py: --recheck: {CHECK_TRAJ} not found")
    scenes = scene_files(args.scenes)
    work = args.work or Path(tempfile.mkdtemp(prefix="generality-"))
    run = run_plain if args.plain_checker else run_kat_plan
    results: dict[str, list[dict]] = {}
    t0 = time.perf_counter()
    for scene in scenes:
        runs = results.setdefault(scene.stem, [])
        mesh = export_mesh(scene, work / scene.stem / "obstacles.stl") if args.recheck else None
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            sets = [*SCENE_SETS.get(scene.stem, ()), *args.set]
            rec = run(scene, seed, args.time, work / scene.stem / f"seed{seed}", sets)
            rec["seed"] = seed
            if args.recheck and rec["solved"] and mesh is not None:
                recheck(rec, mesh)
            runs.append(rec)
            state = "solved" if rec["solved"] else f"not solved: {rec.get('failure')}"
            print(f"{scene.stem} seed {seed}: {rec.get('planning_time')} s, {state}", flush=True)
    elapsed = time.perf_counter() - t0
    text = table(results, args, elapsed)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    args.out.with_suffix(".json").write_text(json.dumps(results, indent=1) + "\n")
    print(text)
    print(f"wrote {args.out} and {args.out.with_suffix('.json')}; run files in {work}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
