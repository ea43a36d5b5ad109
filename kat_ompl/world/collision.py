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
    only when some obstacle is that close. ``clearance`` visits the obstacles
    nearest bounding box first and skips those whose bounding box is farther
    than the best distance so far (between two walls, the far one costs no FCL
    call; the minimum is the same in any order), and remembers the distances of up
    to :data:`DISTANCE_MEMO` free poses it measured. Its cost is FCL's
    BVH distance itself, about 10 to 20 us against a wall mesh (32 triangles):
    the flat faces parallel to the robot's leave FCL's traversal little to
    prune. ``numpy`` arrays as arguments cost about 1 us more than lists.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterable, Sequence
from typing import TYPE_CHECKING

import fcl
import numpy as np

from ..typed import Vector

if TYPE_CHECKING:
    from .geometry import RobotGeometry
    from .obstacles import Obstacle

__all__ = ["BROAD_PHASE_MIN", "DISTANCE_MEMO", "CollisionChecker", "CollisionResult", "PointClearance"]

BROAD_PHASE_MIN = 16
"""Fewest obstacles for which the queries go through the broad phase (:class:`_BroadPhase`) instead of a loop."""
_Box = tuple[float, float, float, float, float, float]
"""``(lx, ly, lz, hx, hy, hz)`` [m]."""
_GROW = 1e-6
"""Margin [m] by which the broad phase's boxes exceed the bounding boxes, so that rounding never drops a candidate."""
DISTANCE_MEMO = 4096
"""Free poses whose distance :class:`CollisionChecker` remembers (stages query some states again); cleared when full."""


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


def _gap(box: _Box, x: float, y: float, z: float) -> float:
    """Distance [m] from the point ``(x, y, z)`` to the axis-aligned box (0 inside it)."""
    lx, ly, lz, hx, hy, hz = box
    dx = lx - x if x < lx else (x - hx if x > hx else 0.0)
    dy = ly - y if y < ly else (y - hy if y > hy else 0.0)
    dz = lz - z if z < lz else (z - hz if z > hz else 0.0)
    return math.sqrt(dx * dx + dy * dy + dz * dz)


class _BroadPhase:
    """FCL's dynamic AABB tree (``DynamicAABBTreeCollisionManager``) over axis-aligned boxes.

    It only proposes candidates; the caller's ``visit`` function makes the exact test, so the
    answers are those of a loop over every box. Each box is registered as an ``fcl.Box`` proxy
    grown by :data:`_GROW` and found again in the callbacks by its centre (python-fcl hands the
    callbacks new wrapper objects, not the registered ones); boxes with the same centre share one
    proxy that holds them all. A query moves a probe of the caller's to the query point: an FCL
    object whose axis-aligned box is the reach around the point (a tiny sphere for
    :class:`PointClearance`, a box that holds the robot at its pose for :class:`CollisionChecker`),
    so that one tree serves both.

    Parameters
    ----------
    boxes : (n, 6) float
        ``(lx, ly, lz, hx, hy, hz)`` of every box [m]; ``visit`` receives indices into it.
    """

    def __init__(self, boxes: np.ndarray) -> None:
        centres = (boxes[:, :3] + boxes[:, 3:]) / 2
        halves = np.maximum(centres - boxes[:, :3], boxes[:, 3:] - centres)
        # grouped by the bytes of the centre, which are those of the proxy's translation in the callbacks
        groups: dict[bytes, list[int]] = {}
        for i, key in enumerate(map(np.ndarray.tobytes, centres)):
            groups.setdefault(key, []).append(i)
        sizes = (2.0 * (halves + _GROW)).tolist()
        self._groups: dict[bytes, tuple[int, ...]] = {}
        proxies = []
        for key, members in groups.items():
            size = sizes[members[0]] if len(members) == 1 else (2.0 * (halves[members].max(axis=0) + _GROW)).tolist()
            proxy = fcl.CollisionObject(fcl.Box(*size))
            proxy.setTranslation(centres[members[0]])  # cheaper than an fcl.Transform
            self._groups[key] = tuple(members)
            proxies.append(proxy)
        self._proxies = proxies  # the manager keeps raw pointers: hold the Python objects
        self._manager = fcl.DynamicAABBTreeCollisionManager()
        self._manager.registerObjects(proxies)
        self._manager.setup()
        self._t = np.zeros(3)
        self._contains: Callable[[int], bool] = _never
        self._closer: Callable[[int, float], float] = _keep
        self._found = False
        self._best = math.inf

    def _move(self, probe: fcl.CollisionObject, x: float, y: float, z: float) -> None:
        t = self._t
        t[0], t[1], t[2] = x, y, z
        probe.setTranslation(t)

    def any_containing(
        self, probe: fcl.CollisionObject, x: float, y: float, z: float, contains: Callable[[int], bool]
    ) -> bool:
        """Whether ``contains(i)`` is true for some box ``i`` within the probe's reach of ``(x, y, z)`` [m].

        ``probe`` is moved to the point; ``contains`` is called only for boxes its axis-aligned box
        overlaps (to within :data:`_GROW`), until it first returns True.
        """
        self._move(probe, x, y, z)
        self._contains = contains
        self._found = False
        self._manager.collide(probe, None, self._on_overlap)
        return self._found

    def nearest(
        self, probe: fcl.CollisionObject, x: float, y: float, z: float, closer: Callable[[int, float], float]
    ) -> float:
        """The smallest value ``closer`` reaches, visiting the boxes nearest ``(x, y, z)`` first.

        ``probe`` is moved to the point. ``closer(i, best)`` returns ``min(best, d_i)`` for a value
        ``d_i`` no smaller than the distance from the probe's axis-aligned box to box ``i``; boxes
        farther than the best value so far are not visited, and the search stops at 0. Returns
        ``inf`` when no box is visited.
        """
        self._move(probe, x, y, z)
        self._closer = closer
        self._best = math.inf
        self._manager.distance(probe, None, self._on_near)
        return self._best

    def _on_overlap(self, o1: fcl.CollisionObject, o2: fcl.CollisionObject, data: object) -> bool:
        contains = self._contains
        for i in self._groups[o1.getTranslation().tobytes()]:
            if contains(i):
                self._found = True
                return True
        return False

    def _on_near(self, o1: fcl.CollisionObject, o2: fcl.CollisionObject, data: object) -> tuple[bool, float]:
        best = self._best
        closer = self._closer
        for i in self._groups[o1.getTranslation().tobytes()]:
            best = closer(i, best)
        self._best = best
        return best <= 0.0, best


def _never(i: int) -> bool:
    return False


def _keep(i: int, best: float) -> float:
    return best


class _Objects:
    """The obstacles' FCL objects, each built on first use (a large scene builds only those near a query)."""

    def __init__(self, obstacles: Sequence[Obstacle], eager: bool) -> None:
        self._obstacles = obstacles
        self._objects: list[fcl.CollisionObject | None] = [ob.fcl_object() if eager else None for ob in obstacles]

    def __getitem__(self, i: int) -> fcl.CollisionObject:
        obj = self._objects[i]
        if obj is None:
            obj = self._objects[i] = self._obstacles[i].fcl_object()
        return obj


class _Index:
    """What the queries over one tuple of obstacles share, built once: boxes, FCL objects, broad phase.

    A :class:`CollisionChecker` and the :class:`PointClearance` of its
    :meth:`~CollisionChecker.point_clearance` use the same one.

    Parameters
    ----------
    obstacles : tuple of Obstacle
    broad_phase : bool or None
        As for :class:`CollisionChecker`.

    Attributes
    ----------
    obstacles : tuple of Obstacle
    array : (n, 6) float
        ``(lx, ly, lz, hx, hy, hz)`` of every obstacle's bounding box [m] (its ``bounds``, in one pass).
    boxes : list of tuple
        The rows of ``array`` as tuples of floats, for the loops.
    first_vertices : (n, 3) float
        The first of each obstacle's ``vertices`` [m].
    broad : _BroadPhase or None
        The tree over ``array``, or None for the loop.
    objects : _Objects
        The FCL objects: built on first use with the broad phase, at once without.
    """

    def __init__(self, obstacles: tuple[Obstacle, ...], broad_phase: bool | None) -> None:
        self.obstacles = obstacles
        if obstacles:
            vertices = [ob.vertices for ob in obstacles]
            starts = np.cumsum([0] + [len(v) for v in vertices[:-1]])
            stacked = np.concatenate(vertices)
            low = np.minimum.reduceat(stacked, starts, axis=0)
            high = np.maximum.reduceat(stacked, starts, axis=0)
            self.array = np.hstack([low, high])
            self.first_vertices = stacked[starts]
        else:
            self.array, self.first_vertices = np.zeros((0, 6)), np.zeros((0, 3))
        self.boxes: list[_Box] = list(map(tuple, self.array.tolist()))
        use_broad = len(obstacles) >= BROAD_PHASE_MIN if broad_phase is None else broad_phase
        self.broad = _BroadPhase(self.array) if use_broad and obstacles else None
        self.objects = _Objects(obstacles, eager=self.broad is None)


class CollisionChecker:
    """Collision and clearance queries of one robot against fixed obstacles.

    From :data:`BROAD_PHASE_MIN` obstacles on, candidates come from FCL's dynamic AABB tree
    (:class:`_BroadPhase`) instead of a loop over every obstacle; the answers are the same.

    Parameters
    ----------
    obstacles : iterable of Obstacle
        :class:`~kat_ompl.world.scene.BoxObstacle`, :class:`~kat_ompl.world.scene.MeshObstacle`
        or :class:`~kat_ompl.world.scene.WallObstacle` objects (anything with ``bounds``,
        ``vertices``, ``fcl_object()`` and ``contains(x, y, z)``).
    robot : RobotGeometry
        The robot's collision geometry.
    broad_phase : bool or None
        Use the broad phase (True), the loop (False), or decide by the obstacle count (None).
    """

    def __init__(self, obstacles: Iterable[Obstacle], robot: RobotGeometry, broad_phase: bool | None = None) -> None:
        self.obstacles: tuple[Obstacle, ...] = tuple(obstacles)
        self.robot = robot
        self._object = fcl.CollisionObject(robot.fcl_geometry())
        self._translation = np.zeros(3)
        self._request = fcl.CollisionRequest()
        self._distance_request = fcl.DistanceRequest()
        # a result that never looks better than a new one, so python-fcl skips copying nearest points into it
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
        index = self._index = _Index(self.obstacles, broad_phase)
        self._boxes = index.boxes
        # an obstacle small enough to fit in the robot may be inside it, and then so is its first vertex
        fits = robot.is_solid & ((index.array[:, 3:] - index.array[:, :3]).max(axis=1) <= 2.0 * radius)
        self._fits: list[bool] = fits.tolist()
        self._first_vertices = index.first_vertices
        self._broad = index.broad
        # the loop's bounding boxes grown by the robot's radius (the robot centre must be inside for a
        # collision), with their indices; the broad phase grows them in _hits
        grown = index.array + np.array([-radius] * 3 + [radius] * 3)
        self._grown_indexed: list[tuple[float, float, float, float, float, float, int]] = (
            [(x0, y0, z0, x1, y1, z1, i) for i, (x0, y0, z0, x1, y1, z1) in enumerate(grown.tolist())]
            if self._broad is None
            else []
        )
        # the robot's own axis-aligned box in the body frame, (cx, cy, cz, hx, hy, hz): the broad phase's probes
        body = robot.mesh().vertices
        low, high = body.min(axis=0), body.max(axis=0)
        self._body_box: tuple[float, ...] = (*((low + high) / 2).tolist(), *((high - low) / 2).tolist())
        # the last pose's probe: (pose, (probe, centre)); the empty pose matches none
        self._probed: tuple[tuple[float, ...], tuple[fcl.CollisionObject, float, float, float]]
        self._probed = ((), (self._object, 0.0, 0.0, 0.0))
        self._objects = index.objects
        self._pose: tuple[float, float, float, Vector] = (0.0, 0.0, 0.0, (1.0, 0.0, 0.0, 0.0))
        self._placed = False
        # the last pose (x, y, z, qw, qx, qy, qz) the exact tests found free: a clearance query of it,
        # which usually follows its validity check, needs only the distance
        self._free: tuple[float, ...] = ()
        self._distances: dict[tuple[float, ...], float] = {}  # (x, y, z, qw, qx, qy, qz) -> distance

    def point_clearance(self) -> PointClearance:
        """The :class:`PointClearance` of the same obstacles, sharing this checker's boxes, FCL objects, broad phase."""
        return PointClearance._of(self._index)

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
        if self._broad is not None:
            self._pose = (x, y, z, quaternion)
            self._placed = False
            if self._broad.any_containing(*self._probe(x, y, z, quaternion), self._hits):
                return True
            self._free = (x, y, z, *quaternion)
            return False
        near = False
        for lx, ly, lz, hx, hy, hz, i in self._grown_indexed:
            if x < lx or x > hx or y < ly or y > hy or z < lz or z > hz:
                continue
            if not near:  # the pose is stored only when some obstacle is near (free space stays cheap)
                self._pose = (x, y, z, quaternion)
                self._placed = False
                near = True
            if self._touches(i):
                return True
        if near:
            self._free = (x, y, z, *quaternion)
        return False

    def _probe(
        self, x: float, y: float, z: float, quaternion: Vector
    ) -> tuple[fcl.CollisionObject, float, float, float]:
        """The broad phase's probe for the robot at this pose: an ``fcl.Box`` of :meth:`_reach`, and its centre [m].

        Kept for the last pose, which a distance query usually repeats right after its collision test.
        """
        key = (x, y, z, *quaternion)
        if key != self._probed[0]:
            lx, ly, lz, hx, hy, hz = self._reach(x, y, z, quaternion)
            box = fcl.CollisionObject(fcl.Box(hx - lx, hy - ly, hz - lz))
            self._probed = (key, (box, (lx + hx) / 2, (ly + hy) / 2, (lz + hz) / 2))
        return self._probed[1]

    def _reach(self, x: float, y: float, z: float, quaternion: Vector) -> _Box:
        """An axis-aligned box [m] that holds the robot at this pose, as the broad phase's probe.

        The robot's body-frame box turned into the world, cut to its bounding sphere's box: tighter
        than the sphere alone (a level robot is 0.12 m tall, not 0.72 m), so FCL's tree hands fewer
        boxes to the callbacks. The answers do not depend on it (the proxies are grown by
        :data:`_GROW`), only how many boxes are visited.
        """
        w, a, b, c = quaternion
        cx, cy, cz, ex, ey, ez = self._body_box
        r = self._radius
        # rows of the rotation matrix, body to world
        rows = (
            (1.0 - 2.0 * (b * b + c * c), 2.0 * (a * b - w * c), 2.0 * (a * c + w * b)),
            (2.0 * (a * b + w * c), 1.0 - 2.0 * (a * a + c * c), 2.0 * (b * c - w * a)),
            (2.0 * (a * c - w * b), 2.0 * (b * c + w * a), 1.0 - 2.0 * (a * a + b * b)),
        )
        low, high = [], []
        for p, (s0, s1, s2) in zip((x, y, z), rows, strict=True):
            mid = p + s0 * cx + s1 * cy + s2 * cz
            half = abs(s0) * ex + abs(s1) * ey + abs(s2) * ez
            low.append(max(mid - half, p - r))
            high.append(min(mid + half, p + r))
        return (low[0], low[1], low[2], high[0], high[1], high[2])

    def _hits(self, i: int) -> bool:
        """The loop's test of obstacle ``i`` at the current pose: grown bounding box, then :meth:`_touches`."""
        x, y, z, _ = self._pose
        lx, ly, lz, hx, hy, hz = self._boxes[i]
        r = self._radius  # the loop's grown boxes, bit for bit: lx - r is lx + (-r)
        if x < lx - r or x > hx + r or y < ly - r or y > hy + r or z < lz - r or z > hz + r:
            return False
        return self._touches(i)

    def _touches(self, i: int) -> bool:
        """Exact test of obstacle ``i`` at the current pose: FCL surfaces, then the two point tests."""
        x, y, z, quaternion = self._pose
        if not self._placed:
            self._place(x, y, z, quaternion)
            self._placed = True
        if fcl.collide(self._object, self._objects[i], self._request):
            return True
        contains = self.obstacles[i].contains
        point = self._body_point
        if point is None:
            if contains(x, y, z):
                return True
        else:
            px, py, pz = _rotate(quaternion, *point)
            if contains(x + px, y + py, z + pz):
                return True
        if not self._fits[i]:
            return False
        vx, vy, vz = self._first_vertices[i].tolist()
        return self.robot.contains(*_rotate(quaternion, vx - x, vy - y, vz - z, inverse=True))

    def clearance(self, position: Vector, quaternion: Vector) -> float:
        """Minimum distance [m] between the robot and the obstacles.

        ``0.0`` in collision (never negative), ``inf`` without obstacles.
        """
        if self._collides(position, quaternion):
            return 0.0
        return self._distance(position, quaternion)

    def check(self, position: Vector, quaternion: Vector) -> CollisionResult:
        """Collision and clearance together (see :meth:`in_collision` and :meth:`clearance`)."""
        if self._collides(position, quaternion):
            return CollisionResult(True, 0.0)
        return CollisionResult(False, self._distance(position, quaternion))

    def _collides(self, position: Vector, quaternion: Vector) -> bool:
        """:meth:`in_collision`, answered without the tests for the last pose they found free."""
        x, y, z = position
        return (x, y, z, *quaternion) != self._free and self.in_collision(position, quaternion)

    def _distance(self, position: Vector, quaternion: Vector) -> float:
        """Distance of a free pose: remembered (:data:`DISTANCE_MEMO`), else :meth:`_measure`."""
        x, y, z = position
        key = (x, y, z, *quaternion)
        d = self._distances.get(key)
        if d is None:
            d = self._measure(x, y, z, quaternion)
            if len(self._distances) >= DISTANCE_MEMO:
                self._distances.clear()
            self._distances[key] = d
        return d

    def _measure(self, x: float, y: float, z: float, quaternion: Vector) -> float:
        """Distance of a free pose from FCL."""
        self._place(x, y, z, quaternion)
        self._pose = (x, y, z, quaternion)
        if self._broad is not None:
            return max(self._broad.nearest(*self._probe(x, y, z, quaternion), self._closer), 0.0)
        # nearest bounding box first, so that the obstacles beyond the nearest distance cost no FCL call
        best = math.inf
        radius = self._radius
        for gap, i in sorted((_gap(box, x, y, z), i) for i, box in enumerate(self._boxes)):
            if gap - radius >= best:
                break  # this box and the ones after it are farther than the nearest obstacle so far
            best = self._closer(i, best)
        return max(best, 0.0)

    def _closer(self, i: int, best: float) -> float:
        """``min(best, distance to obstacle i)``; no FCL call when even the bounding sphere is farther."""
        x, y, z, _ = self._pose
        if _gap(self._boxes[i], x, y, z) - self._radius >= best:
            return best
        d: float = fcl.distance(self._object, self._objects[i], self._distance_request, self._distance_result)
        return d if d < best else best


class PointClearance:
    """Distance [m] from a point to the scene's obstacles (0 inside one): the workspace query of KAT's lifted stage.

    Parameters
    ----------
    obstacles : iterable of obstacles
        Scene obstacles (``bounds``, ``fcl_object()`` and ``contains(x, y, z)``).
    broad_phase : bool or None
        As for :class:`CollisionChecker`.
    """

    def __init__(self, obstacles: Iterable[Obstacle], broad_phase: bool | None = None) -> None:
        self._use(_Index(tuple(obstacles), broad_phase))

    @classmethod
    def _of(cls, index: _Index) -> PointClearance:
        """The query over an existing :class:`_Index` (:meth:`CollisionChecker.point_clearance`)."""
        query = cls.__new__(cls)
        query._use(index)
        return query

    def _use(self, index: _Index) -> None:
        self._boxes = index.boxes
        self._obstacles = index.obstacles
        self._broad = index.broad
        self._objects = index.objects
        self._point = fcl.CollisionObject(fcl.Sphere(1e-9))  # also the broad phase's probe
        self._request = fcl.DistanceRequest()
        # one result for every query, set so that python-fcl never copies nearest points into it
        self._result = fcl.DistanceResult()
        self._result.min_distance = -math.inf
        self._t = np.zeros(3)
        self._xyz = (0.0, 0.0, 0.0)

    def __call__(self, x: float, y: float, z: float) -> float:
        self._xyz = (x, y, z)
        if self._broad is not None:  # it moves the point
            return max(self._broad.nearest(self._point, x, y, z, self._closer), 0.0)
        t = self._t
        t[0], t[1], t[2] = x, y, z
        self._point.setTranslation(t)
        # nearest bounding box first, so that the obstacles beyond the nearest distance cost no query
        best = math.inf
        for gap, i in sorted((_gap(box, x, y, z), i) for i, box in enumerate(self._boxes)):
            if gap >= best:
                break  # this box and the ones after it are farther than the nearest obstacle so far
            best = self._closer(i, best)
            if best <= 0.0:
                break
        return max(best, 0.0)

    def _closer(self, i: int, best: float) -> float:
        """``min(best, distance to obstacle i)``: 0 inside it; no FCL call when its bounding box is farther."""
        x, y, z = self._xyz
        if _gap(self._boxes[i], x, y, z) >= best:
            return best  # its bounding box is farther than the nearest obstacle so far (so the point is not inside)
        if self._obstacles[i].contains(x, y, z):
            return 0.0
        d: float = fcl.distance(self._point, self._objects[i], self._request, self._result)
        return d if d < best else best
