"""Write the mesh files of the generality scenes: ``plate_window_30.stl`` for ``mesh_with_pillar.toml``.

``plate_window_30.stl`` is a 6 x 5 x 0.1 m plate in its own frame (centre at the origin, normal +x)
with a 0.70 x 0.25 m window at its centre whose long axis is inclined by 30 deg from +y towards +z:
the mesh of the equivalent ``type = "wall"`` obstacle (as ``scenes/make_mesh.py`` does for the
bundled mesh scene).

Run from the repository root: ``python benchmarks/scenes/make_meshes.py``.
"""

from pathlib import Path

from kat_ompl.world.scene import WallObstacle


def main() -> None:
    plate = WallObstacle(
        position=(0.0, 0.0, 0.0),
        size=(6.0, 5.0),
        thickness=0.1,
        window_width=0.70,
        window_height=0.25,
        window_angle_deg=30.0,
    )
    plate.mesh().export(Path(__file__).with_name("plate_window_30.stl"))


if __name__ == "__main__":
    main()
