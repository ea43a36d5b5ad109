"""OMPL state and control spaces for the quadrotor ("SE3 plus velocities").

The control-problem state space is the compound ``SE(3) x R^3 x R^3``:
subspace 0 the pose (position, quaternion body-to-world), subspace 1 the
linear velocity in the world frame, subspace 2 the angular velocity in the
body frame. :func:`state_to_array` and :func:`array_to_state` convert to and
from the 13-vector ``[x y z qw qx qy qz vx vy vz wx wy wz]`` (OMPL's
``SO3StateSpace`` stores the quaternion as ``x, y, z, w``; these helpers take
care of the order). The holonomic stage uses a plain ``SE3StateSpace`` with
the same position bounds; :func:`pose_to_array` / :func:`array_to_pose` convert
its states (or the pose part of a compound state) to ``[x y z qw qx qy qz]``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from ompl import base as ob
from ompl import control as oc

from ..typed import Vector
from .model import BODY_RATE, QUATERNION, VELOCITY, QuadrotorModel

__all__ = [
    "PositionProjection",
    "RATE_WEIGHT",
    "StateWriter",
    "VELOCITY_WEIGHT",
    "array_to_pose",
    "array_to_state",
    "make_control_space",
    "make_se3_space",
    "make_state_space",
    "pose_to_array",
    "state_gap",
    "state_to_array",
]


VELOCITY_WEIGHT = 0.3
RATE_WEIGHT = 0.1


class PositionProjection(ob.ProjectionEvaluator):
    """Default projection of the quadrotor spaces: the position ``(x, y, z)``.

    Works on the compound state space (pose is subspace 0) and on a bare
    ``SE3StateSpace``; it makes ``oc.KPIECE1`` and ``og.KPIECE1`` usable.
    """

    def __init__(self, space: ob.StateSpace, compound: bool) -> None:
        super().__init__(space)
        self._compound = compound
        self._extent = space.getMaximumExtent()

    def getDimension(self) -> int:  # noqa: N802 (OMPL's name)
        return 3

    def defaultCellSizes(self) -> None:  # noqa: N802 (OMPL's name)
        self.setCellSizes([0.5, 0.5, 0.5])

    def project(self, state: Any, projection: Any) -> None:
        pose = state[0] if self._compound else state
        projection[0] = pose.getX()
        projection[1] = pose.getY()
        projection[2] = pose.getZ()


def _bounds(low: Vector, high: Vector) -> ob.RealVectorBounds:
    b = ob.RealVectorBounds(len(low))
    for i, (lo, hi) in enumerate(zip(low, high, strict=True)):
        b.setLow(i, float(lo))
        b.setHigh(i, float(hi))
    return b


def _register_projection(space: ob.StateSpace, compound: bool) -> None:
    """Register a :class:`PositionProjection` as the space's default projection.

    The space holds it through a ``shared_ptr`` that keeps the Python object
    alive (``space.getDefaultProjection()`` returns that same object), and the
    compound space holds its subspaces the same way: nothing else needs to.
    """
    space.registerDefaultProjection(PositionProjection(space, compound))


def make_se3_space(low: Vector, high: Vector) -> ob.SE3StateSpace:
    """Geometric ``SE3StateSpace`` with position bounds ``low``, ``high`` [m] and a position projection."""
    space = ob.SE3StateSpace()
    space.setBounds(_bounds(low, high))
    _register_projection(space, compound=False)
    return space


def make_state_space(
    low: Vector, high: Vector, max_speed: float = 20.0, max_angular_speed: float = 30.0
) -> ob.CompoundStateSpace:
    """Compound ``SE(3) x R^3 x R^3`` space with position and velocity bounds.

    Parameters
    ----------
    low, high : (3,) float
        Position bounds [m].
    max_speed : float
        Bound on each linear velocity component [m/s].
    max_angular_speed : float
        Bound on each body rate component [rad/s].
    """
    space = ob.CompoundStateSpace()
    se3 = ob.SE3StateSpace()
    se3.setBounds(_bounds(low, high))
    vel = ob.RealVectorStateSpace(3)
    vel.setBounds(_bounds([-max_speed] * 3, [max_speed] * 3))
    rate = ob.RealVectorStateSpace(3)
    rate.setBounds(_bounds([-max_angular_speed] * 3, [max_angular_speed] * 3))
    space.addSubspace(se3, 1.0)
    space.addSubspace(vel, VELOCITY_WEIGHT)
    space.addSubspace(rate, RATE_WEIGHT)
    space.lock()
    _register_projection(space, compound=True)
    return space


def make_control_space(space: ob.StateSpace, model: QuadrotorModel) -> oc.RealVectorControlSpace:
    """Rotor thrusts ``f1..f4`` within ``[model.min_thrust, model.max_thrust]`` [N]."""
    cspace = oc.RealVectorControlSpace(space, 4)
    cspace.setBounds(_bounds([model.min_thrust] * 4, [model.max_thrust] * 4))
    return cspace


def pose_to_array(pose: Any) -> np.ndarray:
    """(7,) float ``[x y z qw qx qy qz]`` of an SE3 state (or ``state[0]`` of a compound state)."""
    r = pose.rotation()
    return np.array([pose.getX(), pose.getY(), pose.getZ(), r.w, r.x, r.y, r.z])


def array_to_pose(vec: Vector, pose: Any) -> None:
    """Write ``[x y z qw qx qy qz]`` into an SE3 state (the quaternion is normalized)."""
    x, y, z, qw, qx, qy, qz = (float(v) for v in vec[:7])
    n = (qw * qw + qx * qx + qy * qy + qz * qz) ** 0.5
    pose.setXYZ(x, y, z)
    r = pose.rotation()
    r.w, r.x, r.y, r.z = qw / n, qx / n, qy / n, qz / n


def state_to_array(state: Any) -> np.ndarray:
    """(13,) float ``[x y z qw qx qy qz vx vy vz wx wy wz]`` of a compound quadrotor state."""
    pose, v, w = state[0], state[1], state[2]
    r = pose.rotation()
    return np.array([pose.getX(), pose.getY(), pose.getZ(), r.w, r.x, r.y, r.z, v[0], v[1], v[2], w[0], w[1], w[2]])


def array_to_state(vec: Vector, state: Any) -> None:
    """Write a 13-vector into a compound quadrotor state (the quaternion is normalized)."""
    array_to_pose(vec, state[0])
    v, w = state[1], state[2]
    v[0], v[1], v[2] = float(vec[7]), float(vec[8]), float(vec[9])
    w[0], w[1], w[2] = float(vec[10]), float(vec[11]), float(vec[12])


class StateWriter:
    """:func:`array_to_state` into one compound quadrotor state, with its parts looked up once.

    ``writer(vec)`` writes a 13-vector, or a 7-vector pose at rest (zero velocity and body rate),
    with the same numbers as :func:`array_to_state` (the quaternion normalized); a checker that
    writes many states into one scratch state saves the lookups of its subspaces each time.

    Parameters
    ----------
    state : OMPL compound state
        Of :func:`make_state_space`; kept, and written by every call.
    """

    def __init__(self, state: Any) -> None:
        self.state = state
        self._pose = state[0]
        self._rotation = self._pose.rotation()
        self._velocity = state[1]
        self._rate = state[2]

    def __call__(self, vec: Vector) -> None:
        x, y, z, qw, qx, qy, qz = (float(v) for v in vec[:7])
        n = (qw * qw + qx * qx + qy * qy + qz * qz) ** 0.5
        self._pose.setXYZ(x, y, z)
        r = self._rotation
        r.w, r.x, r.y, r.z = qw / n, qx / n, qy / n, qz / n
        v, w = self._velocity, self._rate
        if len(vec) == 7:
            v[0] = v[1] = v[2] = w[0] = w[1] = w[2] = 0.0
        else:
            v[0], v[1], v[2] = float(vec[7]), float(vec[8]), float(vec[9])
            w[0], w[1], w[2] = float(vec[10]), float(vec[11]), float(vec[12])


def state_gap(a: Vector, b: Vector) -> float:
    """Largest difference between two states: position [m], attitude angle [rad], velocity [m/s], body rate [rad/s]."""
    dp = math.dist(a[:3], b[:3])
    dot = min(1.0, abs(sum(x * y for x, y in zip(a[QUATERNION], b[QUATERNION], strict=True))))
    return max(dp, 2 * math.acos(dot), math.dist(a[VELOCITY], b[VELOCITY]), math.dist(a[BODY_RATE], b[BODY_RATE]))
