"""The ``kat`` command line.

Each subcommand is a pair of functions: ``_add_<name>_parser(subparsers)``
declares its arguments and ``_cmd_<name>(args) -> int`` runs it. A user error
(:class:`~kat_ompl.errors.KATError`) becomes one line ``kat: error: <message>``
on stderr and exit status 2; argparse's own errors also exit with 2.

Subcommands:

``kat scene SCENE [--export FILE]``
    Validate a scene file, print a summary, optionally write its obstacles as
    one mesh file.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from ..bench.command import add_bench_parser
from ..errors import KATError
from ..world.scene import Scene, load_scene
from .fly import add_fly_parser
from .plan import add_plan_parser
from .view import add_view_parser


def _fmt(values: Sequence[float]) -> str:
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
    parser.add_argument("scene", metavar="SCENE", help="scene file (.toml)")
    parser.add_argument(
        "--export",
        metavar="FILE",
        help="also write all obstacles as one mesh, format by extension (.stl, .obj, .ply, .off)",
    )
    parser.set_defaults(func=_cmd_scene)


def _cmd_scene(args: argparse.Namespace) -> int:
    scene = load_scene(args.scene)
    for line in scene_summary(scene):
        print(line)
    if args.export:
        path = scene.export(args.export)
        print(f"exported: {path} ({len(scene.mesh().faces)} triangles)")
    return 0


def _build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="kat",
        description="KAT kinodynamic aggressive trajectory planner for quadrotors (OMPL).",
    )
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    _add_scene_parser(subparsers)
    add_plan_parser(subparsers)
    add_bench_parser(subparsers)
    add_view_parser(subparsers)
    add_fly_parser(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the ``kat`` command with ``argv`` (default: ``sys.argv[1:]``); return the exit status.

    Returns 0 on success and 2 on a user error, reported as one line
    ``kat: error: <message>`` on stderr (argparse errors print usage and also
    give 2).
    """
    parser = _build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse has already printed usage or help
        return exc.code if isinstance(exc.code, int) else 2
    try:
        return args.func(args)
    except KATError as exc:
        message = " ".join(str(exc).split())
        print(f"kat: error: {message}", file=sys.stderr)
        return 2
