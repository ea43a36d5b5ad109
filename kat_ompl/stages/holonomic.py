"""Stage 1: the holonomic path in SE(3), dynamics ignored.

Two ways to get it, chosen by KAT's ``holonomic_space`` option:

``se3`` (the paper)
    An ``og.SimpleSetup`` on ``SE3StateSpace`` with the control problem's
    bounds and a validity checker that asks the control problem's own
    checker about the pose at rest, solved by any OMPL geometric planner
    (the planner is handed in; KAT's default is the paper's white-listed RRT).

``lifted`` (this package's default)
    Uniform sampling in SE(3) almost never lands in a window that admits the
    robot only within about ten degrees of one attitude: on the bundled
    scenes OMPL's RRTConnect found no SE(3) path in 20 s. So the same planner
    first finds a lead path in R^3 through open points: with a workspace
    query ``point_clearance(x, y, z)`` (the package's validity checker has
    one) where the robot's core, a sphere of radius ``core_radius``, fits
    (:func:`core_probe`); with nothing but ``isValid``, where the robot fits
    in one of a small set of attitudes (:func:`attitude_probe`). The path is
    then lifted to SE(3): where
    the hover attitude collides along it (a "blocked run"), one attitude and
    one lateral offset valid over the whole run are found by sampling, and
    the attitude is blended in and out over ``lead_in`` metres of free path
    before and after. Every pose and motion of the lifted path is checked
    with the control problem's validity checker, so the result is an SE(3)
    holonomic path as in the paper.

Both simplify with OMPL's ``PathSimplifier``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

import numpy as np
from ompl import base as ob
from ompl import geometric as og

from ..dynamics.rotations import FLIP_B1, quat_mul, slerp, tilt_angle
from ..dynamics.spaces import array_to_pose, make_se3_space, pose_to_array
from ..toolkit.paths import densify, perpendicular_basis, tangents
from ..toolkit.view import ProblemView

__all__ = [
    "BALLS",
    "simplify",
    "LiftFailed",
    "PROBE_ANGLES_DEG",
    "attitude_probe",
    "core_probe",
    "lead_setup",
    "lift",
    "se3_setup",
    "solve_path",
]


PointClearance = Callable[[float, float, float], float]
"""``point_clearance(x, y, z) -> float``: distance [m] from a point to the obstacles (0 inside one)."""

OpenPoint = Callable[[float, float, float], bool]
"""``open_point(x, y, z) -> bool``: whether the lead path may pass the point."""

PROBE_ANGLES_DEG = tuple(range(-90, 91, 15))
"""Roll and pitch angles [deg] of the attitudes :func:`attitude_probe` tries (each about body x and y)."""


BALLS = 4
"""Free balls :func:`core_probe` remembers (the last open points' ones)."""


def core_probe(point_clearance: PointClearance, core_radius: float) -> OpenPoint:
    """A point is open when the robot's core sphere (radius ``core_radius`` [m]) fits there.

    The free balls of the last :data:`BALLS` open points are remembered: a point ``x`` with
    ``|x - p| < c(p) - core_radius`` of such a point ``p`` has clearance ``c(x) >= c(p) - |x - p| >
    core_radius``, so it is open without a query. OMPL checks the points of a motion by halving it
    (the middle first, then the quarters, ...), so the first few queries answer most of the rest in
    free space; the answers are the ones the query would give.
    """
    balls: list[tuple[float, float, float, float]] = []  # centre and squared free radius, newest last

    def open_point(x: float, y: float, z: float) -> bool:
        for cx, cy, cz, free2 in reversed(balls):
            if (x - cx) ** 2 + (y - cy) ** 2 + (z - cz) ** 2 < free2:
                return True
        c = point_clearance(x, y, z)
        if c <= core_radius:
            return False
        balls.append((x, y, z, (c - core_radius) ** 2))
        if len(balls) > BALLS:
            del balls[0]
        return True

    return open_point


def attitude_probe(view: ProblemView, yaw: float = 0.0) -> OpenPoint:
    """A point is open when the robot fits there in some attitude of a small set, by ``isValid`` alone.

    The set: the hover attitude with heading ``yaw`` [rad] rolled, and pitched, by each of
    :data:`PROBE_ANGLES_DEG` (25 attitudes; 15 degrees apart, since a 0.50 x 0.12 m body fits a
    0.70 x 0.25 m window up to about 14 degrees off its angle). The attitude that worked last is
    tried first, so a free region costs one check per point. Any validity checker gives this, so
    the lifted stage works without a clearance query.
    """
    level = np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])
    found: list[np.ndarray] = []
    for deg in PROBE_ANGLES_DEG:
        half = math.radians(deg) / 2
        for axis in ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0)):
            q = quat_mul(level, np.array([math.cos(half), *(math.sin(half) * a for a in axis)]))
            if not any(np.allclose(q, r) for r in found):
                found.append(q)
    attitudes = [tuple(float(v) for v in q) for q in found]
    last = [0]

    def open_point(x: float, y: float, z: float) -> bool:
        k = view.first_valid_attitude((x, y, z), attitudes, last[0])
        if k >= 0:
            last[0] = k
        return k >= 0

    return open_point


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
    open_point: OpenPoint,
    *,
    resolution: float,
    low: Any,
    high: Any,
    start: np.ndarray,
    goal: np.ndarray,
    tolerance: float,
) -> og.SimpleSetup:
    """The lead-path problem: points in R^3 where ``open_point`` holds (:func:`core_probe`, :func:`attitude_probe`).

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
    ss.setStateValidityChecker(lambda s: bool(open_point(s[0], s[1], s[2])))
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
    interrupt: Callable[[], bool] | None = None,
    planner: ob.Planner | None = None,
) -> tuple[np.ndarray | None, ob.Planner]:
    """Solve a holonomic setup with ``make_planner(si)``; the simplified path as (n, d) or None.

    ``interrupt`` (the planner's own termination condition, not a stage's time cap) also cuts
    the simplification short; see :func:`simplify`. With ``planner``, the planner this function
    returned for ``ss`` before, the search continues from where it stopped (its tree kept).
    """
    p = planner
    if p is None:
        p = make_planner(ss.getSpaceInformation())
        ss.setPlanner(p)
    if not ss.solve(ptc) or not ss.haveExactSolutionPath():
        return None, p
    simplify(ss, simplify_time, interrupt)
    path = ss.getSolutionPath()
    states = [path.getState(i) for i in range(path.getStateCount())]
    if isinstance(ss.getStateSpace(), ob.SE3StateSpace):
        return np.array([pose_to_array(st) for st in states]), p
    return np.array([[st[j] for j in range(3)] for st in states]), p


def simplify(ss: og.SimpleSetup, simplify_time: float, interrupt: Callable[[], bool] | None) -> None:
    """OMPL's path simplifier on the solution for ``simplify_time`` [s], or until ``interrupt()`` is true.

    A deadline that fires during the simplification is then noticed within one simplifier step
    (with many obstacles the simplifier alone can take its whole ``simplify_time``); while it
    does not fire, the result is that of ``ss.simplifySolution(simplify_time)`` (which OMPL runs
    on a timed termination condition the same way). ``simplify_time = 0`` is OMPL's
    ``simplifyMax``, which takes no termination condition.
    """
    if interrupt is None or simplify_time <= 0.0:
        ss.simplifySolution(simplify_time)
        return
    stop = ob.plannerOrTerminationCondition(
        ob.PlannerTerminationCondition(lambda: bool(interrupt())), ob.timedPlannerTerminationCondition(simplify_time)
    )
    ss.simplifySolution(stop)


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


class LiftFailed(Exception):
    """The lead path could not be lifted to SE(3); the message says where."""


def lift(
    view: ProblemView,
    lead: np.ndarray,
    start_q: np.ndarray,
    goal_q: np.ndarray,
    rng: np.random.Generator,
    *,
    spacing: float,
    lead_in: float,
    offset_radius: float,
    tries: int,
    point_clearance: PointClearance | None = None,
) -> np.ndarray | None:
    """Lift a lead path (n, 3) to an SE(3) path (m, 7) of valid poses and motions.

    The attitude is the start's along free path (blended to the goal's at the
    end); each blocked run gets one sampled attitude and lateral offset,
    blended in and out over ``lead_in`` metres. With ``point_clearance`` the
    offsets are sampled around the point of the plane across the run (within
    ``CENTRING_RADIUS`` of the lead path) farthest from the obstacles, so a
    lead path that crosses an opening near its edge is moved to its middle.
    """
    pts = densify(np.hstack([lead, np.tile([1.0, 0, 0, 0], (len(lead), 1))]), spacing)[:, :3]
    n = len(pts)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    total = arc[-1] if arc[-1] > 0 else 1.0
    base_q = np.array([slerp(start_q, goal_q, a / total) for a in arc])
    ok = np.array([view.pose_valid(np.concatenate([p, q])) for p, q in zip(pts, base_q, strict=True)])
    poses = np.hstack([pts, base_q])
    tan = tangents(np.hstack([pts, base_q]))
    runs = _blocked_runs(ok)
    for k, (a, b) in enumerate(runs, start=1):
        if a == 0 or b == n:
            raise LiftFailed("lift: the start or the goal pose itself is blocked along the lead path")
        direction = pts[b - 1] - pts[a] if b - 1 > a else tan[a]
        direction = direction / (np.linalg.norm(direction) or 1.0)
        near = [i for i in range(n) if max(arc[a] - arc[i], arc[i] - arc[b - 1], 0.0) < lead_in]
        lo, hi = near[0], near[-1] + 1
        mid = (a + b) // 2
        lead_basis = perpendicular_basis(direction)
        crossings = [_Crossing(pts[lo:hi], *lead_basis)]
        if point_clearance is not None:
            axis = _crossing_axis(point_clearance, pts[mid], direction, 2 * view.body_radius)
            if axis @ direction >= math.cos(math.radians(AXIS_SAME_DEG)):
                centre = pts[mid] + _opening_centre(point_clearance, pts[mid], *lead_basis, rng)
                crossings = [_Crossing(pts[lo:hi] + (centre - pts[mid]), *lead_basis)]
            else:
                # the opening faces another way than the lead path crosses it: find its middle in the
                # wall's plane and cross along its axis (and, every other sample, along the lead path)
                basis = perpendicular_basis(axis)
                plane = _wall_plane_point(point_clearance, pts[mid], axis, view.body_radius)
                centre = plane + _opening_centre(point_clearance, plane, *basis, rng)
                line = centre + np.outer(arc[lo:hi] - arc[mid], axis)
                crossings = [_Crossing(line, *basis), _Crossing(pts[lo:hi] + (centre - pts[mid]), *lead_basis)]
        found = None
        for t in range(tries):
            crossing = crossings[t % len(crossings)]
            q = _random_quaternion(rng)
            r, phi = offset_radius * math.sqrt(rng.uniform()), rng.uniform(0, 2 * math.pi)
            off = r * (math.cos(phi) * crossing.basis[0] + math.sin(phi) * crossing.basis[1])
            run = crossing.line[a - lo : b - lo] + off
            if not view.pose_valid(np.concatenate([run[(b - a) // 2], q])):
                continue
            if not view.path_valid(np.hstack([run, np.tile(q, (b - a, 1))])):
                continue
            flipped = quat_mul(q, FLIP_B1)
            if tilt_angle(q) > math.pi / 2 and view.path_valid(np.hstack([run, np.tile(flipped, (b - a, 1))])):
                q = flipped  # the same body turned upside down: prefer thrust pointing up
            blended = _blend(poses[lo:hi], crossing.line + off, arc[lo:hi], arc[a], arc[b - 1], q, lead_in)
            # the blend in and out must be free too (and meet the poses either side), else sample again
            window = np.vstack([poses[max(lo - 1, 0) : lo], blended, poses[hi : hi + 1]])
            if view.path_valid(window):
                found = blended
                break
        if found is None:
            x, y, z = pts[(a + b) // 2]
            raise LiftFailed(
                f"lift: no attitude valid through blocked run {k} of {len(runs)} (crossing at "
                f"({x:.2f}, {y:.2f}, {z:.2f}) m, {arc[b - 1] - arc[a]:.2f} m long) in {tries} samples"
            )
        poses[lo:hi] = found
    if not view.path_valid(poses):
        raise LiftFailed("lift: the blended attitudes collide between the blocked runs")
    return poses


@dataclasses.dataclass(frozen=True)
class _Crossing:
    """A way through a blocked run: the positions (m, 3) from lead-in to lead-out and the offset plane's basis."""

    line: np.ndarray
    n1: np.ndarray
    n2: np.ndarray

    @property
    def basis(self) -> tuple[np.ndarray, np.ndarray]:
        return self.n1, self.n2


CENTRING_RADIUS = 0.4
"""How far from the lead path [m] the lift looks for the middle of an opening."""


def _opening_centre(
    point_clearance: PointClearance, p: np.ndarray, n1: np.ndarray, n2: np.ndarray, rng: np.random.Generator
) -> np.ndarray:
    """The offset (3,) in the plane ``p + s n1 + t n2`` (within ``CENTRING_RADIUS``) farthest from the obstacles."""
    best, best_c = np.zeros(3), point_clearance(*p)
    for _ in range(300):
        r, phi = CENTRING_RADIUS * math.sqrt(rng.uniform()), rng.uniform(0, 2 * math.pi)
        off = r * (math.cos(phi) * n1 + math.sin(phi) * n2)
        c = point_clearance(*(p + off))
        if c > best_c:
            best, best_c = off, c
    return best


AXIS_SAME_DEG = 3.0
"""An opening's axis within this angle [deg] of the lead path's direction is crossed along the lead path only."""
AXIS_SAMPLES = 400
"""Points on the sphere around an opening whose obstacle contact gives its axis."""
AXIS_FLAT = 0.2
"""Largest ratio of the smallest to the middle spread of those points for them to count as a wall."""
AXIS_MAX_DEG = 60.0
"""An axis farther than this [deg] from the lead path's direction is not trusted."""


def _wall_plane_point(point_clearance: PointClearance, p: np.ndarray, axis: np.ndarray, reach: float) -> np.ndarray:
    """The point of the line ``p + s axis`` (``|s| <= reach`` [m]) nearest the obstacles: where it meets the wall."""
    s = np.linspace(-reach, reach, 41)
    return p + s[int(np.argmin([point_clearance(*(p + si * axis)) for si in s]))] * axis


def _fibonacci_sphere(n: int) -> np.ndarray:
    """``n`` unit vectors (n, 3) spread evenly over the sphere (a Fibonacci lattice: no random draws)."""
    k = np.arange(n) + 0.5
    z = 1 - 2 * k / n
    phi = math.pi * (1 + math.sqrt(5)) * k
    r = np.sqrt(1 - z**2)
    return np.column_stack([r * np.cos(phi), r * np.sin(phi), z])


_SPHERE = _fibonacci_sphere(AXIS_SAMPLES)


def _crossing_axis(
    point_clearance: PointClearance, centre: np.ndarray, direction: np.ndarray, radius: float
) -> np.ndarray:
    """The direction (3,) in which to cross the opening at ``centre``: the normal of the wall around it.

    Points on a sphere of ``radius`` [m] about the centre that are within ``radius / 8`` of an
    obstacle are collected; when they lie in a plane (a wall with the opening in it: their smallest
    spread is under :data:`AXIS_FLAT` times the middle one), the plane's normal, turned along
    ``direction``, is the axis. Otherwise, or when it is more than :data:`AXIS_MAX_DEG` from
    ``direction`` (a pillar beside the opening, a corner), ``direction`` itself.
    """
    near = np.array([v for v in _SPHERE if point_clearance(*(centre + radius * v)) < radius / 8])
    if len(near) < 12:
        return direction
    spread, axes = np.linalg.eigh(np.cov(near.T))
    normal = axes[:, 0]
    if spread[0] > AXIS_FLAT * spread[1]:
        return direction
    normal = normal if normal @ direction >= 0 else -normal
    return normal if normal @ direction >= math.cos(math.radians(AXIS_MAX_DEG)) else direction


def _blend(
    poses: np.ndarray,
    line: np.ndarray,
    arc: np.ndarray,
    run_start: float,
    run_end: float,
    q: np.ndarray,
    lead_in: float,
) -> np.ndarray:
    """Poses on ``line`` with ``q`` inside the run, blended (raised cosine) to the given ones ``lead_in`` away."""
    out = poses.copy()
    for i in range(len(out)):
        d = max(run_start - arc[i], arc[i] - run_end, 0.0)
        w = 0.5 * (1 + math.cos(math.pi * min(d, lead_in) / lead_in))  # 1 inside the run, 0 at lead_in away
        out[i] = np.concatenate(
            [poses[i, :3] + w * (line[i] - poses[i, :3]), slerp(poses[i, 3:], _nearer(q, poses[i, 3:]), w)]
        )
    return out


def _nearer(q: np.ndarray, ref: np.ndarray) -> np.ndarray:
    return -q if q @ ref < 0 else q
