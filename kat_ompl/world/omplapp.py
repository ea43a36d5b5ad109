"""OMPL.app problem files as kat scenes (``kat import omplapp``).

OMPL.app (the GUI and benchmark front end of OMPL) describes a rigid-body problem in a ``.cfg``
file (INI syntax, ``#`` comments): its ``[problem]`` section names the environment mesh
(``world``) and the robot mesh (``robot``), gives the start and goal poses (``start.x``, ``.y``,
``.z``, a rotation ``start.theta`` [rad] about ``start.axis.x``, ``.y``, ``.z``; the same for
``goal``) and optionally the volume the robot may use (``volume.min.x`` ... ``volume.max.z``);
other sections (``[benchmark]``, ``[planner]``...) set up OMPL.app's own planners and are not read.

OMPL.app loads meshes with Assimp, which turns a COLLADA file tagged ``Z_UP`` by (x, y, z) -> (x,
z, -y) and one tagged ``X_UP`` by (x, y, z) -> (-y, x, z) (Assimp's frame is Y-up); the ``.cfg``
coordinates are in the turned frame. So the scene gives the mesh the same turn (``up_axis = "-y"``
for ``Z_UP``; ``up_axis = "z"`` and a 90 deg yaw for ``X_UP``; nothing for ``Y_UP``, untagged
files and other formats) and takes the ``.cfg`` numbers as they are, times the unit. OMPL.app's
3D environments are Z_UP SketchUp models in inches (without a unit tag), and in that frame they
stand upright: Home's floor is at z = 0 and its volume 142 inches (3.6 m) high.
"""

from __future__ import annotations

import configparser
import dataclasses
import json
import os
import tomllib
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import SceneError
from ..files import write_atomic
from .buildings import ROBOT_BOX
from .fields import _FieldError, _one_line
from .geometry import quaternion_from_rpy_deg
from .meshes import read_mesh, unit_metres
from .obstacles import MeshObstacle
from .scene import Scene

__all__ = [
    "ASSIMP_TURNS",
    "DEFAULT_UNIT",
    "ROTATION_NOTE",
    "ImportedScene",
    "OmplappProblem",
    "import_omplapp",
    "omplapp_scene",
    "read_problem",
    "scene_toml",
    "world_turn",
]

DEFAULT_UNIT = "inch"
"""The unit of OMPL.app's 3D environments (SketchUp models in inches) and of their ``.cfg`` numbers."""
ASSIMP_TURNS = {"Z_UP": ("-y", 0.0), "Y_UP": ("z", 0.0), "X_UP": ("z", 90.0)}
"""Assimp's turn of a COLLADA file by its ``<up_axis>`` tag, as a scene's (``up_axis``, yaw [deg])."""
_POSES = ("start", "goal")
_AXES = "xyz"
_REQUIRED = ("world", *(f"{p}.{c}" for p in _POSES for c in _AXES))
_VOLUME = tuple(f"volume.{end}.{c}" for end in ("min", "max") for c in _AXES)
_ROTATIONS = tuple(f"{p}.{k}" for p in _POSES for k in ("theta", "axis.x", "axis.y", "axis.z"))
_NOT_USED = ("robot", "objective", "objective.threshold", "sampler", "threshold", "longest_valid_segment_fraction")
"""Keys of OMPL.app's 3D problems that set up its rigid robot, its planners or its goal test: read, not used."""
_KNOWN = ("name", *_REQUIRED, *_VOLUME, *_ROTATIONS, *_NOT_USED)
ROTATION_NOTE = "their rotations are for OMPL.app's rigid robot, not for a quadrotor, and were dropped (yaw 0)"


@dataclasses.dataclass(frozen=True)
class OmplappProblem:
    """The ``[problem]`` section of an OMPL.app problem file, in the file's units.

    Attributes
    ----------
    cfg : Path
        The problem file.
    name : str
        Its ``name``, else the file name without ``.cfg``.
    world : Path
        The environment mesh (``world``), relative to the problem file's folder.
    start, goal : (3,) float
        Positions [file units], in Assimp's frame of the mesh.
    volume : tuple of two (3,) float, or None
        ``volume.min`` and ``volume.max`` [file units]; None when the file gives none.
    rotations : dict
        The rotations of start and goal as given (``start.theta`` [rad], ``start.axis.x``...), which a
        scene drops.
    not_used : tuple of str
        The keys that were read but have no counterpart in a scene (``robot``, ``objective``...).
    other_sections : tuple of str
        The sections besides ``[problem]``.
    """

    cfg: Path
    name: str
    world: Path
    start: np.ndarray
    goal: np.ndarray
    volume: tuple[np.ndarray, np.ndarray] | None
    rotations: dict[str, float]
    not_used: tuple[str, ...]
    other_sections: tuple[str, ...]


@dataclasses.dataclass(frozen=True)
class ImportedScene:
    """A scene made from an OMPL.app problem: its file's text and what the importer has to say.

    Attributes
    ----------
    text : str
        The scene file (TOML), comments first.
    scene : Scene
        The scene as ``load_scene`` reads that text at the output path.
    notes : tuple of str
        One line each: the dropped rotations, the keys not used, a mesh outside the output's folder.
    """

    text: str
    scene: Scene
    notes: tuple[str, ...]


def read_problem(cfg: str | Path) -> OmplappProblem:
    """Read the ``[problem]`` section of an OMPL.app problem file.

    Raises
    ------
    SceneError
        One line naming the file (and the key): unreadable or not INI, no ``[problem]`` section, a
        key this reader does not know, a missing key (``world``, start and goal ``x``, ``y``, ``z``),
        part of the volume only, a value that is not a number, or a world mesh that does not exist.
    """
    cfg = Path(cfg)
    parser = configparser.ConfigParser(strict=False, interpolation=None, inline_comment_prefixes=("#",))
    parser.optionxform = str  # type: ignore[assignment, method-assign]  # keys are case-sensitive, as in OMPL.app
    try:
        with open(cfg, encoding="utf-8") as f:
            parser.read_file(f)
    except (OSError, UnicodeDecodeError, configparser.Error) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else _one_line(exc)
        raise SceneError(f"{cfg}: cannot read OMPL.app problem file: {reason}") from None
    if not parser.has_section("problem"):
        raise SceneError(f"{cfg}: no [problem] section; is it an OMPL.app problem file?")
    table = dict(parser["problem"])
    for key in table:
        if key not in _KNOWN:
            raise SceneError(
                f"{cfg}: [problem] {key}: unknown key (kat imports OMPL.app's 3D rigid-body problems); "
                f"known keys: {', '.join(_KNOWN)}"
            )
    for key in _REQUIRED:
        if not table.get(key, "").strip():
            raise SceneError(f"{cfg}: [problem] {key}: missing (kat imports OMPL.app's 3D rigid-body problems)")
    given = [key for key in _VOLUME if key in table]
    if given and len(given) < len(_VOLUME):
        missing = next(key for key in _VOLUME if key not in table)
        raise SceneError(f"{cfg}: [problem] {missing}: missing (give all of volume.min.* and volume.max.* or none)")
    numbers = {key: _number(cfg, key, table[key]) for key in (*_REQUIRED[1:], *given, *_ROTATIONS) if key in table}
    world = cfg.parent / table["world"].strip()
    if not world.is_file():
        raise SceneError(f"{cfg}: [problem] world: mesh file not found: {world}")

    def point(prefix: str) -> np.ndarray:
        return np.array([numbers[f"{prefix}.{c}"] for c in _AXES])

    return OmplappProblem(
        cfg=cfg,
        name=table.get("name", "").strip() or cfg.stem,
        world=world,
        start=point("start"),
        goal=point("goal"),
        volume=(point("volume.min"), point("volume.max")) if given else None,
        rotations={key: numbers[key] for key in _ROTATIONS if key in numbers},
        not_used=tuple(key for key in _NOT_USED if key in table),
        other_sections=tuple(s for s in parser.sections() if s != "problem"),
    )


def _number(cfg: Path, key: str, text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not np.isfinite(value):
        raise SceneError(f"{cfg}: [problem] {key}: expected a finite number, got {text.strip()!r}")
    return value


def world_turn(world: Path) -> tuple[str, float]:
    """The scene's (``up_axis``, yaw [deg]) that turn ``world`` as Assimp turns it (:data:`ASSIMP_TURNS`).

    Only COLLADA files carry an up-axis tag (``<asset><up_axis>``, Y_UP when absent); every other
    format, and a file whose head cannot be parsed (the mesh loader then reports it), gets no turn.
    """
    if world.suffix.lower() != ".dae":
        return ASSIMP_TURNS["Y_UP"]
    try:
        for _, element in ET.iterparse(world, events=("end",)):
            tag = element.tag.rsplit("}", 1)[-1]
            if tag == "up_axis":
                return ASSIMP_TURNS.get((element.text or "").strip(), ASSIMP_TURNS["Y_UP"])
            if tag == "asset":
                break
    except (ET.ParseError, OSError):
        pass
    return ASSIMP_TURNS["Y_UP"]


def omplapp_scene(
    problem: OmplappProblem,
    out: Path,
    unit: str | float = DEFAULT_UNIT,
    robot_box: Sequence[float] = ROBOT_BOX,
) -> tuple[dict[str, Any], list[str], list[str]]:
    """The scene of ``problem`` as the tables of a scene file at ``out``, with its comments and notes.

    The world mesh is the one obstacle, its path relative to ``out``'s folder, with ``unit`` and
    Assimp's turn (:func:`world_turn`); the bounds are the volume (else the turned mesh's bounding
    box), start and goal the ``.cfg`` positions as level hover poses with yaw 0; all numbers are
    the ``.cfg``'s times the unit [m].

    Parameters
    ----------
    problem : OmplappProblem
    out : Path
        The scene file that will hold the tables (mesh paths are relative to its folder).
    unit : str or float
        Metres per file unit, a name of :data:`~kat_ompl.world.meshes.UNITS` or a number > 0.
    robot_box : 3 floats
        The quadrotor's collision box [m].

    Returns
    -------
    data : dict
        The scene's tables, as ``tomllib`` would read them.
    comments : list of str
        Lines for the top of the file (without ``#``).
    notes : list of str
        Lines to tell the user.
    """
    metres = unit_metres("--unit", unit)
    up_axis, yaw = world_turn(problem.world)
    mesh_path = Path(os.path.relpath(problem.world, out.parent)).as_posix()
    obstacle: dict[str, Any] = {"type": "mesh", "file": mesh_path, "unit": unit, "up_axis": up_axis}
    if yaw:
        obstacle["rpy_deg"] = [0.0, 0.0, yaw]
    if problem.volume is not None:
        low, high = (v * metres for v in problem.volume)
        bounds_from = "the .cfg volume"
    else:
        try:
            mesh = read_mesh("world", problem.world, unit, up_axis)
        except _FieldError as exc:
            raise SceneError(f"{problem.cfg}: [problem] world: {exc.problem}") from None
        low, high = MeshObstacle(source_mesh=mesh, quaternion=quaternion_from_rpy_deg(0.0, 0.0, yaw)).bounds
        bounds_from = "the mesh's bounding box (the .cfg gives no volume)"
    turn = f'up_axis = "{up_axis}"' + (f" and a yaw of {yaw:g} deg" if yaw else "")
    comments = [
        f"OMPL.app problem {problem.name} ({problem.cfg.name}), imported by kat import omplapp.",
        f"The world mesh {problem.world.name} is in the .cfg's unit (unit = {_toml_value(unit)}: {metres:g} m) and is",
        f"turned as Assimp, and so OMPL.app, turns it ({turn}); bounds = {bounds_from};",
        f"start and goal = the .cfg positions as hover poses; every .cfg number x {metres:g} m.",
        f"Start and goal: {ROTATION_NOTE}.",
    ]
    notes = [f"start and goal: {ROTATION_NOTE}"]
    if problem.not_used or problem.other_sections:
        ignored = ", ".join([*problem.not_used, *(f"[{s}]" for s in problem.other_sections)])
        comments.append(f"Not used: {ignored} (the robot is the quadrotor's box, not {problem.cfg.name}'s robot).")
        notes.append(f"not used: {ignored}")
    if mesh_path.startswith("../") or Path(mesh_path).is_absolute():
        notes.append(f"the mesh {mesh_path} is outside the scene's folder: load the scene with --allow-outside-mesh")
    data = {
        "name": problem.name,
        "bounds": {"low": _metres(low), "high": _metres(high)},
        "robot": {"box": [float(v) for v in robot_box]},
        "start": {"position": _metres(problem.start * metres), "yaw_deg": 0.0},
        "goal": {"position": _metres(problem.goal * metres), "yaw_deg": 0.0},
        "obstacles": [obstacle],
    }
    return data, comments, notes


def _metres(values: np.ndarray) -> list[float]:
    """Values [m] rounded to 1 µm, as written in the file (never ``-0.0``)."""
    return [round(float(v), 6) + 0.0 for v in values]


def scene_toml(data: Mapping[str, Any], comments: Sequence[str] = ()) -> str:
    """The text of a scene file with these tables: ``# comments``, top-level values, tables, arrays of tables.

    Strings are TOML basic strings, booleans ``true`` and ``false``, other numbers floats as Python
    writes them (``repr``), lists inline.
    """
    plain = {k: v for k, v in data.items() if not isinstance(v, (dict, list))}
    lines = [f"# {line}" for line in comments] + [f"{k} = {_toml_value(v)}" for k, v in plain.items()]
    for key, value in data.items():
        tables = [value] if isinstance(value, dict) else value if isinstance(value, list) else []
        for table in tables:
            lines += ["", f"[{key}]" if isinstance(value, dict) else f"[[{key}]]"]
            lines += [f"{k} = {_toml_value(v)}" for k, v in table.items()]
    return "\n".join(lines) + "\n"


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)  # a JSON string is a TOML basic string
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return repr(float(value))


def import_omplapp(
    cfg: str | Path,
    out: str | Path | None = None,
    unit: str | float = DEFAULT_UNIT,
    robot_box: Sequence[float] = ROBOT_BOX,
) -> ImportedScene:
    """Write the scene of an OMPL.app problem file (:func:`omplapp_scene`) to ``out`` and return it.

    The text is read back as ``load_scene`` would read it at ``out`` (the mesh loaded, start and
    goal checked against the robot box) before the file is written, through a temporary file
    renamed at the end (:func:`kat_ompl.files.write_atomic`): a failure leaves no file.

    Parameters
    ----------
    cfg : str or Path
        The OMPL.app problem file.
    out : str or Path, optional
        The scene file to write; default ``cfg`` with ``.toml`` for ``.cfg``, in the same folder.
    unit : str or float
        Metres per unit of the mesh and of the ``.cfg`` numbers; default ``"inch"``.
    robot_box : 3 floats
        The quadrotor's collision box [m]; default the package's 0.5 x 0.5 x 0.12 m.

    Raises
    ------
    SceneError
        One line: the problem file's errors (:func:`read_problem`), or the scene's, prefixed with
        the problem file (an unreadable mesh, a start in collision...).
    """
    unit_metres("--unit", unit)
    problem = read_problem(cfg)
    target = Path(out) if out is not None else problem.cfg.with_suffix(".toml")
    data, comments, notes = omplapp_scene(problem, target, unit, robot_box)
    text = scene_toml(data, comments)
    try:
        scene = Scene.from_dict(tomllib.loads(text), target, allow_outside_mesh=True)
    except SceneError as exc:
        raise SceneError(f"{problem.cfg}: the scene made from it is not valid: {exc}") from None
    write_atomic(target, text)
    return ImportedScene(text, scene, tuple(notes))
