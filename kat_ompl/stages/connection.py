"""Stage 6: one fast forward flight from the start through every local path to the goal.

The paper connects the pieces with near-hover motions. Here the whole path
is one forward rollout of the model under a tracking controller, so every
state is the propagation of the previous one and no junction has to be met
exactly (nothing has to settle at hover on the way):

* between two pieces the reference is a polynomial in position and yaw
  (:class:`Hermite`) that matches position, velocity and acceleration at both
  ends (the start hover, the local paths' ends, flown at speed, the goal
  hover) and, into a local path, its jerk; its duration is the shortest
  multiple of the control period for which the speed, the tilt and the thrust
  it asks for stay inside :class:`FlightLimits`, or inside what its ends
  already ask for;
* where a local path is reached, its states become the reference and its
  rotor thrusts are fed forward (:meth:`~kat_ompl.dynamics.controllers.GeometricController.follow`),
  so the flight reproduces the certified local path up to the small tracking
  error carried in from the connection;
* at the end the controller holds the goal until the goal test holds.

Every motion of the flight is certified with the safety margin
(:mod:`kat_ompl.toolkit.certify`). A connection whose straight reference is
blocked is routed on level poses, along the holonomic path where it is free for
the level body (:func:`route_along`), else through waypoints from OMPL's
RRTConnect (:func:`waypoints`), and flown through them at a cornering speed
(:func:`through`); a connection whose flight fails its certificate is flown
again gentler (slower corners and body rates), up to ``retries`` times.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable, Iterable, Iterator, Sequence
from typing import Any, TypeVar

import numpy as np
from ompl import base as ob
from ompl import geometric as og

from ..dynamics.controllers import GeometricController
from ..dynamics.model import QUATERNION, VELOCITY, QuadrotorModel, integrate
from ..dynamics.rollout import Rollout
from ..dynamics.rotations import cross, matrix_quaternion, quat_to_matrix, yaw_of
from ..toolkit.certify import MotionCertifier
from ..toolkit.view import ProblemView
from ..typed import Vector
from .holonomic import simplify

__all__ = [
    "FlightLimits",
    "Hermite",
    "cheapest_sequence",
    "aimed",
    "direct_time",
    "fly_path",
    "level_pose",
    "route_along",
    "through",
    "timed_reference",
    "waypoints",
]

E3 = np.array([0.0, 0.0, 1.0])
T = TypeVar("T")


@dataclasses.dataclass(frozen=True)
class FlightLimits:
    """Limits of the connection references.

    Attributes
    ----------
    max_speed : float
        Largest reference speed [m/s].
    thrust_fraction : float
        Largest reference thrust as a fraction of the model's total ``4 f_max``; the rest is
        left to the feedback controller.
    max_tilt : float
        Largest reference tilt from upright [rad].
    yaw_rate : float
        Largest reference yaw rate [rad/s].
    route_clearance : float
        Clearance [m] a routed connection's waypoint path keeps from the obstacles when it can (with
        a clearance query; else, or when no such route is found, one that keeps
        ``reference_clearance``), so that the flight's tracking error near walls stays inside the margin.
    reference_clearance : float
        Clearance [m] a connection's reference poses keep from the obstacles (with a clearance
        query): the safety margin and room for the tracking error.
    body_rate : float
        Largest rate [rad/s] at which the reference turns its thrust direction (the body's roll and
        pitch rate it asks for), ``inf`` for none.
    """

    max_speed: float
    thrust_fraction: float
    max_tilt: float
    yaw_rate: float
    route_clearance: float = 0.0
    reference_clearance: float = 0.0
    body_rate: float = math.inf


def level_pose(p: Vector, yaw: float) -> list[float]:
    """7-vector pose at hover attitude with heading ``yaw``."""
    return [p[0], p[1], p[2], math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]


def acceleration_of(model: QuadrotorModel, s: Vector, thrusts: Vector) -> np.ndarray:
    """(3,) float linear acceleration [m/s^2] of the state ``s`` under ``thrusts``."""
    w, x, y, z = s[QUATERNION]
    b3 = np.array([2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y)])
    return sum(thrusts) / model.mass * b3 - model.gravity * E3


class Hermite:
    """Polynomials in ``(x, y, z, yaw)`` over ``[0, T]`` matching value and rates at both ends.

    Of degree ``len(start) + len(end) - 1``: a quintic for ``(p, v, a)`` at both ends, a sextic
    when the end also gives its jerk ``j``, so that the body rate the tracking controller feeds
    forward meets the state it flies into (the connection asks that of the entry of a local path,
    not of where it starts: the tracking controller takes over from any state, and every added
    condition raises the peak acceleration of the shortest reference).

    Parameters
    ----------
    start, end : tuple of three or four (4,) float
        ``(p, v, a[, j])`` at ``t = 0`` and ``t = T``, each ``(x, y, z, yaw)``
        [m, m/s, m/s^2, m/s^3; rad, rad/s, rad/s^2, rad/s^3].
    duration : float
        ``T`` [s].
    """

    def __init__(self, start: Sequence[np.ndarray], end: Sequence[np.ndarray], duration: float) -> None:
        t, k, k_end = duration, len(start), len(end)
        n = k + k_end
        # the first k coefficients from the start, the other k_end from the end conditions
        head = [np.asarray(start[i], dtype=float) / math.factorial(i) for i in range(k)]
        m = np.zeros((k_end, k_end))
        rhs = []
        for d in range(k_end):  # d-th derivative at t = T
            for col, power in enumerate(range(k, n)):
                m[d, col] = math.perm(power, d) * t ** (power - d)
            known = sum(math.perm(power, d) * t ** (power - d) * head[power] for power in range(d, k))
            rhs.append(np.asarray(end[d], dtype=float) - known)
        tail = np.linalg.solve(m, np.stack(rhs))
        self.coefficients = np.vstack([np.stack(head), tail])
        self.duration = duration
        self.start, self.end = tuple(start), tuple(end)
        # coefficients of the d-th derivative, lowest power first
        self._rates = [_falling(n, d)[:, None] * self.coefficients[d:] for d in range(4)]

    def _rate(self, t: float, d: int) -> np.ndarray:
        c = self._rates[d]
        out = c[-1].copy()
        for row in c[-2::-1]:
            out = out * t + row
        return out

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Value, rate and second rate (each (4,)) at ``t`` (clamped to ``[0, T]``)."""
        t = min(max(t, 0.0), self.duration)
        return self._rate(t, 0), self._rate(t, 1), self._rate(t, 2)

    def jerk(self, t: float) -> np.ndarray:
        """Third rate (4,) at ``t`` (clamped to ``[0, T]``)."""
        return self._rate(min(max(t, 0.0), self.duration), 3)

    def rates(self, times: np.ndarray, d: int) -> np.ndarray:
        """The ``d``-th rate at each of ``times`` (in ``[0, T]``), as an array ``(len(times), 4)``."""
        c = self._rates[d]
        return (times[:, None] ** np.arange(len(c))) @ c


@functools.cache
def _falling(n: int, d: int) -> np.ndarray:
    """``p (p - 1) ... (p - d + 1)`` for the powers ``p = d .. n - 1``."""
    return np.array([math.perm(p, d) for p in range(d, n)], dtype=float)


def _within(q: Hermite, model: QuadrotorModel, limits: FlightLimits, samples: int = 40) -> bool:
    """Whether the reference stays inside ``limits``, or inside what its own ends already ask for.

    A boundary flown at speed (a local path's end) may be faster, more tilted or thrust harder than
    the limits; the reference may then reach its ends' values but not go beyond them, nor beyond the
    model's own total thrust ``4 f_max``.
    """
    ends = [q.start, q.end]  # the values the polynomial meets at 0 and T
    speed = max([limits.max_speed] + [_norm(e[1]) for e in ends])
    yaw_rate = max([limits.yaw_rate] + [abs(e[1][3]) for e in ends])
    thrusts = [e[2][:3] + model.gravity * E3 for e in ends]
    f_max = min(
        4.0 * model.max_thrust / model.mass,
        max([limits.thrust_fraction * 4.0 * model.max_thrust / model.mass] + [_norm(f) for f in thrusts]),
    )
    cos_tilt = min([math.cos(limits.max_tilt)] + [f[2] / _norm(f) for f in thrusts])
    times = q.duration * np.arange(samples + 1) / samples
    v, a = q.rates(times, 1), q.rates(times, 2)
    if np.any(np.linalg.norm(v[:, :3], axis=1) > speed * (1 + 1e-9)) or np.any(np.abs(v[:, 3]) > yaw_rate * (1 + 1e-9)):
        return False
    thrust = a[:, :3] + model.gravity * E3
    n = np.linalg.norm(thrust, axis=1)
    if np.any(n > f_max * (1 + 1e-9)) or np.any(thrust[:, 2] < cos_tilt * n - 1e-9):
        return False
    if limits.body_rate == math.inf:
        return True
    # the thrust direction b3 = f / |f| turns at |f' - (f' . b3) b3| / |f|, f' the reference's jerk
    jerk = q.rates(times, 3)[:, :3]
    b3 = thrust / n[:, None]
    across = jerk - np.einsum("ij,ij->i", jerk, b3)[:, None] * b3
    return not np.any(np.linalg.norm(across, axis=1) > limits.body_rate * n * (1 + 1e-9))


def _norm(v: np.ndarray) -> float:
    return math.hypot(float(v[0]), float(v[1]), float(v[2]))


MAX_CONNECTION_TIME = 60.0
"""Longest connection leg [s] :func:`timed_reference` considers before giving up."""


def timed_reference(
    start: Sequence[np.ndarray],
    end: Sequence[np.ndarray],
    model: QuadrotorModel,
    limits: FlightLimits,
    period: float,
    slow_down: float = 1.0,
) -> Hermite | None:
    """The :class:`Hermite` reference between two boundaries with the shortest duration (a multiple of ``period``)
    inside ``limits``.

    ``slow_down`` multiplies the duration found (to fly a connection again more gently). None when
    no duration up to :data:`MAX_CONNECTION_TIME` fits (a boundary itself asks for more than the
    limits, for example).
    """
    length = float(np.linalg.norm(end[0][:3] - start[0][:3]))
    a_max = limits.thrust_fraction * 4.0 * model.max_thrust / model.mass
    v_max = max(limits.max_speed, _norm(start[1]), _norm(end[1]))
    # a lower bound on the duration; with moving ends longer is not always easier (a quintic of fixed end
    # velocities loops back when given too long), so the search climbs from below
    at_rest = _norm(start[1]) < 1e-9 and _norm(end[1]) < 1e-9
    t = max(
        period,
        2.0 * math.sqrt(length / a_max) if at_rest else length / v_max,
        abs(end[0][3] - start[0][3]) / limits.yaw_rate,
    )
    start = tuple(start[:3])  # the tracking controller takes over from any state: no jerk asked of the start
    below = 0.0  # a duration that does not fit (0: none tried)
    while not _within(Hermite(start, end, t), model, limits):
        below, t = t, t * CLIMB
        if t > MAX_CONNECTION_TIME:
            return None
    while below and t > below * REFINE:  # the first fit lies between below and t: halve the bracket
        middle = math.sqrt(below * t)
        if _within(Hermite(start, end, middle), model, limits):
            t = middle
        else:
            below = middle
    steps = max(1, math.ceil(t * slow_down / period - 1e-9))
    return Hermite(start, end, steps * period)


CLIMB = 1.2
"""Factor by which :func:`timed_reference` lengthens a duration that does not fit."""

REFINE = 1.02
"""Ratio to which :func:`timed_reference` narrows the bracket of the shortest duration that fits."""


def _level_setup(
    view: ProblemView, a: np.ndarray, b: np.ndarray, low: Vector, high: Vector, clearance: float
) -> og.SimpleSetup:
    """Level poses ``(x, y, z, yaw)`` from ``a`` to ``b``, valid where the body is free (and ``clearance`` clear)."""
    space = ob.RealVectorStateSpace(4)
    bounds = ob.RealVectorBounds(4)
    for i in range(3):
        bounds.setLow(i, float(low[i]))
        bounds.setHigh(i, float(high[i]))
    bounds.setLow(3, min(a[3], b[3]) - math.pi)
    bounds.setHigh(3, max(a[3], b[3]) + math.pi)
    space.setBounds(bounds)
    ss = og.SimpleSetup(space)
    ends = (np.asarray(a[:3], dtype=float), np.asarray(b[:3], dtype=float))

    def valid(s: Any) -> bool:
        pose = level_pose([s[0], s[1], s[2]], s[3])
        if not view.pose_valid(pose):
            return False
        if clearance <= 0.0 or not view.has_clearance:
            return True
        if min(math.dist(pose[:3], e) for e in ends) < clearance:
            return True
        return view.clearance(pose) >= clearance

    ss.setStateValidityChecker(valid)
    ss.getSpaceInformation().setStateValidityCheckingResolution(view.resolution / space.getMaximumExtent())
    start, goal = space.allocState(), space.allocState()
    for i in range(4):
        start[i], goal[i] = float(a[i]), float(b[i])
    ss.setStartAndGoalStates(start, goal, 1e-6)
    return ss


def _solution(ss: og.SimpleSetup, a: np.ndarray, b: np.ndarray, view: ProblemView, simplify_time: float) -> np.ndarray:
    simplify(ss, simplify_time, view.interrupt)
    path = ss.getSolutionPath()
    pts = np.array([[path.getState(i)[j] for j in range(4)] for i in range(path.getStateCount())])
    pts[0], pts[-1] = a, b
    return pts


def waypoints(
    view: ProblemView,
    a: np.ndarray,
    b: np.ndarray,
    low: Vector,
    high: Vector,
    ptc: ob.PlannerTerminationCondition,
    simplify_time: float,
    clearance: float = 0.0,
) -> np.ndarray | None:
    """Level-pose waypoints ``(n, 4)`` of ``(x, y, z, yaw)`` from ``a`` to ``b`` (OMPL's RRTConnect), or None.

    With ``clearance`` [m] > 0 and a clearance query, the route's poses keep that far from the obstacles
    (its two ends excepted, within ``clearance`` of them).
    """
    ss = _level_setup(view, a, b, low, high, clearance)
    ss.setPlanner(og.RRTConnect(ss.getSpaceInformation()))
    if not ss.solve(ptc) or not ss.haveExactSolutionPath():
        return None
    return _solution(ss, a, b, view, simplify_time)


def route_along(
    view: ProblemView,
    guide: np.ndarray,
    a: np.ndarray,
    b: np.ndarray,
    low: Vector,
    high: Vector,
    simplify_time: float,
    clearance: float = 0.0,
) -> np.ndarray | None:
    """Waypoints as :func:`waypoints` gives them, from a path already planned: the part of ``guide``
    ``(n, 4)`` between its points nearest ``a`` and ``b``, simplified by OMPL's path simplifier, when
    level poses along all of it (checked at ``view.resolution``) are valid and keep ``clearance``; else None.
    """
    i0 = int(np.argmin(np.linalg.norm(guide[:, :3] - a[:3], axis=1)))
    i1 = i0 + int(np.argmin(np.linalg.norm(guide[i0:, :3] - b[:3], axis=1)))
    part = corners(np.vstack([a[:4], guide[i0 : i1 + 1], b[:4]]))
    ss = _level_setup(view, a, b, low, high, clearance)
    ss.setup()
    si = ss.getSpaceInformation()
    path = og.PathGeometric(si)
    for point in [a, *part[1 : -1 : max(1, (len(part) - 2) // ROUTE_GUIDE_POINTS)], b]:
        state = si.allocState()
        for j in range(4):
            state[j] = float(point[j])
        path.append(state)
    if not path.check():
        return None
    ss.getProblemDefinition().addSolutionPath(path)
    return _solution(ss, a, b, view, simplify_time)


ROUTE_GUIDE_POINTS = 200
"""Largest number of a guide path's corners :func:`route_along` keeps (motions between them are checked)."""


def corners(points: np.ndarray, tolerance: float = 1e-6) -> np.ndarray:
    """The rows of a path ``(n, k)`` where it turns: its ends and the points between two segments whose
    unit directions differ by more than ``tolerance`` (about the angle between them [rad] when small),
    with repeated points dropped; a densified straight segment keeps only its ends."""
    steps = np.diff(points, axis=0)
    lengths = np.linalg.norm(steps, axis=1)
    moving = lengths > 1e-12
    points, steps, lengths = points[np.r_[True, moving]], steps[moving], lengths[moving]
    if len(steps) < 2:
        return points
    unit = steps / lengths[:, None]
    turn = np.linalg.norm(unit[1:] - unit[:-1], axis=1) > tolerance
    return points[np.r_[True, turn, True]]


Boundary = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
"""``(p, v, a, j)`` in ``(x, y, z, yaw)`` [m, m/s, m/s^2, m/s^3; rad and its rates]."""


@dataclasses.dataclass
class Piece:
    """One piece of the flight: a local path to follow, or the connection leading to it (or to the goal).

    ``local`` is None for the last connection (to the goal); ``entry`` is where the connection
    ends: the local path's first state, or the goal hover.
    """

    entry: Boundary
    local: Rollout | None


def local_boundary(model: QuadrotorModel, local: Rollout, k: int, yaw_ref: float) -> Boundary:
    """The boundary of a local path at its state ``k`` (0: the first, -1: the last), with the control flown there
    (the last one for the last state; hover if none)."""
    thrusts = local.controls[k] if len(local.controls) else [model.hover_thrust] * 4
    return boundary(model, local.states[k], thrusts, yaw_ref)


def boundary(model: QuadrotorModel, s: Vector, thrusts: Vector, yaw_ref: float) -> Boundary:
    """``(p, v, a)`` in ``(x, y, z, yaw)`` of a state flown with ``thrusts``; its yaw unwrapped near ``yaw_ref``."""
    yaw = yaw_ref + math.remainder(yaw_of(s[QUATERNION]) - yaw_ref, 2 * math.pi)
    a = acceleration_of(model, s, thrusts)
    # the jerk of f / m b3 at a constant thrust: (f / m) R (W x e3), W the body rate
    r = quat_to_matrix(s[QUATERNION])
    f = sum(thrusts) / model.mass
    j = f * (r @ np.array([s[11], -s[10], 0.0]))
    return np.array([*s[:3], yaw]), np.array([*s[VELOCITY], 0.0]), np.array([*a, 0.0]), np.array([*j, 0.0])


def _reference_pose(q: Hermite, t: float, model: QuadrotorModel) -> tuple[np.ndarray, list[float]]:
    """The reference's ``(x, y, z, yaw)`` at ``t`` and its pose (attitude from the thrust direction and the yaw)."""
    p, _, a = q(t)
    b3 = a[:3] + model.gravity * E3
    b3 /= np.linalg.norm(b3)
    heading = np.array([math.cos(p[3]), math.sin(p[3]), 0.0])
    b2 = cross(b3, heading)
    b2 /= np.linalg.norm(b2)
    r = np.column_stack([cross(b2, b3), b2, b3])
    return p, [*p[:3], *matrix_quaternion(r)]


def _reference_clear(view: ProblemView, q: Hermite, model: QuadrotorModel, clearance: float = 0.0) -> bool:
    """Whether the reference poses (attitude from the thrust direction) are free at about ``resolution`` spacing.

    With ``clearance`` [m] > 0 and a clearance query, free means at least that far from the obstacles
    (within :data:`END_ZONE` of either end, only valid: the ends are the start, the goal and the local
    paths' ends, which keep their own clearance); a measured clearance ``c`` answers the samples
    within ``(c - clearance) / 2`` of path length after it without a query.
    """
    pts = [q(q.duration * k / 50)[0][:3] for k in range(51)]
    length = sum(float(np.linalg.norm(b - a)) for a, b in zip(pts[:-1], pts[1:], strict=True))
    n = max(2, math.ceil(length / view.resolution))
    measure = clearance > 0.0 and view.has_clearance
    first, last = pts[0], pts[-1]
    covered = -1.0  # path length up to which the last measured clearance answers
    for k in range(n + 1):
        p, pose = _reference_pose(q, q.duration * k / n, model)
        if not view.pose_valid(pose):
            return False
        s = length * k / n
        near_end = min(_norm(p[:3] - first), _norm(p[:3] - last)) < END_ZONE
        if measure and not near_end and s > covered:
            c = view.clearance(pose)
            if c < clearance:
                return False
            covered = s + (c - clearance) / 2.0
    return True


def direct_time(
    view: ProblemView, origin: Boundary, entry: Boundary, model: QuadrotorModel, limits: FlightLimits, period: float
) -> float:
    """Duration [s] of the direct timed reference from ``origin`` to ``entry``; inf when there is none.

    A quick estimate: the reference's poses are tested for validity at :data:`ESTIMATE_SAMPLES` times
    only (a reference that loops out of the free space fails it), without clearance queries.
    """
    q = timed_reference(origin, entry, model, limits, period)
    if q is None:
        return math.inf
    for k in range(ESTIMATE_SAMPLES + 1):
        if not view.pose_valid(_reference_pose(q, q.duration * k / ESTIMATE_SAMPLES, model)[1]):
            return math.inf
    return q.duration


ESTIMATE_SAMPLES = 20
"""Poses of a reference tested by :func:`direct_time`."""


def cheapest_sequence(
    layers: Sequence[Sequence[T]],
    start: Boundary,
    goal: Boundary,
    *,
    entry: Callable[[T], Boundary],
    exit: Callable[[T], Boundary],
    own: Callable[[T], np.ndarray],
    leg: Callable[[Boundary, Boundary], np.ndarray],
) -> list[T]:
    """One item per layer (a local path per passage), the sequence of the smallest total cost (dynamic programming).

    A sequence costs the sum of ``own(item)`` over its items and of ``leg(a, b)`` over its connections:
    from ``start`` into the first item's ``entry``, from each item's ``exit`` into the next one's, and from
    the last one's into ``goal``. Costs are vectors, compared in lexicographic order (so the first entry
    can count what must not happen, the next ones what to minimise).
    """
    nothing: Any = 0.0  # the cost of the empty sequence (adds to a vector of any length)
    best: list[tuple[np.ndarray, list[T]]] = [(nothing, [])]
    exits = [start]

    def cheapest(items: Iterable[tuple[np.ndarray, list[T]]]) -> tuple[np.ndarray, list[T]]:
        return min(items, key=lambda item: tuple(item[0]))

    for layer in layers:
        best = [
            cheapest(
                (c + leg(e, entry(item)) + own(item), [*seq, item]) for (c, seq), e in zip(best, exits, strict=True)
            )
            for item in layer
        ]
        exits = [exit(item) for item in layer]
    return cheapest((c + leg(e, goal), seq) for (c, seq), e in zip(best, exits, strict=True))[1]


END_ZONE = 0.3
"""Distance [m] from a reference's ends within which :func:`_reference_clear` asks only for validity."""


@dataclasses.dataclass
class Flight:
    """The flown path, where each local path starts in it, and ``failure`` (empty when it reached the goal)."""

    rollout: Rollout
    local_starts: list[int]
    failure: str = ""


class _Recorder:
    """States, controls and clearances of a flight being flown, with the certificate applied per motion."""

    def __init__(self, start: Vector, certifier: MotionCertifier) -> None:
        self.certifier = certifier
        self.states: list[list[float]] = [list(start)]
        self.controls: list[Vector] = []
        self.clearances: list[float] = [certifier.state_clearance(start)]

    def mark(self) -> int:
        return len(self.controls)

    def rewind(self, mark: int) -> None:
        del self.states[mark + 1 :], self.controls[mark:], self.clearances[mark + 1 :]

    def step(self, model: QuadrotorModel, u: Vector, period: float, step: float) -> bool:
        a = self.states[-1]
        b = integrate(model, a, u, period, step)
        c_b = self.certifier.state_clearance(b)
        ok, _, _ = self.certifier.motion(a, u, period, b, self.clearances[-1], c_b)
        if not ok:
            return False
        self.states.append(b)
        self.controls.append(u)
        self.clearances.append(c_b)
        return True


def fly_path(
    view: ProblemView,
    model: QuadrotorModel,
    ctrl: GeometricController,
    certifier: MotionCertifier,
    start: Vector,
    pieces: Sequence[Piece],
    *,
    goal_yaw: float,
    arrived: Callable[[Vector], bool],
    limits: FlightLimits,
    period: float,
    step: float,
    hold_time: float,
    low: Vector,
    high: Vector,
    ptc: ob.PlannerTerminationCondition,
    simplify_time: float,
    route_time: float,
    retries: int = 3,
    guide: np.ndarray | None = None,
    aim_rounds: int = 0,
) -> Flight:
    """Fly from ``start`` through ``pieces`` and hold the goal until ``arrived`` (see the module docstring).

    Each connection's reference starts at the previous piece's last reference state (the start
    state for the first) and ends at ``piece.entry``. A connection that needs a route takes the part
    of the ``guide`` path ``(n, 4)`` of ``(x, y, z, yaw)`` (the holonomic path) between its ends when
    level poses along it are free (:func:`route_along`), else gives RRTConnect ``route_time`` [s] to
    find one (half for a route that keeps ``limits.route_clearance``). With
    ``aim_rounds`` > 0 a connection into a local path is aimed at it (:func:`aimed`).
    """
    rec = _Recorder(start, certifier)
    origin = boundary(model, start, [model.hover_thrust] * 4, yaw_of(start[QUATERNION]))
    local_starts: list[int] = []

    def fail(why: str) -> Flight:
        return _finish(rec, local_starts, period, why)

    for i, piece in enumerate(pieces):
        where = f"to passage {i + 1}" if piece.local is not None else "to the goal"
        entry = piece.entry
        entry = (
            np.array([*entry[0][:3], origin[0][3] + math.remainder(entry[0][3] - origin[0][3], 2 * math.pi)]),
            entry[1],
            entry[2],
            entry[3],
        )
        found = _legs(view, origin, entry, model, limits, period, low, high, ptc, simplify_time, route_time, guide)
        if found is None:
            return fail(f"no connection {where} (blocked, or not flyable within the flight limits)")
        legs, route = found
        mark = rec.mark()
        room = (
            [] if piece.local is None else [certifier.state_clearance(s) - certifier.margin for s in piece.local.states]
        )
        for attempt in range(retries + 1):
            if attempt:
                if route is not None:  # a routed connection again, slower at its waypoints and turning slower
                    gentle = dataclasses.replace(limits, body_rate=ROUTE_BODY_RATES[min(attempt, 3)])
                    again = through(view, route, origin, entry, model, gentle, period, ROUTE_SCALES[min(attempt, 3)])
                else:  # again, slower: a smaller tracking error into the local path (inside the limits)
                    slower = [_slower(q, model, limits, period, 1.5**attempt) for q in legs]
                    again = [q for q in slower if q is not None] if all(q is not None for q in slower) else None
                if again is None or _same(again, legs):
                    continue  # no other reference to fly (between moving ends the limits may not change it)
                legs = again
            flown = legs
            if piece.local is not None and aim_rounds:
                flown = aimed(rec.states[-1], legs, model, ctrl, period, step, aim_rounds)
            if _fly_legs(rec, flown, model, ctrl, period, step) and _follow(rec, piece.local, room, ctrl, period, step):
                break
            rec.rewind(mark)
        else:
            return fail(f"the flight {where} did not keep the safety margin")
        if piece.local is None:
            break
        local_starts.append(rec.mark() - len(piece.local.controls))
        origin = local_boundary(model, piece.local, -1, entry[0][3])
    goal_p = pieces[-1].entry[0][:3]
    for _ in range(max(1, math.ceil(hold_time / period))):
        if arrived(rec.states[-1]):
            return fail("")
        u = ctrl.track(rec.states[-1], goal_p, np.zeros(3), np.zeros(3), goal_yaw)
        if not rec.step(model, u, period, step):
            return fail("holding the goal did not keep the safety margin")
    return fail("" if arrived(rec.states[-1]) else "the flight did not settle at the goal")


def _same(a: Sequence[Hermite], b: Sequence[Hermite]) -> bool:
    """Whether two lists of reference legs are the same polynomials."""
    return len(a) == len(b) and all(np.array_equal(p.coefficients, q.coefficients) for p, q in zip(a, b, strict=True))


ROUTE_SCALES = (1.0, 0.5, 0.25, 0.0)
"""Share of the cornering speed at a route's waypoints, per flight attempt of a routed connection (0: stop)."""

ROUTE_BODY_RATES = (math.inf, 4.0, 2.5, 1.5)
"""Largest body rate [rad/s] of a routed connection's references per flight attempt (``FlightLimits.body_rate``)."""


def _legs(
    view: ProblemView,
    origin: Boundary,
    entry: Boundary,
    model: QuadrotorModel,
    limits: FlightLimits,
    period: float,
    low: Vector,
    high: Vector,
    ptc: ob.PlannerTerminationCondition,
    simplify_time: float,
    route_time: float,
    guide: np.ndarray | None,
) -> tuple[list[Hermite], np.ndarray | None] | None:
    """The first reference legs of one connection, and its route's waypoints when the direct leg is blocked.

    One reference when its poses are free; else the legs (:func:`through`) along the guide's route
    (:func:`route_along`) or through OMPL RRTConnect waypoints (:func:`waypoints`), or None when
    neither exists.
    """
    direct = timed_reference(origin, entry, model, limits, period)
    if direct is None:
        return None
    if _reference_clear(view, direct, model, limits.reference_clearance):
        return [direct], None
    # a route in the open first, else where the references may go (a route closer than the margin cannot
    # be flown): the guide's own route where its level poses are free (it costs no search), else
    # RRTConnect's (half the time each)
    clearances = [limits.reference_clearance]
    if limits.route_clearance > 0.0 and view.has_clearance:
        clearances.insert(0, limits.route_clearance)
    pts = None
    for clearance in clearances:
        if guide is None:
            break
        pts = route_along(view, guide, origin[0], entry[0], low, high, simplify_time, clearance)
        if pts is not None:
            break
    for clearance in clearances if pts is None else ():
        budget = ob.plannerOrTerminationCondition(ptc, ob.timedPlannerTerminationCondition(route_time / 2.0))
        pts = waypoints(view, origin[0], entry[0], low, high, budget, simplify_time, clearance)
        if pts is not None:
            break
    if pts is None:
        return None
    legs = through(view, pts, origin, entry, model, limits, period, ROUTE_SCALES[0])
    return None if legs is None else (legs, pts)


def through(
    view: ProblemView,
    pts: np.ndarray,
    origin: Boundary,
    entry: Boundary,
    model: QuadrotorModel,
    limits: FlightLimits,
    period: float,
    scale: float,
) -> list[Hermite] | None:
    """Hermite legs through the waypoints ``pts`` ``(n, 4)``, flown through at speed (no stop), or None.

    At an interior waypoint the reference's velocity points along the bisector of the route's
    two directions there; its speed is ``scale`` times ``sqrt(a L) cos(turn / 2)`` (``a`` the
    limits' horizontal acceleration, ``L`` the shorter of the two route segments, ``turn`` the
    angle between them), at most ``max_speed``. Where a leg's reference poses are not free
    (it cuts a corner), the speeds at its two ends are halved, up to four times, then set to zero:
    a leg between two stops is the straight route segment, and where it still tilts the body into an
    edge it is flown :data:`GENTLER` times slower. None when a leg still leaves the free space then.
    """
    n = len(pts)
    speeds = np.zeros(n)
    dirs = np.zeros((n, 3))
    g = model.gravity
    a_max = min(g * math.tan(limits.max_tilt), limits.thrust_fraction * 4.0 * model.max_thrust / model.mass)
    for k in range(1, n - 1):
        d_in, d_out = pts[k, :3] - pts[k - 1, :3], pts[k + 1, :3] - pts[k, :3]
        l_in, l_out = _norm(d_in), _norm(d_out)
        if l_in < 1e-9 or l_out < 1e-9:
            continue
        u_in, u_out = d_in / l_in, d_out / l_out
        bisector = u_in + u_out
        if _norm(bisector) < 1e-9:
            continue
        dirs[k] = bisector / _norm(bisector)
        cos_half = math.sqrt(max(0.0, (1.0 + float(u_in @ u_out)) / 2.0))
        speeds[k] = scale * min(limits.max_speed, math.sqrt(a_max * min(l_in, l_out)) * cos_half)
    zero = np.zeros(4)
    for halving in range(5):
        inner = [(pts[k], np.array([*(speeds[k] * dirs[k]), 0.0]), zero, zero) for k in range(1, n - 1)]
        ends = [origin, *inner, entry]
        timed = [timed_reference(a, b, model, limits, period) for a, b in zip(ends[:-1], ends[1:], strict=True)]
        legs = [q for q in timed if q is not None]
        if len(legs) < len(timed):
            return None
        blocked = [k for k, q in enumerate(legs) if not _reference_clear(view, q, model, limits.reference_clearance)]
        if not blocked:
            break
        for k in blocked:
            for w in (k, k + 1):
                if 0 < w < n - 1:
                    speeds[w] = 0.0 if halving == 3 else speeds[w] / 2.0
    for k in blocked:  # a leg between two stops that tilts into an edge: flown slower, it tilts less
        for factor in GENTLER if _norm(ends[k][1]) < 1e-9 and _norm(ends[k + 1][1]) < 1e-9 else ():
            slower = timed_reference(ends[k], ends[k + 1], model, limits, period, factor)
            if slower is not None and _reference_clear(view, slower, model, limits.reference_clearance):
                legs[k] = slower
                break
    if any(not _reference_clear(view, legs[k], model) for k in blocked):
        return None  # a reference that leaves the free space (a moving end's loop) cannot be tracked
    return legs


GENTLER = (1.5, 2.25, 3.4, 5.0)
"""Duration factors :func:`through` tries on a blocked leg between two stops."""


def _slower(q: Hermite, model: QuadrotorModel, limits: FlightLimits, period: float, factor: float) -> Hermite | None:
    """The leg again, gentler: ``factor`` times longer between two hovers, else timed inside tighter limits.

    A reference between moving ends is not slowed by stretching its duration (with its end velocities
    fixed it would loop back); it is timed again with the tilt and the thrust beyond gravity divided
    by ``factor``, which asks for less acceleration and jerk, so the tracking error at its end is smaller.
    """
    start, end = q.start, q.end
    if _norm(start[1]) < 1e-9 and _norm(end[1]) < 1e-9:
        return timed_reference(start, end, model, limits, period, factor)
    total = limits.thrust_fraction * 4.0 * model.max_thrust / model.mass
    g = model.gravity
    gentler = dataclasses.replace(
        limits,
        max_tilt=limits.max_tilt / factor,
        thrust_fraction=(g + max(0.0, total - g) / factor) * model.mass / (4.0 * model.max_thrust),
    )
    return timed_reference(start, end, model, gentler, period)


def aimed(
    state: Vector,
    legs: list[Hermite],
    model: QuadrotorModel,
    ctrl: GeometricController,
    period: float,
    step: float,
    rounds: int,
) -> list[Hermite]:
    """The legs with the last one's end moved so that the tracked flight arrives where the reference ends.

    The legs are flown from ``state`` in the model under the tracking controller (without the
    certificate) and the last leg's end conditions (position, velocity, acceleration, jerk; not the
    yaw) are moved by what the flight missed them by, ``rounds`` times: the tracking lag of
    the model aimed off, so that the flight meets a local path in its own state. The legs are
    returned unchanged when the first miss is larger than :data:`AIM_LIMIT` (a reference the
    controller cannot follow is not made better by moving its end).
    """
    goal = legs[-1].end
    aimed = list(legs)
    mask = np.array([1.0, 1.0, 1.0, 0.0])
    for k in range(rounds):
        s = list(state)
        u: Vector = [model.hover_thrust] * 4
        for ref in _samples(aimed, period):
            u = _track(ctrl, s, ref)
            s = integrate(model, s, u, period, step)
        got = boundary(model, s, u, float(goal[0][3]))
        if k == 0 and _norm(got[0] - goal[0]) > AIM_LIMIT:
            return legs
        end = aimed[-1].end
        moved = tuple(e - (x - g) * mask for e, x, g in zip(end, got, goal, strict=True))
        aimed[-1] = Hermite(aimed[-1].start, moved, aimed[-1].duration)
    return aimed


AIM_LIMIT = 0.05
"""Largest position miss [m] of a connection's flight that :func:`aimed` corrects."""


def _samples(legs: Sequence[Hermite], period: float) -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    """``(p, v, a, j)`` of the legs at each control period, in order."""
    for q in legs:
        for k in range(round(q.duration / period)):
            yield (*q(k * period), q.jerk(k * period))


def _track(ctrl: GeometricController, s: Vector, ref: tuple[np.ndarray, ...]) -> Vector:
    """The tracking controller's rotor thrusts at ``s`` for one reference sample ``(p, v, a, j)``."""
    p, v, a, j = ref
    return ctrl.track(s, p[:3], v[:3], a[:3], float(p[3]), j_d=j[:3], yaw_rate_d=float(v[3]))


def _fly_legs(
    rec: _Recorder,
    legs: Sequence[Hermite],
    model: QuadrotorModel,
    ctrl: GeometricController,
    period: float,
    step: float,
) -> bool:
    return all(rec.step(model, _track(ctrl, rec.states[-1], ref), period, step) for ref in _samples(legs, period))


def _follow(
    rec: _Recorder, local: Rollout | None, room: Sequence[float], ctrl: GeometricController, period: float, step: float
) -> bool:
    """Follow a local path's states with its thrusts fed forward (nothing to do for the goal piece).

    ``room[k]`` is the clearance of the local path's state ``k`` beyond the margin [m]. The thrust
    axis may turn away from the reference's by at most half of what that room, less the position
    error, leaves at the body radius (none at all where nothing is left).
    """
    if local is None:
        return True
    radius = rec.certifier.body_radius
    for k in range(len(local.controls)):
        ref, s = local.states[k], rec.states[-1]
        turn = min(math.pi, max(0.0, room[k] - math.dist(s[:3], ref[:3])) / (2.0 * radius))
        u = ctrl.follow(s, ref, local.controls[k], max_turn=turn)
        if not rec.step(ctrl.model, u, period, step):
            return False
    return True


def _finish(rec: _Recorder, local_starts: list[int], period: float, failure: str) -> Flight:
    states = np.array(rec.states)
    controls = np.array(rec.controls, dtype=float).reshape(-1, 4)
    rollout = Rollout(states=states, controls=controls, durations=np.full(len(controls), period), reached=not failure)
    return Flight(rollout=rollout, local_starts=local_starts, failure=failure)
