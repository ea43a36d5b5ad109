"""Nearest-neighbour search for planner trees, and the state embeddings it works in.

:class:`NearestNeighbors` answers exact Euclidean nearest-neighbour queries over a
set of points that grows one point at a time (a planner tree) and from which
points can be removed (the white list of :mod:`kat_ompl.planners.whitelist_rrt`).
It keeps most points in a :class:`scipy.spatial.cKDTree` and the most recent ones
in a numpy buffer that is scanned linearly. When the buffer holds more than
``c sqrt(n)`` points (``n`` in the kd-tree) they are merged in by rebuilding the
kd-tree. This balances the two costs: a scan of ``m`` buffered points costs
``O(m)`` per query, and a rebuild of ``n`` points costs ``O(n log n)`` once every
``m`` insertions; with ``m ~ sqrt(n)`` both are ``O(sqrt(n))`` per operation, with
small constants (``benchmarks/nn_scaling.py`` measures them). A purely geometric
schedule (rebuild when the buffer reaches a fixed fraction of ``n``) makes
rebuilds cheaper but scans ``O(n)`` per query.

Removal is lazy: a removed point stays in the kd-tree, flagged dead, queries
step over it, and the next rebuild drops it. A rebuild also happens when half
the kd-tree is dead, or when queries have stepped over as many dead points as a
rebuild costs. Removed points cluster where the white list is queried (around
the goal), so the sorted answer of a query that had to step over dead points is
kept: repeating the same query (a fixed goal state) continues down that list
instead of searching the kd-tree again.

:func:`embedding_for` maps OMPL states to vectors whose Euclidean distance
approximates the state space's distance, so that the tree can be searched with
:class:`NearestNeighbors`:

- ``RealVectorStateSpace``: the coordinates themselves (the metric is exact).
- ``SE3StateSpace``: ``[wp x, wp y, wp z, wr q]`` with the unit quaternion ``q``
  and the space's subspace weights ``wp`` (position) and ``wr`` (rotation).
  Since ``q`` and ``-q`` are the same rotation, every state is stored twice,
  once with each sign, and a query uses one sign: the distance to the nearer
  copy is ``sqrt(wp^2 |dp|^2 + wr^2 min(|q1 - q2|, |q1 + q2|)^2)``, a proper
  metric on SE(3). OMPL's SE(3) distance is ``wp |dp| + wr acos(|q1 . q2|)``
  (the SO(3) part lies in ``[0, pi/2]``). With ``theta = acos(|q1 . q2|)`` the
  chord is ``2 sin(theta / 2)``, equal to ``theta`` to second order and at least
  ``0.9 theta`` on the whole range, and the two parts are combined as a
  Euclidean norm instead of a sum, so the embedded distance lies between
  ``0.9 / sqrt(2)`` and ``1`` times ``si.distance``. The neighbour found is
  therefore the nearest one for this metric, which can differ from the nearest
  one for ``si.distance`` when two candidates are almost equally far; the
  planner still measures and interpolates motions with OMPL's own distance and
  ``interpolate``.
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np
import ompl.base as ob
from scipy.spatial import cKDTree

from ..errors import KATError

__all__ = ["NearestNeighbors", "RealVectorEmbedding", "SE3Embedding", "StateEmbedding", "embedding_for"]


_WASTE_PER_ROW = 0.25  # rebuild once queries stepping over dead rows have fetched this many rows per kd-tree row


class NearestNeighbors:
    """Exact Euclidean nearest neighbour over points that are added and removed one by one.

    Each entry is a node id (a non-negative int) with one or more points (rows);
    the distance of an entry to a query is the distance to its nearest row.
    Several rows per entry represent states with several coordinates, such as
    the two signs of a quaternion.

    Parameters
    ----------
    dim : int
        Dimension of the points.
    min_buffer : int, optional
        Smallest number of buffered rows that triggers a rebuild; below a few
        hundred points a linear scan is faster than a kd-tree query.
    buffer_factor : float, optional
        The buffer is merged into the kd-tree when it holds more than
        ``max(min_buffer, buffer_factor * sqrt(n))`` rows, ``n`` the kd-tree's
        rows. The default suits one query per insertion; a structure queried
        more rarely than it grows (a white list) does better with a larger one.
    leafsize : int, optional
        Leaf size of the kd-tree.
    """

    def __init__(self, dim: int, *, min_buffer: int = 512, buffer_factor: float = 4.0, leafsize: int = 16) -> None:
        if dim < 1:
            raise ValueError(f"NearestNeighbors: dim must be >= 1, got {dim}")
        if min_buffer < 1 or not buffer_factor > 0:
            raise ValueError(
                f"NearestNeighbors: need min_buffer >= 1 and buffer_factor > 0, got {min_buffer}, {buffer_factor}"
            )
        self.dim = dim
        self._min_buffer = min_buffer
        self._buffer_factor = buffer_factor
        self._leafsize = leafsize
        self._rows: dict[int, int] = {}  # live id -> number of rows
        self._buf = np.empty((2 * min_buffer, dim))
        self._buf_ids = np.empty(2 * min_buffer, dtype=np.int64)
        self._buf_n = 0
        self._in_buffer: set[int] = set()
        self._tree: cKDTree | None = None
        self._tree_ids = np.empty(0, dtype=np.int64)  # sorted, so an id's rows are found by bisection
        self._tree_alive = np.empty(0, dtype=bool)
        self._dead_rows = 0
        self._wasted = 0  # rows returned by kd-tree queries past a dead nearest row, since the last rebuild
        self._k_hint = 2
        self._cache_q: np.ndarray | None = None
        self._cache: tuple[np.ndarray, np.ndarray] = (np.empty(0), np.empty(0, dtype=np.int64))

    def __len__(self) -> int:
        """Number of live entries (node ids)."""
        return len(self._rows)

    def __contains__(self, node_id: object) -> bool:
        return node_id in self._rows

    def clear(self) -> None:
        """Remove every entry."""
        self._rows.clear()
        self._buf_n = 0
        self._in_buffer.clear()
        self._set_tree(None, np.empty(0, dtype=np.int64))

    def add(self, vec: np.ndarray, node_id: int) -> None:
        """Add an entry.

        Parameters
        ----------
        vec : (dim,) or (k, dim) float
            The entry's point, or its ``k`` points.
        node_id : int
            Non-negative id returned by :meth:`nearest`; must not be present.
        """
        rows = np.asarray(vec, dtype=float)
        if rows.ndim == 1:
            rows = rows[np.newaxis]
        if rows.ndim != 2 or rows.shape[1] != self.dim or len(rows) == 0:
            raise ValueError(f"NearestNeighbors: expected shape ({self.dim},) or (k, {self.dim}), got {rows.shape}")
        if node_id < 0 or node_id in self._rows:
            raise ValueError(f"NearestNeighbors: node id {node_id} is negative or already present")
        k = len(rows)
        n = self._buf_n
        if n + k > len(self._buf):
            size = max(2 * len(self._buf), n + k)
            self._buf = np.resize(self._buf, (size, self.dim))
            self._buf_ids = np.resize(self._buf_ids, size)
        self._buf[n : n + k] = rows
        self._buf_ids[n : n + k] = node_id
        self._buf_n = n + k
        self._rows[node_id] = k
        self._in_buffer.add(node_id)
        if self._buf_n > self._limit():
            self._rebuild()

    def remove(self, node_id: int) -> None:
        """Remove an entry; raises ``KeyError`` if it is not present."""
        try:
            k = self._rows.pop(node_id)
        except KeyError:
            raise KeyError(f"NearestNeighbors: node id {node_id} is not present") from None
        if node_id in self._in_buffer:
            self._in_buffer.remove(node_id)
            for i in np.flatnonzero(self._buf_ids[: self._buf_n] == node_id)[::-1]:
                last = self._buf_n - 1
                self._buf[i] = self._buf[last]
                self._buf_ids[i] = self._buf_ids[last]
                self._buf_n = last
            return
        lo = int(np.searchsorted(self._tree_ids, node_id, side="left"))
        self._tree_alive[lo : lo + k] = False
        self._dead_rows += k
        if 2 * self._dead_rows > len(self._tree_ids):
            self._rebuild()

    def nearest(self, vec: np.ndarray) -> int:
        """Id of the entry nearest to ``vec`` (ties broken arbitrarily).

        Parameters
        ----------
        vec : (dim,) float
            Query point.

        Raises
        ------
        LookupError
            If the structure is empty.
        """
        self._require_entries()
        return self._nearest(np.asarray(vec, dtype=float))[1]

    def _require_entries(self) -> None:
        if not self._rows:
            raise LookupError("NearestNeighbors: no entries")

    def _nearest(self, q: np.ndarray) -> tuple[float, int]:
        """Squared distance and id of the entry nearest to ``q`` (the structure not empty)."""
        best_d2 = math.inf
        best = -1
        n = self._buf_n
        if n:
            diff = self._buf[:n] - q
            d2 = np.einsum("ij,ij->i", diff, diff)
            i = int(d2.argmin())
            best_d2 = float(d2[i])
            best = int(self._buf_ids[i])
        tree = self._tree
        if tree is None or tree.n == self._dead_rows:
            return best_d2, best
        d, node = self._tree_nearest(q, tree)
        if self._wasted > _WASTE_PER_ROW * tree.n:
            self._rebuild()
        return (d * d, node) if d * d < best_d2 else (best_d2, best)

    def nearest_many(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Ids of the entries nearest to each row of ``points``, and the squared distances to them.

        The answers of :meth:`nearest` row by row (up to rounding between entries at the same
        distance), in one kd-tree query and one scan of the buffer for all rows: a planner that draws
        its uniform samples ahead pays the Python cost of a query once per batch.

        ``points`` is ``(k, dim)``; an empty structure raises ``LookupError`` as :meth:`nearest` does.
        """
        self._require_entries()
        q = np.asarray(points, dtype=float)
        if self._dead_rows:  # removed entries still in the kd-tree: row by row
            found = [self._nearest(row) for row in q]
            return np.array([i for _, i in found], dtype=np.int64), np.array([d2 for d2, _ in found])
        best_d2 = np.full(len(q), math.inf)
        best = np.full(len(q), -1, dtype=np.int64)
        n = self._buf_n
        if n:
            d2 = np.zeros((len(q), n))
            for k in range(self.dim):
                d2 += (q[:, k, np.newaxis] - self._buf[np.newaxis, :n, k]) ** 2
            j = d2.argmin(axis=1)
            best_d2 = d2[np.arange(len(q)), j]
            best = self._buf_ids[j]
        if self._tree is not None:
            d, i = self._tree.query(q)
            nearer = d * d < best_d2
            best_d2 = np.where(nearer, d * d, best_d2)
            best = np.where(nearer, self._tree_ids[i], best)
        return best, best_d2

    def _tree_nearest(self, q: np.ndarray, tree: cKDTree) -> tuple[float, int]:
        """Distance and id of the nearest live kd-tree row, ``(inf, -1)`` if there is none.

        When the nearest row is dead, asks for ever more neighbours (4 times
        as many each round, starting from the number the previous such query
        needed) until one is live, and keeps the sorted answer: the kd-tree
        does not change until the next rebuild, so a repeated query (the same
        goal state, again and again) only looks further down that list. The
        rows each round asks for count as wasted work, which triggers a
        rebuild once it outweighs one.
        """
        if self._cache_q is not None and np.array_equal(q, self._cache_q):
            dists, idx = self._cache
        else:
            d, i = tree.query(q)
            if self._tree_alive[i]:
                return d, int(self._tree_ids[i])
            dists, idx = tree.query(q, k=min(tree.n, self._k_hint))
            self._wasted += len(idx)
        while True:
            alive = self._tree_alive[idx]
            if alive.any():
                j = int(alive.argmax())
                self._k_hint = max(self._k_hint, j + 1)
                self._cache_q, self._cache = q.copy(), (dists, idx)
                return float(dists[j]), int(self._tree_ids[idx[j]])
            if len(idx) == tree.n:
                return math.inf, -1
            dists, idx = tree.query(q, k=min(tree.n, 4 * len(idx)))
            self._wasted += len(idx)

    def _limit(self) -> int:
        rows = 0 if self._tree is None else self._tree.n
        return max(self._min_buffer, int(self._buffer_factor * math.sqrt(rows)))

    def _rebuild(self) -> None:
        pts = self._buf[: self._buf_n]
        ids = self._buf_ids[: self._buf_n]
        if self._tree is not None:
            alive = self._tree_alive
            pts = np.concatenate([self._tree.data[alive], pts])
            ids = np.concatenate([self._tree_ids[alive], ids])
        order = np.argsort(ids, kind="stable")
        self._buf_n = 0
        self._in_buffer.clear()
        self._set_tree(pts[order] if len(order) else None, ids[order])

    def _set_tree(self, pts: np.ndarray | None, ids: np.ndarray) -> None:
        self._tree = (
            None if pts is None else cKDTree(pts, leafsize=self._leafsize, compact_nodes=False, balanced_tree=False)
        )
        self._tree_ids = ids
        self._tree_alive = np.ones(len(ids), dtype=bool)
        self._dead_rows = 0
        self._wasted = 0
        self._k_hint = 2
        self._cache_q = None


class StateEmbedding(Protocol):
    """Maps states of one OMPL state space to points for :class:`NearestNeighbors`."""

    dim: int

    def rows(self, state: ob.State) -> np.ndarray:
        """All points that represent ``state``, shape ``(k, dim)``: insert these."""
        ...

    def vector(self, state: ob.State) -> np.ndarray:
        """One point that represents ``state``, shape ``(dim,)``: query with this."""
        ...


class RealVectorEmbedding:
    """The coordinates of a ``RealVectorStateSpace`` state (OMPL's L2 distance, exactly).

    Parameters
    ----------
    dim : int
        Dimension of the space.
    """

    def __init__(self, dim: int) -> None:
        self.dim = dim
        self._index = range(dim)

    def vector(self, state: ob.State) -> np.ndarray:
        """Coordinates, shape ``(dim,)``."""
        return np.array([state[i] for i in self._index])

    def rows(self, state: ob.State) -> np.ndarray:
        """Coordinates, shape ``(1, dim)``."""
        return self.vector(state)[np.newaxis]


class SE3Embedding:
    """``[wp x, wp y, wp z, wr qw, wr qx, wr qy, wr qz]`` of an ``SE3StateSpace`` state.

    Parameters
    ----------
    position_weight, rotation_weight : float
        The SE(3) space's subspace weights (1 and 1 by default in OMPL).
    """

    dim = 7

    def __init__(self, position_weight: float = 1.0, rotation_weight: float = 1.0) -> None:
        self._wp = position_weight
        self._wr = rotation_weight

    def vector(self, state: ob.State) -> np.ndarray:
        """Embedded point with the quaternion as stored, shape ``(7,)``."""
        wp, wr = self._wp, self._wr
        r = state.rotation()
        return np.array(
            [wp * state.getX(), wp * state.getY(), wp * state.getZ(), wr * r.w, wr * r.x, wr * r.y, wr * r.z]
        )

    def rows(self, state: ob.State) -> np.ndarray:
        """Embedded points for ``q`` and ``-q``, shape ``(2, 7)``."""
        v = self.vector(state)
        flipped = v.copy()
        flipped[3:] = -flipped[3:]
        return np.stack([v, flipped])


def embedding_for(space: ob.StateSpace) -> StateEmbedding:
    """The embedding for states of ``space``.

    Parameters
    ----------
    space : ompl.base.StateSpace
        An ``SE3StateSpace`` or a ``RealVectorStateSpace``.

    Raises
    ------
    KATError
        For any other kind of state space.
    """
    if isinstance(space, ob.SE3StateSpace):
        return SE3Embedding(space.getSubspaceWeight(0), space.getSubspaceWeight(1))
    if isinstance(space, ob.RealVectorStateSpace):
        return RealVectorEmbedding(space.getDimension())
    raise KATError(
        f"nearest-neighbour search supports SE3StateSpace and RealVectorStateSpace states, "
        f"not {type(space).__name__} ({space.getName()!r})"
    )
