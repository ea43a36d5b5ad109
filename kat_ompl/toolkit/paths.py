"""Geometry of holonomic paths: densification, tangents and the plane across a path.

Shared by the stages (stage 1 lifts a lead path, stage 2 looks across the
path, stage 3 samples in the plane across it), so none of them borrows from
another.
"""

from __future__ import annotations

import math

import numpy as np

from ..dynamics.rotations import cross, slerp

__all__ = ["densify", "perpendicular_basis", "tangents"]


def densify(path: np.ndarray, spacing: float) -> np.ndarray:
    """Insert poses so that consecutive positions are at most ``spacing`` apart.

    Parameters
    ----------
    path : (n, 7) float
    spacing : float [m]

    Returns
    -------
    (m, 7) float
    """
    out = [path[0]]
    for a, b in zip(path[:-1], path[1:], strict=True):
        n = max(1, math.ceil(np.linalg.norm(b[:3] - a[:3]) / spacing))
        for k in range(1, n + 1):
            t = k / n
            out.append(np.concatenate([a[:3] + t * (b[:3] - a[:3]), slerp(a[3:], b[3:], t)]))
    return np.array(out)


def perpendicular_basis(tangent: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors completing ``tangent`` to a right-handed orthonormal frame."""
    helper = np.array([0.0, 0.0, 1.0]) if abs(tangent[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    n1 = cross(helper, tangent)
    n1 /= np.linalg.norm(n1)
    return n1, cross(tangent, n1)


def tangents(path: np.ndarray) -> np.ndarray:
    """(n, 3) float unit path directions by central differences of the positions."""
    p = path[:, :3]
    d = np.gradient(p, axis=0) if len(p) > 1 else np.zeros_like(p)
    norm = np.linalg.norm(d, axis=1, keepdims=True)
    return d / np.where(norm > 0, norm, 1.0)
