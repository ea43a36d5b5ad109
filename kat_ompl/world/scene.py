"""Scenes: the TOML scene format, its validation, and the obstacle geometry.

A scene (``docs/scenes.md``) gives the world box for the robot centre, the
robot's collision geometry, optional model parameters, hover start and goal
poses and a list of obstacles: boxes, triangle meshes, and walls with one
rectangular window. :func:`load_scene` reads a file and
:meth:`Scene.from_dict` builds the same from a dict; both validate everything
and raise :class:`~kat_ompl.errors.SceneError` with one line naming the file
and the field, e.g. ``scenes/x.toml: obstacles[1].window.width: must be > 0,
got -1``.

Conventions: SI units, angles in degrees in files, quaternions ``[w, x, y, z]``
rotating body to world, ``rpy_deg = [roll, pitch, yaw]`` extrinsic x-y-z, that
is ``R = Rz(yaw) Ry(pitch) Rx(roll)``.

Every obstacle is a closed solid described by one triangle mesh (:meth:`mesh`,
world frame) plus an exact point-in-solid test (:meth:`contains`);
:mod:`kat_ompl.world.collision` uses both, so collision and mesh describe the same
solid. A wall's mesh is the slab with its window cut out, triangulated here by
hand (trimesh boolean operations would need ``manifold3d``).
"""

from __future__ import annotations

import contextlib
import dataclasses
import gc
import tomllib
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from ..dynamics.model import QuadrotorModel
from ..errors import DynamicsError, SceneError
from ..files import write_atomic
from . import maps
from .collision import CollisionChecker
from .fields import (
    _FieldError,
    _fmt,
    _number,
    _one_line,
    _set,
    _show,
    _table,
    _text,
    _vector,
)
from .geometry import (
    _IDENTITY,
    Pose,
    RobotGeometry,
    quaternion_from_rpy_deg,
)
from .meshes import read_mesh, unit_metres
from .obstacles import BoxObstacle, MeshObstacle, Obstacle, VoxelObstacle, WallObstacle, Window

__all__ = [
    "BoxObstacle",
    "MeshObstacle",
    "Obstacle",
    "Pose",
    "RobotGeometry",
    "Scene",
    "VoxelObstacle",
    "WallObstacle",
    "Window",
    "EXPORT_TYPES",
    "load_scene",
    "quaternion_from_rpy_deg",
]
EXPORT_TYPES = ("stl", "obj", "ply", "off")
"""Mesh formats :meth:`Scene.export` writes, by extension."""
MAX_SCENE_BYTES = 16_000_000
"""Largest scene file :func:`load_scene` reads [bytes], about 2 x 10^5 boxes; meshes are separate files."""
MAX_NESTING = 8
"""Deepest nesting of tables and arrays in a scene (the format itself needs 4)."""

# ---------------------------------------------------------------------------
# The scene
# ---------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True, eq=False)
class Scene:
    """A validated planning scene.

    Attributes
    ----------
    name : str
    bounds_low, bounds_high : (3,) float
        World box for the robot centre [m].
    robot : RobotGeometry
    start, goal : Pose
        Hover poses (level, zero velocity).
    obstacles : tuple of Obstacle
    model : QuadrotorModel
    goal_tolerance : float
        Radius of the goal region on the position [m].
    max_speed : float
        Bound on each world velocity component [m/s].
    max_angular_speed : float
        Bound on each body rate component [rad/s].
    path : Path or None
        File the scene was read from.

    Construction checks the bounds, the positive numbers, and that start and
    goal are inside the bounds and collision-free; errors name the scene-file
    field (``bounds.high``, ``goal.tolerance``...).
    """

    name: str
    bounds_low: np.ndarray
    bounds_high: np.ndarray
    robot: RobotGeometry
    start: Pose
    goal: Pose
    obstacles: tuple[Obstacle, ...] = ()
    model: QuadrotorModel = dataclasses.field(default_factory=QuadrotorModel)
    goal_tolerance: float = 0.25
    max_speed: float = 20.0
    max_angular_speed: float = 30.0
    path: Path | None = None
    _checker: CollisionChecker = dataclasses.field(init=False, repr=False)

    def __post_init__(self) -> None:
        _set(self, "name", _text("name", self.name))
        low = _vector("bounds.low", self.bounds_low, 3)
        high = _vector("bounds.high", self.bounds_high, 3)
        if np.any(low >= high):
            raise _FieldError(
                "bounds.high", f"must be > bounds.low in every component, got low {_fmt(low)}, high {_fmt(high)}"
            )
        _set(self, "bounds_low", low)
        _set(self, "bounds_high", high)
        _set(self, "max_speed", _number("bounds.max_speed", self.max_speed, positive=True))
        _set(self, "max_angular_speed", _number("bounds.max_angular_speed", self.max_angular_speed, positive=True))
        _set(self, "goal_tolerance", _number("goal.tolerance", self.goal_tolerance, positive=True))
        _set(self, "obstacles", tuple(self.obstacles))
        _set(self, "_checker", CollisionChecker(self.obstacles, self.robot))
        for label, pose in (("start", self.start), ("goal", self.goal)):
            p = pose.position
            if np.any(p < low) or np.any(p > high):
                raise _FieldError(f"{label}.position", f"{_fmt(p)} is outside the bounds {_fmt(low)} .. {_fmt(high)}")
            if self._checker.in_collision(p, pose.quaternion):
                hits = [
                    f"obstacles[{i}]"
                    for i, ob in enumerate(self.obstacles)
                    if CollisionChecker([ob], self.robot).in_collision(p, pose.quaternion)
                ]
                raise _FieldError(label, f"the robot at {_fmt(p)} collides with {', '.join(hits)}")

    @property
    def windows(self) -> tuple[Window, ...]:
        """The window of every wall, in obstacle order."""
        return tuple(ob.window for ob in self.obstacles if isinstance(ob, WallObstacle))

    def collision_checker(self) -> CollisionChecker:
        """The scene's collision checker (built once, shared)."""
        return self._checker

    def mesh(self) -> trimesh.Trimesh:
        """All obstacles as one triangle mesh in the world frame (empty without obstacles)."""
        if not self.obstacles:
            return trimesh.Trimesh()
        merged = trimesh.util.concatenate([ob.mesh() for ob in self.obstacles])
        assert isinstance(merged, trimesh.Trimesh)
        return merged

    def export(self, path: str | Path) -> Path:
        """Write :meth:`mesh` to ``path``; the format follows the extension (``.stl``, ``.obj``, ``.ply``...).

        The mesh goes to a temporary file in the same folder, renamed over
        ``path`` at the end, so no half-written file is ever left.

        Returns
        -------
        Path
            The written file.

        Raises
        ------
        SceneError
            The scene has no obstacles, the extension is not a mesh format,
            the folder does not exist, or writing fails.
        """
        path = Path(path)
        ext = path.suffix.lower().lstrip(".")
        if ext not in EXPORT_TYPES:
            raise SceneError(
                f"{path}: cannot export: unknown mesh format {path.suffix!r}; use one of "
                + ", ".join("." + e for e in EXPORT_TYPES)
            )
        if not self.obstacles:
            raise SceneError(f"{path}: cannot export: scene {self.name!r} has no obstacles")
        folder = path.parent
        if not folder.is_dir():
            raise SceneError(f"{path}: cannot export: folder {folder} does not exist")
        exported = self.mesh().export(file_type=ext)
        data = exported.encode() if isinstance(exported, str) else exported
        assert isinstance(data, bytes)
        try:
            write_atomic(path, data)
        except OSError as exc:
            raise SceneError(f"{path}: cannot export: {exc.strerror or exc}") from None
        return path

    @classmethod
    def from_dict(
        cls, data: Mapping[str, Any], path: str | Path | None = None, allow_outside_mesh: bool = False
    ) -> Scene:
        """Build and validate a scene from the parsed contents of a scene file.

        Parameters
        ----------
        data : dict
            As ``tomllib`` returns it (see ``docs/scenes.md``).
        path : str or Path, optional
            The scene file: names it in messages (``<scene>`` without it),
            gives the default name, and is the folder mesh paths are relative
            to (the current folder without it).
        allow_outside_mesh : bool
            Let mesh paths leave that folder (refused by default).

        Raises
        ------
        SceneError
            One line: ``<file>: <field>: <problem>``.
        """
        label = str(path) if path is not None else "<scene>"
        file = Path(path) if path is not None else None
        try:
            return _build(data, file, allow_outside_mesh)
        except _FieldError as exc:
            raise SceneError(f"{label}: {exc.field}: {exc.problem}") from None
        except DynamicsError as exc:
            raise SceneError(f"{label}: {exc}") from None


def load_scene(path: str | Path, allow_outside_mesh: bool = False, *, freeze: bool = False) -> Scene:
    """Read and validate a TOML scene file.

    Python's cyclic garbage collector is paused while the file is read (a scene of 10^5 boxes is
    about a million objects, and none of them garbage).

    Parameters
    ----------
    path : str or Path
    allow_outside_mesh : bool
        Let mesh paths leave the scene's folder (``../x.stl``, absolute paths);
        refused by default, so a scene file from elsewhere opens only files
        beside it (``kat ... --allow-outside-mesh``).
    freeze : bool
        Then move everything alive into the collector's permanent generation (``gc.freeze()``),
        so that no collection walks the scene again: for a command that keeps the scene to its
        end and calls ``gc.unfreeze()`` there (``kat plan``, ``kat scene``).

    Raises
    ------
    SceneError
        One line naming the file and the field (or the TOML line), e.g.
        ``scenes/x.toml: obstacles[1].window.width: must be > 0, got -1``;
        also for a file over :data:`MAX_SCENE_BYTES` or nested deeper than
        :data:`MAX_NESTING`.
    """
    try:
        with open(path, "rb") as f:
            raw = f.read(MAX_SCENE_BYTES + 1)
    except OSError as exc:
        raise SceneError(f"{path}: cannot read scene file: {exc.strerror or exc}") from None
    if len(raw) > MAX_SCENE_BYTES:
        raise SceneError(f"{path}: scene file larger than {MAX_SCENE_BYTES} bytes; meshes belong in their own files")
    with _cycle_collection_paused(freeze):
        return _parse(raw, path, allow_outside_mesh)


def _parse(raw: bytes, path: str | Path, allow_outside_mesh: bool) -> Scene:
    """The scene in the bytes ``raw`` of the file ``path`` (:func:`load_scene` after reading the file).

    Through :func:`_fast_toml` when it reads the text and the scene is good; otherwise, and for
    every message, through ``tomllib`` as always.
    """
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise SceneError(f"{path}: invalid TOML: {_one_line(exc)}") from None
    data = _fast_toml(text)
    if data is not None:
        try:
            return _from_data(data, path, allow_outside_mesh)
        except SceneError:
            pass  # a bad scene: its message comes from tomllib's reading, below
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"{path}: invalid TOML: {_one_line(exc)}") from None
    except RecursionError:
        raise SceneError(f"{path}: invalid scene: arrays or tables nested deeper than {MAX_NESTING}") from None
    return _from_data(data, path, allow_outside_mesh)


def _fast_toml(text: str) -> dict[str, Any] | None:
    """``text`` read by ``pytomlpp`` (toml++, the optional extra ``fast``), or None without it or when it refuses.

    About three times as fast as ``tomllib`` (0.8 s instead of 2.5 s for 10^5 boxes, 9 MB), and as
    strict: TOML 1.0 and nothing more, the same data (``docs/dependencies.md``, tested). What it
    refuses, which is also integers beyond 64 bits, floats beyond the doubles and nesting deeper
    than 256, goes to ``tomllib``.
    """
    try:
        import pytomlpp
    except ImportError:
        return None
    try:
        data: dict[str, Any] = pytomlpp.loads(text)
    except Exception:  # noqa: BLE001 - whatever it refuses, tomllib decides
        return None
    return data


def _from_data(data: dict[str, Any], path: str | Path, allow_outside_mesh: bool) -> Scene:
    """The scene of the parsed file ``path``: the nesting check, then :meth:`Scene.from_dict`."""
    where = _too_deep(data)
    if where is not None:
        raise SceneError(f"{path}: {where}: arrays or tables nested deeper than {MAX_NESTING}")
    return Scene.from_dict(data, path, allow_outside_mesh=allow_outside_mesh)


@contextlib.contextmanager
def _cycle_collection_paused(freeze: bool) -> Iterator[None]:
    """Python's cyclic garbage collector (``gc``) off inside the block, back on after it if it was on.

    Reading a scene of 10^5 boxes makes about a million containers (the parsed tables, then the
    obstacles) and no garbage cycles, and every full collection on the way walks all that is alive:
    eleven of them took 1.2 s of the 7.6 s that loading took in ``kat plan`` before. Then the first
    collection after the block still walks what the block made (0.2 to 0.3 s), unless ``freeze``
    (``gc.freeze()`` at the end of the block) takes it out of the collector's sight.
    """
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if freeze:
            gc.freeze()
        if enabled:
            gc.enable()


def _too_deep(data: Mapping[str, Any]) -> str | None:
    """The first field nested deeper than :data:`MAX_NESTING`, or ``None`` (iterative: no recursion limit).

    ``data`` is as ``tomllib`` returns it (tables are dicts, arrays lists). A first pass only walks
    down level by level, over every table and array at once: nothing is too deep when no non-empty
    one is left :data:`MAX_NESTING` levels down. Only otherwise does :func:`_first_too_deep` look
    for the field to name.
    """
    level: list[Any] = [data]
    for _ in range(MAX_NESTING):
        level = [
            child
            for value in level
            for child in (value.values() if type(value) is dict else value)
            if type(child) is dict or type(child) is list
        ]
    return _first_too_deep(data) if any(level) else None


def _first_too_deep(data: Mapping[str, Any]) -> str | None:
    """The first field nested deeper than :data:`MAX_NESTING` in depth-first order, or ``None``.

    Only tables and arrays go on the stack (a value's depth is checked from its container), each with
    the chain of keys that leads to it, so the cost grows with the number of containers and a field
    name is written out only for the answer.
    """
    Chain = tuple[Any, ...]  # (parent chain, key) or ()
    stack: list[tuple[Any, Chain, int]] = [(data, (), 0)]
    while stack:
        value, chain, depth = stack.pop()
        if depth > MAX_NESTING:
            return _field_name(chain)
        items = value.items() if isinstance(value, Mapping) else enumerate(value)
        for key, child in items:
            if depth + 1 > MAX_NESTING or isinstance(child, (Mapping, list)):
                stack.append((child, (chain, key), depth + 1))
    return None


def _field_name(chain: tuple[Any, ...]) -> str:
    """``obstacles[2].window`` from the chain ``((((), "obstacles"), 2), "window")``; ``scene`` for ``()``."""
    keys = []
    while chain:
        chain, key = chain
        keys.append(key)
    name = ""
    for key in reversed(keys):
        name += f"[{key}]" if isinstance(key, int) else (f".{key}" if name else str(key))
    return name or "scene"


# ---------------------------------------------------------------------------
# Reading the tables of a scene file
# ---------------------------------------------------------------------------


def _build(data: Mapping[str, Any], file: Path | None, allow_outside_mesh: bool) -> Scene:
    base = _MeshFolder(file.parent if file is not None else Path(), allow_outside_mesh)
    top = _table("", data, ("bounds", "robot", "start", "goal"), ("name", "model", "obstacles"))
    name = top.get("name", file.stem if file is not None else "scene")
    bounds = _table("bounds", top["bounds"], ("low", "high"), ("max_speed", "max_angular_speed"))
    robot = _read_robot(_table("robot", top["robot"], (), ("box", "mesh", "scale", "unit", "up_axis")), base)
    model = _read_model(top.get("model", {}))
    start_t = _table("start", top["start"], ("position",), ("yaw_deg",))
    goal_t = _table("goal", top["goal"], ("position",), ("yaw_deg", "tolerance"))
    raw = top.get("obstacles", [])
    if not isinstance(raw, list):
        raise _FieldError("obstacles", f"expected an array of tables ([[obstacles]]), got {_show(raw)}")
    obstacles = _read_obstacles(raw, base)
    return Scene(
        name=name,
        bounds_low=bounds["low"],
        bounds_high=bounds["high"],
        max_speed=bounds.get("max_speed", 20.0),
        max_angular_speed=bounds.get("max_angular_speed", 30.0),
        robot=robot,
        model=model,
        start=_read_pose("start", start_t),
        goal=_read_pose("goal", goal_t),
        goal_tolerance=goal_t.get("tolerance", 0.25),
        obstacles=tuple(obstacles),
        path=file,
    )


def _read_pose(label: str, table: dict[str, Any]) -> Pose:
    try:
        return Pose.hover(_vector("position", table["position"], 3), table.get("yaw_deg", 0.0))
    except _FieldError as exc:
        raise exc.within(label) from None


def _read_robot(table: dict[str, Any], base: _MeshFolder) -> RobotGeometry:
    if ("box" in table) == ("mesh" in table):
        raise _FieldError("robot", 'give either box = [l, w, h] or mesh = "file", not both or neither')
    for key in ("scale", "unit", "up_axis"):
        if key in table and "mesh" not in table:
            raise _FieldError(f"robot.{key}", "only applies to a mesh robot")
    try:
        if "mesh" in table:
            mesh, file = _load_mesh("mesh", table["mesh"], base, table)
            unit, up_axis = unit_metres("unit", table.get("unit", "m")), table.get("up_axis", "z")
            return RobotGeometry(
                source_mesh=mesh, scale=table.get("scale", 1.0), mesh_file=file, unit=unit, up_axis=up_axis
            )
        return RobotGeometry(box_size=table["box"])
    except _FieldError as exc:
        raise exc.within("robot") from None


def _read_model(value: Any) -> QuadrotorModel:
    fields = {f.name: f for f in dataclasses.fields(QuadrotorModel)}
    table = _table("model", value, (), tuple(fields))
    kwargs: dict[str, Any] = {}
    for key, raw in table.items():
        default = fields[key].default
        if isinstance(default, tuple):
            kwargs[key] = tuple(_vector(f"model.{key}", raw, len(default)))
        else:
            kwargs[key] = _number(f"model.{key}", raw)
    return QuadrotorModel(**kwargs)


def _read_orientation(table: dict[str, Any]) -> Any:
    if "rpy_deg" in table and "quaternion" in table:
        raise _FieldError("rpy_deg", "give rpy_deg or quaternion, not both")
    if "rpy_deg" in table:
        return quaternion_from_rpy_deg(*_vector("rpy_deg", table["rpy_deg"], 3))
    return table.get("quaternion", _IDENTITY)


_PLAIN_BOX_KEYS = {"type", "size", "position"}


def _read_obstacles(items: list[Any], base: _MeshFolder) -> list[Obstacle]:
    """The obstacles of the ``obstacles`` array, in order; the first bad one raises, named ``obstacles[i]``.

    Plain boxes (a ``type = "box"`` table with only ``size`` and ``position``, three numbers each, all
    finite and the sizes > 0) are checked as one array and built by :meth:`BoxObstacle.axis_aligned`,
    which makes the same objects as :func:`_read_obstacle` does; every other item goes through
    :func:`_read_obstacle`, which also gives the message of a bad one.
    """
    rows = [
        (i, item["size"] + item["position"])
        for i, item in enumerate(items)
        if type(item) is dict
        and item.keys() == _PLAIN_BOX_KEYS
        and item["type"] == "box"
        and type(item["size"]) is list
        and len(item["size"]) == 3
        and type(item["position"]) is list
        and len(item["position"]) == 3
    ]
    if not {type(v) for _, row in rows for v in row} <= {float, int}:  # a boolean or a string: not those boxes
        rows = [(i, row) for i, row in rows if all(type(v) in (float, int) for v in row)]
    try:
        values = np.array([row for _, row in rows], dtype=float).reshape(-1, 2, 3)
    except OverflowError:  # an integer too large for a float: all boxes go through _read_obstacle
        rows, values = [], np.zeros((0, 2, 3))
    good = np.isfinite(values).all(axis=(1, 2)) & (values[:, 0] > 0).all(axis=1)
    boxes = BoxObstacle.axis_aligned(values[good, 0], values[good, 1])
    built = dict(zip(np.array([i for i, _ in rows], dtype=int)[good].tolist(), boxes, strict=True))
    obstacles: list[Obstacle] = []
    for i, item in enumerate(items):
        box = built.get(i)
        if box is not None:
            obstacles.append(box)
            continue
        try:
            obstacles.append(_read_obstacle(item, base))
        except _FieldError as exc:
            raise exc.within(f"obstacles[{i}]") from None
    return obstacles


def _read_obstacle(item: Any, base: _MeshFolder) -> Obstacle:
    if not isinstance(item, Mapping):
        raise _FieldError("type", f"expected a table with a type, got {_show(item)}")
    kinds = ("box", "mesh", "wall", "octomap", "points")
    kind = item.get("type")
    if kind is None:
        raise _FieldError("type", f"missing required field (one of {', '.join(kinds)})")
    if kind not in kinds:
        raise _FieldError("type", f"expected one of {', '.join(kinds)}, got {_show(kind)}")
    pose_keys = ("rpy_deg", "quaternion")
    if kind == "box":
        t = _table("", item, ("type", "size", "position"), pose_keys)
        return BoxObstacle(size=t["size"], position=t["position"], quaternion=_read_orientation(t))
    if kind == "mesh":
        t = _table("", item, ("type", "file"), ("position", "scale", "unit", "up_axis") + pose_keys)
        mesh, file = _load_mesh("file", t["file"], base, t)
        return MeshObstacle(
            source_mesh=mesh,
            position=t.get("position", (0.0, 0.0, 0.0)),
            quaternion=_read_orientation(t),
            scale=t.get("scale", 1.0),
            file=file,
        )
    if kind in ("octomap", "points"):
        return _read_voxels(kind, item, base, pose_keys)
    t = _table("", item, ("type", "position", "size", "thickness", "window"), ("normal",))
    w = _table("window", t["window"], ("width", "height", "angle_deg"), ("offset",))
    return WallObstacle(
        position=t["position"],
        size=t["size"],
        thickness=t["thickness"],
        window_width=w["width"],
        window_height=w["height"],
        window_angle_deg=w["angle_deg"],
        normal=t.get("normal", (1.0, 0.0, 0.0)),
        window_offset=w.get("offset", (0.0, 0.0)),
    )


def _read_voxels(kind: str, item: Mapping[str, Any], base: _MeshFolder, pose_keys: tuple[str, ...]) -> VoxelObstacle:
    """A voxel map: ``type = "octomap"`` (optional ``unknown``) or ``"points"`` (``voxel``), placed like a mesh."""
    octomap = kind == "octomap"
    required, optional = ("type", "file") if octomap else ("type", "file", "voxel"), ("unknown",) if octomap else ()
    t = _table("", item, required, (*optional, "position", *pose_keys))
    file = maps.locate(t["file"], base.folder, base.allow_outside)
    if octomap:
        unknown = t.get("unknown", maps.UNKNOWN[0])
        if unknown not in maps.UNKNOWN:
            raise _FieldError("unknown", f"expected one of {', '.join(map(repr, maps.UNKNOWN))}, got {_show(unknown)}")
        boxes = maps.read_octomap(file, unknown)
    else:
        boxes = maps.read_points(file, _number("voxel", t["voxel"], positive=True))
    return VoxelObstacle(
        low=boxes.low,
        high=boxes.high,
        position=t.get("position", (0.0, 0.0, 0.0)),
        quaternion=_read_orientation(t),
        source=kind,
        file=file,
        note=boxes.note,
    )


@dataclasses.dataclass(frozen=True)
class _MeshFolder:
    """Where a scene's mesh paths are relative to, and whether they may leave it."""

    folder: Path
    allow_outside: bool


def _load_mesh(field: str, value: Any, base: _MeshFolder, table: Mapping[str, Any]) -> tuple[trimesh.Trimesh, Path]:
    """The mesh file ``value`` of the table's ``field``, in metres and z up by the table's ``unit`` and ``up_axis``."""
    file = base.folder / _text(field, value)
    if not base.allow_outside and not file.resolve().is_relative_to(base.folder.resolve()):
        raise _FieldError(
            field,
            f"mesh file {_show(value)} is outside the scene's folder {base.folder.resolve()}; "
            "move it beside the scene or pass --allow-outside-mesh",
        )
    if not file.is_file():
        raise _FieldError(field, f"mesh file not found: {file}")
    return read_mesh(field, file, table.get("unit", "m"), table.get("up_axis", "z")), file
