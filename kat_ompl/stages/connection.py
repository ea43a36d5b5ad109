"""Stage 6: connecting the pieces by slow near-hover flight.

Between the end of one local path (or the start) and the beginning of the
next (or the goal) the quadrotor flies slowly at hover attitude: a geometric
path of level poses ``(x, y, z, yaw)`` is found (the straight segment when it
is free, else OMPL's RRTConnect followed by OMPL's path simplifier), turned
into a minimum-jerk reference that stops at every waypoint with peak speed
``cruise_speed``, and flown with the tracking controller, every state and
motion checked. At the end the controller holds the target until the state
matches it (``arrived``); the caller replaces that last state by the target
state itself, so the only gap in a KAT path is that arrival tolerance.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
from ompl import base as ob
from ompl import geometric as og

from ..dynamics.controllers import GeometricController
from ..dynamics.model import QuadrotorModel
from ..dynamics.rollout import Rollout, fly
from ..planning.view import ProblemView


def level_pose(p: Sequence[float], yaw: float) -> list[float]:
    """7-vector pose at hover attitude with heading ``yaw``."""
    return [p[0], p[1], p[2], math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]


def _segment_free(view: ProblemView, a: np.ndarray, b: np.ndarray) -> bool:
    return view.motion_valid(level_pose(a[:3], a[3]), level_pose(b[:3], b[3]))


def waypoints(
    view: ProblemView,
    a: np.ndarray,
    b: np.ndarray,
    low: Sequence[float],
    high: Sequence[float],
    ptc: ob.PlannerTerminationCondition,
    simplify_time: float,
) -> np.ndarray | None:
    """Level-pose waypoints ``(n, 4)`` of ``(x, y, z, yaw)`` from ``a`` to ``b``, or None when none are found.

    ``b``'s yaw is unwrapped to lie within pi of ``a``'s.
    """
    b = b.copy()
    b[3] = a[3] + math.remainder(b[3] - a[3], 2 * math.pi)
    if _segment_free(view, a, b):
        return np.array([a, b])
    space = ob.RealVectorStateSpace(4)
    bounds = ob.RealVectorBounds(4)
    for i in range(3):
        bounds.setLow(i, float(low[i]))
        bounds.setHigh(i, float(high[i]))
    lo_yaw, hi_yaw = min(a[3], b[3]) - math.pi, max(a[3], b[3]) + math.pi
    bounds.setLow(3, lo_yaw)
    bounds.setHigh(3, hi_yaw)
    space.setBounds(bounds)
    ss = og.SimpleSetup(space)
    ss.setStateValidityChecker(lambda s: view.pose_valid(level_pose([s[0], s[1], s[2]], s[3])))
    ss.getSpaceInformation().setStateValidityCheckingResolution(view.resolution / space.getMaximumExtent())
    start, goal = space.allocState(), space.allocState()
    for i in range(4):
        start[i], goal[i] = float(a[i]), float(b[i])
    ss.setStartAndGoalStates(start, goal, 1e-6)
    ss.setPlanner(og.RRTConnect(ss.getSpaceInformation()))
    if not ss.solve(ptc) or not ss.haveExactSolutionPath():
        return None
    ss.simplifySolution(simplify_time)
    path = ss.getSolutionPath()
    pts = np.array([[path.getState(i)[j] for j in range(4)] for i in range(path.getStateCount())])
    pts[0], pts[-1] = a, b
    return pts


class MinJerkReference:
    """Rest-to-rest minimum-jerk reference through waypoints ``(n, 4)`` of ``(x, y, z, yaw)``.

    Each leg lasts ``max(1.875 L / cruise_speed, 1.875 |dyaw| / yaw_rate, min_time)``
    so the peak speed is at most ``cruise_speed``.
    """

    def __init__(self, pts: np.ndarray, cruise_speed: float, yaw_rate: float = 0.5, min_time: float = 0.5) -> None:
        self.pts = pts
        legs = np.diff(pts, axis=0)
        self.times = np.array(
            [max(1.875 * np.linalg.norm(d[:3]) / cruise_speed, 1.875 * abs(d[3]) / yaw_rate, min_time) for d in legs]
        )
        self.starts = np.concatenate([[0.0], np.cumsum(self.times)])
        self.duration = float(self.starts[-1])

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """Position, velocity, acceleration and yaw at time ``t`` (held at the end)."""
        if t >= self.duration:
            end = self.pts[-1]
            return end[:3], np.zeros(3), np.zeros(3), float(end[3])
        i = int(np.searchsorted(self.starts, t, side="right") - 1)
        T = self.times[i]
        tau = (t - self.starts[i]) / T
        s = tau**3 * (10 - 15 * tau + 6 * tau**2)
        ds = 30 * tau**2 * (1 - tau) ** 2 / T
        dds = 60 * tau * (1 - tau) * (1 - 2 * tau) / T**2
        a, b = self.pts[i], self.pts[i + 1]
        d = b - a
        return a[:3] + s * d[:3], ds * d[:3], dds * d[:3], float(a[3] + s * d[3])


def fly_connection(
    view: ProblemView,
    model: QuadrotorModel,
    ctrl: GeometricController,
    start: Sequence[float],
    pts: np.ndarray,
    cruise_speed: float,
    control_period: float,
    step: float,
    arrived: Callable[[Sequence[float]], bool],
    settle_time: float,
) -> Rollout:
    """Fly the reference through ``pts`` from ``start``; ``reached`` when ``arrived`` holds after it ends."""
    ref = MinJerkReference(pts, cruise_speed)

    def policy(s: Sequence[float], t: float) -> Sequence[float]:
        p, v, a, yaw = ref(t)
        return ctrl.track(s, p, v, a, yaw)

    return fly(
        model,
        policy,
        start,
        control_period,
        step,
        ref.duration + settle_time,
        lambda s, t: t >= ref.duration and arrived(s),
        valid=view.motion_valid,
    )
