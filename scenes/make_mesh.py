"""Write ``scenes/window_wall_40.stl``, the obstacle of ``scenes/mesh_window.toml``.

A 6 x 5 x 0.1 m slab in its own frame (centre at the origin, normal +x), with a
0.70 x 0.25 m window at its centre whose long axis is inclined by 40 deg from
+y towards +z. It is the mesh of the equivalent ``type = "wall"`` obstacle.

Run from the repository root: ``python scenes/make_mesh.py``.
"""

from pathlib import Path

from kat_ompl.world.scene import WallObstacle


def main() -> None:
    wall = WallObstacle(
        position=(0.0, 0.0, 0.0),
        size=(6.0, 5.0),
        thickness=0.1,
        window_width=0.70,
        window_height=0.25,
        window_angle_deg=40.0,
    )
    wall.mesh().export(Path(__file__).with_name("window_wall_40.stl"))


if __name__ == "__main__":
    main()
