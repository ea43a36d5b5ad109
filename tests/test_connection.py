"""Stage 6 at speed: routed connections through a building, moving ends, stage accounting."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from ompl import base as ob

from kat_ompl.dynamics.controllers import GeometricController
from kat_ompl.dynamics.model import QuadrotorModel, integrate
from kat_ompl.dynamics.rotations import tilt_angle
from kat_ompl.planners.kat import KAT
from kat_ompl.setup import control_setup
from kat_ompl.stages.connection import (
    FlightLimits,
    Hermite,
    aimed,
    boundary,
    cheapest_sequence,
    level_pose,
    route_along,
    through,
    timed_reference,
)
from kat_ompl.toolkit.verify import check_path
from kat_ompl.toolkit.view import ProblemView
from kat_ompl.world.buildings import generate_building, write_building
from kat_ompl.world.scene import load_scene

from .conftest import SCENES

LIMITS = FlightLimits(max_speed=8.0, thrust_fraction=0.6, max_tilt=math.radians(45.0), yaw_rate=4.0)


@pytest.mark.slow
def test_a_generated_two_room_scene_with_a_door_is_solved_and_certified(tmp_path: Path) -> None:
    ss = control_setup(load_scene(write_building("two_rooms_door", 0, tmp_path)))
    planner = KAT(ss.getSpaceInformation(), seed=1)
    ss.setPlanner(planner)
    assert ss.solve(60.0).asString() == "Exact solution"
    check = check_path(ss.getSpaceInformation(), ss.getSolutionPath(), goal=ss.getProblemDefinition().getGoal())
    assert check.ok, check.reason
    r = planner.report
    assert r.certified and r.certified_clearance >= r.safety_margin == 0.02
    assert r.passages == 0  # the door is wide: the whole flight is one routed connection


def _door_route() -> tuple[Any, ProblemView, np.ndarray]:
    """A two-room building, its problem view, and the route start -> in front of the door -> behind it -> goal."""
    building = generate_building("two_rooms_door", 0)
    scene = building.scene()
    ss = control_setup(scene)
    view = ProblemView(ss.getSpaceInformation(), 0.02, scene.robot.bounding_radius)
    view.probe_clearance([*scene.start.position, 1.0, 0.0, 0.0, 0.0])
    ((low, high),) = building.doors
    door = (np.array(low) + np.array(high)) / 2.0
    z = scene.start.position[2]
    pts = np.array([
        [*scene.start.position, 0.0],
        [door[0] - 0.6, door[1], z, 0.0],
        [door[0] + 0.6, door[1], z, 0.0],
        [*scene.goal.position, 0.0],
    ])  # fmt: skip
    return scene, view, pts


def test_a_route_through_a_door_is_flown_through_at_speed() -> None:
    """The route through the door: no stop at its waypoints, clear references."""
    scene, view, pts = _door_route()
    zero = np.zeros(4)
    origin = (pts[0], zero, zero, zero)
    entry = (pts[-1], zero, zero, zero)
    limits = dataclasses.replace(LIMITS, reference_clearance=0.05)
    legs = through(view, pts, origin, entry, scene.model, limits, 0.02, 1.0)
    assert legs is not None and len(legs) == 3
    for q in legs[:-1]:
        assert np.linalg.norm(q.end[1][:3]) > 1.0  # flown through each waypoint at speed
    slower = through(view, pts, origin, entry, scene.model, limits, 0.02, 0.0)  # the last retry: stops
    assert slower is not None and all(np.linalg.norm(q.end[1][:3]) == 0.0 for q in slower)
    assert sum(q.duration for q in legs) < sum(q.duration for q in slower)


def test_the_holonomic_path_guides_a_route_where_the_body_fits_level() -> None:
    """Through the door the guide gives a route of a few corners; straight through the wall it gives none."""
    scene, view, corners = _door_route()
    a, b = corners[0], corners[-1]
    guide = np.vstack([np.linspace(p, q, 100) for p, q in zip(corners[:-1], corners[1:], strict=True)])
    pts = route_along(view, guide, a, b, scene.bounds_low, scene.bounds_high, 0.1, 0.05)
    assert pts is not None and 2 <= len(pts) <= len(corners) + 2
    assert np.allclose(pts[0], a) and np.allclose(pts[-1], b)
    for p, q in zip(pts[:-1], pts[1:], strict=True):
        assert all(view.pose_valid(level_pose(x[:3], x[3])) for x in np.linspace(p, q, 200))
    straight = np.linspace(a, b, 300)
    assert route_along(view, straight, a, b, scene.bounds_low, scene.bounds_high, 0.1, 0.05) is None


def test_a_failed_lift_plans_the_holonomic_path_in_se3_instead(tmp_path: Path) -> None:
    ss = control_setup(load_scene(write_building("two_rooms_door", 0, tmp_path)))
    planner = KAT(ss.getSpaceInformation(), seed=1, lift_time=1e-6)  # no lift finishes in a microsecond
    ss.setPlanner(planner)
    assert ss.solve(60.0).asString() == "Exact solution"
    assert planner.report.stage_times["holonomic"] > 0.0  # RRTConnect in SE(3), after the lift's failure
    assert planner.holonomic_path is not None and len(planner.holonomic_path) > 2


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
    ss = control_setup(load_scene(SCENES / "one_wall_30.toml"))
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


def test_a_leg_that_loops_out_of_the_free_space_is_not_offered() -> None:
    """From hover to a state 1.4 m on at 5.6 m/s: the only timed reference loops back past the bounds."""
    scene = load_scene(SCENES / "two_walls_85.toml")
    ss = control_setup(scene)
    view = ProblemView(ss.getSpaceInformation(), 0.02, scene.robot.bounding_radius)
    zero = np.zeros(4)
    origin = (np.array([*scene.start.position, 0.0]), zero, zero, zero)
    entry = (np.array([1.43, -1.41, 1.39, 0.0]), np.array([4.83, 2.41, 1.74, 0.0]), zero, zero)
    direct = timed_reference(origin, entry, scene.model, LIMITS, 0.02)
    assert direct is not None and min(direct(t)[0][0] for t in np.linspace(0, direct.duration, 50)) < -1.0
    pts = np.array([origin[0], entry[0]])
    assert through(view, pts, origin, entry, scene.model, LIMITS, 0.02, 1.0) is None
    near = (np.array([3.0, 0.0, 2.5, 0.0]), np.array([2.0, 0.0, 0.0, 0.0]), zero, zero)  # a reachable one is
    assert through(view, np.array([origin[0], near[0]]), origin, near, scene.model, LIMITS, 0.02, 1.0) is not None


def test_the_local_paths_are_chosen_for_the_whole_flight_not_one_leg_at_a_time() -> None:
    """A greedy choice takes A (the quickest first leg) and then pays for A -> C; the sequence B, C is quicker."""
    times = {"SA": 1.0, "SB": 2.0, "AC": 5.0, "BC": 1.0, "AD": 1.0, "BD": 9.0, "CG": 1.0, "DG": 10.0}

    def leg(a: Any, b: Any) -> np.ndarray:
        return np.array([0.0, times[a + b], 0.0])

    def choose(layers: list[list[str]], blocked: str = "") -> list[str]:
        def cost(a: Any, b: Any) -> np.ndarray:
            return np.array([1.0, 0.0, 0.0]) if a + b == blocked else leg(a, b)

        return cheapest_sequence(
            layers, "S", "G", entry=str, exit=str, own=lambda x: np.array([0.0, 0.0, -ord(x)]), leg=cost
        )

    assert choose([["A", "B"], ["C", "D"]]) == ["B", "C"]
    assert choose([["A", "B"], ["C", "D"]], blocked="BC") == ["A", "C"]  # no way through B, C: the next quickest
    assert choose([["A"], ["C", "D"]]) == ["A", "C"]


def _flown_miss(legs: list[Any], model: QuadrotorModel, ctrl: GeometricController) -> np.ndarray:
    """Position, velocity and acceleration error [m, m/s, m/s^2] at the end of the tracked legs, from hover."""
    s = [0.0, 0.0, 2.5, 1.0, 0, 0, 0, 0, 0, 0, 0, 0, 0]
    u: Any = [model.hover_thrust] * 4
    for q in legs:
        for k in range(round(q.duration / 0.02)):
            p, v, a = q(k * 0.02)
            u = ctrl.track(s, p[:3], v[:3], a[:3], float(p[3]), j_d=q.jerk(k * 0.02)[:3], yaw_rate_d=float(v[3]))
            s = integrate(model, s, u, 0.02, 0.005)
    got = boundary(model, s, u, 0.0)
    return np.array([np.linalg.norm((got[i] - ENTRY[i])[:3]) for i in range(3)])


ENTRY = (np.array([4.0, -0.5, 2.2, 0.0]), np.array([2.2, 1.9, 1.1, 0.0]), np.zeros(4), np.zeros(4))
"""A local path's first state as the two-wall scenes have them: 4 m on, moving 3.1 m/s at 40 degrees to the line."""


def test_an_aimed_connection_meets_the_local_path_in_its_own_state() -> None:
    """The tracked flight misses the end of its reference by its lag; aimed, it meets it within a millimetre."""
    model = QuadrotorModel()
    ctrl = GeometricController(model)
    zero = np.zeros(4)
    hover = (np.array([0.0, 0.0, 2.5, 0.0]), zero, zero)
    q = Hermite(hover, ENTRY, 1.5)
    plain = _flown_miss([q], model, ctrl)
    hit = _flown_miss(
        aimed([0.0, 0.0, 2.5, 1.0, 0, 0, 0, 0, 0, 0, 0, 0, 0], [q], model, ctrl, 0.02, 0.005, 3), model, ctrl
    )
    assert plain[0] > 0.003 and hit[0] < 0.1 * plain[0] and hit[0] < 0.001
    assert hit[1] < 0.1 * plain[1] and hit[2] < 0.1 * plain[2]
    assert aimed([0.0, 0.0, 2.5, 1.0, 0, 0, 0, 0, 0, 0, 0, 0, 0], [q], model, ctrl, 0.02, 0.005, 0) == [q]


def test_a_connection_the_controller_cannot_follow_is_not_aimed() -> None:
    """Half a second for 4 m from hover: the flight misses by far more than AIM_LIMIT, the legs stay as they are."""
    model = QuadrotorModel()
    ctrl = GeometricController(model)
    zero = np.zeros(4)
    q = Hermite((np.array([0.0, 0.0, 2.5, 0.0]), zero, zero), ENTRY, 0.5)
    assert _flown_miss([q], model, ctrl)[0] > 0.05
    assert aimed([0.0, 0.0, 2.5, 1.0, 0, 0, 0, 0, 0, 0, 0, 0, 0], [q], model, ctrl, 0.02, 0.005, 3) == [q]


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
