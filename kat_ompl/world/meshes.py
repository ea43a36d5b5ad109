"""Mesh files as people have them: formats, length units and up axes, turned into metres and z up.

A scene's mesh (an obstacle's ``file``, the robot's ``mesh``) is read with ``trimesh.load(...,
force="mesh")``: STL, OBJ, PLY and OFF natively, glTF (``.gltf``, ``.glb``) natively, COLLADA
(``.dae``) through ``pycollada`` (the extra ``kat_ompl[maps]``). Node transforms of a scene file
(COLLADA, glTF) are applied; the file's own unit and up-axis tags are not (trimesh keeps the
coordinates as written), so the scene says them: ``unit`` (metres per file unit) and ``up_axis``
(the file axis that points up in the world, ``docs/scenes.md``). The vertices are multiplied by
the unit, then turned by the rotation of :data:`UP_AXES`, both before the obstacle's own ``scale``,
rotation and translation.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from .fields import _FieldError, _number, _one_line, _show

__all__ = ["COLLADA_EXTRA", "UNITS", "UP_AXES", "read_mesh", "unit_argument", "unit_metres", "up_axis_rotation"]

UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "inch": 0.0254}
"""Metres per file unit, by the names a scene's ``unit`` field accepts (a number > 0 is also accepted)."""
UP_AXES = {
    "z": np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]),
    "y": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]),
    "-y": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]),
    "x": np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]]),
    "-x": np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]),
    "-z": np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]]),
}
"""Rotation taking file coordinates to the world, by ``up_axis``: the named file axis becomes +z.

``"z"`` keeps the file as it is; ``"y"`` is (x, y, z) -> (x, -z, y), a quarter turn about x (a
Y-up file such as glTF); ``"-y"`` is (x, y, z) -> (x, z, -y), the opposite quarter turn (the turn
Assimp, and so OMPL.app, gives a COLLADA file tagged ``Z_UP``); ``"x"`` is (x, y, z) -> (-z, y, x)
and ``"-x"`` (x, y, z) -> (z, y, -x), quarter turns about y; ``"-z"`` is (x, y, z) -> (x, -y, -z),
a half turn about x.
"""
for _rotation in UP_AXES.values():
    _rotation.flags.writeable = False
COLLADA_EXTRA = "pip install 'kat_ompl[maps]'"
"""How to get ``pycollada``, which trimesh needs for COLLADA files."""


def unit_metres(field: str, value: Any) -> float:
    """Metres per file unit of a ``unit`` field: a name of :data:`UNITS` or a number > 0.

    Raises
    ------
    SceneError
        One line naming ``field``: an unknown name, a number not > 0, or another type.
    """
    if isinstance(value, str):
        if value in UNITS:
            return UNITS[value]
    elif not isinstance(value, bool) and isinstance(value, (int, float)):
        return _number(field, value, positive=True)
    names = ", ".join(f'"{name}"' for name in UNITS)
    raise _FieldError(field, f"expected one of {names} or a number > 0 (metres per file unit), got {_show(value)}")


def unit_argument(text: str) -> str | float:
    """A unit as a command line gives it: a name of :data:`UNITS`, else the number it spells, else the text.

    The text that is neither is kept for :func:`unit_metres` to refuse with the known names.
    """
    if text in UNITS:
        return text
    try:
        return float(text)
    except ValueError:
        return text


def up_axis_rotation(field: str, value: Any) -> np.ndarray:
    """The (3, 3) rotation of :data:`UP_AXES` for an ``up_axis`` field (read-only).

    Raises
    ------
    SceneError
        One line naming ``field`` when the value is not one of the names of :data:`UP_AXES`.
    """
    if isinstance(value, str) and value in UP_AXES:
        return UP_AXES[value]
    names = ", ".join(f'"{name}"' for name in UP_AXES)
    raise _FieldError(field, f"expected one of {names} (the file axis that points up), got {_show(value)}")


def read_mesh(field: str, file: Path, unit: Any = "m", up_axis: Any = "z") -> trimesh.Trimesh:
    """The triangle mesh of ``file`` in metres, z up: its vertices times ``unit``, turned by ``up_axis``.

    Triangles of zero area are dropped (OMPL.app's models have some, and FCL's distance from a
    point to a mesh holding a triangle collapsed to a point comes out 0).

    Parameters
    ----------
    field : str
        The scene field naming the file, for messages (``file``, ``mesh``).
    file : Path
        An existing mesh file (STL, OBJ, PLY, OFF, glTF, COLLADA, or another format trimesh reads).
    unit : str or float
        Metres per file unit, as :func:`unit_metres` reads it; messages name the field ``unit``.
    up_axis : str
        The file axis that points up, as :func:`up_axis_rotation` reads it; messages name ``up_axis``.

    Raises
    ------
    SceneError
        One line naming the field: a bad ``unit`` or ``up_axis``, a COLLADA file without
        ``pycollada`` installed, a file trimesh cannot read, or one without triangles.
    """
    metres = unit_metres("unit", unit)
    rotation = up_axis_rotation("up_axis", up_axis)
    if file.suffix.lower() == ".dae" and importlib.util.find_spec("collada") is None:
        raise _FieldError(field, f"reading COLLADA ({file.name}) needs pycollada: {COLLADA_EXTRA}")
    try:
        mesh = trimesh.load(file, force="mesh")
    except Exception as exc:  # noqa: BLE001 - trimesh raises many types for unreadable files
        raise _FieldError(field, f"cannot load mesh {file}: {_one_line(exc)}") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise _FieldError(field, f"{file} is not a mesh (no triangles read)")
    keep = mesh.nondegenerate_faces()
    if not keep.all():  # FCL's distance from a point to a BVH with a triangle collapsed to a point is 0
        mesh.update_faces(keep)
        mesh.remove_unreferenced_vertices()
    if len(mesh.faces) == 0:
        raise _FieldError(field, f"{file} is not a mesh (every triangle has zero area)")
    if metres != 1.0 or rotation is not UP_AXES["z"]:
        transform = np.eye(4)
        transform[:3, :3] = rotation * metres
        mesh.apply_transform(transform)
    return mesh
