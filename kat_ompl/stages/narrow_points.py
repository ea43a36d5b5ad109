"""Stage 2, the paper's Algorithm 2: narrow points on the holonomic path and their clusters.

A configuration of the (densified) holonomic path is a narrow point when at
least ``count`` of its four neighbours, displaced by ``offset`` along the two
axes perpendicular to the path ("4-connected neighbours"), are in collision.
Narrow points are clustered into one centre per passage: the number of
clusters is chosen adaptively, a new cluster starting where consecutive
narrow points lie more than ``gap`` apart along the path; each cluster's
centroid (mean position, sign-aligned mean quaternion) is the centre
``c*_nar``, and the path configuration nearest to it is ``c^n_nar`` whose
tangent is the path direction there.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..toolkit.paths import perpendicular_basis, tangents
from ..toolkit.view import ProblemView

__all__ = ["NarrowPassage", "cluster", "find_narrow_points"]


@dataclasses.dataclass(frozen=True)
class NarrowPassage:
    """One narrow passage of the holonomic path.

    Attributes
    ----------
    centre : (7,) float
        Cluster centroid ``c*_nar`` ``[x y z qw qx qy qz]`` (may be in collision).
    nearest : (7,) float
        Path configuration ``c^n_nar`` nearest to the centre.
    tangent : (3,) float
        Unit direction of the path at ``nearest``.
    members : (k,) int
        Indices of the narrow points in the densified path.
    length : float
        Path length spanned by the members [m].
    """

    centre: np.ndarray
    nearest: np.ndarray
    tangent: np.ndarray
    members: np.ndarray
    length: float


def find_narrow_points(path: np.ndarray, view: ProblemView, offset: float, count: int) -> np.ndarray:
    """Indices of the path configurations with at least ``count`` colliding 4-connected neighbours."""
    tan = tangents(path)
    found = []
    for i, (c, t) in enumerate(zip(path, tan, strict=True)):
        n1, n2 = perpendicular_basis(t)
        hits = 0
        for k, d in enumerate((n1, -n1, n2, -n2)):
            moved = np.concatenate([c[:3] + offset * d, c[3:]])
            hits += not view.pose_valid(moved)
            if hits + (3 - k) < count:
                break
        if hits >= count:
            found.append(i)
    return np.array(found, dtype=int)


def _mean_quaternion(qs: np.ndarray) -> np.ndarray:
    ref = qs[0]
    aligned = np.where((qs @ ref)[:, None] < 0, -qs, qs)
    m = aligned.mean(axis=0)
    return m / np.linalg.norm(m)


def cluster(path: np.ndarray, indices: np.ndarray, gap: float) -> list[NarrowPassage]:
    """Group narrow points into passages (adaptive k-centroids along the path).

    Parameters
    ----------
    path : (n, 7) float
        Densified holonomic path.
    indices : (k,) int
        Narrow points, increasing.
    gap : float
        Path length [m] between consecutive narrow points that starts a new cluster.
    """
    if len(indices) == 0:
        return []
    seg = np.linalg.norm(np.diff(path[:, :3], axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    groups: list[list[int]] = [[int(indices[0])]]
    for i in indices[1:]:
        if arc[i] - arc[groups[-1][-1]] > gap:
            groups.append([])
        groups[-1].append(int(i))
    tan = tangents(path)
    out = []
    for g in groups:
        members = np.array(g)
        centre = np.concatenate([path[members, :3].mean(axis=0), _mean_quaternion(path[members, 3:])])
        near = int(np.argmin(np.linalg.norm(path[:, :3] - centre[:3], axis=1)))
        out.append(
            NarrowPassage(
                centre=centre,
                nearest=path[near].copy(),
                tangent=tan[near].copy(),
                members=members,
                length=float(arc[members[-1]] - arc[members[0]]),
            )
        )
    return out
