"""``kat import omplapp``: an OMPL.app problem file and its mesh, made here, become a scene that loads."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
import trimesh

from kat_ompl.cli import main
from kat_ompl.world.meshes import UP_AXES
from kat_ompl.world.omplapp import ROTATION_NOTE, read_problem
from kat_ompl.world.scene import load_scene

INCH = 0.0254
TABLE = trimesh.creation.box(extents=(40, 30, 20), transform=trimesh.transformations.translation_matrix((100, 10, 10)))
"""A block in OMPL.app's frame of the mesh [inch]: z up, on the floor z = 0, between start and goal."""
PROBLEM = """[problem]
name = test_room
robot = robot.dae
world = room_env.dae
# OMPL.app's rigid-body keys, with a rotation the quadrotor drops
start.x = 0
start.y = 0
start.z = 50
start.theta = 1.5708
start.axis.x = 0
start.axis.y = 0
start.axis.z = 1
goal.x = 200.0
goal.y = 0.0
goal.z = 50.0   # inline comment
goal.theta = 0
goal.axis.x = 1
goal.axis.y = 0
goal.axis.z = 0
volume.min.x = -50
volume.min.y = -100
volume.min.z = 0
volume.max.x = 250
volume.max.y = 100
volume.max.z = 100

[benchmark]
time_limit = 10.0

[planner]
rrt=
rrt=
"""
TURNS = {"Z_UP": (UP_AXES["-y"], 0.0), "Y_UP": (UP_AXES["z"], 0.0), "X_UP": (UP_AXES["z"], 90.0)}
"""Assimp's turn by the COLLADA tag: the rotation of up_axis, then a yaw [deg]."""


def yaw(deg: float) -> np.ndarray:
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def write_problem(folder: Path, tag: str = "Z_UP", text: str = PROBLEM, mesh: trimesh.Trimesh = TABLE) -> Path:
    """The problem file and its COLLADA mesh, written as SketchUp would: raw coordinates before Assimp's turn."""
    rotation, deg = TURNS[tag]
    raw = mesh.copy()
    raw.vertices = np.asarray(mesh.vertices) @ (yaw(deg) @ rotation)  # the inverse turn, on row vectors
    dae = raw.export(file_type="dae").decode().replace("<up_axis>Y_UP</up_axis>", f"<up_axis>{tag}</up_axis>")
    assert f"<up_axis>{tag}</up_axis>" in dae
    (folder / "room_env.dae").write_text(dae)
    cfg = folder / "room.cfg"
    cfg.write_text(text)
    return cfg


@pytest.mark.parametrize("tag", sorted(TURNS))
def test_an_imported_problem_loads_with_the_cfg_bounds_start_goal_and_mesh(tmp_path, capsys, tag):
    cfg = write_problem(tmp_path, tag)
    assert main(["import", "omplapp", str(cfg)]) == 0
    out, err = capsys.readouterr()
    assert err == ""
    path = tmp_path / "room.toml"  # beside the problem file by default
    scene = load_scene(path)
    assert scene.name == "test_room"
    assert np.allclose(scene.bounds_low, np.array([-50, -100, 0]) * INCH)
    assert np.allclose(scene.bounds_high, np.array([250, 100, 100]) * INCH)
    assert np.allclose(scene.start.position, np.array([0, 0, 50]) * INCH)
    assert np.allclose(scene.goal.position, np.array([200, 0, 50]) * INCH)
    assert scene.start.yaw_deg == 0.0 and np.allclose(scene.start.quaternion, [1, 0, 0, 0])
    assert np.allclose(scene.robot.box_size, [0.5, 0.5, 0.12])
    (table,) = scene.obstacles
    assert np.allclose(table.bounds, TABLE.bounds * INCH, atol=1e-9)  # upright, on the floor, in metres
    text = path.read_text()
    assert f"# Start and goal: {ROTATION_NOTE}." in text
    assert re.search(r'^file = "room_env.dae"$', text, re.MULTILINE) and 'unit = "inch"' in text
    assert f"note: start and goal: {ROTATION_NOTE}" in out.splitlines()
    assert "note: not used: robot, [benchmark], [planner]" in out.splitlines()
    assert out.startswith(f"wrote {path}: scene test_room, bounds x [-1.27, 6.35], y [-2.54, 2.54], z [0, 2.54] m")


def test_unit_robot_box_and_an_output_elsewhere(tmp_path, capsys):
    (tmp_path / "omplapp").mkdir()
    (tmp_path / "scenes").mkdir()
    cfg = write_problem(tmp_path / "omplapp")
    out = tmp_path / "scenes" / "room.toml"
    args = ["import", "omplapp", str(cfg), "--unit", "0.01", "--robot-box", "0.3", "0.3", "0.1", "--out", str(out)]
    assert main(args) == 0
    printed = capsys.readouterr().out
    assert "--allow-outside-mesh" in printed.splitlines()[-1]
    assert 'file = "../omplapp/room_env.dae"' in out.read_text() and "unit = 0.01" in out.read_text()
    scene = load_scene(out, allow_outside_mesh=True)
    assert np.allclose(scene.bounds_high, [2.5, 1.0, 1.0]) and np.allclose(scene.goal.position, [2.0, 0.0, 0.5])
    assert np.allclose(scene.robot.box_size, [0.3, 0.3, 0.1])
    assert np.allclose(scene.obstacles[0].bounds, TABLE.bounds * 0.01, atol=1e-9)


def test_without_a_volume_the_bounds_are_the_meshs_box(tmp_path):
    ends = [
        trimesh.creation.box(extents=(20, 200, 100), transform=trimesh.transformations.translation_matrix((x, 0, 50)))
        for x in (-50, 250)
    ]
    text = "\n".join(line for line in PROBLEM.splitlines() if not line.startswith("volume."))
    cfg = write_problem(tmp_path, text=text, mesh=trimesh.util.concatenate(ends))
    assert read_problem(cfg).volume is None
    assert main(["import", "omplapp", str(cfg)]) == 0
    scene = load_scene(tmp_path / "room.toml")
    assert np.allclose(scene.bounds_low, np.array([-60, -100, 0]) * INCH)
    assert np.allclose(scene.bounds_high, np.array([260, 100, 100]) * INCH)
    assert "bounds = the mesh's bounding box (the .cfg gives no volume)" in (tmp_path / "room.toml").read_text()


BAD = [
    ("no world", lambda t: t.replace("world = room_env.dae\n", ""), "[problem] world: missing"),
    ("missing mesh", lambda t: t.replace("room_env.dae", "gone.dae"), "[problem] world: mesh file not found:"),
    ("unknown key", lambda t: t.replace("start.z", "strat.z"), "[problem] strat.z: unknown key"),
    ("2D problem", lambda t: t.replace("goal.z = 50.0   # inline comment\n", ""), "[problem] goal.z: missing"),
    ("not a number", lambda t: t.replace("goal.z = 50.0", "goal.z = high"), "[problem] goal.z: expected a finite"),
    ("half a volume", lambda t: t.replace("volume.max.z = 100\n", ""), "[problem] volume.max.z: missing"),
    ("no section", lambda t: t.replace("[problem]", "[problems]"), "no [problem] section"),
    ("not INI", lambda t: "world = room_env.dae\n" + t, "cannot read OMPL.app problem file: File contains no section"),
]


@pytest.mark.parametrize(("change", "message"), [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_bad_problem_files_are_one_line_and_exit_2(tmp_path, capsys, change, message):
    cfg = write_problem(tmp_path)
    cfg.write_text(change(PROBLEM))
    assert main(["import", "omplapp", str(cfg)]) == 2
    out, err = capsys.readouterr()
    assert out == "" and len(err.splitlines()) == 1, err
    assert err.startswith(f"kat: error: {cfg}: {message}"), err
    assert not (tmp_path / "room.toml").exists()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--unit", "furlong"], '--unit: expected one of "m", "cm", "mm", "inch" or a number > 0'),
        (["--unit", "-2"], "--unit: must be > 0, got -2"),
        (["--robot-box", "0.5", "0", "0.1"], "--robot-box: the three sizes must be finite and > 0"),
        (["--out", "nowhere/room.toml"], "--out nowhere/room.toml: the folder nowhere does not exist"),
        (["--out", "room.txt"], "--out room.txt: unknown scene format ('.txt'); use one of .toml"),
    ],
)
def test_bad_options_are_one_line_and_exit_2(tmp_path, capsys, monkeypatch, args, message):
    monkeypatch.chdir(tmp_path)
    write_problem(tmp_path)
    assert main(["import", "omplapp", "room.cfg", *args]) == 2
    err = capsys.readouterr().err
    assert err == f"kat: error: {message}\n" or err.startswith(f"kat: error: {message}"), err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["room.cfg", "room_env.dae"]


def test_an_unreadable_mesh_or_problem_file_is_one_line_and_exit_2(tmp_path, capsys):
    cfg = write_problem(tmp_path)
    (tmp_path / "room_env.dae").write_text("<COLLADA><asset><up_axis>Z_UP</up_axis></asset><library_geo")
    assert main(["import", "omplapp", str(cfg)]) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and f"kat: error: {cfg}: the scene made from it is not valid: " in err, err
    assert "obstacles[0].file: cannot load mesh" in err and not (tmp_path / "room.toml").exists()
    cfg.write_bytes(b"\xff\xfe[problem]\x00")
    assert main(["import", "omplapp", str(cfg)]) == 2
    assert capsys.readouterr().err.startswith(f"kat: error: {cfg}: cannot read OMPL.app problem file: ")
    assert main(["import", "omplapp", str(tmp_path / "none.cfg")]) == 2
    assert "none.cfg: cannot read OMPL.app problem file: No such file or directory" in capsys.readouterr().err
