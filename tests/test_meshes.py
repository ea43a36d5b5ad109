"""Mesh files as people have them: COLLADA and glTF beside STL, ``unit`` and ``up_axis``, and their errors."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import trimesh

from kat_ompl.cli import main
from kat_ompl.errors import SceneError
from kat_ompl.world import meshes
from kat_ompl.world.meshes import UNITS, UP_AXES, unit_argument
from kat_ompl.world.scene import Scene, load_scene

INCH = 0.0254
BLOCK = trimesh.creation.box(extents=(0.4, 0.8, 1.2), transform=trimesh.transformations.translation_matrix((3, 1, 2)))
"""A closed block in metres, z up, away from the start (0, 0, 1) and the goal (8, 0, 1); no two sizes alike."""


def scene_data(obstacles: list[dict[str, Any]], robot: dict[str, Any] | None = None) -> dict[str, Any]:
    return {
        "bounds": {"low": [-1.0, -3.0, 0.0], "high": [9.0, 3.0, 4.0]},
        "robot": robot or {"box": [0.5, 0.5, 0.12]},
        "start": {"position": [0.0, 0.0, 1.0]},
        "goal": {"position": [8.0, 0.0, 1.0]},
        "obstacles": obstacles,
    }


def write_toml(path: Path, data: dict[str, Any]) -> Path:
    from kat_ompl.world.omplapp import scene_toml

    path.write_text(scene_toml(data))
    return path


def in_file_frame(mesh: trimesh.Trimesh, metres: float, up_axis: str) -> trimesh.Trimesh:
    """``mesh`` (metres, z up) as a file in ``metres`` per unit with ``up_axis`` up would hold it."""
    out = mesh.copy()
    out.vertices = (np.asarray(mesh.vertices) @ UP_AXES[up_axis]) / metres  # R^T v, row vectors
    return out


def sorted_vertices(mesh: trimesh.Trimesh) -> np.ndarray:
    v = np.asarray(mesh.vertices)
    return v[np.lexsort(v.T[::-1])]


def test_a_collada_file_in_inches_with_y_up_lands_where_the_stl_in_metres_does(tmp_path):
    assert importlib.util.find_spec("collada") is not None, "pycollada is in the test extra"
    BLOCK.export(tmp_path / "block.stl")
    data = in_file_frame(BLOCK, INCH, "y").export(file_type="dae")
    assert b"<up_axis>Y_UP</up_axis>" in data  # trimesh writes the tag; the scene's fields decide
    (tmp_path / "block.dae").write_bytes(data)
    path = write_toml(
        tmp_path / "s.toml",
        scene_data(
            [
                {"type": "mesh", "file": "block.stl"},
                {"type": "mesh", "file": "block.dae", "unit": "inch", "up_axis": "y"},
            ]
        ),
    )
    metric, imperial = load_scene(path).obstacles
    assert np.allclose(imperial.bounds, metric.bounds, atol=1e-9)
    assert np.allclose(imperial.bounds, [[2.8, 0.6, 1.4], [3.2, 1.4, 2.6]])
    assert np.allclose(sorted_vertices(imperial.mesh()), sorted_vertices(metric.mesh()), atol=1e-9)
    assert imperial.is_solid and imperial.contains(3.0, 1.0, 2.0) and not imperial.contains(3.0, 2.0, 1.0)
    # without the fields the same file is 39 times as large and lies on its side
    raw = load_scene(write_toml(tmp_path / "raw.toml", scene_data([{"type": "mesh", "file": "block.dae"}])))
    assert np.allclose(raw.obstacles[0].mesh().extents, np.array([0.4, 1.2, 0.8]) / INCH)


@pytest.mark.parametrize("suffix", ["glb", "gltf"])
def test_a_gltf_file_loads_with_y_up(tmp_path, suffix):
    exported = in_file_frame(BLOCK, 1.0, "y").export(file_type=suffix)
    files = exported if isinstance(exported, dict) else {f"block.{suffix}": exported}
    for name, content in files.items():  # .gltf: the JSON and its .bin buffers
        (tmp_path / (f"block.{suffix}" if name.endswith(suffix) else name)).write_bytes(content)
    path = write_toml(
        tmp_path / "s.toml", scene_data([{"type": "mesh", "file": f"block.{suffix}", "up_axis": "y", "scale": 2.0}])
    )
    (block,) = load_scene(path).obstacles
    expected = BLOCK.copy()
    expected.apply_scale(2.0)
    assert np.allclose(block.bounds, expected.bounds, atol=1e-6)
    assert len(block.mesh().faces) == 12


@pytest.mark.parametrize("axis", sorted(UP_AXES))
def test_each_up_axis_is_a_rotation_that_takes_its_axis_up(axis):
    rotation = UP_AXES[axis]
    assert np.allclose(rotation @ rotation.T, np.eye(3)) and np.isclose(np.linalg.det(rotation), 1.0)
    direction = np.zeros(3)
    direction["xyz".index(axis[-1])] = -1.0 if axis.startswith("-") else 1.0
    assert np.allclose(rotation @ direction, [0.0, 0.0, 1.0])


def test_the_documented_mappings_of_y_and_minus_y():
    x, y, z = 1.0, 2.0, 3.0
    assert np.allclose(UP_AXES["y"] @ [x, y, z], [x, -z, y])
    assert np.allclose(UP_AXES["-y"] @ [x, y, z], [x, z, -y])  # Assimp's turn of a Z_UP COLLADA file


@pytest.mark.parametrize(("unit", "metres"), [*UNITS.items(), (0.5, 0.5), (2, 2.0)])
def test_units_scale_the_file(tmp_path, unit, metres):
    in_file_frame(BLOCK, metres, "z").export(tmp_path / "block.ply")
    obstacle = {"type": "mesh", "file": "block.ply", "unit": unit}
    (block,) = Scene.from_dict(scene_data([obstacle]), tmp_path / "s.toml").obstacles
    assert np.allclose(block.bounds, BLOCK.bounds, atol=1e-9)


def test_a_robot_mesh_takes_unit_and_up_axis(tmp_path):
    robot = trimesh.creation.box(extents=(0.5, 0.4, 0.1))
    in_file_frame(robot, 0.01, "y").export(tmp_path / "robot.obj")
    scene = Scene.from_dict(
        scene_data([], robot={"mesh": "robot.obj", "unit": "cm", "up_axis": "y"}), tmp_path / "s.toml"
    )
    assert np.allclose(scene.robot.mesh().extents, [0.5, 0.4, 0.1])


def test_zero_area_triangles_are_dropped(tmp_path):
    """With a triangle collapsed to a point, FCL's point distance to the mesh comes out 0 (OMPL.app's Apartment)."""
    corner = [2.8, 0.6, 1.4]
    mesh = trimesh.Trimesh(np.vstack([BLOCK.vertices, [corner]]), np.vstack([BLOCK.faces, [[8, 8, 8]]]), process=False)
    mesh.export(tmp_path / "block.obj")
    scene = Scene.from_dict(scene_data([{"type": "mesh", "file": "block.obj"}]), tmp_path / "s.toml")
    (block,) = scene.obstacles
    assert len(block.mesh().faces) == 12 and block.is_solid
    point = scene.collision_checker().point_clearance()
    assert point(0.0, 0.0, 1.0) == pytest.approx(float(np.linalg.norm(np.array(corner) - [0.0, 0.0, 1.0])))


def test_unit_argument_reads_names_and_numbers():
    assert unit_argument("inch") == "inch" and unit_argument("0.3048") == 0.3048 and unit_argument("ft") == "ft"


BAD = [
    ({"unit": "furlong"}, 'obstacles[0].unit: expected one of "m", "cm", "mm", "inch" or a number > 0'),
    ({"unit": -1}, "obstacles[0].unit: must be > 0, got -1"),
    ({"unit": True}, "obstacles[0].unit: expected one of"),
    ({"up_axis": "up"}, 'obstacles[0].up_axis: expected one of "z", "y", "-y", "x", "-x", "-z"'),
    ({"up_axis": 1}, "obstacles[0].up_axis: expected one of"),
    ({"file": "junk.dae"}, "obstacles[0].file: cannot load mesh"),
    ({"file": "junk.glb"}, "obstacles[0].file: cannot load mesh"),
    ({"file": "missing.dae"}, "obstacles[0].file: mesh file not found"),
]


@pytest.mark.parametrize(("change", "message"), BAD, ids=[str(c) for c, _ in BAD])
def test_bad_mesh_fields_and_files_are_one_line_and_exit_2(tmp_path, capsys, change, message):
    BLOCK.export(tmp_path / "block.stl")
    (tmp_path / "junk.dae").write_text("<COLLADA><library_geometries><geometry>")
    (tmp_path / "junk.glb").write_bytes(b"glTF\x02\x00\x00\x00garbage")
    path = write_toml(tmp_path / "s.toml", scene_data([{"type": "mesh", "file": "block.stl", **change}]))
    assert main(["scene", str(path)]) == 2
    out, err = capsys.readouterr()
    assert out == "" and len(err.splitlines()) == 1, err
    assert err.startswith(f"kat: error: {path}: {message}"), err


def test_unit_and_up_axis_only_apply_to_a_mesh_robot():
    with pytest.raises(SceneError, match=r"^<scene>: robot.up_axis: only applies to a mesh robot$"):
        Scene.from_dict(scene_data([], robot={"box": [0.5, 0.5, 0.12], "up_axis": "y"}))


def test_collada_without_pycollada_names_the_extra(tmp_path, monkeypatch):
    (tmp_path / "block.dae").write_bytes(BLOCK.export(file_type="dae"))
    real = importlib.util.find_spec
    monkeypatch.setattr(meshes.importlib.util, "find_spec", lambda name: None if name == "collada" else real(name))
    with pytest.raises(SceneError, match=r"obstacles\[0\].file: reading COLLADA \(block.dae\) needs pycollada: "):
        Scene.from_dict(scene_data([{"type": "mesh", "file": "block.dae"}]), tmp_path / "s.toml")
