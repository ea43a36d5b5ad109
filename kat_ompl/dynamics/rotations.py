"""Quaternion and rotation helpers; quaternions are ``[w, x, y, z]``, body to world."""

from __future__ import annotations

import math

import numpy as np

from ..typed import Vector

__all__ = [
    "FLIP_B1",
    "cross",
    "level_quaternion",
    "matrix_quaternion",
    "norm3",
    "quat_mul",
    "quat_to_matrix",
    "rotvec_quat",
    "slerp",
    "tilt_angle",
    "yaw_of",
]


FLIP_B1 = np.array([0.0, 1.0, 0.0, 0.0])
"""The rotation by 180 degrees about body ``b1`` (the same box body turned upside down)."""


def quat_to_matrix(q: Vector) -> np.ndarray:
    """(3, 3) rotation matrix of a unit quaternion ``[w, x, y, z]`` (body to world)."""
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def tilt_angle(q: Vector) -> float:
    """Angle between body ``b3`` and world ``e3`` [rad]."""
    b3z = 1.0 - 2.0 * (q[1] * q[1] + q[2] * q[2])
    return math.acos(max(-1.0, min(1.0, b3z)))


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of ``[w, x, y, z]`` quaternions."""
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )


def rotvec_quat(v: np.ndarray) -> np.ndarray:
    """Unit quaternion of a rotation vector [rad]."""
    a = float(np.linalg.norm(v))
    if a < 1e-12:
        return np.array([1.0, 0.0, 0.0, 0.0])
    return np.concatenate([[math.cos(a / 2)], math.sin(a / 2) * v / a])


def slerp(q0: Vector, q1: Vector, t: float) -> list[float]:
    """Spherical interpolation of unit quaternions ``[w, x, y, z]`` along the shorter arc."""
    dot = sum(a * b for a, b in zip(q0, q1, strict=True))
    q1 = list(q1)
    if dot < 0:
        dot, q1 = -dot, [-v for v in q1]
    if dot > 0.9995:
        out = [a + t * (b - a) for a, b in zip(q0, q1, strict=True)]
    else:
        th = math.acos(dot)
        s0, s1 = math.sin((1 - t) * th), math.sin(t * th)
        out = [(s0 * a + s1 * b) / math.sin(th) for a, b in zip(q0, q1, strict=True)]
    n = math.sqrt(sum(v * v for v in out))
    return [v / n for v in out]


def yaw_of(q: Vector) -> float:
    """Heading of a quaternion ``[w, x, y, z]`` [rad] (the direction of ``b1`` projected on the ground)."""
    w, x, y, z = q
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def level_quaternion(q: Vector) -> list[float]:
    """Hover attitude with the heading of ``q`` (the direction of ``b1`` projected on the ground)."""
    yaw = yaw_of(q)
    return [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]


def matrix_quaternion(r: np.ndarray) -> list[float]:
    """Unit quaternion ``[w, x, y, z]`` of a rotation matrix (Shepperd's method)."""
    tr = r[0, 0] + r[1, 1] + r[2, 2]
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        return [0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s]
    i = int(np.argmax([r[0, 0], r[1, 1], r[2, 2]]))
    j, k = (i + 1) % 3, (i + 2) % 3
    s = 2.0 * math.sqrt(1.0 + r[i, i] - r[j, j] - r[k, k])
    q = [0.0, 0.0, 0.0, 0.0]
    q[0] = (r[k, j] - r[j, k]) / s
    q[1 + i] = 0.25 * s
    q[1 + j] = (r[j, i] + r[i, j]) / s
    q[1 + k] = (r[k, i] + r[i, k]) / s
    return q


def cross(a: Vector, b: Vector) -> np.ndarray:
    """(3,) float cross product of two 3-vectors (scalar arithmetic: ``np.cross`` costs tens of us per call)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def norm3(a: Vector) -> float:
    """Euclidean norm of a 3-vector."""
    return math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
