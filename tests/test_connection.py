"""Stage 6 at speed: routed connections through a building, moving ends, stage accounting."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from ompl import base as ob

from kat_ompl.dynamics.controllers import GeometricController
from kat_ompl.dynamics.model import QuadrotorModel, integrate
from kat_ompl.dynamics.rotations import tilt_angle
from kat_ompl.planners.kat import KAT
from kat_ompl.planning.verify import check_path
from kat_ompl.problem import control_setup
from kat_ompl.stages.connection import FlightLimits, timed_reference
from kat_ompl.world.buildings import write_building
from kat_ompl.world.scene import load_scene

from .conftest import SCENES

LIMITS = FlightLimits(max_speed=8.0, thrust_fraction=0.6, max_tilt=math.radians(45.0), yaw_rate=4.0)


@pytest.mark.slow
def test_a_generated_two_room_scene_with_a_door_is_flown_through_without_stopping(tmp_path: Path) -> None:
    ss = control_setup(load_scene(write_building("two_rooms_door", 0, tmp_path)))
    planner = KAT(ss.getSpaceInformation(), seed=1)
    ss.setPlanner(planner)
    assert ss.solve(60.0).asString() == "Exact solution"
    check = check_path(ss.getSpaceInformation(), ss.getSolutionPath(), goal=ss.getProblemDefinition().getGoal())
    assert check.ok, check.reason
    r = planner.report
    assert r.certified and r.certified_clearance >= r.safety_margin == 0.02
    path = ss.getSolutionPath()
    speed = np.array([math.hypot(*(path.getState(k)[1][i] for i in range(3))) for k in range(path.getStateCount())])
    moving = np.nonzero(speed > 1.0)[0]
    # from the first time it flies faster than 1 m/s to the last, it never slows to a near-hover
    assert speed[moving[0] : moving[-1]].min() > 0.5


def test_a_start_closed_to_the_lead_path_fails_once_with_its_reason() -> None:
    scene = load_scene(SCENES / "one_wall_0.toml")
    ss = control_setup(scene)
    start = scene.start.position
    calls = []

    def disagreeing(x: float, y: float, z: float) -> float:  # a point query that says the start is inside
        calls.append((x, y, z))
        return 0.0 if abs(x - start[0]) < 0.5 else 1.0

    planner = KAT(ss.getSpaceInformation(), point_clearance=disagreeing)
    ss.setPlanner(planner)
    status = ss.solve(5.0)
    assert status == ob.PlannerStatus.INVALID_START
    assert planner.report.attempts == 0 and len(calls) <= 2
    assert "the start" in planner.report.failure and "closed to the lead path" in planner.report.failure


def test_stage_times_account_for_the_whole_solve() -> None:
    ss = control_setup(load_scene(SCENES / "one_wall_0.toml"))
    planner = KAT(ss.getSpaceInformation(), seed=1)
    ss.setPlanner(planner)
    assert ss.solve(30.0)
    times = dict(planner.report.stage_times)
    total = times.pop("total")
    assert {"lead", "lift", "narrow", "connection", "verify", "other"} <= set(times)
    assert sum(times.values()) == pytest.approx(total, rel=1e-9)
    assert total == pytest.approx(ss.getLastPlanComputationTime(), rel=0.05)


def test_a_connection_between_moving_ends_goes_straight_on() -> None:
    """Two states 4 m apart flying 3 m/s along the line: the reference does not loop back."""
    model = QuadrotorModel()
    zero = np.zeros(4)
    a = (np.zeros(4), np.array([3.0, 0, 0, 0]), zero)
    b = (np.array([4.0, 0, 0, 0]), np.array([3.0, 0, 0, 0]), zero)
    q = timed_reference(a, b, model, LIMITS, 0.02)
    assert q is not None and 4.0 / 8.0 <= q.duration <= 4.0 / 3.0  # no slower than cruising, within max_speed
    assert all(q(t)[1][0] > 0 for t in np.linspace(0, q.duration, 50))


def test_level_out_keeps_the_speed_that_braking_loses() -> None:
    model = QuadrotorModel()
    ctrl = GeometricController(model)
    half = math.radians(50.0) / 2
    rolled = [0.0, 0.0, 2.5, math.cos(half), math.sin(half), 0.0, 0.0, 3.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    kept, braked = list(rolled), list(rolled)
    for _ in range(25):  # 0.5 s
        kept = integrate(model, kept, ctrl.level_out(kept), 0.02, 0.005)
        braked = integrate(model, braked, ctrl.forward(braked), 0.02, 0.005)
    assert math.degrees(tilt_angle(kept[3:7])) < 3.0
    assert kept[7] > 2.9 and braked[7] < 1.5


def test_escape_speeds_are_tried_brisk_first_then_slower() -> None:
    from kat_ompl.planners.kat import escape_speeds

    assert escape_speeds(0.5, 2.0, 3.0, 0.5).tolist() == [2.0, 2.5, 3.0, 1.5, 1.0, 0.5]
    assert escape_speeds(0.5, 0.0, 1.5, 0.5).tolist() == [0.5, 1.0, 1.5]  # the paper's order
