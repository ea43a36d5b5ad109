"""Shared fixtures: the bundled scenes and a random aggressive-state generator."""

from __future__ import annotations

import math
import queue
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
SCENES = ROOT / "scenes"


def yes_no_checker(scene: Any) -> Callable[[Any], bool]:
    """A plain ``isStateValid`` for OMPL on the scene's robot and obstacles: yes or no, no clearance, no bounds."""
    checker = scene.collision_checker()

    def valid(state: Any) -> bool:
        pose = state[0]
        r = pose.rotation()
        return not checker.in_collision((pose.getX(), pose.getY(), pose.getZ()), (r.w, r.x, r.y, r.z))

    return valid


def random_aggressive_state(
    rng: np.random.Generator, max_tilt_deg: float = 85.0, max_speed: float = 8.0, max_rate: float = 5.0
) -> np.ndarray:
    """A 13-vector with tilt, speed and body rate drawn uniformly up to the given limits."""
    tilt = rng.uniform(0.0, math.radians(max_tilt_deg))
    az = rng.uniform(0.0, 2.0 * math.pi)
    yaw = rng.uniform(-math.pi, math.pi)
    # q = q_yaw * q_tilt, tilt about a horizontal axis
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    ct, st = math.cos(tilt / 2), math.sin(tilt / 2)
    ax, ay = math.cos(az) * st, math.sin(az) * st
    q = np.array([cy * ct, cy * ax - sy * ay, cy * ay + sy * ax, sy * ct])
    v = rng.normal(size=3)
    v *= rng.uniform(0.0, max_speed) / np.linalg.norm(v)
    w = rng.normal(size=3)
    w *= rng.uniform(0.0, max_rate) / np.linalg.norm(w)
    return np.concatenate([rng.uniform(-1, 1, 3), q, v, w])


def benchmark_log(ss, planners: list, log: Path, max_time: float, runs: int) -> str:
    """Run ``ompl.tools.Benchmark`` on a SimpleSetup with these planners; the saved log's text.

    Run it inside a temporary working folder: Benchmark writes console files there.
    """
    from ompl import tools as ot

    b = ot.Benchmark(ss, log.stem)
    for planner in planners:
        b.addPlanner(planner)
    req = ot.Request()
    req.maxTime = max_time
    req.maxMem = 4096.0
    req.runCount = runs
    req.displayProgress = False
    b.benchmark(req)
    b.saveResultsToFile(str(log))
    return log.read_text()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@pytest.fixture(autouse=True)
def seeded_ompl() -> None:
    """Every test starts from the same OMPL generator state, so a failure replays."""
    from ompl import util as ou

    ou.RNG.setSeed(20261215)


class CountingCondition:
    """A termination condition that fires at its ``fire_at``-th poll and counts the polls after that.

    Tests of deadlines use it instead of wall time: a planner honours a deadline when it returns
    within a few polls of the condition firing.
    """

    def __init__(self, fire_at: int) -> None:
        self.fire_at = fire_at
        self.polls = 0

    def __call__(self) -> bool:
        self.polls += 1
        return self.polls >= self.fire_at

    @property
    def polls_after_firing(self) -> int:
        return max(0, self.polls - self.fire_at)

    def condition(self):  # noqa: ANN201 (an ob.PlannerTerminationCondition)
        from ompl import base as ob

        return ob.PlannerTerminationCondition(self)


def wait_until(condition: Callable[[], bool], timeout: float, every: float = 0.05) -> bool:
    """Poll ``condition`` every ``every`` seconds until it holds (True) or ``timeout`` [s] has passed (False).

    For states no process announces (a child process started, a file appeared); a test asserts on
    the condition, never on how long it took.
    """
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(every)
    return True


def read_until(stream: IO[str], done: Callable[[str], bool], timeout: float) -> list[str]:
    """Lines of a child process's text ``stream``, read until one makes ``done`` true (it is the last).

    Stops early at the end of the stream, or after ``timeout`` [s] without such a line (the lines
    so far are returned; a reader thread keeps the stream drained until it ends).
    """
    lines: queue.Queue[str | None] = queue.Queue()

    def pump() -> None:
        for line in stream:
            lines.put(line)
        lines.put(None)

    threading.Thread(target=pump, daemon=True).start()
    deadline = time.monotonic() + timeout
    got: list[str] = []
    while (left := deadline - time.monotonic()) > 0:
        try:
            line = lines.get(timeout=left)
        except queue.Empty:
            break
        if line is None:
            break
        got.append(line)
        if done(line):
            break
    return got
