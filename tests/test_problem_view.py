"""The planner's ProblemView answers the package's own checker directly: the same answers as through OMPL."""

from __future__ import annotations

import math

import numpy as np

from kat_ompl.setup import control_setup
from kat_ompl.toolkit.view import ProblemView
from kat_ompl.world.scene import load_scene

from .conftest import SCENES


def _views(name: str) -> tuple[ProblemView, ProblemView]:
    si = control_setup(load_scene(SCENES / name)).getSpaceInformation()
    direct, through_ompl = ProblemView(si, 0.02, 0.36), ProblemView(si, 0.02, 0.36)
    assert direct._direct is not None
    through_ompl._direct = None  # the route every other checker takes: write an OMPL state, si.isValid
    return direct, through_ompl


def _states(rng: np.random.Generator, n: int) -> list[list[float]]:
    """States around the first window of two_walls_50 and across the bounds' faces, some out of bounds."""
    out = []
    for _ in range(n):
        p = rng.normal([5.0, 0.0, 2.5], [0.4, 0.3, 0.3])
        if rng.uniform() < 0.2:
            p[rng.integers(3)] = rng.choice([-1.0 - 1e-17, -1.0, 17.0, 17.0 + 1e-9, 0.0, 5.0, -3.0, 3.0])
        q = rng.normal(size=4) * rng.choice([1.0, 3.0])  # not unit: both routes normalize it the same way
        v = rng.normal(0.0, 8.0, size=3)  # some beyond the 20 m/s velocity bound
        w = rng.normal(0.0, 12.0, size=3)
        out.append([*p, *q, *v, *w])
    return out


def test_direct_validity_and_clearance_equal_the_ompl_route() -> None:
    direct, through_ompl = _views("two_walls_50.toml")
    rng = np.random.default_rng(4)
    states = _states(rng, 3000)
    valid = [direct.state_valid(s) for s in states]
    assert valid == [through_ompl.state_valid(s) for s in states]
    assert 0.1 < np.mean(valid) < 0.9  # both answers occur
    poses = [s[:7] for s in states]
    assert [direct.pose_valid(p) for p in poses] == [through_ompl.pose_valid(p) for p in poses]
    assert [direct.clearance(p) for p in poses[:400]] == [through_ompl.clearance(p) for p in poses[:400]]
    attitudes = [np.array([math.cos(a / 2), math.sin(a / 2), 0.0, 0.0]) for a in np.radians(range(-90, 91, 15))]
    points = [s[:3] for s in states[:600]]
    found = [direct.first_valid_attitude(p, attitudes, 3) for p in points]
    assert found == [through_ompl.first_valid_attitude(p, attitudes, 3) for p in points]
    assert -1 in found and any(k > 0 for k in found)


def test_a_plain_checker_takes_the_ompl_route() -> None:
    si = control_setup(load_scene(SCENES / "two_walls_50.toml")).getSpaceInformation()
    si.setStateValidityChecker(lambda s: True)
    assert ProblemView(si, 0.02, 0.36)._direct is None
