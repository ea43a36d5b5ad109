"""``kat fly``: execute a planned flight closed-loop in RotorPy under disturbances, trial by trial."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from ..errors import KATError

__all__ = ["add_fly_parser", "run_fly"]


def add_fly_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register ``kat fly``."""
    p = subparsers.add_parser(
        "fly",
        help="execute a planned flight closed-loop in RotorPy under disturbances",
        description=__doc__ + " Each trial tracks the plan with a geometric controller fed forward with the planned "
        "thrusts, checks the robot against the obstacles with FCL after every 1 ms step and stops at the first "
        "contact. Writes trials.csv, fly.json, paths.npz and fly.png into --out (docs/usage.md#kat-fly).",
    )
    p.add_argument("json", type=Path, metavar="TRAJ.json", help="the JSON written by kat plan --out (CSV beside it)")
    p.add_argument("--trials", type=int, default=20, help="number of trials, default 20")
    p.add_argument("--seed", type=int, default=1, help="seed of the trials' random draws, default 1")
    p.add_argument(
        "--disturbance",
        default="indoor",
        metavar="NAME|FILE",
        help="nominal, indoor (default) or outdoor, or a TOML file (docs/usage.md#kat-fly)",
    )
    p.add_argument(
        "--controller",
        default="kat",
        metavar="NAME",
        help="kat (default: this package's tracking controller) or se3 (RotorPy's SE3Control) (docs/usage.md#kat-fly)",
    )
    p.add_argument("--out", type=Path, help="output folder (default: <json stem>_fly beside the JSON)")
    p.add_argument("--workers", type=int, help="local worker processes, default 1")
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="send the trials to this Dask distributed scheduler (e.g. tcp://host:8786) instead",
    )
    p.add_argument(
        "--scene", help="the scene file or a bundled scene name (kat scene --list; default: the one in the JSON)"
    )
    p.set_defaults(func=run_fly)


def run_fly(args: argparse.Namespace) -> int:
    """Run ``kat fly``; exit 0 when every trial ran (whatever their outcome), 2 on bad input."""
    from ..bench.sweep import connect
    from ..io.trajectory import read_plan
    from ..sim.disturbances import load_disturbance
    from ..sim.execute import TrialResult, default_gains, run_trials
    from ..sim.figure import plot_trials
    from ..sim.summary import rate_text, summarize, write_outputs
    from ..sim.trackers import controller_record
    from ..sim.vehicle import import_rotorpy
    from ..world.bundled import resolve_scene

    if args.trials < 1:
        raise KATError(f"--trials: must be >= 1, got {args.trials}")
    if args.workers is not None and args.scheduler is not None:
        raise KATError("--workers and --scheduler: give one of them (the cluster has its own workers)")
    workers = 1 if args.workers is None else args.workers
    if workers < 1:
        raise KATError(f"--workers: must be >= 1, got {workers}")
    if not 0 <= args.seed < 2**31:
        raise KATError(f"--seed: must be in [0, 2^31), got {args.seed}")
    name, disturbance = load_disturbance(args.disturbance)
    import_rotorpy()
    scene = None if args.scene is None else resolve_scene(args.scene)
    plan = read_plan(args.json, scene)
    gains = default_gains(disturbance)
    controller = controller_record(args.controller, plan.model, gains)
    client = connect(args.scheduler) if args.scheduler is not None else None
    out = args.out if args.out is not None else args.json.with_name(args.json.stem + "_fly")
    n_windows = len(plan.scene.windows)
    duration = float(plan.trajectory.times[-1])
    print(
        f"plan: {args.json} ({plan.scene.name}, {duration:.2f} s, {n_windows} windows); disturbance: {name}; "
        f"controller {args.controller}; {args.trials} trials, seed {args.seed}, "
        + (f"scheduler {args.scheduler}" if client else f"{workers} workers")
    )
    done = 0
    start = time.perf_counter()

    def progress(r: TrialResult) -> None:
        nonlocal done
        done += 1
        if r.passed:
            outcome = "passed"
        elif r.contact_time is None:
            outcome = f"no contact, but ended {r.end_error:.2f} m from the plan's end"
        else:
            outcome = f"failed at {r.failed_at} (t = {r.contact_time:.2f} s)"
        print(
            f"[{done}/{args.trials} {time.perf_counter() - start:.0f} s] trial {r.trial}: {outcome}, "
            f"min clearance {1000 * r.min_clearance:.1f} mm, max error {1000 * r.max_position_error:.1f} mm "
            f"{r.max_attitude_error_deg:.2f} deg",
            flush=True,
        )

    try:
        results = run_trials(
            args.json,
            disturbance,
            args.seed,
            args.trials,
            scene_path=scene,
            gains=gains,
            controller=args.controller,
            workers=workers,
            client=client,
            on_result=progress,
        )
    finally:
        if client is not None:
            client.close()
    header = {
        "plan": str(args.json),
        "scene": plan.scene.name,
        "seed": args.seed,
        "disturbance_name": name,
        "disturbance": disturbance.as_dict(),
        "controller": controller,
        "simulator": "RotorPy " + _rotorpy_version(),
    }
    paths = write_outputs(out, results, n_windows, header)
    figure = out / "fly.png"
    plot_trials(plan, results, figure, f"{plan.scene.name}: {name}, {args.trials} trials, seed {args.seed}")
    summary = summarize(results, n_windows)
    print(f"all windows: {rate_text(summary['all'])} (95% Wilson interval)")
    for w, rate in enumerate(summary["windows"]):
        median = rate["median_clearance"]
        clear = f", median smallest clearance {1000 * median:.1f} mm" if median is not None else ""
        print(f"window {w + 1}: {rate_text(rate)}{clear}")
    pos, att = summary["position_error"], summary["attitude_error_deg"]
    print(
        f"largest tracking error per trial: median {1000 * pos['median']:.1f} mm {att['median']:.2f} deg, "
        f"worst {1000 * pos['worst']:.1f} mm {att['worst']:.2f} deg"
    )
    print("wrote " + ", ".join(str(p) for p in [*paths, figure]))
    return 0


def _rotorpy_version() -> str:
    from importlib.metadata import version

    return version("rotorpy")
