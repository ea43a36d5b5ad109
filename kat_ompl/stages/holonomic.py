"""Stage 1: the holonomic path in SE(3), dynamics ignored.

Two ways to get it, chosen by KAT's ``holonomic_space`` option:

``se3`` (the paper)
    An ``og.SimpleSetup`` on ``SE3StateSpace`` with the control problem's
    bounds and a validity checker that asks the control problem's own
    checker about the pose at rest, solved by any OMPL geometric planner
    (the planner is handed in; KAT's default is the paper's white-listed RRT).

``lifted`` (this package's default when a workspace query exists)
    Uniform sampling in SE(3) almost never lands in a window that admits the
    robot only within about ten degrees of one attitude: on the bundled
    scenes OMPL's RRTConnect found no SE(3) path in 20 s. So the same planner
    first finds a lead path in R^3 for the robot's core, a sphere of radius
    ``core_radius`` (a query ``point_clearance(x, y, z)``, which the package's
    validity checker provides), and the path is then lifted to SE(3): where
    the hover attitude collides along it (a "blocked run"), one attitude and
    one lateral offset valid over the whole run are found by sampling, and
    the attitude is blended in and out over ``lead_in`` metres of free path
    before and after. Every pose and motion of the lifted path is checked
    with the control problem's validity checker, so the result is an SE(3)
    holonomic path as in the paper.

Both simplify with OMPL's ``PathSimplifier``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from ompl import base as ob
from ompl import geometric as og

from ..dynamics.rotations import FLIP_B1, quat_mul, slerp, tilt_angle
from ..dynamics.spaces import array_to_pose, make_se3_space, pose_to_array
from ..planning.paths import densify, perpendicular_basis, tangents
from ..planning.view import ProblemView

PointClearance = Callable[[float, float, float], float]


def se3_setup(
    view: ProblemView, low: Any, high: Any, start: np.ndarray, goal: np.ndarray, tolerance: float
) -> og.SimpleSetup:
    """The paper's holonomic problem: SE(3) poses checked by the control problem's validity checker."""
    space = make_se3_space(low, high)
    ss = og.SimpleSetup(space)
    ss.setStateValidityChecker(lambda s: view.pose_valid(pose_to_array(s)))
    ss.getSpaceInformation().setStateValidityCheckingResolution(view.resolution / space.getMaximumExtent())
    s, g = space.allocState(), space.allocState()
    array_to_pose(start, s)
    array_to_pose(goal, g)
    ss.setStartAndGoalStates(s, g, tolerance)
    return ss


def lead_setup(
    point_clearance: PointClearance,
    core_radius: float,
    resolution: float,
    low: Any,
    high: Any,
    start: np.ndarray,
    goal: np.ndarray,
    tolerance: float,
) -> og.SimpleSetup:
    """The lead-path problem: points in R^3 whose clearance exceeds ``core_radius``.

    ``resolution`` spaces the points checked along a motion [m]; KAT uses half
    the core radius, since the lifted path is checked again in full.
    """
    space = ob.RealVectorStateSpace(3)
    b = ob.RealVectorBounds(3)
    for i in range(3):
        b.setLow(i, float(low[i]))
        b.setHigh(i, float(high[i]))
    space.setBounds(b)
    ss = og.SimpleSetup(space)
    ss.setStateValidityChecker(lambda s: bool(point_clearance(s[0], s[1], s[2]) > core_radius))
    ss.getSpaceInformation().setStateValidityCheckingResolution(resolution / space.getMaximumExtent())
    s, g = space.allocState(), space.allocState()
    for i in range(3):
        s[i], g[i] = float(start[i]), float(goal[i])
    ss.setStartAndGoalStates(s, g, tolerance)
    return ss


def solve_path(
    ss: og.SimpleSetup,
    make_planner: Callable[[ob.SpaceInformation], ob.Planner],
    ptc: ob.PlannerTerminationCondition,
    simplify_time: float,
) -> tuple[np.ndarray | None, ob.Planner]:
    """Solve a holonomic setup with ``make_planner(si)``; the simplified path as (n, d) or None."""
    p = make_planner(ss.getSpaceInformation())
    ss.setPlanner(p)
    if not ss.solve(ptc) or not ss.haveExactSolutionPath():
        return None, p
    ss.simplifySolution(simplify_time)
    path = ss.getSolutionPath()
    states = [path.getState(i) for i in range(path.getStateCount())]
    if isinstance(ss.getStateSpace(), ob.SE3StateSpace):
        return np.array([pose_to_array(st) for st in states]), p
    return np.array([[st[j] for j in range(3)] for st in states]), p


def _blocked_runs(ok: np.ndarray) -> list[tuple[int, int]]:
    """Maximal index ranges ``[a, b)`` where ``ok`` is false."""
    runs, i = [], 0
    while i < len(ok):
        if ok[i]:
            i += 1
            continue
        j = i
        while j < len(ok) and not ok[j]:
            j += 1
        runs.append((i, j))
        i = j
    return runs


def _random_quaternion(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    return -q if q[0] < 0 else q


def lift(
    view: ProblemView,
    lead: np.ndarray,
    start_q: np.ndarray,
    goal_q: np.ndarray,
    rng: np.random.Generator,
    spacing: float,
    lead_in: float,
    offset_radius: float,
    tries: int,
) -> np.ndarray | None:
    """Lift a lead path (n, 3) to an SE(3) path (m, 7) of valid poses and motions, or None.

    The attitude is the start's along free path (blended to the goal's at the
    end); each blocked run gets one sampled attitude and lateral offset,
    blended in and out over ``lead_in`` metres.
    """
    pts = densify(np.hstack([lead, np.tile([1.0, 0, 0, 0], (len(lead), 1))]), spacing)[:, :3]
    n = len(pts)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    total = arc[-1] if arc[-1] > 0 else 1.0
    base_q = np.array([slerp(start_q, goal_q, a / total) for a in arc])
    ok = np.array([view.pose_valid(np.concatenate([p, q])) for p, q in zip(pts, base_q, strict=True)])
    poses = np.hstack([pts, base_q])
    tan = tangents(np.hstack([pts, base_q]))
    for a, b in _blocked_runs(ok):
        if a == 0 or b == n:
            return None  # the start or the goal itself is blocked
        direction = pts[b - 1] - pts[a] if b - 1 > a else tan[a]
        direction = direction / (np.linalg.norm(direction) or 1.0)
        n1, n2 = perpendicular_basis(direction)
        found = None
        for _ in range(tries):
            q = _random_quaternion(rng)
            r, phi = offset_radius * math.sqrt(rng.uniform()), rng.uniform(0, 2 * math.pi)
            off = r * (math.cos(phi) * n1 + math.sin(phi) * n2)
            mid = (a + b) // 2
            if not view.pose_valid(np.concatenate([pts[mid] + off, q])):
                continue
            run = np.hstack([pts[a:b] + off, np.tile(q, (b - a, 1))])
            if view.path_valid(run):
                found = (q, off)
                break
        if found is None:
            return None
        q, off = found
        flipped = quat_mul(q, FLIP_B1)
        if tilt_angle(q) > math.pi / 2 and view.path_valid(np.hstack([pts[a:b] + off, np.tile(flipped, (b - a, 1))])):
            q = flipped  # the same body turned upside down: prefer thrust pointing up
        for i in range(n):
            d = max(arc[a] - arc[i], arc[i] - arc[b - 1], 0.0)
            if d < lead_in:
                w = 0.5 * (1 + math.cos(math.pi * d / lead_in))  # 1 inside the run, 0 at lead_in away
                qi = slerp(poses[i, 3:], _nearer(q, poses[i, 3:]), w)
                poses[i] = np.concatenate([pts[i] + w * off, qi])
    return poses if view.path_valid(poses) else None


def _nearer(q: np.ndarray, ref: np.ndarray) -> np.ndarray:
    return -q if q @ ref < 0 else q
