"""The ``kat`` command line.

Each subcommand is a pair of functions: ``add_<name>_parser(subparsers)``
declares its arguments and ``run_<name>(args) -> int`` runs it. Declaring the
parsers imports nothing heavy (no OMPL, scipy, trimesh, matplotlib, plotly or
benchmark modules), so ``kat --help`` starts fast; each command imports what it
needs when it runs.

Exit statuses (``docs/usage.md``): 0 done (``kat plan``: solved), 1 not solved
(``kat plan``) or some runs without a result (``kat bench``), 2 bad input, 130
interrupted (SIGINT, Ctrl-C), 141 output closed (the reader of a pipe went away), 143
terminated (SIGTERM). Every error, argparse's included, is one line ``kat: error:
<message>`` on stderr; an interruption is one line ``kat: interrupted``.

Subcommands:

``kat scene SCENE [--export FILE] [--allow-outside-mesh]``, ``kat scene --list``
    Validate a scene file (or a bundled scene, by name), print a summary,
    optionally write its obstacles as one mesh file; or list the bundled scenes.
"""

from __future__ import annotations

import argparse
import atexit
import gc
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING, NoReturn

from ..bench.command import add_bench_parser
from ..errors import KATError
from ..files import Terminated, check_target, terminate_as_exception
from ..typed import Vector
from .fly import add_fly_parser
from .imports import add_import_parser
from .plan import add_plan_parser
from .view import add_view_parser

__all__ = [
    "EXIT_BAD_INPUT",
    "EXIT_BROKEN_PIPE",
    "EXIT_INTERRUPTED",
    "EXIT_TERMINATED",
    "Parser",
    "UsageError",
    "build_parser",
    "main",
    "run",
    "run_scene",
    "scene_summary",
]


if TYPE_CHECKING:
    from ..world.scene import Scene

EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130
EXIT_TERMINATED = 143
EXIT_BROKEN_PIPE = 141
"""The output could not be written: its reader went away (``kat plan | head -1``), as a shell reports SIGPIPE."""


class UsageError(KATError):
    """A command line argparse refuses (unknown flag, missing or malformed value)."""


class Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are a :class:`UsageError` instead of usage text and exit.

    Subparsers made by :meth:`add_subparsers` are of the same class, so the
    errors of ``kat plan``'s arguments are one line too.
    """

    def error(self, message: str) -> NoReturn:
        """Raise :class:`UsageError` naming the (sub)command; ``main`` prints it as one line."""
        raise UsageError(f"{message} (see {self.prog} --help)")


def _fmt(values: Vector) -> str:
    return "(" + ", ".join(f"{v:g}" for v in values) + ")"


def scene_summary(scene: Scene) -> list[str]:
    """Lines of the summary printed by ``kat scene``.

    Name, bounds, robot, model, obstacles (with window angles), and for start
    and goal whether they are valid (inside the bounds and collision-free) and
    their clearance [m].
    """
    low, high = scene.bounds_low, scene.bounds_high
    extent = ", ".join(f"{axis} [{lo:g}, {hi:g}]" for axis, lo, hi in zip("xyz", low, high, strict=True))
    where = f" ({scene.path})" if scene.path is not None else ""
    lines = [
        f"scene: {scene.name}{where}",
        f"bounds: {extent} m; max speed {scene.max_speed:g} m/s, max angular speed {scene.max_angular_speed:g} rad/s",
        f"robot: {scene.robot.describe()}",
        f"model: mass {scene.model.mass:g} kg, thrust-to-weight {scene.model.thrust_to_weight:.2f}",
        f"obstacles: {len(scene.obstacles)}",
    ]
    lines += [f"  [{i}] {ob.describe()}" for i, ob in enumerate(scene.obstacles)]
    if scene.windows:
        lines.append("windows: " + ", ".join(f"{w.angle_deg:g} deg" for w in scene.windows))
    checker = scene.collision_checker()
    for label, pose in (("start", scene.start), ("goal", scene.goal)):
        p, q = pose.position, pose.quaternion
        inside = bool((p >= low).all() and (p <= high).all())
        result = checker.check(p, q)
        valid = "yes" if inside and not result.collides else "no"
        extra = f", tolerance {scene.goal_tolerance:g} m" if label == "goal" else ""
        lines.append(
            f"{label}: {_fmt(p)}, yaw {pose.yaw_deg:g} deg{extra}: valid {valid}, clearance {result.distance:.4g} m"
        )
    return lines


def _add_scene_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "scene",
        help="validate a scene file and print a summary",
        description="Validate a TOML scene file (see docs/scenes.md) and print a summary.",
    )
    parser.add_argument(
        "scene", metavar="SCENE", nargs="?", help="scene file (.toml) or bundled scene name (see --list)"
    )
    parser.add_argument("--list", action="store_true", help="list the bundled scenes, which SCENE may name")
    parser.add_argument(
        "--export",
        metavar="FILE",
        type=Path,
        help="also write all obstacles as one mesh, format by extension (.stl, .obj, .ply, .off)",
    )
    parser.add_argument(
        "--allow-outside-mesh",
        action="store_true",
        help="let the scene name mesh files outside its own folder (refused by default)",
    )
    parser.set_defaults(func=run_scene)


def run_scene(args: argparse.Namespace) -> int:
    """Run ``kat scene``; exit 0 when the scene is valid (and exported) or listed, 2 on bad input."""
    from ..world.bundled import SCENE_FOLDER, bundled_scenes, resolve_scene, scene_description
    from ..world.scene import EXPORT_TYPES, load_scene

    if args.list:
        if args.scene is not None or args.export is not None:
            raise KATError("kat scene --list: give no SCENE and no --export with it")
        scenes = bundled_scenes()
        print(f"bundled scenes ({SCENE_FOLDER}):")
        width = max(map(len, scenes))
        for name, path in scenes.items():
            print(f"  {name:<{width}}  {scene_description(path)}")
        return 0
    if args.scene is None:
        raise KATError("kat scene: give a SCENE (a scene file or a bundled scene name) or --list")
    if args.export is not None:
        check_target(args.export, "--export", EXPORT_TYPES, "mesh")
    scene = load_scene(resolve_scene(args.scene), allow_outside_mesh=args.allow_outside_mesh, freeze=True)
    for line in scene_summary(scene):
        print(line)
    from ..world.passability import impassable_windows

    for problem in impassable_windows(scene.obstacles, scene.robot):
        print(f"warning: {problem}", file=sys.stderr)
    if args.export:
        path = scene.export(args.export)
        print(f"exported: {path} ({len(scene.mesh().faces)} triangles)")
    return 0


def build_parser() -> Parser:
    """The ``kat`` parser with every subcommand (imports no OMPL, scipy, trimesh or plotting module)."""
    parser = Parser(
        prog="kat",
        description="KAT kinodynamic aggressive trajectory planner for quadrotors (OMPL).",
        epilog="Exit status: 0 done, 1 not solved, 2 bad input, 130 interrupted (docs/usage.md).",
    )
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    _add_scene_parser(subparsers)
    add_plan_parser(subparsers)
    add_bench_parser(subparsers)
    add_view_parser(subparsers)
    add_fly_parser(subparsers)
    add_import_parser(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the ``kat`` command with ``argv`` (default: ``sys.argv[1:]``); return the exit status.

    Returns 0 on success, 1 when ``kat plan`` found no solution (or ``kat
    bench`` runs gave no result), 2 on a user error, 130 on SIGINT (Ctrl-C) and
    143 on SIGTERM. An error is one line ``kat: error: <message>`` on stderr,
    an interruption one line ``kat: interrupted`` (or ``kat: terminated``);
    files being written are removed, never left half-written.
    """
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # --help: already printed
        return exc.code if isinstance(exc.code, int) else 0
    except KATError as exc:
        return _error(exc)
    try:
        with terminate_as_exception():
            return args.func(args)
    except KATError as exc:
        return _error(exc)
    except KeyboardInterrupt:
        print("kat: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Terminated:
        print("kat: terminated", file=sys.stderr)
        return EXIT_TERMINATED
    except BrokenPipeError:  # the reader went away: nothing more to say to it
        return EXIT_BROKEN_PIPE
    finally:
        gc.unfreeze()  # what kat plan and kat scene froze with their scene (load_scene(freeze=True))


def run() -> NoReturn:
    """The ``kat`` program (its console script and ``python -m kat_ompl``): :func:`main`, then exit at once.

    Once :func:`main` has returned, every file is written and closed, runs and Dask clients are
    stopped, and the output is flushed here; what the interpreter would still do is a last full
    garbage collection and freeing every object one by one, 0.4 s after a scene of 10^5 boxes.
    So the process ends with ``os._exit`` instead, after the ``atexit`` handlers have run (a
    coverage hook or a user's handler registered at start-up still runs). :func:`main` itself
    returns normally, for callers in Python. A flush that fails (the reader of a pipe went away)
    exits :data:`EXIT_BROKEN_PIPE`.
    """
    code = main()
    atexit._run_exitfuncs()
    try:
        sys.stdout.flush()
        sys.stderr.flush()
    except (OSError, ValueError):  # a closed pipe, or a stream closed by the caller
        code = EXIT_BROKEN_PIPE
    os._exit(code)


def _error(exc: KATError) -> int:
    message = " ".join(str(exc).split())
    print(f"kat: error: {message}", file=sys.stderr)
    return EXIT_BAD_INPUT
