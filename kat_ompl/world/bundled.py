"""The scenes that ship with the package, found by name: ``kat plan two_walls_50``, ``kat scene --list``.

The bundled scenes are the repository's ``scenes/*.toml`` and the mesh files they use. The package
folder ``kat_ompl/scenes`` is a link to that folder in a checkout (and in an editable install), and
the wheel holds a copy of its ``.toml`` and ``.stl`` files as package data (``pyproject.toml``), so
:data:`SCENE_FOLDER` is the same path either way.
"""

from __future__ import annotations

from pathlib import Path

from ..errors import SceneError

__all__ = ["SCENE_FOLDER", "bundled_scenes", "resolve_scene", "scene_description"]

SCENE_FOLDER = Path(__file__).resolve().parent.parent / "scenes"
"""The folder of the bundled scene files."""


def bundled_scenes() -> dict[str, Path]:
    """The bundled scene files by name (the file name without ``.toml``), sorted by name."""
    return {path.stem: path for path in sorted(SCENE_FOLDER.glob("*.toml"))}


def scene_description(path: Path) -> str:
    """The first comment line of a scene file, without its ``#`` ("" when the file starts otherwise)."""
    with open(path, encoding="utf-8") as f:
        first = f.readline().strip()
    return first.lstrip("#").strip() if first.startswith("#") else ""


def resolve_scene(scene: str | Path) -> Path:
    """The scene file a command line names: an existing path as given, else the bundled scene of that name.

    ``two_walls_50`` and ``two_walls_50.toml`` both name the bundled ``two_walls_50``; a path that
    exists is always taken as the file (``load_scene`` then reports a folder or an unreadable file).

    Raises
    ------
    SceneError
        One line naming ``scene`` and listing the bundled names, when it is neither.
    """
    path = Path(scene)
    if path.exists():
        return path
    bundled = bundled_scenes()
    name = path.name[: -len(".toml")] if path.name.endswith(".toml") else path.name
    if path.parent == Path() and name in bundled:
        return bundled[name]
    raise SceneError(
        f"{scene}: no such scene file, and no bundled scene of that name; bundled scenes: {', '.join(bundled)}"
    )
