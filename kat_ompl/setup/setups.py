"""Ready OMPL problems from a scene: validity checker, goal, and the two SimpleSetups.

``control_setup(scene)`` gives an ``oc.SimpleSetup`` on the quadrotor spaces
with propagator, validity checker, start and goal set, so an OMPL script plans
on a scene in three lines::

    ss = control_setup(load_scene("scenes/two_walls_50.toml"))
    ss.setPlanner(KAT(ss.getSpaceInformation()))
    ss.solve(60.0)

``geometric_setup(scene)`` gives the ``og.SimpleSetup`` of the holonomic
stage on ``SE3StateSpace``.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable
from contextlib import AbstractContextManager
from typing import Any

import numpy as np
from ompl import base as ob
from ompl import control as oc
from ompl import geometric as og

from ..dynamics.model import DEFAULT_INTEGRATION_STEP
from ..dynamics.propagator import QuadrotorPropagator, attach
from ..dynamics.spaces import array_to_pose, array_to_state, make_control_space, make_se3_space, make_state_space
from ..typed import Vector
from ..world.collision import CollisionChecker, PointClearance
from ..world.passability import impassable_windows
from ..world.scene import Scene

__all__ = [
    "DEFAULT_PROPAGATION_STEP",
    "MOTION_CHECK_STEP",
    "SceneValidityChecker",
    "control_setup",
    "geometric_setup",
    "hover_vector",
]


DEFAULT_PROPAGATION_STEP = 0.02
"""Control period of the control setups [s]; KAT uses it as the zero-order-hold period."""
MOTION_CHECK_STEP = 0.01
"""Spacing of the states checked along a geometric motion, in SE(3) distance (about metres)."""


class SceneValidityChecker(ob.StateValidityChecker):
    """State validity for the quadrotor spaces: inside the bounds and collision-free.

    Parameters
    ----------
    si : ompl.base.SpaceInformation
        Control (compound space) or geometric (``SE3StateSpace``) space information.
    checker : CollisionChecker
        Robot-versus-obstacles collision and distance queries.
    compound : bool
        Whether states are compound (pose in subspace 0) or bare SE3 states.
    point_clearance : PointClearance, optional
        Workspace distance query, offered to KAT as ``point_clearance(x, y, z)``.
    """

    def __init__(
        self,
        si: ob.SpaceInformation,
        checker: CollisionChecker,
        compound: bool,
        point_clearance: PointClearance | None = None,
    ) -> None:
        super().__init__(si)
        self._si = si
        self._checker = checker
        self._compound = compound
        self._point_clearance = point_clearance

    def _pose(self, state: Any) -> tuple[tuple[float, float, float], tuple[float, float, float, float]]:
        pose = state[0] if self._compound else state
        r = pose.rotation()
        return (pose.getX(), pose.getY(), pose.getZ()), (r.w, r.x, r.y, r.z)

    def isValid(self, state: Any) -> bool:  # noqa: N802 (OMPL's name)
        if not self._si.satisfiesBounds(state):
            return False
        p, q = self._pose(state)
        return not self._checker.in_collision(p, q)

    @property
    def collision_checker(self) -> CollisionChecker:
        """The robot-versus-obstacles queries behind :meth:`isValid` and :meth:`clearance`."""
        return self._checker

    @property
    def compound(self) -> bool:
        """True on the compound quadrotor space, False on ``SE3StateSpace``."""
        return self._compound

    def impassable_windows(self, margin: float) -> list[str]:
        """Windows no attitude of the robot can pass with ``margin`` [m] (see :mod:`kat_ompl.world.passability`)."""
        return impassable_windows(self._checker.obstacles, self._checker.robot, margin)

    @property
    def body_radius(self) -> float:
        """Radius of the smallest body-centred sphere holding the robot [m]."""
        return self._checker.robot.bounding_radius

    def clearance(self, state: Any) -> float:
        p, q = self._pose(state)
        return float(self._checker.clearance(p, q))

    def polling(self, poll: Callable[[], None]) -> AbstractContextManager[None]:
        """:meth:`CollisionChecker.polling` of the collision checker (and so of the point clearance sharing it).

        Nothing for a collision checker without it (a stand-in of a test, say).
        """
        polling = getattr(self._checker, "polling", None)
        return contextlib.nullcontext() if polling is None else polling(poll)

    def point_clearance(self, x: float, y: float, z: float) -> float:
        """Distance [m] from the point to the obstacles, 0 inside one (``inf`` when not configured)."""
        return math.inf if self._point_clearance is None else self._point_clearance(x, y, z)


def hover_vector(position: Vector, quaternion: Vector) -> np.ndarray:
    """(13,) float hover state at a pose: zero velocities."""
    return np.concatenate([np.asarray(position, float), np.asarray(quaternion, float), np.zeros(6)])


def control_setup(
    scene: Scene,
    propagation_step: float = DEFAULT_PROPAGATION_STEP,
    integration_step: float = DEFAULT_INTEGRATION_STEP,
    max_control_steps: int = 10,
) -> oc.SimpleSetup:
    """An ``oc.SimpleSetup`` for the scene's kinodynamic problem.

    Parameters
    ----------
    scene : Scene
    propagation_step : float
        OMPL propagation step size [s] (control period).
    integration_step : float
        RK4 step of the propagator [s].
    max_control_steps : int
        Longest control duration, in propagation steps, for OMPL's sampling planners.

    Returns
    -------
    ompl.control.SimpleSetup
        Start: hover at the scene's start pose. Goal: ``ob.GoalState`` at the
        hover goal pose with threshold ``scene.goal_tolerance`` in the compound
        space's metric.
    """
    space = make_state_space(scene.bounds_low, scene.bounds_high, scene.max_speed, scene.max_angular_speed)
    ss = oc.SimpleSetup(make_control_space(space, scene.model))
    si = ss.getSpaceInformation()
    attach(si, QuadrotorPropagator(scene.model, integration_step))
    checker = scene.collision_checker()
    ss.setStateValidityChecker(SceneValidityChecker(si, checker, True, checker.point_clearance()))
    si.setPropagationStepSize(propagation_step)
    si.setMinMaxControlDuration(1, max_control_steps)
    start = si.allocState()
    array_to_state(hover_vector(scene.start.position, scene.start.quaternion), start)
    goal = si.allocState()
    array_to_state(hover_vector(scene.goal.position, scene.goal.quaternion), goal)
    ss.setStartAndGoalStates(start, goal, scene.goal_tolerance)
    return ss


def geometric_setup(scene: Scene) -> og.SimpleSetup:
    """An ``og.SimpleSetup`` on ``SE3StateSpace`` for the holonomic stage (start and goal poses)."""
    space = make_se3_space(scene.bounds_low, scene.bounds_high)
    ss = og.SimpleSetup(space)
    si = ss.getSpaceInformation()
    ss.setStateValidityChecker(SceneValidityChecker(si, scene.collision_checker(), compound=False))
    si.setStateValidityCheckingResolution(MOTION_CHECK_STEP / space.getMaximumExtent())
    start = si.allocState()
    array_to_pose(np.concatenate([scene.start.position, scene.start.quaternion]), start)
    goal = si.allocState()
    array_to_pose(np.concatenate([scene.goal.position, scene.goal.quaternion]), goal)
    ss.setStartAndGoalStates(start, goal, scene.goal_tolerance)
    return ss
