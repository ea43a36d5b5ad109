"""``kat_ompl.io.trajectory``: a plan written and read back is the same plan; a bad file is one line naming it."""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import numpy as np
import pytest
import trimesh

from kat_ompl.cli import main
from kat_ompl.dynamics.model import QuadrotorModel
from kat_ompl.errors import TrajectoryError
from kat_ompl.io.trajectory import HEADER, Plan, Trajectory, read_csv, read_plan, write_plan
from kat_ompl.world.scene import load_scene

from .conftest import SCENES
from .test_meshes import in_file_frame

SCENE = SCENES / "one_wall_0.toml"


def _trajectory(n: int = 6) -> Trajectory:
    """``n`` states along x at 2.5 m height, level, with uneven thrusts and steps."""
    rng = np.random.default_rng(4)
    states = np.zeros((n, 13))
    states[:, 0] = np.linspace(0.0, 1.0, n)
    states[:, 2] = 2.5
    states[:, 3] = 1.0
    states[:, 7] = rng.uniform(0.5, 1.5, n)
    return Trajectory(states, rng.uniform(1.0, 3.0, (n - 1, 4)), rng.uniform(0.01, 0.05, n - 1))


def _plan(**changes: object) -> Plan:
    scene = load_scene(SCENE)
    fields: dict = {
        "trajectory": _trajectory(),
        "scene": scene,
        "scene_path": SCENE,
        "model": scene.model,
        "passage_times": np.array([0.04, 0.11]),
        "seed": 7,
        "stage_times": {"holonomic": 0.5, "total": 1.25},
        "details": {"escape_speeds": [2.0, 2.5], "kat_options": {"speed_step": 0.5}},
    }
    fields.update(changes)
    return Plan(**fields)


@pytest.fixture
def written(tmp_path: Path) -> Path:
    """``traj.csv`` and ``traj.json`` of :func:`_plan` in ``tmp_path``; returns the JSON's path."""
    return write_plan(tmp_path / "traj.csv", _plan())


def test_a_written_plan_reads_back_the_same(written: Path) -> None:
    plan, back = _plan(), read_plan(written)
    for name in ("states", "controls", "durations"):
        assert np.array_equal(getattr(back.trajectory, name), getattr(plan.trajectory, name)), name
    assert back.model == plan.model and back.scene.name == plan.scene.name and back.scene_path == SCENE
    assert np.array_equal(back.passage_times, plan.passage_times)
    assert back.seed == 7 and back.stage_times == plan.stage_times and back.details == plan.details
    assert back.json_path == written
    meta = json.loads(written.read_text())
    assert meta["csv"] == "traj.csv" and meta["robot"] == {
        "type": "box",
        "size": [0.5, 0.5, 0.12],
        "frame": "body, centred",
    }
    assert meta["passage_times"] == [0.04, 0.11]


def test_the_model_is_the_files_not_the_scenes(tmp_path: Path) -> None:
    heavy = QuadrotorModel(mass=1.2)
    back = read_plan(write_plan(tmp_path / "t.csv", _plan(model=heavy)))
    assert back.model == heavy and back.scene.model != heavy


def test_the_previous_versions_passage_key_is_read(written: Path) -> None:
    meta = json.loads(written.read_text())
    meta["window_passage_times"] = meta.pop("passage_times")
    written.write_text(json.dumps(meta))
    back = read_plan(written)
    assert np.array_equal(back.passage_times, [0.04, 0.11]) and "window_passage_times" not in back.details


def test_details_may_not_hide_the_plans_own_fields(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="seed"):
        write_plan(tmp_path / "t.csv", _plan(details={"seed": 3}))
    assert list(tmp_path.iterdir()) == []


def _csv_lines(written: Path) -> list[str]:
    return (written.parent / "traj.csv").read_text().splitlines()


def _cut_mid_row(lines: list[str]) -> list[str]:
    return lines[:-1] + [lines[-1][: len(lines[-1]) // 2]]


def _with_cell(lines: list[str], row: int, column: str, value: str) -> list[str]:
    cells = lines[row].split(",")
    cells[HEADER.index(column)] = value
    return lines[:row] + [",".join(cells)] + lines[row + 1 :]


CSV_CASES = {
    "cut in a row": (_cut_mid_row, "line 7: expected 19 values, got"),
    "cut after a row": (lambda lines: lines[:-1], "line 6: dt: the last row must have dt = 0"),
    "a row missing": (lambda lines: lines[:3] + lines[4:], "line 4: t:"),
    "not a number": (lambda lines: _with_cell(lines, 2, "vx", "fast"), "line 3: vx: not a number: 'fast'"),
    "not finite": (lambda lines: _with_cell(lines, 2, "f3", "nan"), "line 3: f3: not finite"),
    "dt zero": (lambda lines: _with_cell(lines, 3, "dt", "0.0"), "line 4: dt: must be > 0"),
    "other header": (lambda lines: ["t,x,y,z"] + lines[1:], "line 1: expected the header t,x,y,z,qw"),
    "one row": (lambda lines: lines[:2], "at least 2 rows"),
    "empty": (lambda lines: [], "line 1: expected the header"),
}


@pytest.mark.parametrize("case", sorted(CSV_CASES))
def test_a_bad_csv_is_named_with_its_line_and_column(written: Path, case: str) -> None:
    change, message = CSV_CASES[case]
    csv_path = written.parent / "traj.csv"
    csv_path.write_text("\n".join(change(_csv_lines(written))) + "\n")
    with pytest.raises(TrajectoryError) as err:
        read_csv(csv_path)
    text = str(err.value)
    assert text.startswith(f"{csv_path}: ") and message in text and "\n" not in text, text
    with pytest.raises(TrajectoryError, match="traj.csv"):
        read_plan(written)


JSON_CASES = {
    "cut off": (lambda text, meta: text[: len(text) // 2], "not valid JSON"),
    "no csv": (lambda text, meta: json.dumps({k: v for k, v in meta.items() if k != "csv"}), "missing field 'csv'"),
    "csv missing": (lambda text, meta: json.dumps(dict(meta, csv="gone.csv")), "csv: cannot read its trajectory"),
    "no model": (lambda text, meta: json.dumps(dict(meta, model={"mass": 1})), "model: expected the fields mass"),
    "bad model": (
        lambda text, meta: json.dumps(dict(meta, model=dict(meta["model"], mass=-1))),
        "model: ",
    ),
    "bad passages": (lambda text, meta: json.dumps(dict(meta, passage_times=["a"])), "passage_times: expected"),
    "bad seed": (lambda text, meta: json.dumps(dict(meta, seed="one")), "seed: expected an integer"),
    "bad stage times": (lambda text, meta: json.dumps(dict(meta, stage_times=[1])), "stage_times: expected"),
    "scene missing": (lambda text, meta: json.dumps(dict(meta, scene="no/such.toml")), "scene: file no/such.toml"),
    "other robot": (
        lambda text, meta: json.dumps(dict(meta, robot=dict(meta["robot"], size=[0.3, 0.3, 0.1]))),
        "robot: the flight's robot",
    ),
    "robot size not numbers": (
        lambda text, meta: json.dumps(dict(meta, robot=dict(meta["robot"], size="big"))),
        "robot: the flight's robot (box big)",
    ),
    "not an object": (lambda text, meta: "[1, 2]", "expected a JSON object"),
}


@pytest.mark.parametrize("case", sorted(JSON_CASES))
def test_a_bad_json_is_one_line_naming_the_file_and_field(written: Path, case: str) -> None:
    change, message = JSON_CASES[case]
    text = written.read_text()
    written.write_text(change(text, json.loads(text)))
    with pytest.raises(TrajectoryError) as err:
        read_plan(written)
    line = str(err.value)
    assert line.startswith(f"{written}: ") and message in line and "\n" not in line, line


def test_kat_view_of_a_truncated_plan_is_one_line_and_exit_2(written: Path) -> None:
    csv_path = written.parent / "traj.csv"
    csv_path.write_text("\n".join(_cut_mid_row(_csv_lines(written))) + "\n")
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(["view", str(written)])
    assert code == 2 and out.getvalue() == ""
    assert err.getvalue().startswith(f"kat: error: {csv_path}: line 7: ") and err.getvalue().count("\n") == 1
    assert not list(written.parent.glob("*.html"))


def _mesh_robot_scene(folder: Path, up_axis: str) -> Path:
    """``one_wall_0`` with its robot box (0.5 x 0.5 x 0.12 m) as a Y-up OBJ file in centimetres, read with
    ``unit = "cm"`` and this ``up_axis``."""
    box = trimesh.creation.box(extents=(0.5, 0.5, 0.12))
    in_file_frame(box, 0.01, "y").export(folder / "robot.obj")
    text = SCENE.read_text()
    assert "box = [0.50, 0.50, 0.12]" in text
    path = folder / "one_wall_0.toml"
    path.write_text(text.replace("box = [0.50, 0.50, 0.12]", f'mesh = "robot.obj"\nunit = "cm"\nup_axis = "{up_axis}"'))
    return path


def test_a_mesh_robot_s_unit_and_up_axis_are_recorded_and_checked(tmp_path: Path, capsys) -> None:
    scene_path = _mesh_robot_scene(tmp_path, "y")
    scene = load_scene(scene_path)
    written = write_plan(tmp_path / "traj.csv", _plan(scene=scene, scene_path=scene_path))
    meta = json.loads(written.read_text())
    assert meta["robot"] == {
        "type": "mesh",
        "file": str(tmp_path / "robot.obj"),
        "unit": 0.01,
        "up_axis": "y",
        "scale": 1.0,
        "frame": "body",
    }
    robot = read_plan(written).scene.robot
    assert (robot.unit, robot.up_axis) == (0.01, "y")
    assert np.allclose(robot.mesh().extents, [0.5, 0.5, 0.12])
    # the scene file now reads the same file Z up: another robot (0.5 x 0.12 x 0.5 m), refused by kat view too
    _mesh_robot_scene(tmp_path, "z")
    with pytest.raises(TrajectoryError, match=r"robot: the flight's robot \(mesh .*up_axis y.*up_axis z"):
        read_plan(written)
    assert main(["view", str(written)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "the scene file changed since planning" in err
    # a file of version 0.2.0 and older says neither: the robot's file and scale are still compared
    old = {k: v for k, v in meta["robot"].items() if k not in ("unit", "up_axis")}
    written.write_text(json.dumps(dict(meta, robot=old)))
    assert read_plan(written).scene.robot.up_axis == "z"
    written.write_text(json.dumps(dict(meta, robot=dict(old, scale=2.0))))
    with pytest.raises(TrajectoryError, match="robot: the flight's robot"):
        read_plan(written)


def test_kat_view_takes_a_bundled_scene_name(written: Path, tmp_path: Path, capsys) -> None:
    meta = json.loads(written.read_text())
    written.write_text(json.dumps(dict(meta, scene="moved/one_wall_0.toml")))  # the JSON's scene is not there
    page = tmp_path / "page.html"
    assert main(["view", str(written), "--html", str(page)]) == 2
    assert "give it with --scene" in capsys.readouterr().err
    assert main(["view", str(written), "--html", str(page), "--scene", "one_wall_9"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "one_wall_9: no such scene file, and no bundled scene of that name" in err
    assert main(["view", str(written), "--html", str(page), "--scene", "one_wall_0"]) == 0
    assert f"wrote {page}" in capsys.readouterr().out and page.stat().st_size > 0
