"""Obstacles: boxes, triangle meshes, walls with one window and voxel maps, each with a mesh and an exact point test.

A wall's mesh is the slab with its window cut out, triangulated here by hand (trimesh boolean
operations would need ``manifold3d``). A voxel map (:class:`VoxelObstacle`: an OctoMap's occupied
leaves, a point cloud's occupied voxels) is one obstacle made of many axis-aligned boxes, kept as
arrays: the collision checker tests each box as a solid of its own.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import ClassVar

import fcl
import numpy as np
import trimesh

from ..dynamics.rotations import quat_to_matrix
from .fields import (
    _FieldError,
    _fmt,
    _number,
    _set,
    _unit_quaternion,
    _vector,
)
from .geometry import (
    _IDENTITY,
    _bvh,
    _transform,
)
from .inside import SolidTest

__all__ = ["BoxObstacle", "MeshObstacle", "VoxelObstacle", "WallObstacle", "Window"]

_BOX_TEMPLATE = trimesh.creation.box()
_BOX_CORNERS = np.array(_BOX_TEMPLATE.vertices)
"""(8, 3) float: the corners of trimesh's unit box centred on the origin, in its order."""
_BOX_FACES = np.array(_BOX_TEMPLATE.faces, dtype=np.int64)
_BOX_FACES.flags.writeable = False
_IDENTITY_ARRAY = np.array(_IDENTITY)
_IDENTITY_ARRAY.flags.writeable = False


def _axis_aligned_geometry(sizes: np.ndarray, positions: np.ndarray) -> tuple[np.ndarray, list[tuple[float, ...]]]:
    """Vertices and point-test frames of ``n`` axis-aligned boxes.

    Parameters
    ----------
    sizes, positions : (n, 3) float
        Full sizes and centres [m].

    Returns
    -------
    vertices : (n, 8, 3) float, read-only
        The corners ``trimesh.creation.box(extents=size, transform=transform)`` has, bit for bit (tested) [m].
    frames : list of tuple
        ``BoxObstacle._frame`` of each box: centre, rotation rows, half sizes.
    """
    corners = _BOX_CORNERS * sizes[:, None, :]
    # trimesh leaves out a translation within 1e-8 of zero (transform_points' identity test)
    at_origin = np.abs(positions).max(axis=1) < 1e-8
    np.add(corners, positions[:, None, :], out=corners, where=~at_origin[:, None, None])
    corners.flags.writeable = False
    axes = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)  # shared by every frame: 9 floats fewer a box
    return corners, [(*p, *axes, *h) for p, h in zip(positions.tolist(), (sizes / 2).tolist(), strict=True)]


class _Solid:
    """Shared part of the obstacle types: a world-frame mesh, its vertices and faces, and its FCL object.

    Boxes keep only their 8 vertices and build the trimesh mesh on first use, so that a scene of
    many boxes loads without building a mesh object per box.
    """

    kind: ClassVar[str]
    _vertices: np.ndarray
    _faces: np.ndarray

    def _trimesh(self) -> trimesh.Trimesh:
        mesh: trimesh.Trimesh = self.__dict__["_mesh_cache"]
        return mesh

    def mesh(self) -> trimesh.Trimesh:
        """The obstacle as a closed triangle mesh in the world frame (a copy)."""
        return self._trimesh().copy()

    @property
    def vertices(self) -> np.ndarray:
        """(n, 3) float, read-only: the vertices of :meth:`mesh`, world frame [m]."""
        return self._vertices

    @property
    def bounds(self) -> np.ndarray:
        """(2, 3) float: axis-aligned bounding box ``[low, high]`` in the world [m]."""
        return np.array([self._vertices.min(axis=0), self._vertices.max(axis=0)])

    def fcl_object(self) -> fcl.CollisionObject:
        """FCL collision object: a BVH of :meth:`mesh` at the identity transform (see :meth:`contains`)."""
        return fcl.CollisionObject(_bvh(self._vertices, self._faces))

    def _keep_mesh(self, mesh: trimesh.Trimesh) -> None:
        """Cache ``mesh`` and take the vertices and faces from it (meshes and walls)."""
        _set(self, "_mesh_cache", mesh)
        vertices = np.array(mesh.vertices, dtype=float)
        vertices.flags.writeable = False
        _set(self, "_vertices", vertices)
        _set(self, "_faces", np.asarray(mesh.faces, dtype=np.int64))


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
    _vertices: np.ndarray = dataclasses.field(init=False, repr=False)
    _faces: np.ndarray = dataclasses.field(init=False, repr=False)
    _frame: tuple[float, ...] = dataclasses.field(init=False, repr=False)

    def __post_init__(self) -> None:
        _set(self, "size", _vector("size", self.size, 3, positive=True))
        _set(self, "position", _vector("position", self.position, 3))
        _set(self, "quaternion", _unit_quaternion("quaternion", self.quaternion))
        if self.quaternion.tolist() == [1.0, 0.0, 0.0, 0.0]:  # axis-aligned, the common case: no matrix product
            vertices, frames = _axis_aligned_geometry(self.size[None], self.position[None])
            _set(self, "_vertices", vertices[0])
            _set(self, "_frame", frames[0])
        else:
            # the vertices trimesh.creation.box(extents=size, transform=transform) has, bit for bit (tested)
            transform = _transform(self.quaternion, self.position)
            vertices = trimesh.transformations.transform_points(_BOX_CORNERS * self.size, transform)
            vertices.flags.writeable = False
            frame = (*self.position.tolist(), *transform[:3, :3].T.ravel().tolist(), *(self.size / 2).tolist())
            _set(self, "_vertices", vertices)
            _set(self, "_frame", frame)
        _set(self, "_faces", _BOX_FACES)

    @classmethod
    def axis_aligned(cls, sizes: np.ndarray, positions: np.ndarray) -> list[BoxObstacle]:
        """Axis-aligned boxes built in bulk: equal to ``BoxObstacle(size, position)`` row by row, only faster.

        For scenes of many boxes: a few microseconds a box instead of about 15.

        Parameters
        ----------
        sizes : (n, 3) float
            Full sizes, finite and > 0 [m].
        positions : (n, 3) float
            Centres, finite [m].

        Raises
        ------
        ValueError
            The shapes differ or are not ``(n, 3)``, a value is not finite, or a size is not > 0.
        """
        sizes = np.array(sizes, dtype=float)
        positions = np.array(positions, dtype=float)
        if sizes.ndim != 2 or sizes.shape[1:] != (3,) or positions.shape != sizes.shape:
            raise ValueError(f"expected sizes and positions of shape (n, 3), got {sizes.shape} and {positions.shape}")
        if not (np.isfinite(sizes).all() and np.isfinite(positions).all() and (sizes > 0).all()):
            raise ValueError("sizes and positions must be finite and sizes > 0")
        for array in (sizes, positions):
            array.flags.writeable = False
        vertices, frames = _axis_aligned_geometry(sizes, positions)
        boxes = []
        for size, position, corners, frame in zip(sizes, positions, vertices, frames, strict=True):
            box = object.__new__(cls)
            box.__dict__.update(
                size=size,
                position=position,
                quaternion=_IDENTITY_ARRAY,
                _vertices=corners,
                _faces=_BOX_FACES,
                _frame=frame,
            )
            boxes.append(box)
        return boxes

    def _trimesh(self) -> trimesh.Trimesh:
        mesh: trimesh.Trimesh | None = self.__dict__.get("_mesh_cache")
        if mesh is None:  # built on first use
            mesh = trimesh.creation.box(extents=self.size, transform=_transform(self.quaternion, self.position))
            _set(self, "_mesh_cache", mesh)
        return mesh

    def contains(self, x: float, y: float, z: float) -> bool:
        """Whether the world point ``(x, y, z)`` is inside the box (boundary included)."""
        px, py, pz, r00, r01, r02, r10, r11, r12, r20, r21, r22, hx, hy, hz = self._frame
        dx, dy, dz = x - px, y - py, z - pz
        return (
            abs(r00 * dx + r01 * dy + r02 * dz) <= hx
            and abs(r10 * dx + r11 * dy + r12 * dz) <= hy
            and abs(r20 * dx + r21 * dy + r22 * dz) <= hz
        )

    def distance(self, x: float, y: float, z: float) -> float:
        """Distance [m] from the world point ``(x, y, z)`` to the box (0 inside it), in closed form."""
        px, py, pz, r00, r01, r02, r10, r11, r12, r20, r21, r22, hx, hy, hz = self._frame
        dx, dy, dz = x - px, y - py, z - pz
        du = abs(r00 * dx + r01 * dy + r02 * dz) - hx
        dv = abs(r10 * dx + r11 * dy + r12 * dz) - hy
        dw = abs(r20 * dx + r21 * dy + r22 * dz) - hz
        du, dv, dw = max(du, 0.0), max(dv, 0.0), max(dw, 0.0)
        return math.sqrt(du * du + dv * dv + dw * dw)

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
    _vertices: np.ndarray = dataclasses.field(init=False, repr=False)
    _faces: np.ndarray = dataclasses.field(init=False, repr=False)
    _inside: SolidTest | None = dataclasses.field(init=False, repr=False)
    _box: tuple[float, ...] = dataclasses.field(init=False, repr=False)

    def __post_init__(self) -> None:
        _set(self, "position", _vector("position", self.position, 3))
        _set(self, "quaternion", _unit_quaternion("quaternion", self.quaternion))
        _set(self, "scale", _number("scale", self.scale, positive=True))
        if len(self.source_mesh.faces) == 0:
            raise _FieldError("file", "the mesh has no triangles")
        mesh = self.source_mesh.copy()
        mesh.apply_scale(self.scale)
        mesh.apply_transform(_transform(self.quaternion, self.position))
        self._keep_mesh(mesh)
        _set(self, "_inside", SolidTest.of(mesh))
        _set(self, "_box", tuple(self.bounds.ravel().tolist()))

    @property
    def is_solid(self) -> bool:
        """True when the mesh is watertight, so that it encloses a volume."""
        return self._inside is not None

    def contains(self, x: float, y: float, z: float) -> bool:
        """Whether the world point is inside the mesh (its winding number above 0.5; always False for an open mesh).

        Answered by :class:`~kat_ompl.world.inside.SolidTest`: the crossings of a vertical ray, the
        winding number itself only for a point on or next to the surface.
        """
        lx, ly, lz, hx, hy, hz = self._box
        if x < lx or x > hx or y < ly or y > hy or z < lz or z > hz:
            return False  # outside the bounding box
        return self._inside is not None and self._inside(x, y, z)

    def describe(self) -> str:
        """One-line summary."""
        name = self.file.name if self.file else "mesh"
        solid = "closed" if self.is_solid else "open"
        return f"mesh {name} ({len(self._faces)} triangles, {solid}) at {_fmt(self.position)}, scale {self.scale:g}"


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
    _vertices: np.ndarray = dataclasses.field(init=False, repr=False)
    _faces: np.ndarray = dataclasses.field(init=False, repr=False)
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
        self._keep_mesh(self._build_mesh())
        a = math.radians(self.window_angle_deg)
        frame = (
            *self.position,
            *n,
            *u,
            *v,
            self.thickness / 2,
            *(self.size / 2),
            *self.window_offset,
            math.cos(a),
            math.sin(a),
            self.window_width / 2,
            self.window_height / 2,
        )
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

        events = sorted(
            [(a, 0, i) for i, a in enumerate(normal_angles(outer))]
            + [(a, 1, j) for j, a in enumerate(normal_angles(hole))]
        )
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


_BOX_DIRECTIONS = np.rint(_BOX_TEMPLATE.face_normals).astype(np.int64)
"""(12, 3) int: the outward axis of each triangle of :data:`_BOX_FACES` (two triangles per side of the box)."""


@dataclasses.dataclass(frozen=True, eq=False)
class VoxelObstacle:
    """The occupied cells of a voxel map as one obstacle: axis-aligned boxes in the map's frame, placed in the world.

    An OctoMap's occupied leaves or a point cloud's occupied voxels (:mod:`kat_ompl.world.maps` reads
    both). The boxes are kept as arrays, not as one object each: the collision checker tests every
    box as a solid of its own (:meth:`part_bounds`, :meth:`part_contains`, :meth:`part_fcl_object`),
    and builds the FCL object of a box only when a query reaches it, sharing one BVH among the boxes
    of one size.

    Attributes
    ----------
    low, high : (n, 3) float
        Lower and upper corners of the boxes in the map's frame [m], ``low < high``; read-only.
    position : (3,) float
        Translation of the map's frame in the world [m].
    quaternion : (4,) float
        Rotation ``[w, x, y, z]`` of the map's frame (map to world).
    source : str
        What the boxes are, for :meth:`describe`: ``"octomap"`` or ``"points"``.
    file : Path or None
        The map file.
    note : str
        The rest of the one-line summary, e.g. ``0.08 m leaves, unknown space free``.
    """

    kind: ClassVar[str] = "voxels"
    low: np.ndarray
    high: np.ndarray
    position: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3))
    quaternion: np.ndarray = dataclasses.field(default_factory=lambda: np.array(_IDENTITY))
    source: str = "voxels"
    file: Path | None = None
    note: str = ""
    _rotation: np.ndarray = dataclasses.field(init=False, repr=False)
    _world: np.ndarray = dataclasses.field(init=False, repr=False)
    _models: dict[bytes, fcl.BVHModel] = dataclasses.field(init=False, repr=False)

    def __post_init__(self) -> None:
        _set(self, "position", _vector("position", self.position, 3))
        _set(self, "quaternion", _unit_quaternion("quaternion", self.quaternion))
        low, high = (np.array(a, dtype=float) for a in (self.low, self.high))
        if low.ndim != 2 or low.shape[1:] != (3,) or high.shape != low.shape:
            raise ValueError(f"expected low and high of shape (n, 3), got {low.shape} and {high.shape}")
        if not len(low):
            raise _FieldError("file", "the map has no occupied cells")
        if not (np.isfinite(low).all() and np.isfinite(high).all() and (high > low).all()):
            raise ValueError("low and high must be finite, with high > low")
        for array in (low, high):
            array.flags.writeable = False
        _set(self, "low", low)
        _set(self, "high", high)
        rotation = quat_to_matrix(self.quaternion)
        rotation.flags.writeable = False
        _set(self, "_rotation", rotation)
        # the boxes' axis-aligned bounds in the world: the centre placed, the half sizes through |R|
        centre = (low + high) / 2 @ rotation.T + self.position
        half = (high - low) / 2 @ np.abs(rotation).T
        world = np.hstack([centre - half, centre + half])
        world.flags.writeable = False
        _set(self, "_world", world)
        _set(self, "_models", {})

    def __len__(self) -> int:
        """The number of boxes."""
        return len(self.low)

    @property
    def part_bounds(self) -> np.ndarray:
        """(n, 6) float, read-only: ``(lx, ly, lz, hx, hy, hz)`` of each box's axis-aligned bounds in the world [m]."""
        return self._world

    @property
    def part_corners(self) -> np.ndarray:
        """(n, 3) float: one corner of each box (its ``low`` corner) in the world [m]."""
        return self.low @ self._rotation.T + self.position

    @property
    def bounds(self) -> np.ndarray:
        """(2, 3) float: axis-aligned bounding box ``[low, high]`` of all the boxes in the world [m]."""
        return np.array([self._world[:, :3].min(axis=0), self._world[:, 3:].max(axis=0)])

    @property
    def vertices(self) -> np.ndarray:
        """(8 n, 3) float: the corners of every box in the world [m], eight per box."""
        size = self.high - self.low
        corners = (self.low[:, None, :] + (_BOX_CORNERS + 0.5) * size[:, None, :]).reshape(-1, 3)
        return corners @ self._rotation.T + self.position

    def _map_point(self, x: float, y: float, z: float) -> tuple[float, float, float]:
        """The world point in the map's frame."""
        px, py, pz = self.position.tolist()
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = self._rotation.tolist()
        dx, dy, dz = x - px, y - py, z - pz
        return (
            r00 * dx + r10 * dy + r20 * dz,
            r01 * dx + r11 * dy + r21 * dz,
            r02 * dx + r12 * dy + r22 * dz,
        )

    def part_contains(self, j: int, x: float, y: float, z: float) -> bool:
        """Whether the world point is inside box ``j`` (boundary included)."""
        u, v, w = self._map_point(x, y, z)
        lx, ly, lz = self.low[j].tolist()
        hx, hy, hz = self.high[j].tolist()
        return lx <= u <= hx and ly <= v <= hy and lz <= w <= hz

    def part_distance(self, j: int, x: float, y: float, z: float) -> float:
        """Distance [m] from the world point to box ``j`` (0 inside it)."""
        u, v, w = self._map_point(x, y, z)
        lx, ly, lz = self.low[j].tolist()
        hx, hy, hz = self.high[j].tolist()
        du = lx - u if u < lx else (u - hx if u > hx else 0.0)
        dv = ly - v if v < ly else (v - hy if v > hy else 0.0)
        dw = lz - w if w < lz else (w - hz if w > hz else 0.0)
        return math.sqrt(du * du + dv * dv + dw * dw)

    def part_fcl_object(self, j: int) -> fcl.CollisionObject:
        """FCL object of box ``j``: a BVH of its size (one for all the boxes of that size), placed by a transform."""
        size = self.high[j] - self.low[j]
        key = size.tobytes()
        model = self._models.get(key)
        if model is None:
            model = self._models[key] = _bvh(_BOX_CORNERS * size, _BOX_FACES)
        centre = self._rotation @ ((self.low[j] + self.high[j]) / 2) + self.position
        return fcl.CollisionObject(model, fcl.Transform(self._rotation, centre))

    def contains(self, x: float, y: float, z: float) -> bool:
        """Whether the world point is inside some box (boundary included); a pass over every box."""
        p = np.array(self._map_point(x, y, z))
        return bool(((self.low <= p) & (p <= self.high)).all(axis=1).any())

    def mesh(self) -> trimesh.Trimesh:
        """The boxes as one triangle mesh in the world, without the sides two boxes of one size share.

        Two boxes of the same size side by side on the grid of that size (as an octree's leaves of one
        depth are) hide each other's facing sides; both are left out, so the mesh is the surface of
        the union (a closed surface, though not always a manifold one where boxes meet at an edge).
        """
        size = self.high - self.low
        hidden = np.zeros((len(self.low), 6), dtype=bool)  # per box: -x, +x, -y, +y, -z, +z side hidden
        shapes, group = np.unique(np.round(size, 9), axis=0, return_inverse=True)  # sizes equal to 1 nm
        order = np.argsort(group, kind="stable")
        for shape, rows in zip(shapes, np.split(order, np.cumsum(np.bincount(group))[:-1]), strict=True):
            cells = np.rint(self.low[rows] / shape).astype(np.int64)
            if not np.allclose(cells * shape, self.low[rows], rtol=0.0, atol=1e-9):
                continue  # not on the grid of their size: every side is kept
            cells -= cells.min(axis=0) - 1  # >= 1, so that a neighbour's cell is >= 0
            span = cells.max(axis=0) + 2
            if float(np.prod(span.astype(float))) >= 2.0**62:
                continue
            codes = (cells[:, 0] * span[1] + cells[:, 1]) * span[2] + cells[:, 2]
            known = np.sort(codes)
            for axis in range(3):
                step = int(np.prod(span[axis + 1 :]))
                for side, sign in ((2 * axis, -1), (2 * axis + 1, 1)):
                    neighbour = codes + sign * step
                    at = np.minimum(np.searchsorted(known, neighbour), len(known) - 1)
                    hidden[rows, side] = known[at] == neighbour
        side_of = np.argmax(np.abs(_BOX_DIRECTIONS), axis=1) * 2 + (_BOX_DIRECTIONS.sum(axis=1) > 0)
        keep = ~hidden[:, side_of]  # (n, 12): the triangles of the visible sides
        corners = (self.low[:, None, :] + (_BOX_CORNERS + 0.5) * size[:, None, :]).reshape(-1, 3)
        faces = (_BOX_FACES[None, :, :] + 8 * np.arange(len(self.low))[:, None, None])[keep]
        used = np.zeros(len(corners), dtype=bool)
        used[faces.ravel()] = True  # the corners of hidden sides only are left out
        renumber = np.cumsum(used) - 1
        vertices = corners[used] @ self._rotation.T + self.position
        return trimesh.Trimesh(vertices, renumber[faces], process=False)

    def describe(self) -> str:
        """One-line summary."""
        name = self.file.name if self.file else self.source
        extent = self.bounds
        return (
            f"{self.source} {name}: {len(self.low):,} boxes{', ' + self.note if self.note else ''}, "
            f"within {_fmt(extent[0])} .. {_fmt(extent[1])} m"
        )


Obstacle = BoxObstacle | MeshObstacle | WallObstacle | VoxelObstacle
