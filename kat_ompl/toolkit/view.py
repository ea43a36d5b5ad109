"""How the KAT stages see the problem: only through OMPL's SpaceInformation.

:class:`ProblemView` wraps an ``oc.SpaceInformation`` on the quadrotor spaces
and answers the stages' questions (is this pose or state valid, is this
motion valid, how far is this pose from the obstacles) with its validity
checker, so KAT plans on any problem built on these spaces, including one
whose validity checker is a plain Python function.
"""

from __future__ import annotations

import contextlib
import math
import sys
from collections.abc import Callable, Iterator, Sequence

import numpy as np
from ompl import control as oc

from ..dynamics.model import QUATERNION
from ..dynamics.rotations import slerp
from ..dynamics.spaces import StateWriter
from ..setup.setups import SceneValidityChecker
from ..typed import Vector
from ..world.collision import CollisionChecker
from .capabilities import capabilities

__all__ = ["POLL_EVERY", "PlanningInterrupted", "ProblemView", "ZERO_RATES"]

POLL_EVERY = 16
"""Queries between two polls of the termination condition (a query takes up to a few ms with 10^5 obstacles)."""


ZERO_RATES = (0.0,) * 6

_EPS = sys.float_info.epsilon
"""OMPL's slack on real-vector bounds (``std::numeric_limits<double>::epsilon()``)."""
_NORM_ERROR = 1e-9
"""OMPL's ``MAX_QUATERNION_NORM_ERROR``: how far from 1 a quaternion's norm may be within bounds."""


def _unit(q: Sequence[float]) -> bool:
    """OMPL's ``SO3StateSpace::satisfiesBounds``: the norm within :data:`_NORM_ERROR` of 1."""
    return abs(math.sqrt(q[1] * q[1] + q[2] * q[2] + q[3] * q[3] + q[0] * q[0]) - 1.0) < _NORM_ERROR


class PlanningInterrupted(Exception):
    """Raised inside a stage when the planner termination condition fires."""


class ProblemView:
    """Validity and clearance queries on 13-vector states and 7-vector poses.

    Parameters
    ----------
    si : ompl.control.SpaceInformation
        The control problem's space information (compound quadrotor space).
    resolution : float
        Largest distance [m] between checked poses along a motion.
    body_radius : float
        Radius of a sphere around the centre containing the robot [m]; a
        rotation by ``a`` moves no body point more than ``a * body_radius``.
    interrupt : callable, optional
        Polled every :data:`POLL_EVERY` validity checks and clearance queries; when it returns true,
        :class:`PlanningInterrupted` is raised.
    """

    def __init__(
        self,
        si: oc.SpaceInformation,
        resolution: float,
        body_radius: float,
        interrupt: Callable[[], bool] = lambda: False,
    ) -> None:
        self.si = si
        self.interrupt = interrupt
        self.resolution = resolution
        self.body_radius = body_radius
        self._scratch = si.allocState()
        self._writer = StateWriter(self._scratch)
        self._at_rest = si.allocState()  # for first_valid_attitude: rates stay zero, only the pose is written
        StateWriter(self._at_rest)([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
        self._at_rest_rotation = self._at_rest[0].rotation()
        self._orders: dict[tuple[int, int], tuple[int, ...]] = {}
        self._checker = si.getStateValidityChecker()
        self.checks = 0
        self.has_clearance = False
        self._direct: CollisionChecker | None = None
        if type(self._checker) is SceneValidityChecker and self._checker.compound:
            # the package's own checker: ask its collision checker with the numbers OMPL would hold
            space = si.getStateSpace()
            bounds = [space.getSubspace(i).getBounds() for i in range(3)]
            self._low = [float(v) for b in bounds for v in b.low]
            self._high = [float(v) for b in bounds for v in b.high]
            self._direct = self._checker.collision_checker

    def probe_clearance(self, pose: Vector) -> None:
        """Decide whether the validity checker gives real clearance, from one valid pose."""
        self.has_clearance = capabilities(self._checker).clearance and self.clearance(pose) > 0.0

    @contextlib.contextmanager
    def polling(self) -> Iterator[None]:
        """Within the block, the validity checker's long queries poll :attr:`interrupt` too, if it can (``polling``).

        The package's checker then calls :meth:`_interrupted` every ``POLL_WORK`` units of its own work
        (:mod:`kat_ompl.world.collision`), inside a query as well: a query among a dense cluster of
        obstacles can look at thousands of them, and the polls between queries alone would come late.
        """
        polling = capabilities(self._checker).polling
        if polling is None:
            yield
            return
        with polling(self._interrupted):
            yield

    def _interrupted(self) -> None:
        """Raise :class:`PlanningInterrupted` if :attr:`interrupt` says so."""
        if self.interrupt():
            raise PlanningInterrupted

    def _count(self) -> None:
        """Count one query; every :data:`POLL_EVERY` queries raise :class:`PlanningInterrupted` if interrupted."""
        self.checks += 1
        if not self.checks % POLL_EVERY and self.interrupt():
            raise PlanningInterrupted

    def _write(self, s: Vector) -> None:
        self._writer(s if len(s) == 13 else s[:7])

    def _direct_pose(self, s: Vector) -> tuple[tuple[float, float, float], tuple[float, float, float, float]] | None:
        """The position and unit quaternion OMPL would hold after :meth:`_write`, or None when out of bounds.

        The same arithmetic as :func:`~kat_ompl.dynamics.spaces.array_to_pose` and the same tests as
        OMPL's ``satisfiesBounds`` (each value within its bounds give or take one machine epsilon, the
        quaternion's norm within 1e-9 of 1), so the answers are those of the OMPL route, without
        writing an OMPL state and calling back into Python through ``si.isValid``.
        """
        rates: Sequence[float]
        if len(s) == 13:
            x, y, z, qw, qx, qy, qz, *rates = map(float, s)
        else:
            x, y, z, qw, qx, qy, qz = map(float, s[:7])
            rates = ZERO_RATES
        n = (qw * qw + qx * qx + qy * qy + qz * qz) ** 0.5
        if not (0.0 < n < math.inf):
            return None
        q = (qw / n, qx / n, qy / n, qz / n)
        if not _unit(q):
            return None
        for v, lo, hi in zip((x, y, z, *rates), self._low, self._high, strict=True):
            if v - _EPS > hi or v + _EPS < lo:
                return None
        return (x, y, z), q

    def state_valid(self, s: Vector) -> bool:
        """Bounds and validity checker on a 13-vector state, or on a 7-vector pose at rest."""
        self._count()
        if self._direct is not None:
            pose = self._direct_pose(s)
            return pose is not None and not self._direct.in_collision(*pose)
        self._write(s)
        return bool(self.si.satisfiesBounds(self._scratch) and self.si.isValid(self._scratch))

    pose_valid = state_valid

    def first_valid_attitude(self, position: Vector, attitudes: Sequence[Sequence[float]], first: int = 0) -> int:
        """Index of a valid attitude ``(w, x, y, z)`` (unit, floats) of the robot at rest at ``position``, or -1.

        ``attitudes[first]`` is tried first, then the others in order. The position is written once and only
        the rotation changes between checks (cheaper than :meth:`pose_valid` per attitude).
        """
        order = self._orders.get((len(attitudes), first))
        if order is None:
            order = self._orders[len(attitudes), first] = (first, *(i for i in range(len(attitudes)) if i != first))
        if self._direct is not None:
            pose = self._direct_pose([*position[:3], 1.0, 0.0, 0.0, 0.0])
            if pose is None:
                return -1
            for k in order:
                self._count()
                q = attitudes[k]
                if _unit(q) and not self._direct.in_collision(pose[0], q):
                    return k
            return -1
        at_rest, rot = self._at_rest, self._at_rest_rotation
        at_rest[0].setXYZ(float(position[0]), float(position[1]), float(position[2]))
        if not self.si.satisfiesBounds(at_rest):
            return -1
        for k in order:
            self._count()
            rot.w, rot.x, rot.y, rot.z = attitudes[k]
            if self.si.isValid(at_rest):
                return k
        return -1

    def polled(self, point_clearance: Callable[[float, float, float], float]) -> Callable[[float, float, float], float]:
        """``point_clearance(x, y, z)`` counted with the validity checks, so that it polls :attr:`interrupt` too.

        The stage-1 lead path is planned and simplified on this query alone; with many obstacles
        its calls would otherwise run for long stretches without a poll.
        """

        def polled_clearance(x: float, y: float, z: float) -> float:
            self._count()
            return point_clearance(x, y, z)

        return polled_clearance

    def clearance(self, pose: Vector) -> float:
        """The validity checker's clearance of a state, or of a pose at rest [m] (0 where it provides none)."""
        self._count()
        if self._direct is not None:
            x, y, z, qw, qx, qy, qz = map(float, pose[:7])
            n = (qw * qw + qx * qx + qy * qy + qz * qz) ** 0.5
            return float(self._direct.clearance((x, y, z), (qw / n, qx / n, qy / n, qz / n)))
        self._write(pose)
        return float(self._checker.clearance(self._scratch))

    state_clearance = clearance

    def motion_valid(self, a: Vector, b: Vector) -> bool:
        """Validity of ``b`` and of poses between ``a`` and ``b`` at most ``resolution`` apart.

        ``a`` is taken as already checked. The spacing bound counts the
        translation of the centre and the sweep of the rotation at the body
        radius.
        """
        dp = math.dist(a[:3], b[:3])
        dot = min(1.0, abs(sum(x * y for x, y in zip(a[QUATERNION], b[QUATERNION], strict=True))))
        sweep = dp + 2.0 * math.acos(dot) * self.body_radius
        n = max(1, math.ceil(sweep / self.resolution))
        for k in range(1, n):
            t = k / n
            s = [x + t * (y - x) for x, y in zip(a, b, strict=True)]
            s[QUATERNION] = slerp(a[QUATERNION], b[QUATERNION], t)
            if not self.state_valid(s):
                return False
        return self.state_valid(b)

    def path_valid(self, states: np.ndarray) -> bool:
        """Whether every state (or pose) of a sequence and every motion between consecutive ones is valid."""
        if not self.state_valid(states[0]):
            return False
        return all(self.motion_valid(states[k - 1], states[k]) for k in range(1, len(states)))
