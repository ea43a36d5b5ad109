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
:mod:`kat_ompl.collision` uses both, so collision and mesh describe the same
solid. A wall's mesh is the slab with its window cut out, triangulated here by
hand (trimesh boolean operations would need ``manifold3d``).
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import numbers
import tomllib
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any, ClassVar

import fcl
import numpy as np
import trimesh

from .collision import CollisionChecker
from .errors import DynamicsError, SceneError
from .files import write_atomic
from .model import QuadrotorModel
from .rotations import quat_mul, quat_to_matrix

__all__ = [
    "BoxObstacle",
    "MeshObstacle",
    "Obstacle",
    "Pose",
    "RobotGeometry",
    "Scene",
    "WallObstacle",
    "Window",
    "load_scene",
    "quaternion_from_rpy_deg",
]

_IDENTITY = (1.0, 0.0, 0.0, 0.0)
_EXPORT_TYPES = ("stl", "obj", "ply", "off")
_set = object.__setattr__  # assignment inside the frozen dataclasses' __post_init__


# ---------------------------------------------------------------------------
# Field validation
# ---------------------------------------------------------------------------


class _FieldError(SceneError):
    """A problem with one field; :meth:`Scene.from_dict` adds the file name in front."""

    def __init__(self, field: str, problem: str) -> None:
        super().__init__(f"{field}: {problem}")
        self.field = field
        self.problem = problem

    def within(self, prefix: str) -> _FieldError:
        """The same problem, with ``prefix.`` in front of the field name."""
        return _FieldError(f"{prefix}.{self.field}", self.problem)


def _show(value: Any) -> str:
    """Short text for a value in a message."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value:g}"
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _one_line(text: object) -> str:
    return " ".join(str(text).split())


def _number(field: str, value: Any, *, positive: bool = False) -> float:
    """A finite float (``> 0`` when ``positive``); booleans and strings are rejected."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise _FieldError(field, f"expected a number, got {_show(value)}")
    x = float(value)
    if not math.isfinite(x):
        raise _FieldError(field, f"must be a finite number, got {_show(value)}")
    if positive and x <= 0.0:
        raise _FieldError(field, f"must be > 0, got {_show(value)}")
    return x


def _vector(field: str, value: Any, n: int, *, positive: bool = False) -> np.ndarray:
    """A read-only (n,) float array of finite numbers."""
    if not isinstance(value, (list, tuple, np.ndarray)) or len(value) != n:
        raise _FieldError(field, f"expected a list of {n} numbers, got {_show(value)}")
    out = np.array([_number(f"{field}[{i}]", v, positive=positive) for i, v in enumerate(value)])
    out.flags.writeable = False
    return out


def _text(field: str, value: Any) -> str:
    if not isinstance(value, str) or not value.strip():
        raise _FieldError(field, f"expected a non-empty string, got {_show(value)}")
    return value


def _unit_quaternion(field: str, value: Any) -> np.ndarray:
    q = np.array(_vector(field, value, 4))
    norm = float(np.linalg.norm(q))
    if norm < 1e-9:
        raise _FieldError(field, f"must not be zero, got {_fmt(q)}")
    q /= norm
    q.flags.writeable = False
    return q


def _table(field: str, value: Any, required: Iterable[str], optional: Iterable[str]) -> dict[str, Any]:
    """Check that ``value`` is a table with all ``required`` keys and no others."""
    if not isinstance(value, Mapping):
        raise _FieldError(field or "scene", f"expected a table, got {_show(value)}")
    required, optional = tuple(required), tuple(optional)
    known = required + optional
    prefix = f"{field}." if field else ""
    for key in value:
        if key not in known:
            close = difflib.get_close_matches(str(key), known, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise _FieldError(f"{prefix}{key}", f"unknown field{hint}; known fields: {', '.join(known)}")
    for key in required:
        if key not in value:
            raise _FieldError(f"{prefix}{key}", "missing required field")
    return dict(value)


# ---------------------------------------------------------------------------
# Rotations and small geometry helpers
# ---------------------------------------------------------------------------


def quaternion_from_rpy_deg(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Unit quaternion ``[w, x, y, z]`` of ``R = Rz(yaw) Ry(pitch) Rx(roll)`` (angles in degrees)."""
    r, p, y = (math.radians(a) / 2.0 for a in (roll, pitch, yaw))
    qx = np.array([math.cos(r), math.sin(r), 0.0, 0.0])
    qy = np.array([math.cos(p), 0.0, math.sin(p), 0.0])
    qz = np.array([math.cos(y), 0.0, 0.0, math.sin(y)])
    return quat_mul(qz, quat_mul(qy, qx))


def _transform(quaternion: np.ndarray, position: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = quat_to_matrix(quaternion)
    out[:3, 3] = position
    return out


def _winding_number(triangles: np.ndarray, point: Iterable[float]) -> float:
    """Generalized winding number of a closed triangle soup (n, 3, 3) about ``point``.

    About 1 inside and 0 outside a closed, consistently oriented mesh (Van
    Oosterom and Strackee's solid angle of each triangle, summed).
    """
    d = triangles - np.asarray(point, dtype=float)
    a, b, c = d[:, 0], d[:, 1], d[:, 2]
    la, lb, lc = (np.linalg.norm(v, axis=1) for v in (a, b, c))
    det = np.einsum("ij,ij->i", a, np.cross(b, c))
    ab, bc, ca = (np.einsum("ij,ij->i", p, q) for p, q in ((a, b), (b, c), (c, a)))
    den = la * lb * lc + ab * lc + bc * la + ca * lb
    return float(np.arctan2(det, den).sum() / (2.0 * math.pi))


def _bvh(mesh: trimesh.Trimesh) -> fcl.BVHModel:
    model = fcl.BVHModel()
    model.beginModel(len(mesh.vertices), len(mesh.faces))
    model.addSubModel(np.asarray(mesh.vertices, dtype=float), np.asarray(mesh.faces, dtype=np.int64))
    model.endModel()
    return model


def _fmt(values: Iterable[float]) -> str:
    return "(" + ", ".join(f"{v:g}" for v in values) + ")"


# ---------------------------------------------------------------------------
# Poses and robot geometry
# ---------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True, eq=False)
class Pose:
    """A rigid pose.

    Attributes
    ----------
    position : (3,) float
        Position of the body origin in the world [m].
    quaternion : (4,) float
        Unit quaternion ``[w, x, y, z]`` rotating body to world (normalised on construction).
    """

    position: np.ndarray
    quaternion: np.ndarray = dataclasses.field(default_factory=lambda: np.array(_IDENTITY))

    def __post_init__(self) -> None:
        _set(self, "position", _vector("position", self.position, 3))
        _set(self, "quaternion", _unit_quaternion("quaternion", self.quaternion))

    @classmethod
    def hover(cls, position: Iterable[float], yaw_deg: float = 0.0) -> Pose:
        """Level pose (zero roll and pitch) at ``position`` turned by ``yaw_deg`` about world z."""
        yaw = math.radians(_number("yaw_deg", yaw_deg)) / 2.0
        return cls(position, np.array([math.cos(yaw), 0.0, 0.0, math.sin(yaw)]))

    @property
    def yaw_deg(self) -> float:
        """Yaw angle [deg] of the body x axis projected on the horizontal plane."""
        w, x, y, z = self.quaternion
        return math.degrees(math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))


@dataclasses.dataclass(frozen=True, eq=False)
class RobotGeometry:
    """Collision geometry of the robot, in the body frame.

    Give either ``box_size`` (full sizes along ``b1 b2 b3``, centred on the
    body origin) or ``source_mesh`` (a triangle mesh in body coordinates,
    multiplied by ``scale``).

    Attributes
    ----------
    box_size : (3,) float or None
        Full sizes of the collision box [m].
    source_mesh : trimesh.Trimesh or None
        Unscaled robot mesh, body coordinates [m / scale].
    scale : float
        Factor applied to ``source_mesh``.
    mesh_file : Path or None
        File the mesh came from (for messages and summaries).
    """

    box_size: np.ndarray | None = None
    source_mesh: trimesh.Trimesh | None = dataclasses.field(default=None, repr=False)
    scale: float = 1.0
    mesh_file: Path | None = None
    _mesh: trimesh.Trimesh = dataclasses.field(init=False, repr=False)
    _triangles: np.ndarray | None = dataclasses.field(init=False, repr=False)

    def __post_init__(self) -> None:
        if (self.box_size is None) == (self.source_mesh is None):
            raise _FieldError("robot", 'give either box = [l, w, h] or mesh = "file", not both or neither')
        if self.box_size is not None:
            size = _vector("box", self.box_size, 3, positive=True)
            _set(self, "box_size", size)
            mesh = trimesh.creation.box(extents=size)
        else:
            scale = _number("scale", self.scale, positive=True)
            _set(self, "scale", scale)
            mesh = self.source_mesh.copy()
            mesh.apply_scale(scale)
        _set(self, "_mesh", mesh)
        solid_mesh = self.box_size is None and mesh.is_watertight
        _set(self, "_triangles", np.array(mesh.triangles) if solid_mesh else None)

    @property
    def is_solid(self) -> bool:
        """True for a box or a closed (watertight) mesh; an open mesh is only a surface."""
        return self.box_size is not None or self._triangles is not None

    @property
    def bounding_radius(self) -> float:
        """Radius of the smallest body-centred sphere holding the robot [m]."""
        return float(np.linalg.norm(self._mesh.vertices, axis=1).max())

    def mesh(self) -> trimesh.Trimesh:
        """The robot as a triangle mesh in the body frame (a copy)."""
        return self._mesh.copy()

    def fcl_geometry(self) -> fcl.BVHModel:
        """FCL geometry of the robot: a BVH of :meth:`mesh`, also for a box.

        python-fcl's ``distance`` between ``fcl.Box`` shapes goes through
        libccd's GJK and is wrong by up to tens of centimetres in some aligned
        configurations (FCL issue #508; python-fcl cannot select the other GJK
        solver for distances), while BVH-to-BVH distances use exact
        triangle-triangle computations.
        """
        return _bvh(self._mesh)

    def contains(self, x: float, y: float, z: float) -> bool:
        """Whether the body-frame point ``(x, y, z)`` is inside the robot (False for an open mesh)."""
        if self.box_size is not None:
            lx, ly, lz = self.box_size
            return abs(x) <= lx / 2 and abs(y) <= ly / 2 and abs(z) <= lz / 2
        return self._triangles is not None and _winding_number(self._triangles, (x, y, z)) > 0.5

    def describe(self) -> str:
        """One-line summary, e.g. ``box 0.5 x 0.5 x 0.12 m``."""
        if self.box_size is not None:
            return "box " + " x ".join(f"{v:g}" for v in self.box_size) + " m"
        name = self.mesh_file.name if self.mesh_file else "mesh"
        ext = " x ".join(f"{v:.3g}" for v in self._mesh.extents)
        return f"mesh {name} (scale {self.scale:g}, {len(self._mesh.faces)} triangles, extents {ext} m)"


# ---------------------------------------------------------------------------
# Obstacles
# ---------------------------------------------------------------------------


class _Solid:
    """Shared part of the obstacle types: a cached world-frame mesh."""

    kind: ClassVar[str]
    _mesh: trimesh.Trimesh

    def mesh(self) -> trimesh.Trimesh:
        """The obstacle as a closed triangle mesh in the world frame (a copy)."""
        return self._mesh.copy()

    @property
    def bounds(self) -> np.ndarray:
        """(2, 3) float: axis-aligned bounding box ``[low, high]`` in the world [m]."""
        return np.array(self._mesh.bounds)

    def fcl_object(self) -> fcl.CollisionObject:
        """FCL collision object: a BVH of :meth:`mesh` at the identity transform (see :meth:`contains`)."""
        return fcl.CollisionObject(_bvh(self._mesh))


@dataclasses.dataclass(frozen=True, eq=False)
class BoxObstacle(_Solid):
    """A box.

    Attributes
    ----------
    size : (3,) float
        Full sizes along the box's own axes [m].
    position : (3,) float
        Centre in the world [m].
    quaternion : (4,) float
        Orientation ``[w, x, y, z]`` (box to world).
    """

    kind: ClassVar[str] = "box"
    size: np.ndarray
    position: np.ndarray
    quaternion: np.ndarray = dataclasses.field(default_factory=lambda: np.array(_IDENTITY))
    _mesh: trimesh.Trimesh = dataclasses.field(init=False, repr=False)
    _frame: tuple[float, ...] = dataclasses.field(init=False, repr=False)

    def __post_init__(self) -> None:
        _set(self, "size", _vector("size", self.size, 3, positive=True))
        _set(self, "position", _vector("position", self.position, 3))
        _set(self, "quaternion", _unit_quaternion("quaternion", self.quaternion))
        transform = _transform(self.quaternion, self.position)
        _set(self, "_mesh", trimesh.creation.box(extents=self.size, transform=transform))
        frame = (*self.position, *transform[:3, :3].T.ravel(), *(self.size / 2))
        _set(self, "_frame", tuple(float(v) for v in frame))

    def contains(self, x: float, y: float, z: float) -> bool:
        """Whether the world point ``(x, y, z)`` is inside the box (boundary included)."""
        px, py, pz, r00, r01, r02, r10, r11, r12, r20, r21, r22, hx, hy, hz = self._frame
        dx, dy, dz = x - px, y - py, z - pz
        return (
            abs(r00 * dx + r01 * dy + r02 * dz) <= hx
            and abs(r10 * dx + r11 * dy + r12 * dz) <= hy
            and abs(r20 * dx + r21 * dy + r22 * dz) <= hz
        )

    def describe(self) -> str:
        """One-line summary."""
        return f"box {' x '.join(f'{v:g}' for v in self.size)} m at {_fmt(self.position)}"


@dataclasses.dataclass(frozen=True, eq=False)
class MeshObstacle(_Solid):
    """A triangle mesh placed in the world.

    A closed (watertight) mesh is a solid: a robot entirely inside it is in
    collision. An open mesh is only a surface, and a robot enclosed by it
    without touching it is not reported.

    Attributes
    ----------
    source_mesh : trimesh.Trimesh
        The mesh in its own coordinates, before scaling.
    position : (3,) float
        Translation applied after scaling and rotation [m].
    quaternion : (4,) float
        Rotation ``[w, x, y, z]`` applied after scaling.
    scale : float
        Uniform scale factor.
    file : Path or None
        File the mesh came from.
    """

    kind: ClassVar[str] = "mesh"
    source_mesh: trimesh.Trimesh = dataclasses.field(repr=False)
    position: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3))
    quaternion: np.ndarray = dataclasses.field(default_factory=lambda: np.array(_IDENTITY))
    scale: float = 1.0
    file: Path | None = None
    _mesh: trimesh.Trimesh = dataclasses.field(init=False, repr=False)
    _triangles: np.ndarray | None = dataclasses.field(init=False, repr=False)

    def __post_init__(self) -> None:
        _set(self, "position", _vector("position", self.position, 3))
        _set(self, "quaternion", _unit_quaternion("quaternion", self.quaternion))
        _set(self, "scale", _number("scale", self.scale, positive=True))
        if len(self.source_mesh.faces) == 0:
            raise _FieldError("file", "the mesh has no triangles")
        mesh = self.source_mesh.copy()
        mesh.apply_scale(self.scale)
        mesh.apply_transform(_transform(self.quaternion, self.position))
        _set(self, "_mesh", mesh)
        _set(self, "_triangles", np.array(mesh.triangles) if mesh.is_watertight else None)

    @property
    def is_solid(self) -> bool:
        """True when the mesh is watertight, so that it encloses a volume."""
        return self._triangles is not None

    def contains(self, x: float, y: float, z: float) -> bool:
        """Whether the world point is inside the mesh (winding number; always False for an open mesh)."""
        return self._triangles is not None and _winding_number(self._triangles, (x, y, z)) > 0.5

    def describe(self) -> str:
        """One-line summary."""
        name = self.file.name if self.file else "mesh"
        solid = "closed" if self.is_solid else "open"
        return (
            f"mesh {name} ({len(self._mesh.faces)} triangles, {solid}) at {_fmt(self.position)}, "
            f"scale {self.scale:g}"
        )


@dataclasses.dataclass(frozen=True, eq=False)
class Window:
    """The window of a wall, in world coordinates.

    Attributes
    ----------
    center : (3,) float
        Centre of the window (mid-plane of the slab) [m].
    normal : (3,) float
        Unit normal of the wall.
    long_axis, short_axis : (3,) float
        Unit vectors along the window's width and height;
        ``long_axis x short_axis = normal``.
    width, height : float
        Lengths along the long and short axes [m].
    angle_deg : float
        Inclination of the long axis from the wall's horizontal axis, right-handed about the normal [deg].
    thickness : float
        Thickness of the wall, i.e. depth of the window [m].
    """

    center: np.ndarray
    normal: np.ndarray
    long_axis: np.ndarray
    short_axis: np.ndarray
    width: float
    height: float
    angle_deg: float
    thickness: float


@dataclasses.dataclass(frozen=True, eq=False)
class WallObstacle(_Solid):
    """A rectangular slab with one rectangular window through it.

    The in-plane axes are ``u = normalize(z x normal)`` (horizontal) and
    ``v = normal x u`` ("up"); for ``normal = +x`` they are ``+y`` and ``+z``.
    The window's long axis is ``cos(a) u + sin(a) v`` with ``a`` = ``window_angle_deg``.

    Attributes
    ----------
    position : (3,) float
        Centre of the slab [m].
    size : (2,) float
        Extent of the slab along ``u`` and ``v`` [m].
    thickness : float
        Extent along the normal [m].
    window_width, window_height : float
        Window lengths along its long and short axes [m].
    window_angle_deg : float
        Inclination of the window's long axis [deg].
    normal : (3,) float
        Slab normal (normalised on construction; must not be vertical).
    window_offset : (2,) float
        Window centre relative to the slab centre, along ``u`` and ``v`` [m].
    """

    kind: ClassVar[str] = "wall"
    position: np.ndarray
    size: np.ndarray
    thickness: float
    window_width: float
    window_height: float
    window_angle_deg: float
    normal: np.ndarray = dataclasses.field(default_factory=lambda: np.array([1.0, 0.0, 0.0]))
    window_offset: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(2))
    _axes: tuple[np.ndarray, np.ndarray] = dataclasses.field(init=False, repr=False)
    _mesh: trimesh.Trimesh = dataclasses.field(init=False, repr=False)
    _frame: tuple[float, ...] = dataclasses.field(init=False, repr=False)

    def __post_init__(self) -> None:
        _set(self, "position", _vector("position", self.position, 3))
        _set(self, "size", _vector("size", self.size, 2, positive=True))
        _set(self, "thickness", _number("thickness", self.thickness, positive=True))
        _set(self, "window_width", _number("window.width", self.window_width, positive=True))
        _set(self, "window_height", _number("window.height", self.window_height, positive=True))
        _set(self, "window_angle_deg", _number("window.angle_deg", self.window_angle_deg))
        _set(self, "window_offset", _vector("window.offset", self.window_offset, 2))
        n = np.array(_vector("normal", self.normal, 3))
        if np.linalg.norm(n) < 1e-9:
            raise _FieldError("normal", "must not be zero")
        n /= np.linalg.norm(n)
        u = np.cross([0.0, 0.0, 1.0], n)
        if np.linalg.norm(u) < 1e-6:
            raise _FieldError(
                "normal", f"must not be vertical (the wall's horizontal axis is undefined), got {_fmt(self.normal)}"
            )
        u /= np.linalg.norm(u)
        v = np.cross(n, u)
        for vec in (n, u, v):
            vec.flags.writeable = False
        _set(self, "normal", n)
        _set(self, "_axes", (u, v))
        self._check_window_fits()
        _set(self, "_mesh", self._build_mesh())
        a = math.radians(self.window_angle_deg)
        frame = (*self.position, *n, *u, *v, self.thickness / 2, *(self.size / 2), *self.window_offset,
                 math.cos(a), math.sin(a), self.window_width / 2, self.window_height / 2)
        _set(self, "_frame", tuple(float(x) for x in frame))

    @property
    def u_axis(self) -> np.ndarray:
        """(3,) float: the wall's in-plane horizontal unit axis."""
        return self._axes[0]

    @property
    def v_axis(self) -> np.ndarray:
        """(3,) float: the wall's in-plane "up" unit axis."""
        return self._axes[1]

    @property
    def window(self) -> Window:
        """The window in world coordinates."""
        u, v = self._axes
        a = math.radians(self.window_angle_deg)
        long_axis = math.cos(a) * u + math.sin(a) * v
        short_axis = np.cross(self.normal, long_axis)
        ox, oy = self.window_offset
        return Window(
            center=self.position + ox * u + oy * v,
            normal=self.normal.copy(),
            long_axis=long_axis,
            short_axis=short_axis,
            width=self.window_width,
            height=self.window_height,
            angle_deg=self.window_angle_deg,
            thickness=self.thickness,
        )

    def _window_corners(self) -> np.ndarray:
        """(4, 2) float: window corners in slab coordinates (u, v), counter-clockwise."""
        a = math.radians(self.window_angle_deg)
        ea = np.array([math.cos(a), math.sin(a)])
        es = np.array([-math.sin(a), math.cos(a)])
        hw, hh = self.window_width / 2, self.window_height / 2
        signs = ((-1, -1), (1, -1), (1, 1), (-1, 1))
        return np.array([self.window_offset + i * hw * ea + j * hh * es for i, j in signs])

    def _check_window_fits(self) -> None:
        half = self.size / 2
        tol = 1e-9 * float(half.max())
        corners = self._window_corners()
        if np.any(np.abs(corners) >= half - tol):
            worst = corners[np.argmax(np.max(np.abs(corners) / half, axis=1))]
            raise _FieldError(
                "window",
                f"the {self.window_width:g} x {self.window_height:g} m window at {self.window_angle_deg:g} deg "
                f"(offset {_fmt(self.window_offset)}) does not fit inside the "
                f"{self.size[0]:g} x {self.size[1]:g} m wall: "
                f"its corner at (u, v) = {_fmt(np.round(worst, 4))} m is on or outside the edge",
            )

    def _build_mesh(self) -> trimesh.Trimesh:
        """Closed mesh of the slab minus the window, 32 triangles.

        Each face is the annulus between the slab rectangle and the window,
        triangulated with 8 triangles by merging the two polygons' edges in
        the order of their outward normals (as for a Minkowski sum): every
        edge of one polygon makes a triangle with the vertex of the other that
        is extreme along that edge's normal, which keeps the triangle off the
        window and inside the slab. Side quads close the outer and window
        edges.
        """
        hu, hv = self.size / 2
        outer = np.array([(-hu, -hv), (hu, -hv), (hu, hv), (-hu, hv)])
        hole = self._window_corners()
        points = np.vstack([outer, hole])  # 0..3 outer, 4..7 window, both counter-clockwise

        def normal_angles(poly: np.ndarray) -> np.ndarray:
            e = np.roll(poly, -1, axis=0) - poly
            return np.arctan2(-e[:, 0], e[:, 1]) % (2.0 * math.pi)

        events = sorted([(a, 0, i) for i, a in enumerate(normal_angles(outer))]
                        + [(a, 1, j) for j, a in enumerate(normal_angles(hole))])
        o = next(i for _, kind, i in events if kind == 0)
        h = next(j for _, kind, j in events if kind == 1)
        annulus = []
        for _, kind, i in events:
            if kind == 0:  # outer edge i -> i+1 with the current window vertex
                annulus.append((i, (i + 1) % 4, 4 + h))
                o = (i + 1) % 4
            else:  # window edge i -> i+1 with the current outer vertex
                annulus.append((4 + (i + 1) % 4, 4 + i, o))
                h = (i + 1) % 4
        u, v = self._axes
        half_t = self.thickness / 2 * self.normal
        mid = self.position + points[:, :1] * u + points[:, 1:] * v
        vertices = np.vstack([mid + half_t, mid - half_t])  # front (+normal) 0..7, back 8..15
        faces = annulus + [(8 + a, 8 + c, 8 + b) for a, b, c in annulus]
        # boundary edges with the solid on their left: outer counter-clockwise, window clockwise
        boundary = [(i, (i + 1) % 4) for i in range(4)] + [(4 + (j + 1) % 4, 4 + j) for j in range(4)]
        for i, k in boundary:
            faces += [(i, 8 + i, 8 + k), (i, 8 + k, k)]
        return trimesh.Trimesh(vertices, np.array(faces), process=False)

    def contains(self, x: float, y: float, z: float) -> bool:
        """Whether the world point is inside the slab and not in the window (boundary included)."""
        (cx, cy, cz, nx, ny, nz, ux, uy, uz, vx, vy, vz, ht, hu, hv, ox, oy, ca, sa, hw, hh) = self._frame
        dx, dy, dz = x - cx, y - cy, z - cz
        if abs(nx * dx + ny * dy + nz * dz) > ht:
            return False
        pu = ux * dx + uy * dy + uz * dz
        pv = vx * dx + vy * dy + vz * dz
        if abs(pu) > hu or abs(pv) > hv:
            return False
        pu -= ox
        pv -= oy
        return abs(ca * pu + sa * pv) >= hw or abs(-sa * pu + ca * pv) >= hh

    def describe(self) -> str:
        """One-line summary."""
        w, h = self.size
        return (
            f"wall {w:g} x {h:g} x {self.thickness:g} m at {_fmt(self.position)}, normal {_fmt(self.normal)}, "
            f"window {self.window_width:g} x {self.window_height:g} m at {self.window_angle_deg:g} deg, "
            f"offset {_fmt(self.window_offset)}"
        )


Obstacle = BoxObstacle | MeshObstacle | WallObstacle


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
                raise _FieldError(
                    f"{label}.position", f"{_fmt(p)} is outside the bounds {_fmt(low)} .. {_fmt(high)}"
                )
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
        return trimesh.util.concatenate([ob.mesh() for ob in self.obstacles])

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
        if ext not in _EXPORT_TYPES:
            raise SceneError(f"{path}: cannot export: unknown mesh format {path.suffix!r}; use one of "
                             + ", ".join("." + e for e in _EXPORT_TYPES))
        if not self.obstacles:
            raise SceneError(f"{path}: cannot export: scene {self.name!r} has no obstacles")
        folder = path.parent
        if not folder.is_dir():
            raise SceneError(f"{path}: cannot export: folder {folder} does not exist")
        data = self.mesh().export(file_type=ext)
        if isinstance(data, str):
            data = data.encode()
        try:
            write_atomic(path, data)
        except OSError as exc:
            raise SceneError(f"{path}: cannot export: {exc.strerror or exc}") from None
        return path

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], path: str | Path | None = None) -> Scene:
        """Build and validate a scene from the parsed contents of a scene file.

        Parameters
        ----------
        data : dict
            As ``tomllib`` returns it (see ``docs/scenes.md``).
        path : str or Path, optional
            The scene file: names it in messages (``<scene>`` without it),
            gives the default name, and is the folder mesh paths are relative
            to (the current folder without it).

        Raises
        ------
        SceneError
            One line: ``<file>: <field>: <problem>``.
        """
        label = str(path) if path is not None else "<scene>"
        file = Path(path) if path is not None else None
        try:
            return _build(data, file)
        except _FieldError as exc:
            raise SceneError(f"{label}: {exc.field}: {exc.problem}") from None
        except DynamicsError as exc:
            raise SceneError(f"{label}: {exc}") from None


def load_scene(path: str | Path) -> Scene:
    """Read and validate a TOML scene file.

    Raises
    ------
    SceneError
        One line naming the file and the field (or the TOML line), e.g.
        ``scenes/x.toml: obstacles[1].window.width: must be > 0, got -1``.
    """
    try:
        with open(path, "rb") as f:
            data = tomllib.load(f)
    except OSError as exc:
        raise SceneError(f"{path}: cannot read scene file: {exc.strerror or exc}") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise SceneError(f"{path}: invalid TOML: {_one_line(exc)}") from None
    return Scene.from_dict(data, path)


# ---------------------------------------------------------------------------
# Reading the tables of a scene file
# ---------------------------------------------------------------------------


def _build(data: Mapping[str, Any], file: Path | None) -> Scene:
    base = file.parent if file is not None else Path()
    top = _table("", data, ("bounds", "robot", "start", "goal"), ("name", "model", "obstacles"))
    name = top.get("name", file.stem if file is not None else "scene")
    bounds = _table("bounds", top["bounds"], ("low", "high"), ("max_speed", "max_angular_speed"))
    robot = _read_robot(_table("robot", top["robot"], (), ("box", "mesh", "scale")), base)
    model = _read_model(top.get("model", {}))
    start_t = _table("start", top["start"], ("position",), ("yaw_deg",))
    goal_t = _table("goal", top["goal"], ("position",), ("yaw_deg", "tolerance"))
    raw = top.get("obstacles", [])
    if not isinstance(raw, list):
        raise _FieldError("obstacles", f"expected an array of tables ([[obstacles]]), got {_show(raw)}")
    obstacles = []
    for i, item in enumerate(raw):
        try:
            obstacles.append(_read_obstacle(item, base))
        except _FieldError as exc:
            raise exc.within(f"obstacles[{i}]") from None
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


def _read_robot(table: dict[str, Any], base: Path) -> RobotGeometry:
    if ("box" in table) == ("mesh" in table):
        raise _FieldError("robot", 'give either box = [l, w, h] or mesh = "file", not both or neither')
    if "scale" in table and "mesh" not in table:
        raise _FieldError("robot.scale", "only applies to a mesh robot")
    try:
        if "mesh" in table:
            mesh, file = _load_mesh("mesh", table["mesh"], base)
            return RobotGeometry(source_mesh=mesh, scale=table.get("scale", 1.0), mesh_file=file)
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


def _read_obstacle(item: Any, base: Path) -> Obstacle:
    if not isinstance(item, Mapping):
        raise _FieldError("type", f"expected a table with a type, got {_show(item)}")
    kinds = ("box", "mesh", "wall")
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
        t = _table("", item, ("type", "file"), ("position", "scale") + pose_keys)
        mesh, file = _load_mesh("file", t["file"], base)
        return MeshObstacle(
            source_mesh=mesh,
            position=t.get("position", (0.0, 0.0, 0.0)),
            quaternion=_read_orientation(t),
            scale=t.get("scale", 1.0),
            file=file,
        )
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


def _load_mesh(field: str, value: Any, base: Path) -> tuple[trimesh.Trimesh, Path]:
    file = base / _text(field, value)
    if not file.is_file():
        raise _FieldError(field, f"mesh file not found: {file}")
    try:
        mesh = trimesh.load(file, force="mesh")
    except Exception as exc:  # noqa: BLE001 - trimesh raises many types for unreadable files
        raise _FieldError(field, f"cannot load mesh {file}: {_one_line(exc)}") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise _FieldError(field, f"{file} is not a mesh (no triangles read)")
    return mesh, file
