"""Whether a point is inside a closed triangle mesh: the generalized winding number, and a fast exact equal of it.

:func:`winding_number` sums the solid angles of every triangle: exact and robust, but it costs
O(triangles) a point (63 ms for a floor of 196,608 triangles). :class:`SolidTest` gives the same
answer, ``winding_number(triangles, p) > 0.5``, from the triangles a vertical ray from the point
crosses: for a closed mesh whose triangles are consistently oriented, the winding number is the
number of triangles the ray leaves the solid through minus the number it enters through, as long as
the ray passes no edge and the point lies on no triangle. A grid over x and y gives the few
triangles under or over the point. Where a point is within :data:`ON_SURFACE` of an edge the ray
meets, or of a triangle's plane where the ray meets it, the sum decides (:func:`winding_number`), so
the answer is the sum's in every case.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import trimesh

__all__ = ["GRID_MIN", "ON_SURFACE", "SolidTest", "winding_number"]

ON_SURFACE = 1e-9
"""Distance [m] (times the mesh's size when that is above 1 m) from an edge or a plane within which
:class:`SolidTest` leaves a point to :func:`winding_number`."""
GRID_MIN = 64
"""Fewest triangles for which :class:`SolidTest` counts crossings; below, the sum over every triangle is as cheap
(about 50 us either way at 48 triangles; at 192 the sum 85 us, the count 42 us)."""
_ENTRIES_PER_TRIANGLE = 3
"""Most grid entries a triangle has on average; larger triangles make the grid coarser."""


def winding_number(triangles: np.ndarray, point: Iterable[float]) -> float:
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


class SolidTest:
    """``winding_number(triangles, (x, y, z)) > 0.5`` for a closed mesh, from a vertical ray's crossings.

    Parameters
    ----------
    triangles : (n, 3, 3) float
        The mesh's triangles, world frame [m].
    consistent : bool
        Whether the triangles are consistently oriented (trimesh's ``is_winding_consistent``). When
        not, the winding number need not be a whole number, and every point goes to
        :func:`winding_number`; so it does for a mesh of fewer than :data:`GRID_MIN` triangles.

    The grid is built on the first call (about 0.2 s for 2 x 10^5 triangles); then a call costs tens
    of microseconds (about 80 us on those).
    """

    def __init__(self, triangles: np.ndarray, consistent: bool) -> None:
        self.triangles = triangles
        self._consistent = consistent
        self._grid: _Grid | None = None

    @classmethod
    def of(cls, mesh: trimesh.Trimesh) -> SolidTest | None:
        """The test of a watertight mesh; ``None`` for an open one, which encloses nothing."""
        return cls(np.array(mesh.triangles), mesh.is_winding_consistent) if mesh.is_watertight else None

    def __call__(self, x: float, y: float, z: float) -> bool:
        """Whether the point ``(x, y, z)`` [m] is inside (a winding number above 0.5)."""
        if self._consistent and len(self.triangles) >= GRID_MIN:
            if self._grid is None:
                self._grid = _Grid(self.triangles)
            count = self._grid.crossings(x, y, z)
            if count is not None:
                return count > 0.5
        return winding_number(self.triangles, (x, y, z)) > 0.5


class _Grid:
    """The triangles' x-y bounding boxes over a uniform grid, and what a crossing test needs of each triangle."""

    def __init__(self, triangles: np.ndarray) -> None:
        t = np.asarray(triangles, dtype=float)  # (n, 3, 3), n >= 1
        n = len(t)
        extent = float(np.ptp(t.reshape(-1, 3), axis=0).max())
        self.tol = ON_SURFACE * max(1.0, extent)
        low = t[:, :, :2].min(axis=1) - 2.0 * self.tol
        high = t[:, :, :2].max(axis=1) + 2.0 * self.tol
        self.origin = low.min(axis=0)
        span = high.max(axis=0) - self.origin  # > 0: the boxes are grown
        # cells of about two triangles' area; never finer than 4 n cells along the longer side
        cell = max(2.0 * math.sqrt(float(span[0] * span[1]) / n), float(span.max()) / (4.0 * n))
        while True:  # coarser until the triangles' boxes make at most a few entries each
            first = np.floor((low - self.origin) / cell).astype(np.int64)
            last = np.floor((high - self.origin) / cell).astype(np.int64)
            counts = np.prod(last - first + 1, axis=1)
            if int(counts.sum()) <= _ENTRIES_PER_TRIANGLE * n + 1024:
                break
            cell *= 2.0
        self.cell = cell
        self.shape = (int(last[:, 0].max()) + 1, int(last[:, 1].max()) + 1)
        # every (triangle, cell) pair of the boxes, by cell: cell k holds ids[starts[k]:starts[k + 1]]
        owner = np.repeat(np.arange(n), counts)
        rank = np.arange(int(counts.sum())) - np.repeat(np.cumsum(counts) - counts, counts)
        width = (last[:, 0] - first[:, 0] + 1)[owner]
        cells = (first[owner, 0] + rank % width) * self.shape[1] + first[owner, 1] + rank // width
        order = np.argsort(cells, kind="stable")
        self.ids = owner[order]
        self.starts = np.searchsorted(cells[order], np.arange(self.shape[0] * self.shape[1] + 1))
        # per triangle: corners, edges, orientation of the x-y projection, plane
        a, b, c = t[:, 0], t[:, 1], t[:, 2]
        self.corners = t
        self.edges = np.stack([b - a, c - b, a - c], axis=1)[:, :, :2]  # (n, 3, 2)
        lengths = np.linalg.norm(self.edges, axis=2)
        self.inverse = np.divide(1.0, lengths, out=np.zeros_like(lengths), where=lengths > 0)
        area2 = self.edges[:, 0, 0] * (c - a)[:, 1] - self.edges[:, 0, 1] * (c - a)[:, 0]
        height = np.abs(area2) / np.maximum(lengths.max(axis=1), 1e-300)
        # +1 where the projection turns counterclockwise (the normal points up), -1 clockwise, 0 for a
        # sliver (projected height under 4 tol: no point inside it is more than 2 tol from its edges)
        self.orientation = np.where(height < 4.0 * self.tol, 0.0, np.sign(area2))
        normal = np.cross(b - a, c - a)
        size = np.linalg.norm(normal, axis=1)
        self.normal = normal / np.maximum(size, 1e-300)[:, None]
        # how much rounding a signed distance to the plane can carry, per metre from the first corner
        self.spread = 8.0 * np.finfo(float).eps * np.linalg.norm(b - a, axis=1) * np.linalg.norm(c - a, axis=1)
        self.spread /= np.maximum(size, 1e-300)

    def crossings(self, x: float, y: float, z: float) -> float | None:
        """Triangles the upward ray from ``(x, y, z)`` leaves the solid through, minus those it enters through.

        ``None`` when the ray comes within :attr:`tol` of an edge or the point of a triangle's plane
        where the ray meets it: then the caller asks the winding number.
        """
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
            return None  # no cell to look in; the sum answers as it always did
        i = math.floor((x - self.origin[0]) / self.cell)
        j = math.floor((y - self.origin[1]) / self.cell)
        if not (0 <= i < self.shape[0] and 0 <= j < self.shape[1]):
            return 0.0  # beside every triangle: the ray meets none
        k = i * self.shape[1] + j
        ids = self.ids[self.starts[k] : self.starts[k + 1]]
        if len(ids) == 0:
            return 0.0
        corners = self.corners[ids]
        rel = np.array([x, y]) - corners[:, :, :2]  # (m, 3, 2): from each corner to the point
        edges = self.edges[ids]
        # signed distances to the three edge lines, positive on the side the triangle lies
        side = (edges[:, :, 0] * rel[:, :, 1] - edges[:, :, 1] * rel[:, :, 0]) * self.inverse[ids]
        orientation = self.orientation[ids]
        side *= orientation[:, None]
        tol = self.tol
        over = (side > tol).all(axis=1)
        beside = (side < -tol).any(axis=1)
        sliver = orientation == 0.0
        if np.any(~over & ~beside & ~sliver):
            return None  # within tol of an edge of a triangle the ray may meet
        if sliver.any() and _near_segments(rel[sliver], edges[sliver]) < 2.0 * tol:
            return None  # by a triangle seen edge-on
        if not over.any():
            return 0.0
        ids, corners = ids[over], corners[over]
        offset = np.array([x, y, z]) - corners[:, 0]
        distance = np.einsum("ij,ij->i", offset, self.normal[ids])  # signed, along the normal
        if np.any(np.abs(distance) <= tol + self.spread[ids] * np.linalg.norm(offset, axis=1)):
            return None  # on a triangle's plane where the ray meets it
        # the ray meets the triangles above the point, that is behind their normal's up side (or ahead of a down one)
        up = orientation[over]
        above = distance * up < 0.0
        return float(up[above].sum())


def _near_segments(rel: np.ndarray, edges: np.ndarray) -> float:
    """Smallest distance [m] from the point to the projected edges; ``rel`` (m, 3, 2) from each corner to it."""
    length2 = np.einsum("ijk,ijk->ij", edges, edges)
    t = np.clip(
        np.divide(np.einsum("ijk,ijk->ij", rel, edges), length2, out=np.zeros_like(length2), where=length2 > 0),
        0.0,
        1.0,
    )
    gap = rel - t[:, :, None] * edges
    return float(np.sqrt(np.einsum("ijk,ijk->ij", gap, gap)).min())
