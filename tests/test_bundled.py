"""Bundled scenes: found by name from any folder, listed, refused by name, and shipped in the wheel."""

from __future__ import annotations

import fnmatch
import os
import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

from kat_ompl.cli import main
from kat_ompl.errors import SceneError
from kat_ompl.world.bundled import SCENE_FOLDER, bundled_scenes, resolve_scene
from kat_ompl.world.scene import load_scene

from .conftest import ROOT, SCENES


def test_the_bundled_scenes_are_the_repositorys_scenes():
    assert SCENE_FOLDER.resolve() == SCENES.resolve()
    assert list(bundled_scenes()) == sorted(p.stem for p in SCENES.glob("*.toml"))
    assert "two_walls_50" in bundled_scenes()


def test_a_name_resolves_from_any_folder_and_a_file_comes_first(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert resolve_scene("two_walls_50") == SCENE_FOLDER / "two_walls_50.toml"
    assert resolve_scene("two_walls_50.toml") == SCENE_FOLDER / "two_walls_50.toml"
    (tmp_path / "two_walls_50.toml").write_text("# mine\n")
    assert resolve_scene("two_walls_50.toml") == Path("two_walls_50.toml")  # an existing file is the file
    assert resolve_scene("two_walls_50") == SCENE_FOLDER / "two_walls_50.toml"


@pytest.mark.parametrize("given", ["two_walls_5", "elsewhere/two_walls_50.toml"])
def test_neither_a_file_nor_a_bundled_name_lists_the_names(tmp_path, monkeypatch, given):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SceneError) as caught:
        resolve_scene(given)
    message = str(caught.value)
    assert message == (
        f"{given}: no such scene file, and no bundled scene of that name; bundled scenes: "
        + ", ".join(bundled_scenes())
    )


def test_kat_scene_and_plan_take_a_name(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["scene", "mesh_window"]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"scene: mesh_window ({SCENE_FOLDER / 'mesh_window.toml'})")
    assert "[0] mesh window_wall_40.stl (64 triangles, closed)" in out  # its mesh is found beside it
    assert main(["plan", "no_such_scene", "--time", "1"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("kat: error: no_such_scene: no such scene file, and no bundled scene of that name; ")
    assert len(err.splitlines()) == 1


def test_kat_scene_list(capsys):
    assert main(["scene", "--list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == f"bundled scenes ({SCENE_FOLDER}):"
    assert [line.split()[0] for line in lines[1:]] == list(bundled_scenes())
    assert (
        "  two_walls_50  Two walls: x = 5 m with the window at +50 deg, x = 11 m with the window at -50 deg." in lines
    )
    assert main(["scene", "--list", "two_walls_50"]) == 2
    assert main(["scene"]) == 2
    assert capsys.readouterr().err.splitlines()[-1] == (
        "kat: error: kat scene: give a SCENE (a scene file or a bundled scene name) or --list"
    )


def shipped_files() -> set[str]:
    """The files under ``kat_ompl/scenes`` that the package-data patterns of ``pyproject.toml`` take."""
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    patterns = config["package-data"]["kat_ompl"]
    names = {f"scenes/{p.name}" for p in SCENES.iterdir()}
    return {name for name in names if any(fnmatch.fnmatch(name, pattern) for pattern in patterns)}


def test_the_package_data_holds_every_scene_and_every_mesh_it_uses():
    needed = set()
    for path in bundled_scenes().values():
        scene = load_scene(path)
        needed.add(f"scenes/{path.name}")
        needed |= {f"scenes/{ob.file.name}" for ob in scene.obstacles if getattr(ob, "file", None) is not None}
    assert "scenes/window_wall_40.stl" in needed
    assert needed <= shipped_files()
    assert "scenes/make_mesh.py" not in shipped_files()


@pytest.mark.slow
def test_a_built_wheel_holds_the_scenes(tmp_path):
    """``pip wheel`` of a copy of the sources (pip fetches setuptools for the build, as for any install)."""
    source = tmp_path / "src"
    source.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, source / name)
    shutil.copytree(ROOT / "scenes", source / "scenes")
    ignore = shutil.ignore_patterns("__pycache__", "*.egg-info")
    shutil.copytree(ROOT / "kat_ompl", source / "kat_ompl", symlinks=True, ignore=ignore)
    assert os.readlink(source / "kat_ompl" / "scenes") == "../scenes"
    wheels = tmp_path / "wheels"
    run = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(wheels), str(source)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    (wheel,) = wheels.glob("kat_ompl-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    assert {f"kat_ompl/{name}" for name in shipped_files()} <= names
    assert {f"kat_ompl/scenes/{p.name}" for p in SCENES.glob("*.toml")} <= names
    assert "kat_ompl/scenes/make_mesh.py" not in names and "kat_ompl/world/bundled.py" in names
