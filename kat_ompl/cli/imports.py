"""``kat import``: scenes from other tools' problem files; ``kat import omplapp PROBLEM.cfg`` for OMPL.app."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from ..errors import KATError
from ..files import check_target

__all__ = ["DESCRIPTION", "add_import_parser", "run_import_omplapp"]


DESCRIPTION = (
    "Write a scene file from an OMPL.app problem file (.cfg): its world mesh as the one obstacle (in the "
    "unit of --unit, turned as OMPL.app turns it), its volume as the bounds, its start and goal positions as "
    "hover poses (their rotations are for OMPL.app's rigid robot and are dropped), the quadrotor's box as the "
    "robot. The scene is checked as kat scene would check it before it is written. Exit status: 0 written, 2 bad "
    "input (docs/scenes.md)."
)


def add_import_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register ``kat import`` and its one format, ``omplapp``."""
    p = subparsers.add_parser("import", help="write a scene from another tool's problem file", description=DESCRIPTION)
    formats = p.add_subparsers(dest="format", metavar="FORMAT", required=True)
    o = formats.add_parser("omplapp", help="an OMPL.app problem file (.cfg)", description=DESCRIPTION)
    o.add_argument("cfg", type=Path, metavar="PROBLEM.cfg", help="the OMPL.app problem file")
    o.add_argument(
        "--unit",
        default="inch",
        help="unit of the mesh and of the .cfg numbers: m, cm, mm, inch or metres per unit; default inch "
        "(OMPL.app's 3D environments)",
    )
    o.add_argument(
        "--robot-box",
        type=float,
        nargs=3,
        metavar=("X", "Y", "Z"),
        help="full sizes of the quadrotor's collision box [m], default 0.5 0.5 0.12",
    )
    o.add_argument("--out", type=Path, help="the scene file to write (.toml); default the .cfg's name with .toml")
    o.set_defaults(func=run_import_omplapp)


def run_import_omplapp(args: argparse.Namespace) -> int:
    """Run ``kat import omplapp``; exit 0 when the scene is written, 2 on bad input."""
    from ..world.buildings import ROBOT_BOX
    from ..world.meshes import unit_argument
    from ..world.omplapp import import_omplapp

    out = args.out if args.out is not None else args.cfg.with_suffix(".toml")
    check_target(out, "--out", ("toml",), "scene")
    box = ROBOT_BOX if args.robot_box is None else tuple(args.robot_box)
    if not all(math.isfinite(v) and v > 0 for v in box):
        raise KATError(f"--robot-box: the three sizes must be finite and > 0 [m], got {' '.join(map(str, box))}")
    imported = import_omplapp(args.cfg, out, unit_argument(args.unit), box)
    scene = imported.scene
    low, high = scene.bounds_low, scene.bounds_high
    extent = ", ".join(f"{axis} [{lo:g}, {hi:g}]" for axis, lo, hi in zip("xyz", low, high, strict=True))
    print(f"wrote {out}: scene {scene.name}, bounds {extent} m, {len(scene.mesh().faces)} triangles")
    for label, pose in (("start", scene.start), ("goal", scene.goal)):
        print(f"{label}: ({', '.join(f'{v:g}' for v in pose.position)}) m, hover, yaw 0")
    for note in imported.notes:
        print(f"note: {note}")
    return 0
