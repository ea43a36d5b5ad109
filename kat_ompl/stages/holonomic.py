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
    in one of a small set of attitudes (:func:`attitude_probe`). With the
    clearance query, the planner's samples also probe for openings where its
    tree runs into an obstacle (:class:`PassageSampler`). The path is then
    lifted to SE(3): where the hover attitude collides along it (a "blocked
    run"), one attitude and one lateral offset valid over the whole run are
    found by sampling (with the clearance query, also near attitudes aligned
    with the opening once uniform ones have not fitted), and the attitude is
    blended in and out over ``lead_in`` metres of free path before and after.
    Every pose and motion of the lifted path is checked with the control
    problem's validity checker, so the result is an SE(3) holonomic path as
    in the paper.

Both simplify with OMPL's ``PathSimplifier``.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Callable
from typing import Any

import numpy as np
from ompl import base as ob
from ompl import geometric as og

from ..dynamics.rotations import FLIP_B1, cross, matrix_quaternion, quat_mul, rotvec_quat, slerp, tilt_angle
from ..dynamics.spaces import array_to_pose, make_se3_space, pose_to_array
from ..toolkit.paths import densify, perpendicular_basis, tangents
from ..toolkit.view import ProblemView

__all__ = [
    "BALLS",
    "CENTRING_RADIUS",
    "CONTACTS",
    "PROBE_BACKOFF",
    "PROBE_GAP",
    "PassageSampler",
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


CONTACTS = 64
"""Blocked extensions :class:`PassageSampler` keeps for probing (the latest ones)."""

PROBE_GAP = 4
"""Uniform samples :class:`PassageSampler` draws after a probe that found an opening, before the next probe."""

PROBE_BACKOFF = 64
"""Most uniform samples :class:`PassageSampler` draws between two probes after probes that found no opening."""


class PassageSampler:
    """The lead-path RRT's samples: uniform ones, and points through the openings found where it was blocked.

    Uniform samples rarely land in a window that is small beside its wall. The tree's own blocked
    extensions show where it is stopped: each one (:meth:`blocked`) is kept (the latest
    :data:`CONTACTS`), and before the next uniform sample the latest is probed on the surface it ran
    into:

    1. the point ``p`` where the extension meets the obstacles, by sphere tracing (steps of the
       free radius ``clearance - core_radius``, at least ``resolution``; a point is open when its
       clearance exceeds ``core_radius``);
    2. the surface normal ``n`` there, the clearance's gradient at ``p`` (forward differences);
    3. ``probes`` points two core radii behind the surface's tangent plane, uniform in a disc of
       ``radius`` about the nearest obstacle point ``p - c(p) n``: an open one lies in an opening of
       the surface (a window in a wall, a gap between obstacles, an edge);
    4. from the first open one ``z``, a sphere trace along ``-n`` through the opening, up to
       ``2 radius`` or until the clearance exceeds ``radius`` (out on the other side);
       the point in front of ``z``, ``z`` and the last open point of that trace are the next
       samples, in that order, so the tree is led into the opening and through it.

    Each blocked extension is probed at most once, and between two probes :data:`PROBE_GAP` samples
    are uniform, twice as many after each probe that found no opening (at most
    :data:`PROBE_BACKOFF`; back to :data:`PROBE_GAP` after one that found one). So the probes cost
    ``probes`` and a few more clearance queries per ``PROBE_GAP + 1`` samples at most, a share that
    halves with each miss where the surfaces have no opening within reach (the walls of a building),
    and none where nothing blocks the tree; uniform samples keep exploring between them (a room of
    low partitions, where every probe finds an opening over one). A sample outside the bounds is
    dropped. The tree still checks every motion to the samples as before; the probes only choose
    where it samples.

    Parameters
    ----------
    uniform : ompl.base.StateSampler
        The space's own sampler, for the uniform samples.
    point_clearance : callable
        ``point_clearance(x, y, z)`` [m].
    core_radius, resolution, radius : float
        The lead path's core radius, its motion-checking resolution, the probe disc's radius [m].
    low, high : (3,) float
        The bounds [m].
    rng : numpy.random.Generator
    probes : int
        Points probed per blocked extension.
    """

    def __init__(
        self,
        uniform: ob.StateSampler,
        point_clearance: PointClearance,
        *,
        core_radius: float,
        resolution: float,
        radius: float,
        low: Any,
        high: Any,
        rng: np.random.Generator,
        probes: int,
    ) -> None:
        self._uniform = uniform
        self._clearance = point_clearance
        self._core, self._step, self._radius = core_radius, resolution, radius
        self._low, self._high = np.asarray(low, dtype=float), np.asarray(high, dtype=float)
        self._rng = rng
        self._probes = probes
        self._blocked: list[tuple[np.ndarray, np.ndarray]] = []
        self._queue: list[np.ndarray] = []
        self._backoff = PROBE_GAP  # uniform samples after the latest probe
        self._wait = 0  # uniform samples left before the next probe
        self.probed = 0
        """Blocked extensions probed so far."""
        self.openings = 0
        """Probes that found an open point behind the surface."""

    def blocked(self, start: ob.State, target: ob.State) -> None:
        """Record an extension of the tree from ``start`` toward ``target`` that the obstacles block."""
        self._blocked.append((np.array([start[0], start[1], start[2]]), np.array([target[0], target[1], target[2]])))
        if len(self._blocked) > CONTACTS:
            del self._blocked[0]

    def sampleUniform(self, state: ob.State) -> None:  # noqa: N802 (OMPL's name)
        """The next sample: a queued one, else (after probing the latest blocked extension) a uniform one."""
        if self._wait:
            self._wait -= 1
        elif not self._queue and self._blocked:
            found = self._probe(*self._blocked.pop())
            if found is not None:
                self._backoff = PROBE_GAP if found else min(2 * self._backoff, PROBE_BACKOFF)
                self._wait = self._backoff
        if self._queue:
            x = self._queue.pop(0)
            for i in range(3):
                state[i] = float(x[i])
        else:
            self._uniform.sampleUniform(state)

    def _trace(self, a: np.ndarray, d: np.ndarray, length: float, stop: float) -> tuple[np.ndarray, float, bool]:
        """Sphere trace from ``a`` along unit ``d`` for ``length`` [m]: the last open point, its clearance, blocked?

        Ends early (not blocked) where the clearance exceeds ``stop``.
        """
        last, c_last = a, self._clearance(*a)
        s = max(c_last - self._core, self._step)
        while s <= length:
            x = a + s * d
            c = self._clearance(*x)
            if c <= self._core:
                return last, c_last, True
            last, c_last = x, c
            if c > stop:
                break
            s += max(c - self._core, self._step)
        return last, c_last, False

    def _probe(self, a: np.ndarray, b: np.ndarray) -> bool | None:
        """Probe the surface the extension ``a -> b`` runs into for an opening; queue the samples through it.

        Whether an opening was found; None when there was no surface to probe.
        """
        length = float(np.linalg.norm(b - a))
        if length == 0.0:
            return None
        d = (b - a) / length
        p, c, hit = self._trace(a, d, length, math.inf)
        if not hit:
            return None
        self.probed += 1
        e = 0.5 * max(c, self._core)
        grad = np.array([self._clearance(*(p + e * u)) - c for u in np.eye(3)]) / e
        norm = float(np.linalg.norm(grad))
        if norm < 0.5:  # no single nearest surface (a corner, a crease): no plane to probe
            return None
        n = grad / norm
        n1, n2 = perpendicular_basis(n)
        below = p - (c + 2 * self._core) * n
        for _ in range(self._probes):
            r, phi = self._radius * math.sqrt(self._rng.uniform()), self._rng.uniform(0.0, 2 * math.pi)
            z = below + r * (math.cos(phi) * n1 + math.sin(phi) * n2)
            if not self._inside(z) or self._clearance(*z) <= self._core:
                continue
            self.openings += 1
            front = z + (2 * self._core + max(c, 2 * self._core)) * n
            back, _, _ = self._trace(z, -n, 2 * self._radius, self._radius)
            self._queue += [q for q in (front, z, back) if self._inside(q)]
            return True
        return False

    def _inside(self, x: np.ndarray) -> bool:
        return bool(np.all(x >= self._low) and np.all(x <= self._high))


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


CENTRING_RADIUS = 0.4
"""How far from the lead path [m] the lift looks for the middle of an opening, for the default robot
(KAT multiplies it by ``length_scale``)."""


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
    centring_radius: float = CENTRING_RADIUS,
) -> np.ndarray | None:
    """Lift a lead path (n, 3) to an SE(3) path (m, 7) of valid poses and motions.

    The attitude is the start's along free path (blended to the goal's at the
    end); each blocked run gets one sampled attitude and lateral offset,
    blended in and out over ``lead_in`` metres. With ``point_clearance`` the
    offsets are sampled around the point of the plane across the run (within
    ``centring_radius`` [m] of the lead path) farthest from the obstacles, so a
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
                centre = pts[mid] + _opening_centre(point_clearance, pts[mid], *lead_basis, rng, centring_radius)
                crossings = [_Crossing(pts[lo:hi] + (centre - pts[mid]), *lead_basis)]
            else:
                # the opening faces another way than the lead path crosses it: find its middle in the
                # wall's plane and cross along its axis (and, every other sample, along the lead path)
                basis = perpendicular_basis(axis)
                plane = _wall_plane_point(point_clearance, pts[mid], axis, view.body_radius)
                centre = plane + _opening_centre(point_clearance, plane, *basis, rng, centring_radius)
                line = centre + np.outer(arc[lo:hi] - arc[mid], axis)
                crossings = [_Crossing(line, *basis), _Crossing(pts[lo:hi] + (centre - pts[mid]), *lead_basis)]
        aligned: list[list[np.ndarray]] = []
        found = None
        for t in range(tries):
            crossing = crossings[t % len(crossings)]
            if t == ALIGN_AFTER and point_clearance is not None:
                aligned = [_aligned_attitudes(point_clearance, c, mid - lo) for c in crossings]
            if aligned and (t // len(crossings)) % 2:
                # every other sample from here on: turned a little from an attitude aligned with the opening
                q = _turned(aligned[t % len(crossings)][int(rng.integers(ALIGNMENTS))], ALIGNED_TURN, rng)
            else:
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


ALIGN_AFTER = 2000
"""Uniform attitude samples of a blocked run after which the lift also samples near aligned attitudes."""
ALIGNMENTS = 24
"""Attitudes with one body axis along the opening's narrowest direction and another along its axis (each way)."""
ALIGNED_TURN = 0.2
"""Largest turn [rad] of an aligned attitude sample away from its alignment (uniform in that ball of rotations)."""
NARROW_DIRECTIONS = 36
"""Directions over a half turn in which :func:`_narrow_direction` measures an opening's width."""


def _narrow_direction(
    point_clearance: PointClearance, centre: np.ndarray, n1: np.ndarray, n2: np.ndarray
) -> np.ndarray:
    """The direction (3,) of the plane ``(n1, n2)`` in which the opening at ``centre`` is narrowest.

    With ``c`` the centre's clearance, the points ``centre +- c u`` reach the rim where the opening is
    narrowest: the direction ``u`` (of :data:`NARROW_DIRECTIONS` over a half turn) where the sum of
    their clearances is least.
    """
    c = point_clearance(*centre)
    best, best_u = math.inf, n1
    for k in range(NARROW_DIRECTIONS):
        a = k * math.pi / NARROW_DIRECTIONS
        u = math.cos(a) * n1 + math.sin(a) * n2
        width = point_clearance(*(centre + c * u)) + point_clearance(*(centre - c * u))
        if width < best:
            best, best_u = width, u
    return best_u


def _aligned_attitudes(point_clearance: PointClearance, crossing: _Crossing, middle: int) -> list[np.ndarray]:
    """The :data:`ALIGNMENTS` attitudes with a body axis along the opening's narrowest direction, another along
    the crossing's axis (either way each), for the opening at the crossing's point ``middle``."""
    axis = cross(*crossing.basis)
    narrow = _narrow_direction(point_clearance, crossing.line[middle], *crossing.basis)
    out = []
    for i, j in itertools.permutations(range(3), 2):
        for si, sj in itertools.product((1.0, -1.0), repeat=2):
            m = np.zeros((3, 3))
            m[:, i], m[:, j] = si * narrow, sj * axis
            k = 3 - i - j
            m[:, k] = cross(m[:, (k + 1) % 3], m[:, (k + 2) % 3])
            out.append(np.array(matrix_quaternion(m)))
    return out


def _turned(q: np.ndarray, largest: float, rng: np.random.Generator) -> np.ndarray:
    """``q`` turned by a rotation uniform in the ball of rotation vectors of radius ``largest`` [rad]."""
    axis = rng.normal(size=3)
    turn = largest * rng.uniform() ** (1 / 3) * axis / np.linalg.norm(axis)
    out = quat_mul(rotvec_quat(turn), q)
    return out / np.linalg.norm(out)


def _opening_centre(
    point_clearance: PointClearance,
    p: np.ndarray,
    n1: np.ndarray,
    n2: np.ndarray,
    rng: np.random.Generator,
    radius: float,
) -> np.ndarray:
    """The offset (3,) in the plane ``p + s n1 + t n2`` (within ``radius`` [m]) farthest from the obstacles."""
    best, best_c = np.zeros(3), point_clearance(*p)
    for _ in range(300):
        r, phi = radius * math.sqrt(rng.uniform()), rng.uniform(0, 2 * math.pi)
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
