"""Geometry of a scene: poses, the robot's collision geometry, transforms and a point-in-mesh test."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable
from pathlib import Path

import fcl
import numpy as np
import trimesh

from ..dynamics.rotations import quat_mul, quat_to_matrix
from .fields import (
    _FieldError,
    _number,
    _set,
    _unit_quaternion,
    _vector,
)
from .inside import SolidTest

__all__ = ["Pose", "RobotGeometry", "quaternion_from_rpy_deg"]


_IDENTITY = (1.0, 0.0, 0.0, 0.0)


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


def _bvh(vertices: np.ndarray, faces: np.ndarray) -> fcl.BVHModel:
    model = fcl.BVHModel()
    model.beginModel(len(vertices), len(faces))
    model.addSubModel(np.asarray(vertices, dtype=float), np.asarray(faces, dtype=np.int64))
    model.endModel()
    return model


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
        return cls(np.asarray(position, dtype=float), np.array([math.cos(yaw), 0.0, 0.0, math.sin(yaw)]))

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
    unit : float
        Metres per unit of ``mesh_file``, and
    up_axis : str
        the file axis turned to +z (a name of :data:`kat_ompl.world.meshes.UP_AXES`): how the file
        was read into ``source_mesh`` (already applied; ``traj.json`` records them).
    """

    box_size: np.ndarray | None = None
    source_mesh: trimesh.Trimesh | None = dataclasses.field(default=None, repr=False)
    scale: float = 1.0
    mesh_file: Path | None = None
    unit: float = 1.0
    up_axis: str = "z"
    _mesh: trimesh.Trimesh = dataclasses.field(init=False, repr=False)
    _inside: SolidTest | None = dataclasses.field(init=False, repr=False)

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
            assert self.source_mesh is not None  # a mesh robot without its mesh is refused by the reader
            mesh = self.source_mesh.copy()
            mesh.apply_scale(scale)
        _set(self, "_mesh", mesh)
        _set(self, "_inside", SolidTest.of(mesh) if self.box_size is None else None)  # a box: contains says it

    @property
    def is_solid(self) -> bool:
        """True for a box or a closed (watertight) mesh; an open mesh is only a surface."""
        return self.box_size is not None or self._inside is not None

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
        return _bvh(self._mesh.vertices, self._mesh.faces)

    def contains(self, x: float, y: float, z: float) -> bool:
        """Whether the body-frame point ``(x, y, z)`` is inside the robot (False for an open mesh)."""
        if self.box_size is not None:
            lx, ly, lz = self.box_size
            return abs(x) <= lx / 2 and abs(y) <= ly / 2 and abs(z) <= lz / 2
        return self._inside is not None and self._inside(x, y, z)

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
