"""A corpus of bad scene files and bad command lines: each is exit 2 and exactly one line on stderr.

The scenes are generated from ``scenes/one_wall_0.toml`` (one mutation each) into a temporary
folder; the command lines are run against a good scene. Everything runs ``kat_ompl.cli.main`` in
this process and fails before any planning, so the corpus stays fast; a few cases also run as a
subprocess of the installed command, where a traceback or nanobind's exit report would show.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from kat_ompl.cli import main
from kat_ompl.errors import SceneError
from kat_ompl.world.scene import MAX_SCENE_BYTES

from .conftest import SCENES

BASE = (SCENES / "one_wall_0.toml").read_text()
WALL = """
[[obstacles]]
type = "wall"
position = [5.0, 0.0, 2.5]
normal = [1.0, 0.0, 0.0]
size = [6.0, 5.0]
thickness = 0.1
[obstacles.window]
width = 0.70
height = 0.25
angle_deg = 0.0
offset = [0.0, 0.0]
"""
assert WALL.strip() in BASE
HEAD = BASE[: BASE.index("[[obstacles]]")]


def replace(old: str, new: str) -> str:
    """The base scene with one piece of text replaced (which must be there)."""
    assert old in BASE, old
    return BASE.replace(old, new, 1)


def extra_obstacle(text: str) -> str:
    return BASE + "\n[[obstacles]]\n" + text + "\n"


DEEP = 50_000
SCENE_CORPUS: dict[str, str | bytes] = {
    # the file itself
    "empty": "",
    "binary": b"\x00\xff\xfe\x00garbage",
    "latin1": BASE.replace("one_wall_0", "caf\xe9").encode("latin-1"),
    "too_large": BASE + "# " + "x" * MAX_SCENE_BYTES + "\n",
    "deep_arrays": replace("low = [-1.0, -3.0, 0.0]", "low = " + "[" * DEEP + "]" * DEEP),
    "deep_inline_tables": replace("[robot]\n", "[robot]\nx = " + "{a=" * DEEP + "1" + "}" * DEEP + "\n"),
    "nested_twenty": replace("low = [-1.0, -3.0, 0.0]", "low = " + "[" * 20 + "1" + "]" * 20),
    # TOML integers of any length: beyond the float range they are not finite numbers
    "huge_integer_bound": replace("low = [-1.0, -3.0, 0.0]", "low = [-1.0, -3.0, " + "9" * 400 + "]"),
    "huge_integer_box": extra_obstacle('type = "box"\nsize = [0.1, 0.1, 0.1]\nposition = [' + "9" * 400 + ", 0, 1]"),
    "huge_integer_model": BASE + "\n[model]\nmass = " + "9" * 400 + "\n",
    # TOML syntax
    "no_value": replace('name = "one_wall_0"', "name ="),
    "unterminated_string": replace('name = "one_wall_0"', 'name = "one_wall_0'),
    "duplicate_key": replace('name = "one_wall_0"', 'name = "a"\nname = "b"'),
    "duplicate_table": BASE + "\n[robot]\nbox = [1.0, 1.0, 1.0]\n",
    "bad_array": replace("low = [-1.0, -3.0, 0.0]", "low = [-1.0, -3.0, 0.0"),
    # top level
    "missing_bounds": replace("[bounds]\nlow = [-1.0, -3.0, 0.0]\nhigh = [17.0, 3.0, 5.0]\n", ""),
    "missing_robot": replace("[robot]\nbox = [0.50, 0.50, 0.12]\n", ""),
    "missing_start": replace("[start]\nposition = [0.0, 0.0, 2.5]\nyaw_deg = 0.0\n", ""),
    "missing_goal": replace("[goal]\nposition = [16.0, 0.0, 2.5]\nyaw_deg = 0.0\ntolerance = 0.25\n", ""),
    "unknown_top_key": replace('name = "one_wall_0"', 'name = "one_wall_0"\ncolour = "red"'),
    "name_empty": replace('name = "one_wall_0"', 'name = "  "'),
    "name_number": replace('name = "one_wall_0"', "name = 3"),
    "name_bool": replace('name = "one_wall_0"', "name = true"),
    "bounds_not_table": replace("[bounds]\nlow = [-1.0, -3.0, 0.0]\nhigh = [17.0, 3.0, 5.0]\n", "bounds = 3\n"),
    # bounds
    "bounds_typo": replace("high = [17.0, 3.0, 5.0]", "hihg = [17.0, 3.0, 5.0]"),
    "low_short": replace("low = [-1.0, -3.0, 0.0]", "low = [-1.0, -3.0]"),
    "low_string": replace("low = [-1.0, -3.0, 0.0]", 'low = "everywhere"'),
    "low_nan": replace("low = [-1.0, -3.0, 0.0]", "low = [nan, -3.0, 0.0]"),
    "high_inf": replace("high = [17.0, 3.0, 5.0]", "high = [inf, 3.0, 5.0]"),
    "low_above_high": replace("low = [-1.0, -3.0, 0.0]", "low = [18.0, -3.0, 0.0]"),
    "low_bool": replace("low = [-1.0, -3.0, 0.0]", "low = [true, -3.0, 0.0]"),
    "max_speed_negative": replace("high = [17.0, 3.0, 5.0]", "high = [17.0, 3.0, 5.0]\nmax_speed = -1.0"),
    "max_speed_zero": replace("high = [17.0, 3.0, 5.0]", "high = [17.0, 3.0, 5.0]\nmax_speed = 0"),
    "max_rate_string": replace("high = [17.0, 3.0, 5.0]", 'high = [17.0, 3.0, 5.0]\nmax_angular_speed = "fast"'),
    # robot
    "robot_box_and_mesh": replace("box = [0.50, 0.50, 0.12]", 'box = [0.50, 0.50, 0.12]\nmesh = "r.stl"'),
    "robot_neither": replace("box = [0.50, 0.50, 0.12]", ""),
    "robot_box_negative": replace("box = [0.50, 0.50, 0.12]", "box = [-0.50, 0.50, 0.12]"),
    "robot_box_zero": replace("box = [0.50, 0.50, 0.12]", "box = [0.0, 0.50, 0.12]"),
    "robot_box_short": replace("box = [0.50, 0.50, 0.12]", "box = [0.50, 0.50]"),
    "robot_scale_without_mesh": replace("box = [0.50, 0.50, 0.12]", "box = [0.50, 0.50, 0.12]\nscale = 2.0"),
    "robot_mesh_missing": replace("box = [0.50, 0.50, 0.12]", 'mesh = "no_such_robot.stl"'),
    "robot_mesh_parent": replace("box = [0.50, 0.50, 0.12]", 'mesh = "../outside.stl"'),
    "robot_mesh_absolute": replace("box = [0.50, 0.50, 0.12]", 'mesh = "/etc/passwd"'),
    "robot_mesh_not_a_mesh": replace("box = [0.50, 0.50, 0.12]", 'mesh = "notes.txt"'),
    "robot_mesh_number": replace("box = [0.50, 0.50, 0.12]", "mesh = 7"),
    # start and goal
    "start_outside": replace("position = [0.0, 0.0, 2.5]", "position = [-5.0, 0.0, 2.5]"),
    "start_in_wall": replace("position = [0.0, 0.0, 2.5]", "position = [5.0, 2.0, 2.5]"),
    "start_position_string": replace("position = [0.0, 0.0, 2.5]", 'position = "home"'),
    "start_yaw_string": replace("yaw_deg = 0.0\n", 'yaw_deg = "north"\n'),
    "start_unknown_key": replace("position = [0.0, 0.0, 2.5]", "position = [0.0, 0.0, 2.5]\nspeed = 1.0"),
    "goal_tolerance_zero": replace("tolerance = 0.25", "tolerance = 0"),
    "goal_tolerance_negative": replace("tolerance = 0.25", "tolerance = -0.25"),
    "goal_outside": replace("position = [16.0, 0.0, 2.5]", "position = [16.0, 0.0, 9.0]"),
    "goal_in_wall": replace("position = [16.0, 0.0, 2.5]", "position = [5.0, -2.0, 2.5]"),
    "goal_missing_position": replace("position = [16.0, 0.0, 2.5]\n", ""),
    # obstacles
    "obstacles_number": HEAD + "obstacles = 3\n",
    "obstacles_strings": HEAD + 'obstacles = ["wall"]\n',
    "obstacle_missing_type": replace('type = "wall"\n', ""),
    "obstacle_unknown_type": replace('type = "wall"', 'type = "door"'),
    "obstacle_type_number": replace('type = "wall"', "type = 1"),
    "wall_missing_window": HEAD + WALL[: WALL.index("[obstacles.window]")],
    "window_width_negative": replace("width = 0.70", "width = -1"),
    "window_height_zero": replace("height = 0.25", "height = 0"),
    "window_angle_string": replace("angle_deg = 0.0\noffset", 'angle_deg = "steep"\noffset'),
    "window_offset_short": replace("offset = [0.0, 0.0]", "offset = [0.0]"),
    "window_unknown_key": replace("offset = [0.0, 0.0]", 'offset = [0.0, 0.0]\ncolour = "red"'),
    "wall_thickness_zero": replace("thickness = 0.1", "thickness = 0"),
    "wall_size_three": replace("size = [6.0, 5.0]", "size = [6.0, 5.0, 1.0]"),
    "wall_normal_zero": replace("normal = [1.0, 0.0, 0.0]", "normal = [0.0, 0.0, 0.0]"),
    "box_missing_size": extra_obstacle('type = "box"\nposition = [8.0, 0.0, 1.0]'),
    "box_size_negative": extra_obstacle('type = "box"\nsize = [-1.0, 1.0, 1.0]\nposition = [8.0, 0.0, 1.0]'),
    "box_rpy_and_quaternion": extra_obstacle(
        'type = "box"\nsize = [1.0, 1.0, 1.0]\nposition = [8.0, 0.0, 1.0]\nrpy_deg = [0.0, 0.0, 0.0]\n'
        "quaternion = [1.0, 0.0, 0.0, 0.0]"
    ),
    "box_quaternion_zero": extra_obstacle(
        'type = "box"\nsize = [1.0, 1.0, 1.0]\nposition = [8.0, 0.0, 1.0]\nquaternion = [0.0, 0.0, 0.0, 0.0]'
    ),
    "mesh_missing_file": extra_obstacle('type = "mesh"\nposition = [8.0, 0.0, 1.0]'),
    "mesh_outside_folder": extra_obstacle('type = "mesh"\nfile = "../../etc/hostname"'),
    "mesh_unknown_key": extra_obstacle('type = "mesh"\nfile = "r.stl"\nsize = 2.0'),
    # model
    "model_mass_negative": BASE + "\n[model]\nmass = -1.0\n",
    "model_mass_bool": BASE + "\n[model]\nmass = true\n",
    "model_unknown_key": BASE + "\n[model]\ncolour = 1.0\n",
    "model_inertia_short": BASE + "\n[model]\ninertia = [0.01, 0.01]\n",
    "model_not_table": BASE.replace("[robot]", "model = 3\n\n[robot]", 1),
}


@pytest.fixture(scope="module")
def corpus(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The corpus as files in ``corpus/`` of a temporary folder (``notes.txt`` beside, not a mesh)."""
    folder = tmp_path_factory.mktemp("bad") / "corpus"
    folder.mkdir()
    (folder / "notes.txt").write_text("not a mesh\n")
    for name, text in SCENE_CORPUS.items():
        path = folder / f"{name}.toml"
        if isinstance(text, bytes):
            path.write_bytes(text)
        else:
            path.write_text(text)
    return folder


def one_error_line(err: str) -> str:
    lines = err.splitlines()
    assert len(lines) == 1, err[:2000]
    assert lines[0].startswith("kat: error: ") and len(lines[0]) < 1000
    return lines[0]


def test_the_corpus_is_large_enough() -> None:
    assert len(SCENE_CORPUS) >= 60 and len(BAD_COMMAND_LINES) >= 25


@pytest.mark.parametrize("name", sorted(SCENE_CORPUS))
def test_a_bad_scene_is_one_line_and_exit_2(corpus: Path, name: str, capsys: pytest.CaptureFixture) -> None:
    path = corpus / f"{name}.toml"
    assert main(["scene", str(path)]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert str(path) in one_error_line(err)


@pytest.mark.parametrize("name", sorted(SCENE_CORPUS))
def test_a_bad_scene_has_the_same_message_with_the_fast_toml_reader_and_without(
    corpus: Path, name: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    pytest.importorskip("pytomlpp")
    from kat_ompl.world import scene

    messages = []
    for fast in (True, False):
        if not fast:
            monkeypatch.setattr(scene, "_fast_toml", lambda text: None)
        with pytest.raises(SceneError) as info:
            scene.load_scene(corpus / f"{name}.toml")
        messages.append(str(info.value))
    assert messages[0] == messages[1]


@pytest.mark.parametrize("argv", [["scene"], ["scene", "missing.toml"], ["scene", "."]])
def test_a_missing_or_unreadable_scene_is_one_line(argv: list[str], capsys: pytest.CaptureFixture) -> None:
    assert main(argv) == 2
    one_error_line(capsys.readouterr().err)


GOOD = str(SCENES / "one_wall_0.toml")
BAD_COMMAND_LINES: dict[str, list[str]] = {
    "no_command": [],
    "unknown_command": ["fly", GOOD],
    "unknown_flag": ["plan", GOOD, "--frobnicate"],
    "missing_scene": ["plan"],
    "seed_text": ["plan", GOOD, "--seed", "abc"],
    "seed_missing_value": ["plan", GOOD, "--seed"],
    "seed_negative": ["plan", GOOD, "--seed", "-1"],
    "seed_huge": ["plan", GOOD, "--seed", str(2**31)],
    "seed_float": ["plan", GOOD, "--seed", "1.5"],
    "time_text": ["plan", GOOD, "--time", "abc"],
    "time_zero": ["plan", GOOD, "--time", "0"],
    "time_negative": ["plan", GOOD, "--time", "-1"],
    "time_inf": ["plan", GOOD, "--time", "inf"],
    "time_nan": ["plan", GOOD, "--time", "nan"],
    "set_without_equals": ["plan", GOOD, "--set", "speed_step"],
    "set_empty_name": ["plan", GOOD, "--set", "=3"],
    "set_unknown": ["plan", GOOD, "--set", "bogus=1"],
    "set_seed": ["plan", GOOD, "--seed", "3", "--set", "seed=5"],
    "set_bool_maybe": ["plan", GOOD, "--set", "hold=maybe"],
    "set_absurd": ["plan", GOOD, "--set", "speed_step=1e308"],
    "set_negative": ["plan", GOOD, "--set", "speed_step=-1"],
    "set_text_for_number": ["plan", GOOD, "--set", "speed_step=fast"],
    "set_nan": ["plan", GOOD, "--set", "speed_step=nan"],
    "set_inf": ["plan", GOOD, "--set", "speed_step=inf"],
    "set_int_as_float": ["plan", GOOD, "--set", "lift_tries=1.5"],
    "set_int_out_of_range": ["plan", GOOD, "--set", "narrow_count=9"],
    "set_choice": ["plan", GOOD, "--set", "holonomic_planner=astar"],
    "set_above_range": ["plan", GOOD, "--set", "resolution=2"],
    "out_folder": ["plan", GOOD, "--out", "."],
    "out_format": ["plan", GOOD, "--out", "traj.txt"],
    "out_missing_folder": ["plan", GOOD, "--out", "no/such/traj.csv"],
    "out_unwritable": ["plan", GOOD, "--out", "/proc/traj.csv"],
    "plot_format": ["plan", GOOD, "--plot", "x.xyz"],
    "plot_unwritable": ["plan", GOOD, "--out", "t.csv", "--plot", "/proc/x.png"],
    "plot_folder": ["plan", GOOD, "--plot", "/"],
    "export_format": ["scene", GOOD, "--export", "walls.xyz"],
    "bench_runs_text": ["bench", GOOD, "--runs", "two"],
    "bench_unknown_planner": ["bench", GOOD, "--planners", "kat,astar"],
    "bench_out_file": ["bench", GOOD, "--out", GOOD],
    "view_missing_json": ["view"],
    "view_bad_html": ["view", "traj.json", "--html", "page.txt"],
}


@pytest.mark.parametrize("name", sorted(BAD_COMMAND_LINES))
def test_a_bad_command_line_is_one_line_and_exit_2(
    name: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture
) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(BAD_COMMAND_LINES[name]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    one_error_line(err)
    assert list(tmp_path.iterdir()) == []  # nothing written, not even a temporary file


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (["plan", GOOD, "--seed", "abc"], ["--seed", "invalid int value", "kat plan --help"]),
        (["plan", GOOD, "--set", "seed=5"], ["--set seed=5", "--seed"]),
        (["plan", GOOD, "--set", "hold=maybe"], ["KAT.hold", "true or false"]),
        (["plan", GOOD, "--set", "speed_step=1e308"], ["KAT.speed_step", "1e+06"]),
        (["plan", GOOD, "--out", "."], ["--out", "is a folder"]),
        (["plan", GOOD, "--plot", "x.xyz"], ["--plot", "unknown picture format", ".png"]),
    ],
)
def test_the_line_says_what_is_wrong_and_what_is_allowed(
    argv: list[str], words: list[str], capsys: pytest.CaptureFixture
) -> None:
    assert main(argv) == 2
    line = one_error_line(capsys.readouterr().err)
    for word in words:
        assert word in line


@pytest.mark.parametrize("case", ["deep_arrays", "too_large", "robot_mesh_absolute", "binary"])
def test_the_installed_command_prints_only_the_line(corpus: Path, case: str) -> None:
    run = subprocess.run(
        [sys.executable, "-m", "kat_ompl", "scene", str(corpus / f"{case}.toml")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 2 and run.stdout == ""
    one_error_line(run.stderr)
