"""The deadline holds in a large world: KAT polls its termination condition after a bounded amount of work.

No wall time: a wrapped collision checker counts the queries (collision, clearance, point
clearance) between two polls of the termination condition. With the broad phase each query costs
about the logarithm of the obstacle count, so a bound on the queries between polls is a bound on
the time by which a deadline can be overrun, in any world.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from kat_ompl.planners.kat import KAT
from kat_ompl.problem.setups import SceneValidityChecker, control_setup
from kat_ompl.world.collision import CollisionChecker, PointClearance
from kat_ompl.world.scene import BoxObstacle, Scene, load_scene

from .conftest import SCENES

BOXES = 10_000
MAX_QUERIES_BETWEEN_POLLS = 128  # measured: at most 57 (POLL_EVERY = 16, and the stages' own loops between polls)


def crowded_scene(count: int) -> Scene:
    """``two_walls_50`` with ``count`` 5 cm boxes beside the corridor (``2 <= |y| <= 2.95``)."""
    base = load_scene(SCENES / "two_walls_50.toml")
    rng = np.random.default_rng(12)
    y = rng.choice([-1.0, 1.0], count) * rng.uniform(2.0, 2.95, count)
    points = np.column_stack([rng.uniform(-1, 17, count), y, rng.uniform(0.1, 4.9, count)])
    boxes = tuple(BoxObstacle(size=(0.05, 0.05, 0.05), position=p) for p in points)
    return Scene(
        name="crowded",
        bounds_low=base.bounds_low,
        bounds_high=base.bounds_high,
        robot=base.robot,
        start=base.start,
        goal=base.goal,
        obstacles=base.obstacles + boxes,
    )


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
