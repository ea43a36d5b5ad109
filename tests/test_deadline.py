"""The deadline holds in a large world: KAT polls its termination condition after a bounded amount of work.

No wall time: a wrapped collision checker counts the queries (collision, clearance, point
clearance) between two polls of the termination condition. With the broad phase each query costs
about the logarithm of the obstacle count, so a bound on the queries between polls is a bound on
the time by which a deadline can be overrun, in any world.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from kat_ompl.planners.kat import KAT
from kat_ompl.setup.setups import SceneValidityChecker, control_setup
from kat_ompl.world.collision import CLEARANCE_TOLERANCE, POLL_WORK, CollisionChecker, PointClearance
from kat_ompl.world.scene import BoxObstacle, Scene, load_scene

from .conftest import SCENES

pytestmark = pytest.mark.xdist_group("test_deadline")  # all on one worker: the module fixtures are made once

BOXES = 10_000
MAX_QUERIES_BETWEEN_POLLS = 128  # measured: at most 57 (POLL_EVERY = 16, and the stages' own loops between polls)


def two_walls_with(name: str, boxes: list[BoxObstacle]) -> Scene:
    """``two_walls_50`` with these boxes added."""
    base = load_scene(SCENES / "two_walls_50.toml")
    return Scene(
        name=name,
        bounds_low=base.bounds_low,
        bounds_high=base.bounds_high,
        robot=base.robot,
        start=base.start,
        goal=base.goal,
        obstacles=base.obstacles + tuple(boxes),
    )


def crowded_scene(count: int) -> Scene:
    """``two_walls_50`` with ``count`` 5 cm boxes beside the corridor (``2 <= |y| <= 2.95``)."""
    rng = np.random.default_rng(12)
    y = rng.choice([-1.0, 1.0], count) * rng.uniform(2.0, 2.95, count)
    points = np.column_stack([rng.uniform(-1, 17, count), y, rng.uniform(0.1, 4.9, count)])
    return two_walls_with("crowded", [BoxObstacle(size=(0.05, 0.05, 0.05), position=p) for p in points])


class Counted:
    """Counts the queries made through it (``queries``) and passes them on."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.queries = 0
        self.obstacles, self.robot = getattr(inner, "obstacles", ()), getattr(inner, "robot", None)

    def in_collision(self, *args: Any) -> bool:
        self.queries += 1
        return bool(self.inner.in_collision(*args))

    def clearance(self, *args: Any) -> float:
        self.queries += 1
        return float(self.inner.clearance(*args))

    def __call__(self, x: float, y: float, z: float) -> float:
        self.queries += 1
        return float(self.inner(x, y, z))


class GapCondition:
    """A termination condition that records the most queries between two polls until it fires.

    It fires at the first poll where ``fire()`` is true, and then counts the queries made
    until the planner returns.
    """

    def __init__(self, counters: tuple[Counted, ...], fire: Callable[[], bool]) -> None:
        self.counters, self.fire = counters, fire
        self.polls, self.fired_at, self.largest_gap, self._last = 0, 0, 0, 0

    def total(self) -> int:
        return sum(c.queries for c in self.counters)

    def __call__(self) -> bool:
        self.polls += 1
        if self.fired_at:
            return True
        now = self.total()
        self.largest_gap = max(self.largest_gap, now - self._last)
        self._last = now
        if self.fire():
            self.fired_at = self.polls
        return bool(self.fired_at)

    def queries_after_firing(self) -> int:
        return self.total() - self._last


def planner_on(scene: Scene) -> tuple[KAT, tuple[Counted, Counted]]:
    ss = control_setup(scene)
    si = ss.getSpaceInformation()
    checker, points = Counted(CollisionChecker(scene.obstacles, scene.robot)), Counted(PointClearance(scene.obstacles))
    si.setStateValidityChecker(SceneValidityChecker(si, checker, True, points))  # the counting stand-ins
    planner = KAT(si, seed=3)
    ss.setPlanner(planner)
    ss.setup()
    return planner, (checker, points)


@pytest.fixture(scope="module")
def crowded() -> Scene:
    return crowded_scene(BOXES)


@pytest.mark.parametrize(
    "after",
    [
        "",  # at the 300th poll: planning the lead path (stage 1)
        "lift",  # narrow passages, margin, escape direction (stages 2 to 4)
        "escape",  # dual-direction local paths (stage 5)
        pytest.param("dual", marks=pytest.mark.slow),  # the flight (stage 6)
        pytest.param("connection", marks=pytest.mark.slow),  # the path check
    ],
)
def test_deadline_holds_among_ten_thousand_boxes(crowded: Scene, after: str) -> None:
    """The condition fires in each stage in turn; the planner stops within a bounded number of queries."""
    from ompl import base as ob

    planner, counters = planner_on(crowded)
    deadline = GapCondition(counters, lambda: after in planner.report.stage_times if after else deadline.polls >= 300)
    status = planner.solve(ob.PlannerTerminationCondition(deadline))
    assert deadline.fired_at, f"the planner finished before the condition fired: {planner.report.stage_times}"
    assert status.asString() == "Timeout"
    assert deadline.largest_gap <= MAX_QUERIES_BETWEEN_POLLS
    assert deadline.queries_after_firing() <= MAX_QUERIES_BETWEEN_POLLS
    assert deadline.polls - deadline.fired_at < 50


@pytest.mark.slow
def test_a_whole_solve_among_ten_thousand_boxes_polls_after_a_bounded_number_of_queries(crowded: Scene) -> None:
    """Without a deadline: wherever one would fire, at most the bound of queries follow before the next poll."""
    from ompl import base as ob

    planner, counters = planner_on(crowded)
    deadline = GapCondition(counters, lambda: False)
    status = planner.solve(ob.PlannerTerminationCondition(deadline))
    assert status.asString() == "Exact solution"
    assert deadline.total() > 20 * MAX_QUERIES_BETWEEN_POLLS  # it did plan among the boxes
    assert deadline.largest_gap <= MAX_QUERIES_BETWEEN_POLLS


DENSE_BLOCK = 100_000
DENSE_LOW, DENSE_HIGH = np.array([16.8, 2.8, 0.0]), np.array([17.0, 3.0, 0.04])
LARGEST_SPEND = 128  # one numpy cluster (at most 1024 boxes: 68 units), one small cluster, one FCL test (16)


def dense_block_scene() -> Scene:
    """``two_walls_50`` with 10^5 boxes of 1 cm, centres uniform in a 20 x 20 x 4 cm block in its corner (issue 21)."""
    centres = np.random.default_rng(21).uniform(DENSE_LOW + 0.005, DENSE_HIGH - 0.005, (DENSE_BLOCK, 3))
    return two_walls_with("dense_block", BoxObstacle.axis_aligned(np.full((DENSE_BLOCK, 3), 0.01), centres))


class WorkGaps:
    """A termination condition that records the most query work (``CollisionChecker.work``) between two polls.

    It fires at the first poll where ``fire()`` is true, then keeps firing, and counts the work done after
    that until the planner returns.
    """

    def __init__(self, checker: CollisionChecker, fire: Callable[[], bool]) -> None:
        self.checker, self.fire = checker, fire
        self.polls, self.fired_at, self.largest_gap, self._last = 0, 0, 0, checker.work

    def __call__(self) -> bool:
        self.polls += 1
        if self.fired_at:
            return True
        now = self.checker.work
        self.largest_gap = max(self.largest_gap, now - self._last)
        self._last = now
        if self.fire():
            self.fired_at = self.polls
        return bool(self.fired_at)

    def work_after_firing(self) -> int:
        return self.checker.work - self._last


@pytest.fixture(scope="module")
def dense() -> Scene:
    return dense_block_scene()


def test_the_dense_block_costs_queries_little_work(dense: Scene) -> None:
    """Clearance next to the block, and far from it with the block the nearest obstacle: a bounded amount of work.

    Before the clusters and their bounds, the robot rolled by 25 degrees at the goal cost an FCL distance
    computation for each of the 10^5 boxes (its bounding sphere's reach leaves them all nearer than the
    nearest one's distance); now 2, with the same answer.
    """
    checker = dense.collision_checker()
    rng = np.random.default_rng(5)
    level = (1.0, 0.0, 0.0, 0.0)
    rolled = (math.cos(math.radians(25)), math.sin(math.radians(25)), 0.0, 0.0)
    poses = [((16.0, 0.0, 2.5), level), ((16.0, 0.0, 2.5), rolled)]
    near = [tuple(DENSE_HIGH + rng.uniform(0.3, 0.6, 3) * (-1, -1, 1)) for _ in range(5)]
    poses += [(p, q) for p in near for q in (level, rolled)]
    exact = CollisionChecker(dense.obstacles[2:], dense.robot)  # the block alone: its nearest box, exactly
    for p, q in poses:
        before = checker.work
        d = checker.clearance(p, q)
        assert 0.0 < d < math.inf
        assert checker.work - before <= POLL_WORK  # a poll or none, whatever the layout
        nearest = exact.clearance(p, q)
        assert nearest >= d >= nearest / (1 + CLEARANCE_TOLERANCE) - 1e-12


@pytest.mark.parametrize("after", ["dual", pytest.param("", marks=pytest.mark.slow)])
def test_deadline_holds_beside_a_dense_block(dense: Scene, after: str) -> None:
    """The condition fires in the flight's connections (near the goal, the block the nearest obstacle) or never.

    Between two polls the queries do at most ``POLL_WORK`` units of work (plus one step of it); after
    the condition fires, at most that much more before the planner returns.
    """
    from ompl import base as ob

    ss = control_setup(dense)
    planner = KAT(ss.getSpaceInformation(), seed=1)
    ss.setPlanner(planner)
    ss.setup()
    checker = dense.collision_checker()
    deadline = WorkGaps(checker, lambda: bool(after) and after in planner.report.stage_times)
    status = planner.solve(ob.PlannerTerminationCondition(deadline))
    assert deadline.largest_gap <= POLL_WORK + LARGEST_SPEND
    if after:
        assert deadline.fired_at, f"the planner finished before the condition fired: {planner.report.stage_times}"
        assert status.asString() == "Timeout"
        assert deadline.work_after_firing() <= POLL_WORK + LARGEST_SPEND
    else:
        assert status.asString() == "Exact solution"
        assert checker.work > 100 * POLL_WORK  # it did plan among the boxes
