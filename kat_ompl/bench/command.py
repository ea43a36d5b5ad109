"""kat bench: benchmark KAT and OMPL's planners on scene files with ompl.tools.Benchmark.

Every (scene, planner, run) runs in a fresh process, locally (--workers) or on a Dask
cluster (--scheduler); OUT gets OMPL's logs and console files, a Planner Arena database,
CSV and Markdown summaries and plots (docs/benchmarking.md). A run counts as solved only
when its path passes kat_ompl.toolkit.verify.check_path.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..errors import KATError
from .defaults import DEFAULT_PLANNERS

__all__ = ["add_bench_parser", "run_bench"]


def add_bench_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register ``kat bench``."""
    p = subparsers.add_parser(
        "bench",
        help="benchmark KAT against OMPL's planners",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("scenes", nargs="+", metavar="SCENE", help="scene files (TOML) or bundled scene names")
    p.add_argument(
        "--planners",
        metavar="LIST",
        help=f"comma-separated planners; default {','.join(DEFAULT_PLANNERS[False])}, with --holonomic "
        f"{','.join(DEFAULT_PLANNERS[True])} (sst and pdst are tried, and refused while the "
        "bindings cannot construct them)",
    )
    p.add_argument("--runs", type=int, default=10, help="runs per scene and planner, default 10")
    p.add_argument("--time", type=float, default=60.0, help="time limit per run [s], default 60")
    p.add_argument("--seed", type=int, default=1, help="run i seeds OMPL's generator with SEED + i; default 1")
    p.add_argument("--out", type=Path, default=Path("kat_bench"), help="output folder, default ./kat_bench")
    p.add_argument("--workers", type=int, help="local run processes at a time, default 1")
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="send the runs to this Dask distributed scheduler (e.g. tcp://host:8786) instead",
    )
    p.add_argument("--resume", action="store_true", help="finish the sweep already in --out")
    p.add_argument(
        "--holonomic",
        action="store_true",
        help="the geometric problem in SE(3) with WhitelistRRT and OMPL's geometric planners (Table I)",
    )
    p.add_argument(
        "--fly",
        type=int,
        default=0,
        metavar="N",
        help="fly each verified KAT path N times closed-loop in RotorPy (as kat fly) and add the executed "
        "success to the tables and the database; default 0 (needs 'kat_ompl[sim]')",
    )
    p.add_argument(
        "--disturbance",
        default="indoor",
        metavar="NAME|FILE",
        help="with --fly: nominal, indoor (default) or outdoor, or a TOML file (as kat fly)",
    )
    p.add_argument(
        "--allow-outside-mesh",
        action="store_true",
        help="let the scenes name mesh files outside their own folders (refused by default)",
    )
    p.set_defaults(func=run_bench)


def run_bench(args: argparse.Namespace) -> int:
    """Run ``kat bench``; exit 0 when every run finished, 1 when some gave no result, 2 on bad input.

    An interruption (``KeyboardInterrupt``) kills the runs in flight; the finished ones stay in
    ``--out`` for ``--resume``.
    """
    from ompl import util as ou

    from .sweep import Sweep, run_sweep

    if args.workers is not None and args.scheduler is not None:
        raise KATError("--workers and --scheduler: give one of them (the cluster has its own workers)")
    planners = None if args.planners is None else [p.strip() for p in args.planners.split(",")]
    ou.setLogLevel(ou.LOG_WARN)
    from ..world.bundled import resolve_scene

    sweep = Sweep.create(
        [resolve_scene(s) for s in args.scenes],
        planners,
        args.runs,
        args.time,
        args.seed,
        args.holonomic,
        args.allow_outside_mesh,
        args.fly,
        args.disturbance,
    )
    outcome = run_sweep(
        sweep,
        args.out,
        1 if args.workers is None else args.workers,
        args.scheduler,
        args.resume,
        progress=lambda line: print(line, file=sys.stderr, flush=True),
    )
    if outcome.summary_markdown:
        print(outcome.summary_markdown, end="")
        print(
            f"kat bench: {outcome.total} runs, {outcome.reused} resumed and {outcome.ran} run now; outputs in "
            f"{args.out} (benchmark.db, runs.csv, summary.csv, summary.md, plots/)"
        )
    if outcome.failures:
        print(
            f"kat bench: {len(outcome.failures)} run(s) gave no result (first: {outcome.failures[0]}); "
            "run again with --resume to retry them",
            file=sys.stderr,
        )
        return 1
    return 0
