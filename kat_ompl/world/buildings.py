"""Indoor building scenes: houses, offices, a warehouse and a stairwell, generated as kat scene files.

Each kind of :data:`BUILDING_KINDS` is a floor plan drawn at random from one seed
(:func:`generate_building`): the same kind and seed always give the same scene text, byte for byte.
A building has a floor slab below ``z = 0``, a ceiling slab on top, exterior walls 0.2 m thick and
rooms 3 to 6 m across with ceilings 2.6 to 3 m high; doors are openings at least 0.9 m wide and
2.0 m high in walls 0.1 to 0.15 m thick, built as the box pieces around the opening (a ``wall``
obstacle has exactly one window, and a door must reach the floor). The scene bounds are the
building's outer box, floor to ceiling, so the robot centre cannot leave the building.

The robot is the package's 0.50 x 0.50 x 0.12 m box (:data:`ROBOT_BOX`). The start and goal hover
poses (level, yaw 0) are drawn in two different rooms with the scene's own collision checker:
each has a clearance of at least :data:`MIN_CLEARANCE` (0.3 m), and the straight segment between
them collides, so a planner has to find its way through the doors (or the window, or the shaft).

Two kinds need mesh files beside the scene (``mesh_room``: the walls as one open triangle mesh;
``closed_mesh_furniture``: closed furniture meshes); :meth:`Building.write` and
:func:`write_building` write them with the TOML, and :meth:`Building.scene` loads any kind in memory.

Example::

    from kat_ompl.world.buildings import BUILDING_KINDS, write_building
    for kind in BUILDING_KINDS:
        path = write_building(kind, seed=1, folder="out/buildings")  # out/buildings/<kind>.toml
"""

from __future__ import annotations

import dataclasses
import io
import math
import tempfile
import tomllib
import zlib
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from ..errors import OptionsError, SceneError
from ..files import write_atomic
from .collision import CollisionChecker
from .geometry import RobotGeometry, quaternion_from_rpy_deg
from .obstacles import BoxObstacle, MeshObstacle, Obstacle, WallObstacle
from .scene import Scene, load_scene

__all__ = [
    "BUILDING_KINDS",
    "EXTERIOR_WALL",
    "MIN_CLEARANCE",
    "ROBOT_BOX",
    "Building",
    "Room",
    "building_scene",
    "describe_kind",
    "generate_building",
    "write_building",
]

ROBOT_BOX = (0.50, 0.50, 0.12)
"""Full sizes of the robot's collision box [m], the package default."""
MIN_CLEARANCE = 0.3
"""Smallest clearance [m] of the robot at the start and goal hover poses."""
EXTERIOR_WALL = 0.2
"""Thickness of the exterior walls [m]."""
SLAB = 0.2
"""Thickness of the floor and ceiling slabs [m] (outside the bounds)."""
DOOR_KEEPOUT = 1.2
"""Depth [m] in front of each side of a door kept free of furniture and clutter."""
_TRIES = 400
"""Random draws for one hover pose, and for one piece of furniture, before giving up."""

Vec3 = tuple[float, float, float]


def _r(x: float) -> float:
    """``x`` rounded to 0.1 mm, as written in the file (never ``-0.0``)."""
    v = round(float(x), 4)
    return 0.0 if v == 0 else v


def _v(values: Sequence[float] | np.ndarray) -> list[float]:
    return [_r(x) for x in values]


def _p3(values: Sequence[float] | np.ndarray) -> Vec3:
    return (_r(values[0]), _r(values[1]), _r(values[2]))


@dataclasses.dataclass(frozen=True)
class Room:
    """An axis-aligned free region of a building where hover poses are drawn.

    Attributes
    ----------
    name : str
    low, high : (3,) float
        Corners of the region [m].
    hover_z : (2,) float
        Range of hover heights drawn in it [m].
    """

    name: str
    low: Vec3
    high: Vec3
    hover_z: tuple[float, float]

    def contains(self, point: Sequence[float] | np.ndarray) -> bool:
        """Whether the point [m] lies in the region (boundary included)."""
        return all(lo <= p <= hi for lo, p, hi in zip(self.low, point, self.high, strict=True))


@dataclasses.dataclass(frozen=True)
class Building:
    """One generated building: the scene text, its mesh files, and where start and goal were drawn.

    Attributes
    ----------
    kind : str
    seed : int
    text : str
        The TOML scene (``docs/scenes.md``); mesh paths in it are relative to its folder.
    meshes : dict of str to bytes
        Mesh files (binary STL) to write beside the scene, by file name; empty for most kinds.
    rooms : tuple of Room
        The regions start and goal may be drawn in.
    start_room, goal_room : str
        Names of the rooms holding the start and the goal (different rooms).
    doors : tuple of ((3,) float, (3,) float)
        Low and high corners of each door's opening through its wall [m] (free space).
    """

    kind: str
    seed: int
    text: str
    meshes: Mapping[str, bytes]
    rooms: tuple[Room, ...]
    start_room: str
    goal_room: str
    doors: tuple[tuple[Vec3, Vec3], ...] = ()

    def room(self, name: str) -> Room:
        """The room of that name."""
        return next(r for r in self.rooms if r.name == name)

    def write(self, folder: str | Path) -> Path:
        """Write ``<kind>.toml`` and its mesh files into ``folder`` (created if missing); the TOML path."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        for name, data in self.meshes.items():
            write_atomic(folder / name, data)
        path = folder / f"{self.kind}.toml"
        write_atomic(path, self.text)
        return path

    def scene(self) -> Scene:
        """The validated scene; with mesh files it is read from a temporary folder, removed after (``scene.path``)."""
        if not self.meshes:
            return Scene.from_dict(tomllib.loads(self.text))
        with tempfile.TemporaryDirectory(prefix="kat_building_") as tmp:
            return load_scene(self.write(tmp))


# ---------------------------------------------------------------------------
# The builder: obstacles as scene tables and as checked solids, rooms, hover poses
# ---------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class _Opening:
    """A rectangular opening in a wall: ``center`` and ``width`` along the wall, ``bottom``..``top`` in z [m]."""

    center: float
    width: float
    bottom: float
    top: float


@dataclasses.dataclass(frozen=True)
class _Piece:
    """A piece of furniture: boxes ``(low, high)`` in its own frame (x along its back, y away from it, z up)."""

    name: str
    width: float
    depth: float
    boxes: tuple[tuple[Vec3, Vec3], ...]
    against_wall: bool = True


class _Builder:
    """Collects one building: obstacle tables (in file order), the same obstacles as solids, rooms."""

    def __init__(self, kind: str, seed: int, mesh_walls: bool = False) -> None:
        self.kind = kind
        self.seed = seed
        self.rng = np.random.default_rng([seed, zlib.crc32(kind.encode())])  # one stream per kind and seed
        self.tables: list[tuple[str, dict[str, Any]]] = []
        self.solids: list[Obstacle] = []
        self.meshes: dict[str, bytes] = {}
        self.rooms: dict[str, Room] = {}
        self.keepout: list[tuple[np.ndarray, np.ndarray]] = []
        self.doors: list[tuple[Vec3, Vec3]] = []
        self.low = np.zeros(3)
        self.high = np.ones(3)
        self.wall_meshes: list[trimesh.Trimesh] | None = [] if mesh_walls else None
        self._planes: tuple[float, ...] = ()

    # -- random numbers -----------------------------------------------------

    def uniform(self, low: float, high: float, step: float = 0.01) -> float:
        """A uniform draw in ``[low, high]`` rounded to ``step``."""
        return _r(round(float(self.rng.uniform(low, high)) / step) * step)

    def ceiling(self, low: float = 2.6, high: float = 3.0) -> float:
        """A ceiling height [m]."""
        return self.uniform(low, high)

    def thickness(self) -> float:
        """An interior wall thickness [m]."""
        return self.uniform(0.1, 0.15)

    # -- obstacles ----------------------------------------------------------

    def box(self, low: Sequence[float], high: Sequence[float], label: str, structural: bool = False) -> None:
        """An axis-aligned box between two corners [m]; ``structural`` (walls, slabs) goes to the mesh in mesh mode."""
        lo, hi = np.asarray(low, float), np.asarray(high, float)
        if np.any(hi - lo <= 1e-6):
            return
        if structural and self.wall_meshes is not None:
            self.wall_meshes.append(self._open_box(lo, hi))
            return
        size, position = _v(hi - lo), _v((lo + hi) / 2)
        self.tables.append((label, {"type": "box", "size": size, "position": position}))
        self.solids.append(BoxObstacle(size=np.array(size), position=np.array(position)))

    def rotated_box(self, size: Sequence[float], position: Sequence[float], yaw_deg: float, label: str) -> None:
        """A box turned by ``yaw_deg`` about world z [m, deg]."""
        s, p, yaw = _v(size), _v(position), _r(yaw_deg)
        self.tables.append((label, {"type": "box", "size": s, "position": p, "rpy_deg": [0.0, 0.0, yaw]}))
        self.solids.append(
            BoxObstacle(size=np.array(s), position=np.array(p), quaternion=quaternion_from_rpy_deg(0, 0, yaw))
        )

    def window_wall(
        self,
        position: Sequence[float],
        size: Sequence[float],
        thickness: float,
        window: tuple[float, float, float],
        offset: Sequence[float],
        label: str,
    ) -> None:
        """A ``wall`` obstacle with normal +x and one window ``(width, height, angle_deg)`` at ``offset`` (u, v)."""
        width, height, angle = (_r(v) for v in window)
        p, s, t, o = _v(position), _v(size), _r(thickness), _v(offset)
        table: dict[str, Any] = {"type": "wall", "position": p, "normal": [1.0, 0.0, 0.0], "size": s, "thickness": t}
        table["window"] = {"width": width, "height": height, "angle_deg": angle, "offset": o}
        self.tables.append((label, table))
        self.solids.append(
            WallObstacle(
                position=np.array(p),
                size=np.array(s),
                thickness=t,
                window_width=width,
                window_height=height,
                window_angle_deg=angle,
                window_offset=np.array(o),
            )
        )

    def mesh(
        self, file: str, mesh: trimesh.Trimesh, label: str, position: Sequence[float] = (0, 0, 0), yaw_deg: float = 0.0
    ) -> None:
        """A mesh obstacle written to ``file`` (binary STL) beside the scene, placed at ``position`` turned by yaw."""
        data = mesh.export(file_type="stl")
        assert isinstance(data, bytes)
        self.meshes[file] = data
        loaded = trimesh.load(io.BytesIO(data), file_type="stl", force="mesh")  # what load_scene will read
        assert isinstance(loaded, trimesh.Trimesh)
        table: dict[str, Any] = {"type": "mesh", "file": file}
        p, yaw = _v(position), _r(yaw_deg)
        if any(p):
            table["position"] = p
        if yaw:
            table["rpy_deg"] = [0.0, 0.0, yaw]
        self.tables.append((label, table))
        q = quaternion_from_rpy_deg(0, 0, yaw)
        self.solids.append(MeshObstacle(source_mesh=loaded, position=np.array(p), quaternion=q, file=Path(file)))

    def _open_box(self, lo: np.ndarray, hi: np.ndarray) -> trimesh.Trimesh:
        """A box's surface without the faces lying on a floor or ceiling plane (mesh mode: an open mesh)."""
        box = trimesh.creation.box(bounds=np.array([lo, hi]))
        tri = box.triangles
        flat = np.abs(box.face_normals[:, 2]) > 0.99
        on_plane = np.zeros(len(tri), bool)
        for z in self._planes:
            on_plane |= np.all(np.abs(tri[:, :, 2] - z) < 1e-9, axis=1)
        return trimesh.Trimesh(vertices=box.vertices, faces=box.faces[~(flat & on_plane)], process=False)

    # -- building parts -----------------------------------------------------

    def shell(self, size_x: float, size_y: float, height: float) -> None:
        """Floor and ceiling slabs and the four exterior walls of the footprint ``[0, size_x] x [0, size_y]``.

        Sets the bounds to the building's outer box from the floor (z = 0) to the ceiling (``height``).
        In mesh mode the floor and ceiling are single quads and the walls lose their faces on them.
        """
        e = EXTERIOR_WALL
        self.low = np.array([0.0, 0.0, 0.0])
        self.high = np.array([_r(size_x), _r(size_y), _r(height)])
        if self.wall_meshes is not None:
            self._planes = (0.0, float(height))
            for z in (0.0, height):
                corners = [[0, 0, z], [size_x, 0, z], [size_x, size_y, z], [0, size_y, z]]
                self.wall_meshes.append(trimesh.Trimesh(vertices=corners, faces=[[0, 1, 2], [0, 2, 3]], process=False))
        else:
            self.box((0, 0, -SLAB), (size_x, size_y, 0), "floor slab")
            self.box((0, 0, height), (size_x, size_y, height + SLAB), "ceiling slab")
        self.box((0, 0, 0), (e, size_y, height), "exterior wall, west", structural=True)
        self.box((size_x - e, 0, 0), (size_x, size_y, height), "exterior wall, east", structural=True)
        self.box((e, 0, 0), (size_x - e, e, height), "exterior wall, south", structural=True)
        self.box((e, size_y - e, 0), (size_x - e, size_y, height), "exterior wall, north", structural=True)

    def door(
        self,
        axis: int,
        at: float,
        span: tuple[float, float],
        thickness: float,
        floor: float = 0.0,
        width: float | None = None,
        height: float | None = None,
    ) -> _Opening:
        """A door opening somewhere in ``span`` of a wall (see :meth:`wall`), its approach kept free of furniture.

        Width 0.9 to 1.1 m and height 2.0 to 2.1 m unless given; at least 0.3 m from the span's ends.
        """
        w = self.uniform(0.9, 1.1) if width is None else width
        h = self.uniform(2.0, 2.1) if height is None else height
        low, high = span[0] + 0.3 + w / 2, span[1] - 0.3 - w / 2
        if low > high:
            raise AssertionError(f"{self.kind}: no room for a {w} m door in {span}")
        c = self.uniform(low, high)
        along = (c - w / 2 - 0.3, c + w / 2 + 0.3)
        across = (at - thickness / 2 - DOOR_KEEPOUT, at + thickness / 2 + DOOR_KEEPOUT)
        x, y = (across, along) if axis == 0 else (along, across)
        self.keepout.append((np.array([x[0], y[0], floor]), np.array([x[1], y[1], floor + h])))
        along = (c - w / 2, c + w / 2)
        across = (at - thickness / 2, at + thickness / 2)
        x, y = (across, along) if axis == 0 else (along, across)
        self.doors.append((_p3((x[0], y[0], floor)), _p3((x[1], y[1], floor + h))))
        return _Opening(c, w, floor, floor + h)

    def wall(
        self,
        axis: int,
        at: float,
        span: tuple[float, float],
        z: tuple[float, float],
        thickness: float,
        openings: Sequence[_Opening] = (),
        label: str = "wall",
    ) -> None:
        """A vertical wall as the boxes around its openings.

        ``axis`` 0: the wall's normal is x, it stands at ``x = at`` and runs along y over ``span``;
        ``axis`` 1: normal y, at ``y = at``, running along x. ``z`` is its bottom and top [m].
        """
        pieces: list[tuple[float, float, float, float]] = []
        pos = span[0]
        for op in sorted(openings, key=lambda o: o.center):
            lo, hi = op.center - op.width / 2, op.center + op.width / 2
            if lo < pos - 1e-9 or hi > span[1] + 1e-9:
                raise AssertionError(f"{self.kind}: opening {op} outside the wall span {span}")
            pieces.append((pos, lo, z[0], z[1]))
            pieces.append((lo, hi, z[0], op.bottom))
            pieces.append((lo, hi, op.top, z[1]))
            pos = hi
        pieces.append((pos, span[1], z[0], z[1]))
        t = thickness / 2
        for a, b, c, d in pieces:
            if axis == 0:
                self.box((at - t, a, c), (at + t, b, d), label, structural=True)
            else:
                self.box((a, at - t, c), (b, at + t, d), label, structural=True)

    def room(
        self, name: str, low: Sequence[float], high: Sequence[float], hover_z: tuple[float, float] | None = None
    ) -> Room:
        """Register a room (or part of one) for hover poses; default heights 0.9 to 1.7 m above its floor."""
        z = (low[2] + 0.9, low[2] + 1.7) if hover_z is None else hover_z
        r = Room(name, _p3(low), _p3(high), (_r(z[0]), _r(z[1])))
        self.rooms[name] = r
        return r

    # -- furniture ----------------------------------------------------------

    def _free(self, lo: np.ndarray, hi: np.ndarray, placed: list[tuple[np.ndarray, np.ndarray]], gap: float) -> bool:
        for a, b in [*self.keepout, *placed]:
            if np.all(lo[:2] < b[:2] + gap) and np.all(hi[:2] > a[:2] - gap) and lo[2] < b[2] and hi[2] > a[2]:
                return False
        return True

    def furnish(self, room: Room, pieces: Sequence[_Piece], gap: float = 0.15) -> None:
        """Place each piece in the room, against a wall or free-standing, clear of doors and of each other.

        A piece that finds no place in :data:`_TRIES` draws is left out (the draws depend on the seed only).
        """
        x0, y0, z0 = room.low
        x1, y1, _ = room.high
        placed: list[tuple[np.ndarray, np.ndarray]] = []
        for piece in pieces:
            for _ in range(_TRIES):
                boxes = self._pose_piece(piece, (x0, y0, x1, y1))
                if boxes is None:
                    continue
                lo = np.min([b[0] for b in boxes], axis=0) + [0, 0, z0]
                hi = np.max([b[1] for b in boxes], axis=0) + [0, 0, z0]
                if self._free(lo, hi, placed, gap):
                    placed.append((lo, hi))
                    for a, b in boxes:
                        self.box(a + [0, 0, z0], b + [0, 0, z0], f"{room.name}: {piece.name}")
                    break

    def _pose_piece(
        self, piece: _Piece, area: tuple[float, float, float, float]
    ) -> list[tuple[np.ndarray, np.ndarray]] | None:
        """The piece's boxes in world x, y (z above the room's floor) at one random placement, or None."""
        x0, y0, x1, y1 = area
        w, d = piece.width, piece.depth
        if piece.against_wall:
            side = int(self.rng.integers(4))  # 0 south, 1 east, 2 north, 3 west: the piece's back on that wall
            length = (x1 - x0) if side % 2 == 0 else (y1 - y0)
            if length < w + 0.1:
                return None
            s = self.uniform(0.05, length - w - 0.05)
            origin, turn = [(x0 + s, y0), (x1, y0 + s), (x1 - s, y1), (x0, y1 - s)][side], 90.0 * side
        else:
            turn = 90.0 * int(self.rng.integers(2))
            rw, rd = (w, d) if turn == 0 else (d, w)
            if x1 - x0 < rw + 1.4 or y1 - y0 < rd + 1.4:
                return None
            cx, cy = (
                self.uniform(x0 + 0.7 + rw / 2, x1 - 0.7 - rw / 2),
                self.uniform(y0 + 0.7 + rd / 2, y1 - 0.7 - rd / 2),
            )
            c, s_ = math.cos(math.radians(turn)), math.sin(math.radians(turn))
            origin = (cx - (c * w / 2 - s_ * d / 2), cy - (s_ * w / 2 + c * d / 2))
        c, s_ = round(math.cos(math.radians(turn))), round(math.sin(math.radians(turn)))
        out = []
        for lo, hi in piece.boxes:
            corners = np.array([[x, y] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])])
            world = np.column_stack(
                [origin[0] + c * corners[:, 0] - s_ * corners[:, 1], origin[1] + s_ * corners[:, 0] + c * corners[:, 1]]
            )
            out.append((np.array([*world.min(axis=0), lo[2]]), np.array([*world.max(axis=0), hi[2]])))
        return out

    # -- start, goal and the file -------------------------------------------

    def _hover(self, room: Room, checker: CollisionChecker) -> np.ndarray:
        margin = max(ROBOT_BOX[:2]) / 2 + MIN_CLEARANCE + 0.05
        lo = np.array([room.low[0] + margin, room.low[1] + margin, room.hover_z[0]])
        hi = np.array([room.high[0] - margin, room.high[1] - margin, room.hover_z[1]])
        if np.any(hi < lo):
            raise AssertionError(f"{self.kind}: room {room.name} is too small for a hover pose")
        for _ in range(_TRIES):
            p = np.array(_v(np.round(self.rng.uniform(lo, hi), 2)))
            if checker.clearance(p, (1.0, 0.0, 0.0, 0.0)) >= MIN_CLEARANCE:
                return p
        raise SceneError(
            f"{self.kind} (seed {self.seed}): no hover pose with {MIN_CLEARANCE} m clearance in {room.name}"
        )

    def finish(self, start_room: str, goal_room: str, description: str) -> Building:
        """Draw start and goal (clear, in different rooms, the segment between them blocked) and write the text."""
        if self.wall_meshes is not None:
            walls = trimesh.util.concatenate(self.wall_meshes)
            assert isinstance(walls, trimesh.Trimesh)
            self.mesh(f"{self.kind}_walls.stl", walls, "floor, ceiling and walls: one open triangle mesh")
        checker = CollisionChecker(self.solids, RobotGeometry(box_size=np.array(ROBOT_BOX)))
        for _ in range(_TRIES):
            start = self._hover(self.rooms[start_room], checker)
            goal = self._hover(self.rooms[goal_room], checker)
            if _segment_blocked(checker, start, goal):
                break
        else:
            raise SceneError(f"{self.kind} (seed {self.seed}): start and goal always see each other")
        text = _render(self, description, start, goal, start_room, goal_room)
        rooms = tuple(self.rooms.values())
        return Building(self.kind, self.seed, text, dict(self.meshes), rooms, start_room, goal_room, tuple(self.doors))


def _segment_blocked(checker: CollisionChecker, a: np.ndarray, b: np.ndarray, step: float = 0.02) -> bool:
    """Whether the level robot collides somewhere on the straight segment from ``a`` to ``b`` [m]."""
    n = max(2, math.ceil(float(np.linalg.norm(b - a)) / step))
    level = (1.0, 0.0, 0.0, 0.0)
    return any(checker.in_collision(a + (b - a) * k / n, level) for k in range(n + 1))


def _value(v: Any) -> str:
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    return repr(_r(v))


def _render(b: _Builder, description: str, start: np.ndarray, goal: np.ndarray, start_room: str, goal_room: str) -> str:
    lines = [
        f"# {b.kind}, seed {b.seed}: {description}",
        "# Generated by kat_ompl.world.buildings (units m and degrees; the floor is z = 0).",
        f"# Start in {start_room}, goal in {goal_room}.",
        f"name = {_value(b.kind)}",
        "",
        "[bounds]",
        f"low = {_value(list(b.low))}",
        f"high = {_value(list(b.high))}",
        "",
        "[robot]",
        f"box = {_value(list(ROBOT_BOX))}",
        "",
        "[start]",
        f"position = {_value(list(start))}",
        "yaw_deg = 0.0",
        "",
        "[goal]",
        f"position = {_value(list(goal))}",
        "yaw_deg = 0.0",
        "tolerance = 0.25",
    ]
    for label, table in b.tables:
        lines += ["", f"# {label}", "[[obstacles]]"]
        lines += [f"{k} = {_value(v)}" for k, v in table.items() if k != "window"]
        if "window" in table:
            lines.append("[obstacles.window]")
            lines += [f"{k} = {_value(v)}" for k, v in table["window"].items()]
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------
# Furniture
# ---------------------------------------------------------------------------


def _legs(w: float, d: float, top: float, leg: float = 0.05) -> tuple[tuple[Vec3, Vec3], ...]:
    return tuple(((x, y, 0.0), (x + leg, y + leg, top)) for x in (0.0, w - leg) for y in (0.0, d - leg))


def _table(name: str, w: float, d: float, h: float, against_wall: bool = False) -> _Piece:
    return _Piece(name, w, d, (((0, 0, h - 0.04), (w, d, h)), *_legs(w, d, h - 0.04)), against_wall)


def _block(name: str, w: float, d: float, h: float, z: float = 0.0) -> _Piece:
    return _Piece(name, w, d, (((0, 0, z), (w, d, h)),))


def _sofa(w: float) -> _Piece:
    d = 0.9
    return _Piece(
        "sofa",
        w,
        d,
        (
            ((0, 0, 0), (w, 0.2, 0.85)),
            ((0, 0.2, 0), (w, d, 0.42)),
            ((0, 0.2, 0), (0.15, d, 0.6)),
            ((w - 0.15, 0.2, 0), (w, d, 0.6)),
        ),
    )


def _bed(w: float) -> _Piece:
    return _Piece("bed", w, 2.05, (((0, 0, 0), (w, 0.08, 1.0)), ((0, 0.08, 0), (w, 2.05, 0.5))))


def _desk(w: float) -> _Piece:
    d = 0.65
    return _Piece(
        "desk",
        w,
        d,
        (((0, 0, 0.71), (w, d, 0.74)), ((0, 0, 0), (0.03, d, 0.71)), ((w - 0.03, 0, 0), (w, d, 0.71))),
    )


def _kitchen(w: float) -> _Piece:
    return _Piece(
        "kitchen counter and wall cabinets", w, 0.6, (((0, 0, 0), (w, 0.6, 0.9)), ((0, 0, 1.45), (w, 0.35, 2.15)))
    )


# ---------------------------------------------------------------------------
# The kinds
# ---------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class _Pair:
    """Two rooms side by side along x: the partition stands at ``x = xw`` and runs over ``span`` in y."""

    size_x: float
    size_y: float
    height: float
    xw: float
    thickness: float
    span: tuple[float, float]


def _pair(b: _Builder, west: tuple[float, float], east: tuple[float, float], depth: tuple[float, float]) -> _Pair:
    """The shell of two rooms side by side and their rooms ``west room`` and ``east room`` (no partition yet)."""
    e = EXTERIOR_WALL
    a, c, d, t, h = b.uniform(*west), b.uniform(*east), b.uniform(*depth), b.thickness(), b.ceiling()
    sx, sy = 2 * e + a + t + c, 2 * e + d
    b.shell(sx, sy, h)
    b.room("west room", (e, e, 0), (e + a, sy - e, h))
    b.room("east room", (e + a + t, e, 0), (sx - e, sy - e, h))
    return _Pair(sx, sy, h, e + a + t / 2, t, (e, sy - e))


def _two_rooms_door(b: _Builder) -> tuple[str, str]:
    """Two rooms side by side, one door in the wall between them."""
    p = _pair(b, (3.5, 5.5), (3.5, 5.5), (3.5, 5.5))
    door = b.door(0, p.xw, p.span, p.thickness)
    b.wall(0, p.xw, p.span, (0, p.height), p.thickness, [door], "partition with a door")
    return "west room", "east room"


def _half_open_door(b: _Builder) -> tuple[str, str]:
    """Two rooms; the door leaf (0.04 m thick) stands open at 45 to 55 degrees in the doorway, into the east room."""
    p = _pair(b, (3.5, 5.0), (3.5, 5.0), (3.5, 5.0))
    door = b.door(0, p.xw, p.span, p.thickness, width=b.uniform(1.15, 1.25))
    b.wall(0, p.xw, p.span, (0, p.height), p.thickness, [door], "partition with a doorway")
    theta = b.uniform(45.0, 55.0, 1.0)
    south = bool(b.rng.random() < 0.5)  # hinge on the south jamb, else on the north one
    length, thick, tall = door.width - 0.05, 0.04, door.top - 0.02
    hinge_y = door.center - door.width / 2 + 0.01 if south else door.center + door.width / 2 - 0.01
    sin, cos = math.sin(math.radians(theta)), math.cos(math.radians(theta))
    centre = (
        p.xw + p.thickness / 2 + 0.03 + length / 2 * sin,
        hinge_y + (1 if south else -1) * length / 2 * cos,
        0.01 + tall / 2,
    )
    b.rotated_box((thick, length, tall), centre, -theta if south else theta, f"door leaf open at {theta:g} deg")
    return "west room", "east room"


def _inclined_window(b: _Builder) -> tuple[str, str]:
    """Two rooms whose wall has one opening: a 0.70 x 0.25 m window inclined by 35 to 45 degrees."""
    p = _pair(b, (3.5, 5.0), (3.5, 5.0), (3.5, 5.0))
    angle = b.uniform(35.0, 45.0, 1.0) * (1 if b.rng.random() < 0.5 else -1)
    wy, wz = b.uniform(1.0 + EXTERIOR_WALL, p.size_y - 1.0 - EXTERIOR_WALL), b.uniform(1.2, 1.6)
    b.window_wall(
        (p.xw, p.size_y / 2, p.height / 2),
        (p.size_y, p.height),
        p.thickness,
        (0.70, 0.25, angle),
        (wy - p.size_y / 2, wz - p.height / 2),
        f"partition with a window inclined at {angle:g} deg",
    )
    return "west room", "east room"


def _door_and_window(b: _Builder) -> tuple[str, str]:
    """Two rooms; a door at the south end of the wall between them, an inclined 0.70 x 0.25 m window in the north part.

    Start and goal are drawn in the north parts, so the window is the short way and the door the long one.
    """
    e = EXTERIOR_WALL
    p = _pair(b, (3.5, 5.0), (3.5, 5.0), (4.5, 6.0))
    split = e + b.uniform(1.8, 2.2)
    door = b.door(0, p.xw, (e, split), p.thickness)
    b.wall(0, p.xw, (e, split), (0, p.height), p.thickness, [door], "partition, door part")
    angle = b.uniform(30.0, 50.0, 1.0) * (1 if b.rng.random() < 0.5 else -1)
    length = p.size_y - split
    b.window_wall(
        (p.xw, split + length / 2, p.height / 2),
        (length, p.height),
        p.thickness,
        (0.70, 0.25, angle),
        (0.0, b.uniform(1.2, 1.6) - p.height / 2),
        f"partition, window part: window inclined at {angle:g} deg",
    )
    west, east = b.rooms.pop("west room"), b.rooms.pop("east room")
    b.room("west room, north part", (west.low[0], split + 0.5, 0), west.high)
    b.room("east room, north part", (east.low[0], split + 0.5, 0), east.high)
    return "west room, north part", "east room, north part"


def _three_rooms_chain(b: _Builder) -> tuple[str, str]:
    """Three rooms in a row; the two doors are at opposite ends of their walls (a zig-zag)."""
    e = EXTERIOR_WALL
    widths = [b.uniform(3.5, 5.0) for _ in range(3)]
    d, h = b.uniform(3.5, 5.0), b.ceiling()
    t = [b.thickness(), b.thickness()]
    sx, sy = 2 * e + sum(widths) + sum(t), 2 * e + d
    b.shell(sx, sy, h)
    south_first = bool(b.rng.random() < 0.5)
    x = e
    names = ["west room", "middle room", "east room"]
    for i, w in enumerate(widths):
        b.room(names[i], (x, e, 0), (x + w, sy - e, h))
        x += w
        if i < 2:
            xw = x + t[i] / 2
            half = (e, e + d / 2) if (i == 0) == south_first else (e + d / 2, sy - e)
            door = b.door(0, xw, half, t[i])
            b.wall(0, xw, (e, sy - e), (0, h), t[i], [door], f"wall {i + 1} with a door")
            x += t[i]
    return "west room", "east room"


def _corridor_rooms(b: _Builder) -> tuple[str, str]:
    """A corridor along x with three rooms on each side, one door from each room to the corridor."""
    e = EXTERIOR_WALL
    n = 3
    widths = [b.uniform(3.0, 4.5) for _ in range(n)]
    ds, dn, wc, t, h = b.uniform(3.0, 4.0), b.uniform(3.0, 4.0), b.uniform(1.5, 2.0), b.thickness(), b.ceiling()
    sx, sy = 2 * e + sum(widths) + (n - 1) * t, 2 * e + ds + wc + 2 * t + dn
    b.shell(sx, sy, h)
    ys, yn = e + ds + t / 2, e + ds + 1.5 * t + wc  # the corridor's two walls
    south_doors, north_doors = [], []
    x = e
    for i, w in enumerate(widths):
        b.room(f"south room {i + 1}", (x, e, 0), (x + w, ys - t / 2, h))
        b.room(f"north room {i + 1}", (x, yn + t / 2, 0), (x + w, sy - e, h))
        south_doors.append(b.door(1, ys, (x, x + w), t))
        north_doors.append(b.door(1, yn, (x, x + w), t))
        x += w
        if i < n - 1:
            b.wall(0, x + t / 2, (e, ys - t / 2), (0, h), t, (), "wall between south rooms")
            b.wall(0, x + t / 2, (yn + t / 2, sy - e), (0, h), t, (), "wall between north rooms")
            x += t
    b.wall(1, ys, (e, sx - e), (0, h), t, south_doors, "corridor wall, south, with doors")
    b.wall(1, yn, (e, sx - e), (0, h), t, north_doors, "corridor wall, north, with doors")
    b.room("corridor", (e, ys + t / 2, 0), (sx - e, yn - t / 2, h))
    i, j = int(b.rng.integers(n)), int(b.rng.integers(n))
    return f"south room {i + 1}", f"north room {j + 1}"


def _l_corridor(b: _Builder) -> tuple[str, str]:
    """An L-shaped corridor around a block of two rooms (a door from each leg); start and goal at its two ends."""
    e = EXTERIOR_WALL
    w, lx, ly, t, h = b.uniform(1.4, 2.0), b.uniform(7.0, 10.0), b.uniform(6.5, 9.0), b.thickness(), b.ceiling()
    sx, sy = 2 * e + lx, 2 * e + ly
    b.shell(sx, sy, h)
    yw, xw = e + w + t / 2, sx - e - w - t / 2  # the block's corridor walls
    door = b.door(1, yw, (e, xw - t / 2), t)
    b.wall(1, yw, (e, xw + t / 2), (0, h), t, [door], "corridor wall along x, with a door into the block")
    mid = b.uniform(yw + t / 2 + 2.0, sy - e - 2.0)
    door = b.door(0, xw, (mid + t / 2, sy - e), t)
    b.wall(0, xw, (yw + t / 2, sy - e), (0, h), t, [door], "corridor wall along y, with a door into the block")
    b.wall(1, mid, (e, xw - t / 2), (0, h), t, (), "wall between the two rooms of the block")
    b.room("corridor, west end", (e, e, 0), (e + 2.0, e + w, h))
    b.room("corridor, north end", (xw + t / 2, sy - e - 2.0, 0), (sx - e, sy - e, h))
    return "corridor, west end", "corridor, north end"


def _office_cubicles(b: _Builder) -> tuple[str, str]:
    """An open-plan office: two rows of cubicles back to back, partitions 1.4 to 1.6 m high, a desk in each."""
    e = EXTERIOR_WALL
    lx, ly, h = b.uniform(9.0, 12.0), b.uniform(7.5, 9.0), b.ceiling(2.7, 3.0)
    c, hp, pt = b.uniform(2.0, 2.4), b.uniform(1.4, 1.6), 0.06
    sx, sy = 2 * e + lx, 2 * e + ly
    b.shell(sx, sy, h)
    m = int((lx - 3.0) // c)
    x0, ys = _r(e + (lx - m * c) / 2), _r(e + (ly - 2 * c) / 2)
    xs = [_r(x0 + i * c) for i in range(m + 1)]
    b.wall(1, ys + c, (x0, xs[-1]), (0, hp), pt, (), "cubicles: spine partition")
    for x in xs:
        b.wall(0, x, (ys, ys + 2 * c), (0, hp), pt, (), "cubicles: side partition")
    for row, front, sign in (("S", ys, 1), ("N", ys + 2 * c, -1)):
        for i in range(m):
            lo, hi = xs[i], xs[i + 1]
            centre = b.uniform(lo + 0.6, hi - 0.6)
            b.wall(1, front, (lo, hi), (0, hp), pt, [_Opening(centre, 0.9, 0.0, hp)], f"cubicle {row}{i + 1}: front")
            spine = ys + c - sign * pt / 2
            desk_y = (spine - sign * 0.7, spine)
            y_lo, y_hi = min(desk_y), max(desk_y)
            b.box((lo + 0.1, y_lo, 0.72), (hi - 0.1, y_hi, 0.75), f"cubicle {row}{i + 1}: desk top")
            b.box((lo + 0.1, y_lo, 0), (lo + 0.13, y_hi, 0.72), f"cubicle {row}{i + 1}: desk side")
            b.box((hi - 0.13, y_lo, 0), (hi - 0.1, y_hi, 0.72), f"cubicle {row}{i + 1}: desk side")
            y_room = (front, ys + c) if sign == 1 else (ys + c, front)
            b.room(
                f"cubicle {row}{i + 1}",
                (lo + pt / 2, y_room[0] + pt / 2, 0),
                (hi - pt / 2, y_room[1] - pt / 2, h),
                (1.0, hp - 0.2),
            )
    i = int(b.rng.integers(m))
    j = int(b.rng.choice([k for k in range(m) if k != i]))
    return f"cubicle S{i + 1}", f"cubicle N{j + 1}"


def _furnished_home(b: _Builder) -> tuple[str, str]:
    """A living room beside a bedroom and a kitchen (a door to each), furnished with boxes: sofa, tables, bed..."""
    e = EXTERIOR_WALL
    a, c, d1, d2, t, h = (
        b.uniform(4.5, 6.0),
        b.uniform(3.5, 4.5),
        b.uniform(2.9, 3.1),
        b.uniform(2.9, 3.1),
        b.thickness(),
        b.ceiling(2.6, 2.8),
    )
    sx, sy = 2 * e + a + t + c, 2 * e + d1 + t + d2
    b.shell(sx, sy, h)
    xw, yw = e + a + t / 2, e + d1 + t / 2
    doors = [b.door(0, xw, (e, yw - t / 2), t), b.door(0, xw, (yw + t / 2, sy - e), t)]
    b.wall(0, xw, (e, sy - e), (0, h), t, doors, "living room wall, doors to bedroom and kitchen")
    b.wall(1, yw, (xw + t / 2, sx - e), (0, h), t, (), "wall between bedroom and kitchen")
    living = b.room("living room", (e, e, 0), (e + a, sy - e, h))
    bedroom = b.room("bedroom", (xw + t / 2, e, 0), (sx - e, yw - t / 2, h))
    kitchen = b.room("kitchen", (xw + t / 2, yw + t / 2, 0), (sx - e, sy - e, h))
    b.furnish(
        living,
        [
            _sofa(b.uniform(1.8, 2.3)),
            _block("bookshelf", b.uniform(1.2, 2.0), 0.4, b.uniform(1.8, 2.2)),
            _block("TV stand", b.uniform(1.2, 1.8), 0.45, 0.5),
            _table("coffee table", b.uniform(0.9, 1.2), 0.6, 0.45),
            _block("armchair", 0.85, 0.85, 0.8),
        ],
    )
    b.furnish(bedroom, [_bed(b.uniform(1.4, 1.8)), _block("wardrobe", b.uniform(1.2, 1.8), 0.6, 2.1), _desk(1.2)])
    b.furnish(
        kitchen,
        [
            _kitchen(b.uniform(2.0, 2.8)),
            _block("fridge", 0.7, 0.7, 1.9),
            _table("dining table", b.uniform(1.2, 1.6), 0.9, 0.75),
        ],
    )
    return "living room", ("bedroom" if b.rng.random() < 0.5 else "kitchen")


def _clutter_room(b: _Builder) -> tuple[str, str]:
    """Two rooms with a door; the east room is cluttered with 10 to 16 boxes at random yaws, some stacked."""
    p = _pair(b, (3.5, 5.0), (4.0, 5.5), (4.0, 5.5))
    door = b.door(0, p.xw, p.span, p.thickness)
    b.wall(0, p.xw, p.span, (0, p.height), p.thickness, [door], "partition with a door")
    for name, count in (("east room", int(b.rng.integers(10, 17))), ("west room", int(b.rng.integers(3, 6)))):
        room = b.rooms[name]
        placed: list[tuple[np.ndarray, np.ndarray, float]] = []  # footprint box and top of each box
        for k in range(count):
            for _ in range(_TRIES):
                sx, sy, sz = b.uniform(0.3, 1.2), b.uniform(0.3, 1.2), b.uniform(0.3, 1.4)
                yaw = b.uniform(0.0, 90.0, 1.0)
                cy, sn = math.cos(math.radians(yaw)), math.sin(math.radians(yaw))
                hx, hy = (sx * cy + sy * sn) / 2, (sx * sn + sy * cy) / 2
                if placed and b.rng.random() < 0.25:  # on top of an earlier box
                    base = placed[int(b.rng.integers(len(placed)))]
                    centre = (base[0][:2] + base[1][:2]) / 2
                    x, y, z0 = _r(centre[0]), _r(centre[1]), base[2]
                    sx, sy = min(sx, 0.6), min(sy, 0.6)
                    hx, hy = (sx * cy + sy * sn) / 2, (sx * sn + sy * cy) / 2
                else:
                    x = b.uniform(room.low[0] + hx + 0.05, room.high[0] - hx - 0.05)
                    y = b.uniform(room.low[1] + hy + 0.05, room.high[1] - hy - 0.05)
                    z0 = 0.0
                lo, hi = np.array([x - hx, y - hy, z0]), np.array([x + hx, y + hy, z0 + sz])
                if z0 + sz < p.height - 0.9 and b._free(lo, hi, [], 0.05):
                    b.rotated_box((sx, sy, sz), (x, y, z0 + sz / 2), yaw, f"{name}: clutter box {k + 1}")
                    placed.append((lo, hi, _r(z0 + sz)))
                    break
    return "west room", "east room"


def _warehouse_shelves(b: _Builder) -> tuple[str, str]:
    """A warehouse hall of long shelf racks (some with a cross aisle) and an office beside it with a wide door."""
    e = EXTERIOR_WALL
    o, lx, ly, t, h = (
        b.uniform(3.0, 4.0),
        b.uniform(10.0, 13.0),
        b.uniform(8.0, 10.5),
        b.thickness(),
        b.ceiling(2.8, 3.0),
    )
    sx, sy = 2 * e + o + t + lx, 2 * e + ly
    b.shell(sx, sy, h)
    xw = e + o + t / 2
    door = b.door(0, xw, (e, sy - e), t, width=b.uniform(1.2, 2.0), height=b.uniform(2.1, 2.4))
    b.wall(0, xw, (e, sy - e), (0, h), t, [door], "office wall with a wide door")
    b.room("office", (e, e, 0), (xw - t / 2, sy - e, h))
    depth, tall, aisle, end = b.uniform(0.9, 1.2), b.uniform(2.1, 2.4), b.uniform(1.6, 2.2), b.uniform(1.5, 2.0)
    k = int((ly - aisle) // (depth + aisle))
    first = (ly - k * depth - (k - 1) * aisle) / 2
    x0, x1 = xw + t / 2 + end, sx - e - end
    for j in range(k):
        y = e + first + j * (depth + aisle)
        if b.rng.random() < 0.5:
            gap = b.uniform(x0 + 2.0, x1 - 3.4)
            b.box((x0, y, 0), (gap, y + depth, tall), f"rack {j + 1}, west part")
            b.box((gap + 1.4, y, 0), (x1, y + depth, tall), f"rack {j + 1}, east part")
        else:
            b.box((x0, y, 0), (x1, y + depth, tall), f"rack {j + 1}")
        b.room(f"aisle {j}", (x0, y - (first if j == 0 else aisle), 0), (x1, y, h))
    b.room(f"aisle {k}", (x0, e + first + k * depth + (k - 1) * aisle, 0), (x1, sy - e, h))
    return "office", f"aisle {int(b.rng.integers(k + 1))}"


def _stairwell_shaft(b: _Builder) -> tuple[str, str]:
    """Two floors joined by a straight stair under a hole in the slab between them; start downstairs, goal upstairs.

    Each floor has a room in the west and a stair hall in the east behind a wall with a door; a rail
    guards the hole upstairs on its west and south sides.
    """
    e = EXTERIOR_WALL
    a, c, ly, t = b.uniform(3.0, 4.0), b.uniform(2.8, 3.4), b.uniform(5.9, 6.5), b.thickness()
    h1, h2, slab = b.ceiling(2.6, 2.8), b.ceiling(2.6, 2.8), 0.25
    up = h1 + slab  # floor of the upper storey
    sx, sy, top = 2 * e + a + t + c, 2 * e + ly, up + h2
    b.shell(sx, sy, top)
    # the stair: solid steps along the east wall rising to the north
    width, run = 1.0, 0.28
    n = math.ceil(up / 0.185)
    rise, y0 = up / n, e + 0.2
    for k in range(1, n + 1):
        b.box((sx - e - width, y0 + (k - 1) * run, 0), (sx - e, y0 + k * run, k * rise), f"stair step {k}")
    hole_x, hole_y = (sx - e - b.uniform(2.0, min(2.4, c - 0.4)), (y0 + 4 * run, y0 + n * run))
    b.box((e, e, h1), (sx - e, hole_y[0], up), "slab between the floors, south of the hole")
    b.box((e, hole_y[1], h1), (sx - e, sy - e, up), "slab between the floors, north of the hole")
    b.box((e, hole_y[0], h1), (hole_x, hole_y[1], up), "slab between the floors, west of the hole")
    b.box((hole_x - 0.05, hole_y[0], up), (hole_x, hole_y[1], up + 1.0), "rail, west of the hole")
    b.box((hole_x - 0.05, hole_y[0] - 0.05, up), (sx - e, hole_y[0], up + 1.0), "rail, south of the hole")
    xw = e + a + t / 2
    for floor, ceiling, name in ((0.0, h1, "downstairs"), (up, top, "upstairs")):
        door = b.door(0, xw, (e, sy - e), t, floor=floor)
        b.wall(0, xw, (e, sy - e), (floor, ceiling), t, [door], f"{name}: wall with a door to the stair hall")
        b.room(f"{name} room", (e, e, floor), (xw - t / 2, sy - e, ceiling))
    return "downstairs room", "upstairs room"


def _mesh_room(b: _Builder) -> tuple[str, str]:
    """Four rooms in a 2 x 2 grid joined by three doors; floor, ceiling and walls are one open triangle mesh (STL)."""
    e = EXTERIOR_WALL
    a1, a2, d1, d2, t, h = (
        b.uniform(3.5, 5.0),
        b.uniform(3.5, 5.0),
        b.uniform(3.5, 5.0),
        b.uniform(3.5, 5.0),
        b.thickness(),
        b.ceiling(),
    )
    sx, sy = 2 * e + a1 + t + a2, 2 * e + d1 + t + d2
    b.shell(sx, sy, h)
    xm, ym = e + a1 + t / 2, e + d1 + t / 2
    south, north = (e, ym - t / 2), (ym + t / 2, sy - e)
    west, east = (e, xm - t / 2), (xm + t / 2, sx - e)
    missing = int(b.rng.integers(4))  # which of the four possible doors is left out
    doors_x = [b.door(0, xm, span, t) for i, span in enumerate((south, north)) if i != missing]
    b.wall(0, xm, (e, sy - e), (0, h), t, doors_x, "wall along y")
    for i, span in enumerate((west, east)):
        doors = [b.door(1, ym, span, t)] if i + 2 != missing else []
        b.wall(1, ym, span, (0, h), t, doors, "wall along x")
    b.room("south-west room", (e, e, 0), (xm - t / 2, ym - t / 2, h))
    b.room("north-east room", (xm + t / 2, ym + t / 2, 0), (sx - e, sy - e, h))
    return "south-west room", "north-east room"


def _closed_mesh_furniture(b: _Builder) -> tuple[str, str]:
    """Two rooms with a door; an L-shaped sofa and a round pedestal table, closed meshes (STL) placed with a yaw."""
    p = _pair(b, (4.0, 5.5), (4.0, 5.5), (4.0, 5.5))
    door = b.door(0, p.xw, p.span, p.thickness)
    b.wall(0, p.xw, p.span, (0, p.height), p.thickness, [door], "partition with a door")
    lw, lc = b.uniform(2.0, 2.4), b.uniform(1.5, 1.9)
    outline = np.array([(0, 0), (lw, 0), (lw, 0.9), (0.9, 0.9), (0.9, lc), (0, lc)], float)
    sofa = trimesh.creation.extrude_triangulation(outline, np.array([(3, 4, 5), (3, 5, 0), (3, 0, 1), (3, 1, 2)]), 0.8)
    sofa.apply_translation([-lw / 2, -lc / 2, 0])
    top = trimesh.creation.cylinder(radius=0.5, height=0.04, sections=32)
    top.apply_translation([0, 0, 0.73])
    stem = trimesh.creation.cylinder(radius=0.05, height=0.69, sections=16)
    stem.apply_translation([0, 0, 0.365])
    foot = trimesh.creation.cylinder(radius=0.3, height=0.02, sections=32)
    foot.apply_translation([0, 0, 0.01])
    table = trimesh.util.concatenate([top, stem, foot])
    assert isinstance(table, trimesh.Trimesh)
    for room_name, mesh, name in (("west room", sofa, "sofa"), ("east room", table, "table")):
        room = b.rooms[room_name]
        for _ in range(_TRIES):
            yaw = b.uniform(0.0, 360.0, 15.0) % 360.0
            corners = trimesh.bounds.corners(mesh.bounds)[:, :2]
            turned = corners @ np.array(
                [
                    [math.cos(math.radians(yaw)), math.sin(math.radians(yaw))],
                    [-math.sin(math.radians(yaw)), math.cos(math.radians(yaw))],
                ]
            )
            hx, hy = np.max(np.abs(turned), axis=0)
            if room.high[0] - room.low[0] < 2 * hx + 0.1 or room.high[1] - room.low[1] < 2 * hy + 0.1:
                continue
            x = b.uniform(room.low[0] + hx + 0.05, room.high[0] - hx - 0.05)
            y = b.uniform(room.low[1] + hy + 0.05, room.high[1] - hy - 0.05)
            if b._free(np.array([x - hx, y - hy, 0]), np.array([x + hx, y + hy, 0.8]), [], 0.05):
                break
        else:
            raise SceneError(f"{b.kind} (seed {b.seed}): no place for the {name} in the {room_name}")
        b.mesh(f"{b.kind}_{name}.stl", mesh, f"{room_name}: {name}, a closed mesh", (x, y, 0.0), yaw)
    return "west room", "east room"


_KINDS: dict[str, Callable[[_Builder], tuple[str, str]]] = {
    "two_rooms_door": _two_rooms_door,
    "corridor_rooms": _corridor_rooms,
    "l_corridor": _l_corridor,
    "office_cubicles": _office_cubicles,
    "furnished_home": _furnished_home,
    "stairwell_shaft": _stairwell_shaft,
    "half_open_door": _half_open_door,
    "inclined_window": _inclined_window,
    "clutter_room": _clutter_room,
    "warehouse_shelves": _warehouse_shelves,
    "door_and_window": _door_and_window,
    "three_rooms_chain": _three_rooms_chain,
    "mesh_room": _mesh_room,
    "closed_mesh_furniture": _closed_mesh_furniture,
}
_MESH_WALLS = ("mesh_room",)

BUILDING_KINDS: tuple[str, ...] = tuple(_KINDS)
"""Names of the kinds of building :func:`generate_building` draws."""


def _kind(kind: str) -> Callable[[_Builder], tuple[str, str]]:
    if kind not in _KINDS:
        raise OptionsError(f"building kind: expected one of {', '.join(BUILDING_KINDS)}, got {kind!r}")
    return _KINDS[kind]


def describe_kind(kind: str) -> str:
    """One-line description of a kind of building."""
    doc = _kind(kind).__doc__ or ""
    return doc.strip().splitlines()[0]


def generate_building(kind: str, seed: int = 0) -> Building:
    """Draw one building of a kind from a seed (the same kind and seed give the same text).

    Raises
    ------
    OptionsError
        Unknown kind, or a seed that is not an integer >= 0.
    SceneError
        No valid start and goal could be drawn (not seen for any kind and seed tried).
    """
    layout = _kind(kind)
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise OptionsError(f"building seed: expected an integer >= 0, got {seed!r}")
    b = _Builder(kind, int(seed), mesh_walls=kind in _MESH_WALLS)
    start_room, goal_room = layout(b)
    return b.finish(start_room, goal_room, describe_kind(kind))


def building_scene(kind: str, seed: int = 0) -> str:
    """The TOML text of a building scene; kinds with mesh files need :func:`write_building` to load."""
    return generate_building(kind, seed).text


def write_building(kind: str, seed: int, folder: str | Path) -> Path:
    """Write ``<kind>.toml`` (and its mesh files) into ``folder``, created if missing; the TOML path."""
    return generate_building(kind, seed).write(folder)
