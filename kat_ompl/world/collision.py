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

Many obstacles
    From :data:`BROAD_PHASE_MIN` parts on (a voxel map's boxes each count), FCL's dynamic AABB tree
    over clusters of parts (:func:`_clusters`) proposes the candidates (:class:`_BroadPhase`), and
    bounds in the robot's body frame skip those that cannot touch or be nearer; the answers stay the
    loop's, except that a clearance query past :data:`EXACT_DISTANCES` FCL distance computations
    returns a lower bound within :data:`CLEARANCE_TOLERANCE`. :meth:`CollisionChecker.polling` lets
    a long query hear of a deadline (``docs/scenes.md``).
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
from collections.abc import Callable, Iterable, Iterator
from typing import TYPE_CHECKING, Any

import fcl
import numpy as np

from ..dynamics.rotations import quat_to_matrix
from ..typed import Vector
from .obstacles import BoxObstacle, VoxelObstacle

if TYPE_CHECKING:
    from .geometry import RobotGeometry
    from .obstacles import Obstacle

__all__ = [
    "BROAD_PHASE_MIN",
    "CLEARANCE_TOLERANCE",
    "CLUSTER_SIZE",
    "DISTANCE_MEMO",
    "EXACT_DISTANCES",
    "POLL_WORK",
    "CollisionChecker",
    "CollisionResult",
    "PointClearance",
]

BROAD_PHASE_MIN = 16
"""Fewest obstacles (or boxes of voxel maps) for which the queries go through the broad phase instead of a loop."""
CLUSTER_SIZE = 8
"""Boxes in one leaf of the broad phase's tree, but in dense cells and where they lie apart (:func:`_clusters`)."""
_NUMPY_CLUSTER = 24
"""Clusters of more boxes than this are sifted with numpy (bounds of all their boxes at once) instead of one by one."""
EXACT_DISTANCES = 64
"""FCL distance computations a clearance query makes before it prunes at :data:`CLEARANCE_TOLERANCE`."""
CLEARANCE_TOLERANCE = 0.01
"""Relative tolerance of a clearance query past :data:`EXACT_DISTANCES`: it then returns a lower bound
within this fraction of the minimum (dense clusters of small obstacles, where thousands lie within
millimetres of the same distance)."""
POLL_WORK = 2048
"""Units of work between two calls of the poll set with :meth:`CollisionChecker.polling`: one box looked at
is one unit, an FCL test :data:`_FCL_WORK` units."""
_FCL_WORK = 16
"""Units of work (:data:`POLL_WORK`) of one FCL test (collision or distance, with the BVH built on first use)."""
_Box = tuple[float, float, float, float, float, float]
"""``(lx, ly, lz, hx, hy, hz)`` [m]."""
_GROW = 1e-6
"""Margin [m] by which the broad phase's boxes exceed the bounding boxes, so that rounding never drops a candidate;
the numpy bounds of :data:`_NUMPY_CLUSTER` clusters are lowered by as much."""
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


class _Work:
    """The work of the queries over one :class:`_Index`, counted, and the poll called every :data:`POLL_WORK` units."""

    def __init__(self) -> None:
        self.done = 0
        self.poll: Callable[[], None] | None = None
        self._next = POLL_WORK

    def spend(self, units: int) -> None:
        """Count ``units`` of work; once :data:`POLL_WORK` more are done since the last poll, poll (it may raise)."""
        done = self.done = self.done + units
        if done >= self._next:
            self._next = done + POLL_WORK
            if self.poll is not None:
                self.poll()


def _sift_units(count: int) -> int:
    """Units of work (:data:`POLL_WORK`) of looking at the bounds of ``count`` boxes with numpy at once."""
    return 4 + count // 16


class _Pruning:
    """How a distance query prunes: exactly until it has made :data:`EXACT_DISTANCES` FCL distance computations,
    then at :data:`CLEARANCE_TOLERANCE`, so that its answer is a lower bound within that fraction of the minimum."""

    __slots__ = ("computed", "shrink")

    def __init__(self) -> None:
        self.computed, self.shrink = 0, 1.0

    def reset(self) -> None:
        self.computed, self.shrink = 0, 1.0

    def computing(self) -> None:
        """Count one FCL distance computation."""
        self.computed += 1
        if self.computed >= EXACT_DISTANCES:
            self.shrink = 1.0 / (1.0 + CLEARANCE_TOLERANCE)

    def cut(self, best: float) -> float:
        """Obstacles whose lower bound is at least this need no distance computation, given the best so far."""
        return best * self.shrink


_MAX_CLUSTER = 1024
"""Most boxes in one cluster of a dense cell (a dense cell is cut into clusters of at most this many)."""
_DENSE = 64
"""More boxes than this with their centres in one cell of :func:`_clusters` make it a dense cell."""


def _clusters(boxes: np.ndarray) -> list[np.ndarray]:
    """The broad phase's clusters: indices of boxes that lie close together, :data:`CLUSTER_SIZE` to a cluster.

    The cells of a grid of four times the median box size that hold the centres of more than
    :data:`_DENSE` boxes (overlapping boxes, or boxes much smaller than the others) are dense: their
    boxes make clusters of up to :data:`_MAX_CLUSTER`, which the queries sift with numpy. The other
    boxes, in the order of the Morton code of their centres (which keeps neighbours together), are
    cut into runs of :data:`CLUSTER_SIZE`; a run whose bounds span more than eight median box sizes
    (a jump of the curve, a large box) is cut in halves, and so on down to single boxes. So a sparse
    world keeps about one box a leaf, a map of voxels gets full leaves, and a dense block a few large ones.
    """
    low, high = boxes[:, :3], boxes[:, 3:]
    centres = (low + high) / 2
    origin = low.min(axis=0)
    cell = max(4.0 * float(np.median((high - low).max(axis=1))), 1e-9)
    keys = np.floor((centres - origin) / cell).astype(np.int64)
    _, group, counts = np.unique(keys @ np.array([1 << 42, 1 << 21, 1]), return_inverse=True, return_counts=True)
    dense = counts[group] > _DENSE
    out: list[np.ndarray] = []
    if dense.any():
        members = np.flatnonzero(dense)
        order = members[np.argsort(group[members], kind="stable")]
        sizes = np.bincount(group[members])
        for run in _cut(order, np.cumsum([0, *sizes[sizes > 0][:-1]])):
            out.extend(np.array_split(run, -(-len(run) // _MAX_CLUSTER)))
    rest = np.flatnonzero(~dense)
    if len(rest):
        span = max(float((high.max(axis=0) - origin).max()), 1e-9)
        grid = np.minimum((centres[rest] - origin) / span * (1 << 21), (1 << 21) - 1).astype(np.uint64)
        order = rest[np.argsort(_spread(grid[:, 0]) << 2 | _spread(grid[:, 1]) << 1 | _spread(grid[:, 2]))]
        length = CLUSTER_SIZE
        while len(order):
            starts = np.arange(0, len(order), length)
            run_low = np.minimum.reduceat(low[order], starts, axis=0)
            run_high = np.maximum.reduceat(high[order], starts, axis=0)
            compact = (run_high - run_low).max(axis=1) <= 2.0 * cell
            if length == 1:
                compact[:] = True
            runs = _cut(order, starts)
            keep = compact.tolist()
            out.extend(run for run, k in zip(runs, keep, strict=True) if k)
            order = np.concatenate([run for run, k in zip(runs, keep, strict=True) if not k] or [rest[:0]])
            length //= 2
    return out


def _cut(order: np.ndarray, starts: np.ndarray) -> list[np.ndarray]:
    """``order`` cut before each of ``starts`` (increasing, the first 0), as views."""
    bounds = [*np.asarray(starts).tolist(), len(order)]
    return [order[a:b] for a, b in zip(bounds[:-1], bounds[1:], strict=True)]


def _spread(v: np.ndarray) -> np.ndarray:
    """The 21 low bits of each value, two zero bits after each (for a Morton code of three of them)."""
    v = (v | v << np.uint64(32)) & np.uint64(0x1F00000000FFFF)
    v = (v | v << np.uint64(16)) & np.uint64(0x1F0000FF0000FF)
    v = (v | v << np.uint64(8)) & np.uint64(0x100F00F00F00F00F)
    v = (v | v << np.uint64(4)) & np.uint64(0x10C30C30C30C30C3)
    return (v | v << np.uint64(2)) & np.uint64(0x1249249249249249)


class _Cluster:
    """One leaf of the broad phase: the indices of its boxes and, for more than :data:`_NUMPY_CLUSTER`, their bounds.

    Attributes
    ----------
    members : tuple of int
    index : (m,) int or None
        ``members`` as an array, for a cluster sifted with numpy (else None).
    low, high, centre, half : (m, 3) float
        Bounds, centres and half sizes of its boxes [m] (empty for a small cluster).
    whole : tuple of float
        The bounds of all its boxes together, ``(lx, ly, lz, hx, hy, hz)`` [m].
    """

    __slots__ = ("centre", "half", "high", "index", "low", "members", "whole")

    def __init__(self, members: np.ndarray, boxes: np.ndarray) -> None:
        self.members: tuple[int, ...] = tuple(members.tolist())
        self.index: np.ndarray | None = None
        self.low = self.high = self.centre = self.half = np.zeros((0, 3))
        rows = boxes[members]
        self.whole: _Box = (*rows[:, :3].min(axis=0).tolist(), *rows[:, 3:].max(axis=0).tolist())
        if len(members) > _NUMPY_CLUSTER:
            self.index = members
            self.low, self.high = rows[:, :3], rows[:, 3:]
            self.centre = (self.low + self.high) / 2
            self.half = (self.high - self.low) / 2


class _BroadPhase:
    """FCL's dynamic AABB tree (``DynamicAABBTreeCollisionManager``) over clusters of axis-aligned boxes.

    It only proposes candidates; the caller's functions make the exact tests, so the answers are those
    of a loop over every box. Each cluster of boxes (:func:`_clusters`) is registered as an ``fcl.Box``
    proxy of its bounds grown by :data:`_GROW` and found again in the callbacks by its centre
    (python-fcl hands the callbacks new wrapper objects, not the registered ones); clusters with the
    same centre share one proxy. A query moves a probe of the caller's to the query point: an FCL
    object whose axis-aligned box is the reach around the point (a tiny sphere for
    :class:`PointClearance`, a box that holds the robot at its pose for :class:`CollisionChecker`),
    so that one tree serves both. The boxes of a cluster are looked at one by one, or, past
    :data:`_NUMPY_CLUSTER` boxes, sifted with numpy by the caller's bounds first.

    Every box looked at and every exact test is counted in ``work`` (:class:`_Work`), whose poll may
    raise: FCL would swallow an exception raised in its callbacks, so the search is stopped there
    and the exception raised again when FCL returns.

    Parameters
    ----------
    boxes : (n, 6) float
        ``(lx, ly, lz, hx, hy, hz)`` of every box [m]; the callers' functions receive indices into it.
    work : _Work
    """

    def __init__(self, boxes: np.ndarray, rows: list[_Box], work: _Work) -> None:
        self._work = work
        self._rows = rows
        clusters = _clusters(boxes)
        order = np.concatenate(clusters)
        starts = np.cumsum([0] + [len(c) for c in clusters[:-1]])
        low = np.minimum.reduceat(boxes[order, :3], starts, axis=0)
        high = np.maximum.reduceat(boxes[order, 3:], starts, axis=0)
        centres = (low + high) / 2
        halves = np.maximum(centres - low, high - centres)
        # grouped by the bytes of the centre, which are those of the proxy's translation in the callbacks
        groups: dict[bytes, list[int]] = {}
        for c, key in enumerate(map(np.ndarray.tobytes, centres)):
            groups.setdefault(key, []).append(c)
        sizes = (2.0 * (halves + _GROW)).tolist()
        self._groups: dict[bytes, _Cluster] = {}
        proxies = []
        for key, ids in groups.items():
            if len(ids) == 1:
                members, size = clusters[ids[0]], sizes[ids[0]]
            else:
                members = np.concatenate([clusters[c] for c in ids])
                size = (2.0 * (halves[ids].max(axis=0) + _GROW)).tolist()
            proxy = fcl.CollisionObject(fcl.Box(*size))
            proxy.setTranslation(centres[ids[0]])  # cheaper than an fcl.Transform
            self._groups[key] = _Cluster(members, boxes)
            proxies.append(proxy)
        self._proxies = proxies  # the manager keeps raw pointers: hold the Python objects
        self._manager = fcl.DynamicAABBTreeCollisionManager()
        self._manager.registerObjects(proxies)
        self._manager.setup()
        self._t = np.zeros(3)
        self._contains: Callable[[int], bool] = _never
        self._reaches: Callable[[_Box], bool] = _never
        self._sift: Callable[[_Cluster], np.ndarray] = _none
        self._closer: Callable[[int, float], float] = _keep
        self._near = (0.0, 0.0, 0.0, 0.0)
        self._lower: Callable[[_Box], float] = _far
        self._bound: Callable[[_Cluster], np.ndarray] = _unbounded
        self._cut: Callable[[float], float] = _same
        self._found = False
        self._best = math.inf
        self._error: BaseException | None = None

    def _move(self, probe: fcl.CollisionObject, x: float, y: float, z: float) -> None:
        t = self._t
        t[0], t[1], t[2] = x, y, z
        probe.setTranslation(t)

    def _raise_stored(self) -> None:
        """Raise again the exception a callback stopped the search for."""
        error, self._error = self._error, None
        if error is not None:
            raise error

    def any_containing(
        self,
        probe: fcl.CollisionObject,
        x: float,
        y: float,
        z: float,
        contains: Callable[[int], bool],
        reaches: Callable[[_Box], bool],
        sift: Callable[[_Cluster], np.ndarray],
    ) -> bool:
        """Whether ``contains(i)`` is true for some box ``i`` within the probe's reach of ``(x, y, z)`` [m].

        ``probe`` is moved to the point; ``contains`` is called only for boxes of the clusters its
        axis-aligned box overlaps (to within :data:`_GROW`), and in a numpy cluster only if
        ``reaches(cluster.whole)``, for the boxes ``sift(cluster)`` marks (a superset of those
        ``contains`` accepts), until it first returns True.
        """
        self._move(probe, x, y, z)
        self._contains, self._reaches, self._sift = contains, reaches, sift
        self._found = False
        self._manager.collide(probe, None, self._on_overlap)
        self._raise_stored()
        return self._found

    def nearest(
        self,
        probe: fcl.CollisionObject,
        x: float,
        y: float,
        z: float,
        closer: Callable[[int, float], float],
        near: tuple[float, float, float, float],
        lower: Callable[[_Box], float],
        bound: Callable[[_Cluster], np.ndarray],
        cut: Callable[[float], float],
    ) -> float:
        """The smallest value ``closer`` reaches, visiting the boxes nearest ``(x, y, z)`` first.

        ``probe`` is moved to the point. ``closer(i, best)`` returns ``min(best, d_i)`` for a value
        ``d_i`` no smaller than the distance from the probe's axis-aligned box to box ``i``;
        ``near = (px, py, pz, offset)`` gives a quick lower bound of ``d_i``, the distance from
        ``(px, py, pz)`` to box ``i`` less ``offset``, by which the boxes of a small cluster are
        visited, nearest first (and not at all past the cut); ``lower(box)`` is a lower bound of
        that value for any box inside ``box`` (asked of a numpy cluster's ``whole``), and
        ``bound(cluster)`` gives such bounds for each box of a numpy cluster, which are visited in
        their order. Clusters and boxes whose bound is at least ``cut(best)`` are not visited
        (``cut(best) = best`` prunes exactly), and the search stops at 0. Returns ``inf`` when no
        box is visited.
        """
        self._move(probe, x, y, z)
        self._closer, self._near, self._lower, self._bound, self._cut = closer, near, lower, bound, cut
        self._best = math.inf
        self._manager.distance(probe, None, self._on_near)
        self._raise_stored()
        return self._best

    def _on_overlap(self, o1: fcl.CollisionObject, o2: fcl.CollisionObject, data: object) -> bool:
        try:
            cluster = self._groups[o1.getTranslation().tobytes()]
            if cluster.index is None:
                self._work.spend(len(cluster.members))
                candidates: Iterable[int] = cluster.members
            elif self._reaches(cluster.whole):  # (else no box of it can touch)
                self._work.spend(_sift_units(len(cluster.members)))
                candidates = cluster.index[self._sift(cluster)].tolist()
            else:
                return False
            contains = self._contains
            for i in candidates:
                if contains(i):
                    self._found = True
                    return True
            return False
        except BaseException as exc:  # noqa: BLE001 - FCL would swallow it: raised again once FCL returns
            self._error = exc
            return True

    def _on_near(self, o1: fcl.CollisionObject, o2: fcl.CollisionObject, data: object) -> tuple[bool, float]:
        try:
            cluster = self._groups[o1.getTranslation().tobytes()]
            best, closer, cut = self._best, self._closer, self._cut
            if cluster.index is None:
                self._work.spend(len(cluster.members))
                px, py, pz, offset = self._near
                limit, rows, ahead = cut(best), self._rows, []
                for i in cluster.members:
                    lx, ly, lz, hx, hy, hz = rows[i]
                    dx = lx - px if px < lx else (px - hx if px > hx else 0.0)
                    dy = ly - py if py < ly else (py - hy if py > hy else 0.0)
                    dz = lz - pz if pz < lz else (pz - hz if pz > hz else 0.0)
                    low = math.sqrt(dx * dx + dy * dy + dz * dz) - offset
                    if low < limit:
                        ahead.append((low, i))
                for low, i in sorted(ahead):
                    if low >= cut(best):
                        break  # this box and the ones after it are farther than the nearest one so far
                    best = closer(i, best)
            elif self._lower(cluster.whole) < cut(best):  # (else every box of it is beyond the cut)
                self._work.spend(_sift_units(len(cluster.members)))
                lower = self._bound(cluster)
                members = cluster.members
                for k, low in zip(np.argsort(lower).tolist(), np.sort(lower).tolist(), strict=True):
                    if low >= cut(best):
                        break  # this box and the ones after it are farther than the nearest one so far
                    best = closer(members[k], best)
            self._best = best
            return best <= 0.0, cut(best)
        except BaseException as exc:  # noqa: BLE001 - FCL would swallow it: raised again once FCL returns
            self._error = exc
            return True, 0.0


def _never(i: object) -> bool:
    return False


def _far(box: object) -> float:
    return math.inf


def _none(cluster: _Cluster) -> np.ndarray:
    return np.zeros(len(cluster.low), dtype=bool)


def _keep(i: int, best: float) -> float:
    return best


def _unbounded(cluster: _Cluster) -> np.ndarray:
    return np.full(len(cluster.members), math.inf)


def _same(best: float) -> float:
    return best


def _norms(gaps: np.ndarray) -> np.ndarray:
    """Row norms of an (m, 3) array."""
    return np.sqrt(np.einsum("ij,ij->i", gaps, gaps))


class _Index:
    """What the queries over one tuple of obstacles share, built once: their boxes, FCL objects, broad phase, work.

    The queries see *parts*: each obstacle is one part, except a :class:`~kat_ompl.world.obstacles.VoxelObstacle`,
    each of whose boxes is a part (taken from its arrays, with no object per box). A
    :class:`CollisionChecker` and the :class:`PointClearance` of its
    :meth:`~CollisionChecker.point_clearance` use the same one.

    Parameters
    ----------
    obstacles : tuple of Obstacle
    broad_phase : bool or None
        As for :class:`CollisionChecker`, by the number of parts.

    Attributes
    ----------
    obstacles : tuple of Obstacle
    array : (n, 6) float
        ``(lx, ly, lz, hx, hy, hz)`` of every part's bounding box [m] (an obstacle's ``bounds``, a voxel's box).
    boxes : list of tuple
        The rows of ``array`` as tuples of floats, for the loops.
    first_vertices : (n, 3) float
        A vertex of each part [m] (the first of an obstacle's ``vertices``, a corner of a voxel).
    broad : _BroadPhase or None
        The tree over ``array``, or None for the loop.
    work : _Work
        The work of every query over these parts, and its poll.
    """

    def __init__(self, obstacles: tuple[Obstacle, ...], broad_phase: bool | None) -> None:
        self.obstacles = obstacles
        arrays, firsts, owners, local = [], [], [], []
        plain: list[Obstacle] = []
        for ob in (*obstacles, None):
            if ob is not None and not isinstance(ob, VoxelObstacle):
                plain.append(ob)
                continue
            if plain:  # a run of plain obstacles: bounds from their vertices, in one pass
                vertices = [p.vertices for p in plain]
                starts = np.cumsum([0] + [len(v) for v in vertices[:-1]])
                stacked = np.concatenate(vertices)
                low = np.minimum.reduceat(stacked, starts, axis=0)
                arrays.append(np.hstack([low, np.maximum.reduceat(stacked, starts, axis=0)]))
                firsts.append(stacked[starts])
                owners += plain
                local.append(np.full(len(plain), -1))
                plain = []
            if ob is not None:
                arrays.append(ob.part_bounds)
                firsts.append(ob.part_corners)
                owners += [ob] * len(ob)
                local.append(np.arange(len(ob)))
        self.array: np.ndarray = np.concatenate(arrays) if arrays else np.zeros((0, 6))
        self.first_vertices = np.concatenate(firsts) if firsts else np.zeros((0, 3))
        self._owners: list[Obstacle] = owners
        self._local = np.concatenate(local) if local else np.zeros(0, dtype=int)
        rows: list[Any] = self.array.tolist()
        self.boxes: list[_Box] = list(map(tuple, rows))
        self.work = _Work()
        use_broad = len(owners) >= BROAD_PHASE_MIN if broad_phase is None else broad_phase
        self.broad = _BroadPhase(self.array, self.boxes, self.work) if use_broad and owners else None
        self._objects: list[fcl.CollisionObject | None] = [None] * len(owners)
        if self.broad is None:  # the loop: every object at once
            for i in range(len(owners)):
                self.fcl_object(i)

    def fcl_object(self, i: int) -> fcl.CollisionObject:
        """Part ``i``'s FCL object, built on first use (a large world builds only those near a query)."""
        obj = self._objects[i]
        if obj is None:
            owner = self._owners[i]
            obj = owner.part_fcl_object(int(self._local[i])) if isinstance(owner, VoxelObstacle) else owner.fcl_object()
            self._objects[i] = obj
        return obj

    def contains(self, i: int, x: float, y: float, z: float) -> bool:
        """Whether the world point is inside part ``i``."""
        owner = self._owners[i]
        if isinstance(owner, VoxelObstacle):
            return owner.part_contains(int(self._local[i]), x, y, z)
        return owner.contains(x, y, z)

    def point_distance(self, i: int, x: float, y: float, z: float) -> float | None:
        """Distance [m] from the world point to part ``i`` in closed form (a box, a voxel's box), else None."""
        owner = self._owners[i]
        if isinstance(owner, VoxelObstacle):
            return owner.part_distance(int(self._local[i]), x, y, z)
        if isinstance(owner, BoxObstacle):
            return owner.distance(x, y, z)
        return None


class CollisionChecker:
    """Collision and clearance queries of one robot against fixed obstacles.

    From :data:`BROAD_PHASE_MIN` parts on (obstacles, each box of a voxel map counted), candidates
    come from FCL's dynamic AABB tree (:class:`_BroadPhase`) instead of a loop over every part; the
    answers are the same. A clearance query that needs more than :data:`EXACT_DISTANCES` FCL distance
    computations prunes at :data:`CLEARANCE_TOLERANCE` and returns a lower bound within that fraction
    of the minimum (``docs/scenes.md``).

    Parameters
    ----------
    obstacles : iterable of Obstacle
        :class:`~kat_ompl.world.scene.BoxObstacle`, :class:`~kat_ompl.world.scene.MeshObstacle`,
        :class:`~kat_ompl.world.scene.WallObstacle` or :class:`~kat_ompl.world.scene.VoxelObstacle`
        objects (anything with ``bounds``, ``vertices``, ``fcl_object()`` and ``contains(x, y, z)``,
        or a voxel map's arrays).
    robot : RobotGeometry
        The robot's collision geometry.
    broad_phase : bool or None
        Use the broad phase (True), the loop (False), or decide by the part count (None).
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
        self._work = index.work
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
        self._body_centre, self._body_half = np.array((low + high) / 2), np.array((high - low) / 2)  # not trimesh's
        # the last pose's probe: (pose, (probe, centre)); the empty pose matches none
        self._probed: tuple[tuple[float, ...], tuple[fcl.CollisionObject, float, float, float]]
        self._probed = ((), (self._object, 0.0, 0.0, 0.0))
        # the last pose's frame for the bounds: (pose, (numpy arrays of _frame, floats of _scalars))
        self._framed: tuple[tuple[float, ...], tuple[tuple[np.ndarray, ...], tuple[float, ...]]] = ((), ((), ()))
        self._pose: tuple[float, float, float, Vector] = (0.0, 0.0, 0.0, (1.0, 0.0, 0.0, 0.0))
        self._placed = False
        # the last pose (x, y, z, qw, qx, qy, qz) the exact tests found free: a clearance query of it,
        # which usually follows its validity check, needs only the distance
        self._free: tuple[float, ...] = ()
        self._distances: dict[tuple[float, ...], float] = {}  # (x, y, z, qw, qx, qy, qz) -> distance
        self._pruning = _Pruning()

    def point_clearance(self) -> PointClearance:
        """The :class:`PointClearance` of the same obstacles, sharing this checker's boxes, FCL objects, broad phase."""
        return PointClearance._of(self._index)

    @property
    def work(self) -> int:
        """Units of work (:data:`POLL_WORK`) done so far by the queries of this checker and its point clearance."""
        return self._work.done

    @contextlib.contextmanager
    def polling(self, poll: Callable[[], None]) -> Iterator[None]:
        """Within the block, call ``poll()`` every :data:`POLL_WORK` units of query work (point clearance included).

        So that a caller with a deadline hears of it inside a long query, not only between queries:
        an exception ``poll`` raises ends the query it was called in and propagates from it (the checker
        stays usable). The poll of an enclosing block is restored at the end.
        """
        work = self._work
        outer, work.poll = work.poll, poll
        try:
            yield
        finally:
            work.poll = outer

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
            if self._broad.any_containing(*self._probe(x, y, z, quaternion), self._hits, self._reaches, self._sift):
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

    def _frame(self) -> tuple[np.ndarray, ...]:
        """The current pose for numpy: position, rotation (body to world), its absolute values, reach low and high."""
        return self._framing()[0]

    def _scalars(self) -> tuple[float, ...]:
        """The current pose as floats: position, rotation by rows, reach low and high (18)."""
        return self._framing()[1]

    def _framing(self) -> tuple[tuple[np.ndarray, ...], tuple[float, ...]]:
        x, y, z, quaternion = self._pose
        key = (x, y, z, *quaternion)
        if key != self._framed[0]:
            reach = self._reach(x, y, z, quaternion)
            rotation = quat_to_matrix(quaternion)
            low, high = np.array(reach[:3]), np.array(reach[3:])
            arrays = (np.array([x, y, z]), rotation, np.abs(rotation), low, high)
            self._framed = (key, (arrays, (x, y, z, *rotation.ravel().tolist(), *reach)))
        return self._framed[1]

    def _body_overlap(self, box: _Box) -> tuple[float, float, float, float, float, float]:
        """Per body axis, the gap between the box's bounds turned into the body frame and the robot's box [m],
        then per world axis the gap between the bounds and the reach box (each <= 0 where they overlap)."""
        lx, ly, lz, hx, hy, hz = box
        x, y, z, r00, r01, r02, r10, r11, r12, r20, r21, r22, ax, ay, az, bx, by, bz = self._scalars()
        cx, cy, cz, ex, ey, ez = self._body_box
        dx, dy, dz = (lx + hx) / 2 - x, (ly + hy) / 2 - y, (lz + hz) / 2 - z
        sx, sy, sz = (hx - lx) / 2, (hy - ly) / 2, (hz - lz) / 2
        return (
            abs(r00 * dx + r10 * dy + r20 * dz - cx) - abs(r00) * sx - abs(r10) * sy - abs(r20) * sz - ex,
            abs(r01 * dx + r11 * dy + r21 * dz - cy) - abs(r01) * sx - abs(r11) * sy - abs(r21) * sz - ey,
            abs(r02 * dx + r12 * dy + r22 * dz - cz) - abs(r02) * sx - abs(r12) * sy - abs(r22) * sz - ez,
            max(ax - hx, lx - bx),
            max(ay - hy, ly - by),
            max(az - hz, lz - bz),
        )

    def _reaches(self, box: _Box) -> bool:
        """Whether something inside the box may touch the robot at the current pose (:meth:`_sift` for one box)."""
        x, y, z, _ = self._pose
        lx, ly, lz, hx, hy, hz = box
        r = self._radius + _GROW
        if x < lx - r or x > hx + r or y < ly - r or y > hy + r or z < lz - r or z > hz + r:
            return False
        return max(self._body_overlap(box)) <= _GROW

    def _lower(self, box: _Box) -> float:
        """A lower bound [m] of the robot's distance to anything inside the box (:meth:`_bound` for one box)."""
        u, v, w, a, b, c = (max(g, 0.0) for g in self._body_overlap(box))
        return math.sqrt(max(u * u + v * v + w * w, a * a + b * b + c * c)) - _GROW

    def _body_gaps(self, cluster: _Cluster) -> np.ndarray:
        """(m, 3): per body axis, how far each box's bounds, turned into the body frame, are from the robot's box [m].

        Negative or zero on every axis where they overlap; the norm of the positive parts is a lower bound
        of the distance (the robot lies in its body-frame box, each box in its turned bounds).
        """
        p, rotation, absolute, _, _ = self._frame()
        centre = (cluster.centre - p) @ rotation  # R^T (c - p), row by row
        half = cluster.half @ absolute
        return np.abs(centre - self._body_centre) - half - self._body_half

    def _sift(self, cluster: _Cluster) -> np.ndarray:
        """Which boxes of a numpy cluster may touch the robot at the current pose (all that :meth:`_hits` accepts)."""
        p, _, _, low, high = self._frame()
        r = self._radius
        grown = ((cluster.low - r - _GROW <= p) & (p <= cluster.high + r + _GROW)).all(axis=1)
        reach = ((cluster.low <= high + _GROW) & (cluster.high >= low - _GROW)).all(axis=1)
        body = (self._body_gaps(cluster) <= _GROW).all(axis=1)
        out: np.ndarray = grown & reach & body
        return out

    def _bound(self, cluster: _Cluster) -> np.ndarray:
        """Lower bounds [m] of the robot's distance to the boxes of a numpy cluster, at the current pose.

        The larger of two, each less :data:`_GROW`: the gap between the reach box and the box's bounds in
        the world, and the gap between the robot's box and the box's bounds turned into the body frame.
        """
        _, _, _, low, high = self._frame()
        world = np.maximum(np.maximum(low - cluster.high, cluster.low - high), 0.0)
        body = np.maximum(self._body_gaps(cluster), 0.0)
        return np.maximum(_norms(world), _norms(body)) - _GROW

    def _hits(self, i: int) -> bool:
        """The loop's test of part ``i`` at the current pose: grown bounding box, then :meth:`_touches`."""
        x, y, z, _ = self._pose
        lx, ly, lz, hx, hy, hz = self._boxes[i]
        r = self._radius  # the loop's grown boxes, bit for bit: lx - r is lx + (-r)
        if x < lx - r or x > hx + r or y < ly - r or y > hy + r or z < lz - r or z > hz + r:
            return False
        return self._reaches(self._boxes[i]) and self._touches(i)

    def _touches(self, i: int) -> bool:
        """Exact test of part ``i`` at the current pose: FCL surfaces, then the two point tests."""
        x, y, z, quaternion = self._pose
        if not self._placed:
            self._place(x, y, z, quaternion)
            self._placed = True
        self._work.spend(_FCL_WORK)
        if fcl.collide(self._object, self._index.fcl_object(i), self._request):
            return True
        point = self._body_point
        if point is None:
            if self._index.contains(i, x, y, z):
                return True
        else:
            px, py, pz = _rotate(quaternion, *point)
            if self._index.contains(i, x + px, y + py, z + pz):
                return True
        if not self._fits[i]:
            return False
        vx, vy, vz = self._first_vertices[i].tolist()
        return self.robot.contains(*_rotate(quaternion, vx - x, vy - y, vz - z, inverse=True))

    def clearance(self, position: Vector, quaternion: Vector) -> float:
        """Minimum distance [m] between the robot and the obstacles.

        ``0.0`` in collision (never negative), ``inf`` without obstacles. Past :data:`EXACT_DISTANCES`
        FCL distance computations in one query, a lower bound within :data:`CLEARANCE_TOLERANCE` of it.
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
        """Distance of a free pose from FCL (a lower bound within the tolerance once :class:`_Pruning` loosens)."""
        self._place(x, y, z, quaternion)
        self._pose = (x, y, z, quaternion)
        pruning = self._pruning
        pruning.reset()
        if self._broad is not None:
            probe = self._probe(x, y, z, quaternion)
            near = (x, y, z, self._radius)
            best = self._broad.nearest(*probe, self._closer, near, self._lower, self._bound, pruning.cut)
        else:
            # nearest bounding box first, so that the obstacles beyond the nearest distance cost no FCL call
            best = math.inf
            radius = self._radius
            for gap, i in sorted((_gap(box, x, y, z), i) for i, box in enumerate(self._boxes)):
                if gap - radius >= pruning.cut(best):
                    break  # this box and the ones after it are farther than the nearest obstacle so far
                best = self._closer(i, best)
        return max(pruning.cut(best), 0.0)

    def _closer(self, i: int, best: float) -> float:
        """``min(best, distance to part i)``; no FCL call when its bounds are farther than the cut (:meth:`_lower`)."""
        x, y, z, _ = self._pose
        pruning = self._pruning
        box = self._boxes[i]
        if _gap(box, x, y, z) - self._radius >= pruning.cut(best) or self._lower(box) >= pruning.cut(best):
            return best
        self._work.spend(_FCL_WORK)
        pruning.computing()
        d: float = fcl.distance(self._object, self._index.fcl_object(i), self._distance_request, self._distance_result)
        return d if d < best else best


class PointClearance:
    """Distance [m] from a point to the scene's obstacles (0 inside one): the workspace query of KAT's lifted stage.

    Parameters
    ----------
    obstacles : iterable of obstacles
        Scene obstacles (``bounds``, ``fcl_object()`` and ``contains(x, y, z)``, or voxel maps).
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
        self._index = index
        self._boxes = index.boxes
        self._broad = index.broad
        self._work = index.work
        self._point = fcl.CollisionObject(fcl.Sphere(1e-9))  # also the broad phase's probe
        self._request = fcl.DistanceRequest()
        # one result for every query, set so that python-fcl never copies nearest points into it
        self._result = fcl.DistanceResult()
        self._result.min_distance = -math.inf
        self._t = np.zeros(3)
        self._xyz = (0.0, 0.0, 0.0)
        self._p = np.zeros(3)
        self._pruning = _Pruning()

    def __call__(self, x: float, y: float, z: float) -> float:
        self._xyz = (x, y, z)
        pruning = self._pruning
        pruning.reset()
        if self._broad is not None:  # it moves the point
            self._p = np.array([x, y, z])
            broad = self._broad
            near = (x, y, z, 0.0)
            best = broad.nearest(self._point, x, y, z, self._closer, near, self._lower, self._bound, pruning.cut)
            return max(pruning.cut(best), 0.0)
        t = self._t
        t[0], t[1], t[2] = x, y, z
        self._point.setTranslation(t)
        # nearest bounding box first, so that the obstacles beyond the nearest distance cost no query
        best = math.inf
        for gap, i in sorted((_gap(box, x, y, z), i) for i, box in enumerate(self._boxes)):
            if gap >= pruning.cut(best):
                break  # this box and the ones after it are farther than the nearest obstacle so far
            best = self._closer(i, best)
            if best <= 0.0:
                break
        return max(pruning.cut(best), 0.0)

    def _lower(self, box: _Box) -> float:
        """A lower bound [m] of the point's distance to anything inside the box."""
        x, y, z = self._xyz
        return _gap(box, x, y, z) - _GROW

    def _bound(self, cluster: _Cluster) -> np.ndarray:
        """Lower bounds [m] of the point's distance to the boxes of a numpy cluster: the gaps to their bounds."""
        p = self._p
        gaps = np.maximum(np.maximum(cluster.low - p, p - cluster.high), 0.0)
        return _norms(gaps) - _GROW

    def _closer(self, i: int, best: float) -> float:
        """``min(best, distance to part i)``: 0 inside it; no FCL call when its bounding box is farther than the cut."""
        x, y, z = self._xyz
        pruning = self._pruning
        if _gap(self._boxes[i], x, y, z) >= pruning.cut(best):
            return best  # its bounding box is farther than the nearest obstacle so far (so the point is not inside)
        d = self._index.point_distance(i, x, y, z)
        if d is not None:  # a box, or a box of a voxel map: its distance in closed form
            return d if d < best else best
        if self._index.contains(i, x, y, z):
            return 0.0
        self._work.spend(_FCL_WORK)
        pruning.computing()
        d = fcl.distance(self._point, self._index.fcl_object(i), self._request, self._result)
        return d if d < best else best
