"""Collision and clearance between the robot and the obstacles of a scene, through python-fcl.

One checker, :class:`CollisionChecker`, and one result type,
:class:`CollisionResult`. Poses are a position ``(x, y, z)`` [m] and a unit
quaternion ``[w, x, y, z]`` (body to world), as plain sequences of floats (lists,
tuples or numpy arrays). The bounds of the scene are not checked here.

How it works
    The robot and every obstacle are FCL BVH meshes (obstacles in world
    coordinates, built once). BVH meshes only meet where their surfaces do, so
    two extra point tests make the answer exact for solids: a robot point
    inside an obstacle (the robot entirely inside it), and, for obstacles small
    enough to fit in the robot, an obstacle vertex inside the robot. Box
    primitives are not used: python-fcl's ``distance`` between boxes is wrong
    by up to 0.5 m in some aligned configurations (FCL issue #508; choosing
    ``GST_INDEP`` changed nothing in python-fcl 0.7), and ``fcl.Convex`` was
    wrong as well, whereas mesh-to-mesh distances matched exact values to
    1e-6 m.

Clearance sign convention
    ``clearance`` is the minimum distance between the robot and the obstacles
    [m], ``> 0`` when free, and exactly ``0.0`` whenever the robot is in
    collision (touching counts as collision); it is never negative: no
    penetration depth is computed. With no obstacles it is ``inf``.

Speed (``timeit``, best of 5 x 20000 calls, scene ``two_walls_50``, python-fcl 0.7.0.11, on a
noisy shared machine; the manager column is FCL's ``DynamicAABBTreeCollisionManager`` with
python-fcl's default callbacks and a new ``CollisionData`` / ``DistanceData`` per query, without
the two point tests)

    ==============================  ============  ========  =========  ========
    pose                            in_collision  manager   clearance  manager
                                    (loop)        collide   (loop)     distance
    ==============================  ============  ========  =========  ========
    free space, 3 m from the walls  0.2 us        2.5 us    17 us      20 us
    near a wall (0.1 m), free       2.0 us        2.6 us    17 us      19 us
    level, at a wall (collides)     4.6 us        6.6 us    4.6 us     9.5 us
    rolled, in the window (free)    4.1 us        5.4 us    25 us      26 us
    ==============================  ============  ========  =========  ========

    So a plain loop is used: each obstacle's bounding box, grown by the robot's
    bounding radius, is tested in Python first, and the robot's
    ``fcl.CollisionObject`` is moved (``setTranslation`` and
    ``setQuatRotation``, 0.8 us; building an ``fcl.Transform`` costs 1.9 us)
    only when some obstacle is that close. ``clearance`` skips obstacles whose
    bounding box is farther than the best distance so far. Its cost is FCL's
    BVH distance itself, about 10 to 20 us against a wall mesh (32 triangles):
    the flat faces parallel to the robot's leave FCL's traversal little to
    prune. ``numpy`` arrays as arguments cost about 1 us more than lists.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable
from typing import TYPE_CHECKING

import fcl
import numpy as np

from ..typed import Vector

if TYPE_CHECKING:
    from .geometry import RobotGeometry
    from .obstacles import Obstacle

__all__ = ["CollisionChecker", "CollisionResult", "PointClearance"]


@dataclasses.dataclass(frozen=True)
class CollisionResult:
    """Outcome of :meth:`CollisionChecker.check`.

    Attributes
    ----------
    collides : bool
        Whether the robot intersects (or touches) an obstacle.
    distance : float
        Clearance [m]: ``0.0`` when ``collides``, else the minimum distance to
        the obstacles (``inf`` without obstacles).
    """

    collides: bool
    distance: float


def _rotate(q: Vector, x: float, y: float, z: float, inverse: bool = False) -> tuple[float, float, float]:
    """Rotate ``(x, y, z)`` by the unit quaternion ``q = [w, x, y, z]`` (by its inverse if asked)."""
    w, a, b, c = q
    if inverse:
        a, b, c = -a, -b, -c
    # v + 2 w (r x v) + 2 r x (r x v), r = (a, b, c)
    tx = 2.0 * (b * z - c * y)
    ty = 2.0 * (c * x - a * z)
    tz = 2.0 * (a * y - b * x)
    return (
        x + w * tx + (b * tz - c * ty),
        y + w * ty + (c * tx - a * tz),
        z + w * tz + (a * ty - b * tx),
    )


class CollisionChecker:
    """Collision and clearance queries of one robot against fixed obstacles.

    Parameters
    ----------
    obstacles : iterable of Obstacle
        :class:`~kat_ompl.world.scene.BoxObstacle`, :class:`~kat_ompl.world.scene.MeshObstacle`
        or :class:`~kat_ompl.world.scene.WallObstacle` objects (anything with
        ``mesh()``, ``fcl_object()`` and ``contains(x, y, z)``).
    robot : RobotGeometry
        The robot's collision geometry.
    """

    def __init__(self, obstacles: Iterable[Obstacle], robot: RobotGeometry) -> None:
        self.obstacles: tuple[Obstacle, ...] = tuple(obstacles)
        self.robot = robot
        self._object = fcl.CollisionObject(robot.fcl_geometry())
        self._translation = np.zeros(3)
        self._request = fcl.CollisionRequest()
        self._distance_request = fcl.DistanceRequest()
        # a result that never looks better than a new one, so python-fcl skips copying nearest points
        self._distance_result = fcl.DistanceResult()
        self._distance_result.min_distance = -math.inf
        radius = robot.bounding_radius
        self._radius = radius
        # a robot point for the "robot inside an obstacle" test: its origin when inside, else a vertex
        if robot.contains(0.0, 0.0, 0.0):
            self._body_point: tuple[float, float, float] | None = None
        else:
            x, y, z = (float(v) for v in robot.mesh().vertices[0])
            self._body_point = (x, y, z)
        self._entries = []
        for ob in self.obstacles:
            mesh = ob.mesh()
            (lx, ly, lz), (hx, hy, hz) = (tuple(float(v) for v in row) for row in mesh.bounds)
            fits_in_robot = robot.is_solid and float(mesh.extents.max()) <= 2.0 * radius
            vertex = tuple(float(v) for v in mesh.vertices[0]) if fits_in_robot else None
            self._entries.append(
                (
                    ob.fcl_object(),
                    lx - radius,
                    ly - radius,
                    lz - radius,
                    hx + radius,
                    hy + radius,
                    hz + radius,
                    lx,
                    ly,
                    lz,
                    hx,
                    hy,
                    hz,
                    ob.contains,
                    vertex,
                )
            )

    def _place(self, x: float, y: float, z: float, quaternion: Vector) -> None:
        t = self._translation
        t[0] = x
        t[1] = y
        t[2] = z
        self._object.setTranslation(t)
        self._object.setQuatRotation(quaternion)

    def in_collision(self, position: Vector, quaternion: Vector) -> bool:
        """Whether the robot at this pose intersects or touches an obstacle.

        Parameters
        ----------
        position : (3,) float
            Robot centre in the world [m].
        quaternion : (4,) float
            Unit quaternion ``[w, x, y, z]``, body to world.
        """
        x, y, z = position
        placed = False
        for obj, lx, ly, lz, hx, hy, hz, _, _, _, _, _, _, contains, vertex in self._entries:
            if x < lx or x > hx or y < ly or y > hy or z < lz or z > hz:
                continue
            if not placed:
                self._place(x, y, z, quaternion)
                placed = True
            if fcl.collide(self._object, obj, self._request):
                return True
            point = self._body_point
            if point is None:
                if contains(x, y, z):
                    return True
            else:
                px, py, pz = _rotate(quaternion, *point)
                if contains(x + px, y + py, z + pz):
                    return True
            if vertex is not None and self.robot.contains(
                *_rotate(quaternion, vertex[0] - x, vertex[1] - y, vertex[2] - z, inverse=True)
            ):
                return True
        return False

    def clearance(self, position: Vector, quaternion: Vector) -> float:
        """Minimum distance [m] between the robot and the obstacles.

        ``0.0`` in collision (never negative), ``inf`` without obstacles.
        """
        if self.in_collision(position, quaternion):
            return 0.0
        return self._distance(position, quaternion)

    def check(self, position: Vector, quaternion: Vector) -> CollisionResult:
        """Collision and clearance together (see :meth:`in_collision` and :meth:`clearance`)."""
        if self.in_collision(position, quaternion):
            return CollisionResult(True, 0.0)
        return CollisionResult(False, self._distance(position, quaternion))

    def _distance(self, position: Vector, quaternion: Vector) -> float:
        x, y, z = position
        self._place(x, y, z, quaternion)
        best = math.inf
        r = self._radius
        for obj, _, _, _, _, _, _, lx, ly, lz, hx, hy, hz, _, _ in self._entries:
            dx = lx - x if x < lx else (x - hx if x > hx else 0.0)
            dy = ly - y if y < ly else (y - hy if y > hy else 0.0)
            dz = lz - z if z < lz else (z - hz if z > hz else 0.0)
            if math.sqrt(dx * dx + dy * dy + dz * dz) - r >= best:
                continue  # even the bounding sphere is farther than the best so far
            d = fcl.distance(self._object, obj, self._distance_request, self._distance_result)
            if d < best:
                best = d
        return max(best, 0.0)


class PointClearance:
    """Distance [m] from a point to the scene's obstacles (0 inside one): the workspace query of KAT's lifted stage.

    Parameters
    ----------
    obstacles : iterable of obstacles
        Scene obstacles (``fcl_object()`` and ``contains(x, y, z)``).
    """

    def __init__(self, obstacles: Iterable[Obstacle]) -> None:
        self._entries = []
        for ob_ in obstacles:
            (lx, ly, lz), (hx, hy, hz) = (tuple(float(v) for v in row) for row in ob_.mesh().bounds)
            self._entries.append((ob_.fcl_object(), ob_.contains, lx, ly, lz, hx, hy, hz))
        self._point = fcl.CollisionObject(fcl.Sphere(1e-9))
        self._request = fcl.DistanceRequest()
        # one result for every query, set so that python-fcl never copies nearest points into it
        self._result = fcl.DistanceResult()
        self._result.min_distance = -math.inf
        self._t = np.zeros(3)

    def __call__(self, x: float, y: float, z: float) -> float:
        t = self._t
        t[0], t[1], t[2] = x, y, z
        self._point.setTranslation(t)
        best = math.inf
        for obj, contains, lx, ly, lz, hx, hy, hz in self._entries:
            dx = lx - x if x < lx else (x - hx if x > hx else 0.0)
            dy = ly - y if y < ly else (y - hy if y > hy else 0.0)
            dz = lz - z if z < lz else (z - hz if z > hz else 0.0)
            if math.sqrt(dx * dx + dy * dy + dz * dz) >= best:
                continue  # its bounding box is farther than the nearest obstacle so far (so the point is not inside)
            if contains(x, y, z):
                return 0.0
            best = min(best, fcl.distance(self._point, obj, self._request, self._result))
        return max(best, 0.0)
