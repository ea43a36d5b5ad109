"""``kat plan``: plan a scene with KAT, print a summary, write the trajectory files and a plot."""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from ..errors import KATError
from ..files import check_target

__all__ = ["DESCRIPTION", "SEED_RULE", "add_plan_parser", "run_plan"]


DESCRIPTION = (
    "Plan a scene with KAT and print whether it was solved, the stage times, the path's duration, "
    "largest speed and tilt, and the escape speed at each window. With --out, write the trajectory "
    "CSV and a JSON beside it (same name, .json); with --plot, a picture of the flight. Output "
    "paths are checked before planning. Exit status: 0 solved, 1 not solved (nothing written), "
    "2 bad input, 130 interrupted."
)
SEED_RULE = "--seed sets KAT's seed too: give the seed with --seed, not --set seed=N"


def add_plan_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register ``kat plan``."""
    p = subparsers.add_parser("plan", help="plan a scene with KAT", description=DESCRIPTION)
    p.add_argument("scene", help="scene file (TOML) or bundled scene name (kat scene --list)")
    p.add_argument("--seed", type=int, default=1, help="random seed of OMPL's RNG and of KAT's own, default 1")
    p.add_argument("--time", type=float, default=60.0, help="planning time limit [s], default 60")
    p.add_argument("--out", type=Path, help="write the trajectory CSV here (.csv), and its JSON beside it")
    p.add_argument("--plot", type=Path, help="write a picture of the flight here (.png, .pdf, .svg, ...)")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="a KAT option, repeatable (docs/parameters.md); the seed is --seed's",
    )
    p.add_argument("-v", "--verbose", action="store_true", help="show OMPL's and KAT's progress lines")
    p.add_argument(
        "--allow-outside-mesh",
        action="store_true",
        help="let the scene name mesh files outside its own folder (refused by default)",
    )
    p.set_defaults(func=run_plan)


def _options(pairs: list[str]) -> Any:
    from ..planners.kat import KATOptions

    changes: dict[str, Any] = {}
    for pair in pairs:
        name, sep, value = pair.partition("=")
        if not sep:
            raise KATError(f"--set {pair!r}: expected NAME=VALUE")
        if name.strip() == "seed":
            raise KATError(f"--set {pair}: {SEED_RULE}")
        changes[name.strip()] = value
    return KATOptions().replace(**changes)


def _check_outputs(out: Path | None, plot: Path | None) -> None:
    """Refuse bad output paths before planning (``kat_ompl.files.check_target``)."""
    if out is not None:
        check_target(out, "--out", ("csv",), "trajectory")
        check_target(out.with_suffix(".json"), "--out (its JSON)")
    if plot is not None:
        from ..viz.plot import PLOT_FORMATS

        check_target(plot, "--plot", PLOT_FORMATS, "picture")
        if out is not None and plot.resolve() in (out.resolve(), out.with_suffix(".json").resolve()):
            raise KATError(f"--plot {plot}: the same file as --out's CSV or JSON")


def run_plan(args: argparse.Namespace) -> int:
    """Run ``kat plan``; exit 0 when solved, 1 when not, 2 on bad input."""
    if not 0 < args.time < float("inf"):
        raise KATError(f"--time: must be a finite number > 0, got {args.time}")
    if not 0 <= args.seed < 2**31:
        raise KATError(f"--seed: must be in [0, 2^31), got {args.seed}")
    _check_outputs(args.out, args.plot)
    options = _options(args.set)

    from ompl import util as ou

    from ..io.trajectory import Plan, Trajectory, write_plan
    from ..planners.kat import KAT
    from ..setup import control_setup
    from ..toolkit.status import status_text
    from ..world.bundled import resolve_scene
    from ..world.scene import load_scene

    scene_file = resolve_scene(args.scene)
    scene = load_scene(scene_file, allow_outside_mesh=args.allow_outside_mesh, freeze=True)
    ou.setLogLevel(ou.LOG_INFO if args.verbose else ou.LOG_WARN)
    ou.RNG.setSeed(args.seed)
    ss = control_setup(scene)
    planner = KAT(ss.getSpaceInformation(), options.replace(seed=args.seed))
    ss.setPlanner(planner)
    t0 = time.perf_counter()
    status = ss.solve(args.time)
    elapsed = time.perf_counter() - t0
    r = planner.report
    solved = bool(status) and ss.haveExactSolutionPath()
    print(f"scene: {scene.name}   seed: {args.seed}   solved: {'yes' if solved else 'no'} ({status_text(status)})")
    print(f"planning time: {elapsed:.2f} s in {r.attempts} attempt(s)")
    print("stage times [s]: " + ", ".join(f"{k} {v:.2f}" for k, v in r.stage_times.items()))
    if not solved:
        print(f"last failure: {r.failure or 'none'}; no files written")
        return 1
    traj = Trajectory.from_path(ss.getSolutionPath())
    print(
        f"path: {traj.states.shape[0]} states, duration {r.path_duration:.2f} s, max speed {r.max_speed:.2f} m/s, "
        f"max tilt {r.max_tilt_deg:.1f} deg, dynamically consistent (largest mismatch {r.consistency_error:.1e})"
    )
    print(
        f"flight: {r.path_duration:.2f} s, {r.duration_ratio:.1f} x the point-mass lower bound of "
        f"{r.lower_bound:.2f} s for the same start, goal and thrust"
    )
    print(f"clearance: {r.clearance_statement()}")
    rows = zip(r.escape_speeds, r.passage_times, r.window_clearances, strict=True)
    for i, (v, t, c) in enumerate(rows, start=1):
        print(f"window {i}: escape speed {v:.2f} m/s at t = {t:.2f} s, clearance {1000 * c:.1f} mm")
    if args.out is not None:
        plan = Plan.from_kat(traj, planner, scene, scene_file, args.seed)
        json_path = write_plan(args.out, plan)
        print(f"wrote {args.out} and {json_path}")
    if args.plot is not None:
        from ..viz.plot import plot_flight

        plot_flight(scene, traj, r.passage_times, args.plot)
        print(f"wrote {args.plot}")
    return 0
