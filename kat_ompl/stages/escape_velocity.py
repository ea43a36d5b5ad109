"""Stage 4, the paper's Algorithm 3: the direction of the escape velocity.

Directions ``d_i`` are drawn uniformly on the unit sphere; those with
``<d_i, d_nar> <= 0`` (against the holonomic path's tangent at the passage)
are removed; each remaining one gets a length ``t_i ~ N(mu_nar, sigma_nar)``
and is removed when the narrow configuration translated by ``t_i d_i``
collides. The direction is ``sum(t_i d_i) / |sum(t_i d_i)|``; when no
direction survives, the path tangent is used.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..toolkit.view import ProblemView

__all__ = ["EscapeDirection", "escape_direction"]


@dataclasses.dataclass(frozen=True)
class EscapeDirection:
    """Unit escape direction (3,), and how many of the sampled directions were kept."""

    direction: np.ndarray
    kept: int
    sampled: int


def escape_direction(
    view: ProblemView,
    pose: np.ndarray,
    tangent: np.ndarray,
    rng: np.random.Generator,
    *,
    directions: int,
    mu: float,
    sigma: float,
) -> EscapeDirection:
    """Algorithm 3 for one narrow configuration ``pose`` (7,) with path tangent ``tangent`` (3,)."""
    d = rng.normal(size=(directions, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    d = d[d @ tangent > 0]
    total = np.zeros(3)
    kept = 0
    for di in d:
        ti = rng.normal(mu, sigma)
        moved = np.concatenate([pose[:3] + ti * di, pose[3:]])
        if view.pose_valid(moved):
            total += ti * di
            kept += 1
    norm = np.linalg.norm(total)
    direction = total / norm if kept and norm > 1e-12 else tangent / np.linalg.norm(tangent)
    return EscapeDirection(direction=direction, kept=kept, sampled=directions)
