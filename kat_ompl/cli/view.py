"""``kat view``: write an interactive, self-contained HTML page of a planned flight."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..files import check_target

__all__ = ["DESCRIPTION", "add_view_parser", "run_view"]


DESCRIPTION = (
    "Write an interactive, self-contained HTML page of a planned flight. The page (plotly.js inlined, "
    "opens from disk with no network) shows the scene, the path coloured by speed and the robot moving "
    "along it, with the rotor thrusts, speed and tilt on the same time slider; with --trials, the flights "
    "kat fly executed are drawn over the plan."
)


def add_view_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register ``kat view``."""
    p = subparsers.add_parser(
        "view", help="write an interactive HTML page of a planned flight", description=DESCRIPTION
    )
    p.add_argument("json", type=Path, metavar="TRAJ.json", help="the JSON written by kat plan --out (CSV beside it)")
    p.add_argument("--html", type=Path, help="where to write the page (.html; default: the JSON's name with .html)")
    p.add_argument(
        "--scene", help="the scene file or a bundled scene name (kat scene --list; default: the one in the JSON)"
    )
    p.add_argument(
        "--trials",
        type=Path,
        metavar="DIR",
        help="a kat fly --out folder: draw its executed trials over the plan (green passed, red touched)",
    )
    p.set_defaults(func=run_view)


def run_view(args: argparse.Namespace) -> int:
    """Run ``kat view``; exit 0 when the page is written, 2 on bad input."""
    out = args.html if args.html is not None else args.json.with_suffix(".html")
    check_target(out, "--html", ("html", "htm"), "page")

    from ..viz.viewer import write_view  # plotly is only imported by the command that needs it
    from ..world.bundled import resolve_scene

    out = write_view(args.json, out, None if args.scene is None else resolve_scene(args.scene), args.trials)
    size = out.stat().st_size / 1e6
    print(f"wrote {out} ({size:.1f} MB); open it in a browser")
    return 0
