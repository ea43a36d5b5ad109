"""Write the mesh of a 6 x 5 x 0.1 m slab with a 0.70 x 0.25 m window at its centre.

The slab is in its own frame (centre at the origin, normal +x); the window's long axis is
inclined by ``--angle`` degrees from +y towards +z. It is the mesh of the equivalent
``type = "wall"`` obstacle. Two scenes use such a mesh:

- ``python scenes/make_mesh.py`` writes ``scenes/window_wall_40.stl`` (40 deg) for
  ``scenes/mesh_window.toml``;
- ``python scenes/make_mesh.py --angle 30 --out benchmarks/scenes/plate_window_30.stl`` writes the
  plate of ``benchmarks/scenes/mesh_with_pillar.toml``.

Run from the repository root.
"""

import argparse
from pathlib import Path

from kat_ompl.world.scene import WallObstacle


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--angle", type=float, default=40.0, help="window angle [deg], default 40")
    ap.add_argument("--out", type=Path, default=Path(__file__).with_name("window_wall_40.stl"))
    args = ap.parse_args()
    wall = WallObstacle(
        position=(0.0, 0.0, 0.0),
        size=(6.0, 5.0),
        thickness=0.1,
        window_width=0.70,
        window_height=0.25,
        window_angle_deg=args.angle,
    )
    wall.mesh().export(args.out)


if __name__ == "__main__":
    main()
