"""The ``kat scene`` command: summaries, export, and one-line errors with exit status 2."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from kat_ompl.cli import main
from kat_ompl.world.scene import load_scene

from .test_scene import BAD_CASES, BUNDLED, scene_file, write_bad_scene


def error_lines(stderr: str) -> list[str]:
    return [line for line in stderr.splitlines() if line.strip()]


@pytest.mark.parametrize("name", BUNDLED)
def test_summary_of_each_bundled_scene(name, capsys):
    assert main(["scene", str(scene_file(name))]) == 0
    out, err = capsys.readouterr()
    assert err == ""
    scene = load_scene(scene_file(name))
    lines = out.splitlines()
    assert lines[0] == f"scene: {name} ({scene_file(name)})"
    assert "bounds: x [-1, 17], y [-3, 3], z [0, 5] m" in out
    assert "robot: box 0.5 x 0.5 x 0.12 m" in out
    assert f"obstacles: {len(scene.obstacles)}" in out
    for window in scene.windows:
        assert f"window 0.7 x 0.25 m at {window.angle_deg:g} deg" in out
    if scene.windows:
        assert "windows: " + ", ".join(f"{w.angle_deg:g} deg" for w in scene.windows) in lines
    checker = scene.collision_checker()
    start = next(line for line in lines if line.startswith("start: "))
    goal = next(line for line in lines if line.startswith("goal: "))
    assert "valid yes" in start and "valid yes" in goal
    assert f"clearance {checker.clearance(scene.start.position, scene.start.quaternion):.4g} m" in start
    assert f"clearance {checker.clearance(scene.goal.position, scene.goal.quaternion):.4g} m" in goal
    assert "tolerance 0.25 m" in goal


def test_export_writes_a_mesh_with_the_scene_bounds(tmp_path, capsys):
    out_file = tmp_path / "out.stl"
    assert main(["scene", str(scene_file("two_walls_85")), "--export", str(out_file)]) == 0
    assert f"exported: {out_file}" in capsys.readouterr().out
    back = trimesh.load(out_file, force="mesh")
    expected = load_scene(scene_file("two_walls_85")).mesh()
    np.testing.assert_allclose(back.bounds, expected.bounds, atol=1e-5)
    assert len(back.faces) == len(expected.faces)
    assert [p.name for p in tmp_path.iterdir()] == ["out.stl"]


def test_export_to_a_missing_folder_is_an_error(tmp_path, capsys):
    target = tmp_path / "missing" / "out.stl"
    assert main(["scene", str(scene_file("one_wall_50")), "--export", str(target)]) == 2
    lines = error_lines(capsys.readouterr().err)
    assert len(lines) == 1 and lines[0].startswith("kat: error: ")
    assert "does not exist" in lines[0] and str(target) in lines[0]
    assert list(tmp_path.iterdir()) == []


def test_export_with_an_unknown_format_leaves_nothing(tmp_path, capsys):
    assert main(["scene", str(scene_file("one_wall_50")), "--export", str(tmp_path / "out.xyz")]) == 2
    assert "unknown mesh format" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(("replacements", "field"), [c[1:] for c in BAD_CASES], ids=[c[0] for c in BAD_CASES])
def test_bad_scene_is_one_line_and_exit_2(tmp_path, capsys, replacements, field):
    path = write_bad_scene(tmp_path, replacements)
    assert main(["scene", str(path)]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    lines = error_lines(err)
    assert len(lines) == 1
    assert lines[0].startswith(f"kat: error: {path}: ")
    assert field in lines[0]


def test_installed_command_reports_one_line_without_traceback(tmp_path):
    kat = Path(sys.executable).with_name("kat")
    if not kat.exists():
        pytest.skip(f"the kat entry point is not installed next to {sys.executable}")
    path = write_bad_scene(tmp_path, [("width = 0.70", "width = -1")])
    run = subprocess.run([str(kat), "scene", str(path)], capture_output=True, text=True, timeout=120)
    assert run.returncode == 2
    assert run.stdout == ""
    lines = error_lines(run.stderr)
    assert lines == [f"kat: error: {path}: obstacles[1].window.width: must be > 0, got -1"]
    assert "Traceback" not in run.stderr


@pytest.mark.parametrize("argv", [[], ["scene"], ["nope"], ["scene", "a.toml", "--bogus"]])
def test_argparse_errors_exit_2(argv, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("kat: error: ") and err.count("\n") == 1  # one line, no usage text (issue 14)


def test_help_exits_0(capsys):
    assert main(["scene", "--help"]) == 0
    assert "--export" in capsys.readouterr().out


def test_the_collector_pauses_while_loading_and_nothing_stays_frozen(tmp_path, capsys):
    """``load_scene`` pauses the cyclic collector and gives it back on; ``kat scene`` unfreezes what it froze."""
    import gc

    assert gc.isenabled() and gc.get_freeze_count() == 0
    load_scene(scene_file("two_walls_50"), freeze=True)
    assert gc.isenabled() and gc.get_freeze_count() > 0
    gc.unfreeze()
    gc.disable()
    try:
        load_scene(scene_file("two_walls_50"))
        assert not gc.isenabled()  # left as it was
    finally:
        gc.enable()
    bad = tmp_path / "bad.toml"
    bad.write_text("name = \n")
    for path in (scene_file("two_walls_50"), bad):
        main(["scene", str(path)])
        assert gc.isenabled() and gc.get_freeze_count() == 0
    capsys.readouterr()


def test_atexit_handlers_registered_at_start_up_run_when_kat_exits(tmp_path: Path) -> None:
    """kat ends with os._exit (no interpreter teardown), but after the atexit handlers."""
    import os

    from .conftest import SCENES

    marker = tmp_path / "ran"
    (tmp_path / "sitecustomize.py").write_text(
        f"import atexit, pathlib\natexit.register(lambda: pathlib.Path({str(marker)!r}).write_text('yes'))\n"
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")])}
    run = subprocess.run(
        [sys.executable, "-m", "kat_ompl", "scene", str(SCENES / "one_wall_0.toml")],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 0, run.stderr
    assert marker.read_text() == "yes"
