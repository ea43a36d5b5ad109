"""KAT as an OMPL planner: SimpleSetup, Benchmark, termination, options, plain-Python problems."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from ompl import base as ob
from ompl import control as oc

from kat_ompl.dynamics.model import QuadrotorModel
from kat_ompl.dynamics.propagator import QuadrotorPropagator, attach
from kat_ompl.dynamics.rotations import quat_to_matrix
from kat_ompl.dynamics.spaces import array_to_state, make_control_space, make_state_space
from kat_ompl.errors import KATError, OptionsError
from kat_ompl.planners.kat import KAT, KATOptions, KATReport
from kat_ompl.setup import control_setup
from kat_ompl.toolkit.verify import check_path
from kat_ompl.world.scene import load_scene

from .conftest import SCENES, CountingCondition, benchmark_log


@pytest.mark.slow
def test_kat_solves_two_walls_50_in_simple_setup() -> None:
    ss = control_setup(load_scene(SCENES / "two_walls_50.toml"))
    planner = KAT(ss.getSpaceInformation())
    ss.setPlanner(planner)
    status = ss.solve(40.0)
    assert status.asString() == "Exact solution"
    assert ss.haveExactSolutionPath()
    path = ss.getSolutionPath()
    pdef = ss.getProblemDefinition()
    check = check_path(ss.getSpaceInformation(), path, goal=pdef.getGoal())
    assert check.ok, check.reason
    assert check.max_error < 1e-5
    r = planner.report
    assert r.passages == 2 and len(r.escape_speeds) == 2
    assert r.max_tilt_deg > 40  # it really rolls through the windows
    assert set(r.stage_times) >= {"lead", "lift", "narrow", "margin", "escape", "dual", "connection", "total"}


def test_check_path_rejects_a_tampered_path() -> None:
    ss = control_setup(load_scene(SCENES / "one_wall_30.toml"))
    ss.setPlanner(KAT(ss.getSpaceInformation()))
    assert ss.solve(40.0) and ss.haveExactSolutionPath()
    si = ss.getSpaceInformation()
    path = ss.getSolutionPath()
    goal = ss.getProblemDefinition().getGoal()
    assert check_path(si, path, goal=goal).ok
    k = path.getStateCount() // 2
    path.getState(k)[1][0] = path.getState(k)[1][0] + 1e-3  # a velocity jump
    bad = check_path(si, path, goal=goal)
    assert not bad.ok and f"state {k} " in bad.reason
    path.getState(k)[1][0] = path.getState(k)[1][0] - 1e-3
    path.getControl(3)[0] = 99.0  # beyond the rotor bound
    bad = check_path(si, path, goal=goal)
    assert not bad.ok and "control 3" in bad.reason


@pytest.mark.slow
def test_kat_runs_in_ompl_benchmark_next_to_rrt(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)  # Benchmark writes console files into the working folder
    ss = control_setup(load_scene(SCENES / "one_wall_0.toml"))
    si = ss.getSpaceInformation()
    text = benchmark_log(ss, [KAT(si), oc.RRT(si)], tmp_path / "kat_vs_rrt.log", max_time=8.0, runs=1)
    assert "control_RRT" in text
    block = text.split("\ncontrol_KAT\n")[1].splitlines()
    start = next(i for i, ln in enumerate(block) if ln.endswith("properties for each run"))
    names = [ln.rsplit(" ", 1)[0] for ln in block[start + 1 : block.index("1 runs")]]
    values = dict(zip(names, block[block.index("1 runs") + 1].split("; ")[:-1], strict=True))
    assert values["solved"] == "1"
    assert values["correct solution"] == "1"  # OMPL's own PathControl::check: junctions below float epsilon


def test_termination_within_a_few_polls_of_the_deadline() -> None:
    ss = control_setup(load_scene(SCENES / "two_walls_85.toml"))
    ss.setPlanner(KAT(ss.getSpaceInformation(), holonomic_space="se3"))  # se3 cannot finish this fast
    ss.setup()
    deadline = CountingCondition(fire_at=2000)
    status = ss.getPlanner().solve(deadline.condition())
    assert deadline.polls >= deadline.fire_at  # it did plan until the condition fired
    assert deadline.polls_after_firing < 50  # and then returned at once
    assert status.asString() == "Timeout"


@pytest.mark.parametrize(
    ("name", "value", "message"),
    [
        ("integration_step", "-0.01", "KAT.integration_step"),
        ("holonomic_planner", "no_such_planner", "KAT.holonomic_planner"),
        ("narrow_count", "5", "KAT.narrow_count"),
        ("epsilon", "0", "KAT.epsilon"),
        ("speed_step", "abc", "KAT.speed_step"),
        ("no_such_option", "1", "unknown option"),
    ],
)
def test_bad_options_name_the_option(name: str, value: str, message: str) -> None:
    with pytest.raises(OptionsError, match=message):
        KATOptions().replace(**{name: value})


def test_options_by_name_as_in_ompl() -> None:
    ss = control_setup(load_scene(SCENES / "one_wall_0.toml"))
    planner = KAT(ss.getSpaceInformation(), speed_step=0.5)
    planner.setParam("speed_max", "7.5")
    assert planner.getParam("speed_max") == "7.5"
    assert planner.getParam("speed_step") == "0.5"
    assert planner.settings()["holonomic_planner"] == "whitelist_rrt"
    with pytest.raises(KATError, match="speed_max"):
        planner.setParam("speed_max", "0.1")  # below speed_min


def test_no_model_is_a_clear_error() -> None:
    space = make_state_space([-1, -1, 0], [1, 1, 2])
    si = oc.SpaceInformation(space, make_control_space(space, QuadrotorModel()))
    with pytest.raises(KATError, match="no quadrotor model"):
        KAT(si).model()


# --- a problem with a plain Python validity function: no FCL, no scene file -------------------
WALL_X, HALF_T = 3.0, 0.05
WIN_W, WIN_H, WIN_ANGLE = 0.8, 0.3, math.radians(40)
BOX = np.array([0.5, 0.5, 0.12])
CORNERS = np.array([[sx, sy, sz] for sx in (-1, 0, 1) for sy in (-1, -0.5, 0, 0.5, 1) for sz in (-1, 1)]) * BOX / 2
U = np.array([0.0, math.cos(WIN_ANGLE), math.sin(WIN_ANGLE)])  # window long axis
V = np.array([0.0, -math.sin(WIN_ANGLE), math.cos(WIN_ANGLE)])
CENTRE = np.array([WALL_X, 0.0, 1.5])


def _in_wall(p: np.ndarray) -> np.ndarray:
    """Points (n, 3) inside the slab but outside the window."""
    d = p - CENTRE
    in_slab = np.abs(d[:, 0]) <= HALF_T
    in_window = (np.abs(d @ U) < WIN_W / 2) & (np.abs(d @ V) < WIN_H / 2)
    return in_slab & ~in_window


def _point_clearance(x: float, y: float, z: float) -> float:
    """Distance from a point to the slab with its window (exact for points in front of the opening)."""
    d = np.array([x, y, z]) - CENTRE
    edge = min(WIN_W / 2 - abs(d @ U), WIN_H / 2 - abs(d @ V))  # > 0 in front of the opening
    off = max(0.0, abs(d[0]) - HALF_T)
    return float(math.hypot(off, edge) if edge > 0 else off)


def _hand_made_setup(low: list[float], high: list[float], start_x: float, goal_x: float, z: float):
    """An ordinary OMPL control setup on the package's spaces, without a scene: hover start and goal."""
    space = make_state_space(low, high)
    model = QuadrotorModel()
    ss = oc.SimpleSetup(make_control_space(space, model))
    si = ss.getSpaceInformation()
    attach(si, QuadrotorPropagator(model))
    start, goal = si.allocState(), si.allocState()
    array_to_state([start_x, 0.0, z, 1, 0, 0, 0] + [0.0] * 6, start)
    array_to_state([goal_x, 0.0, z, 1, 0, 0, 0] + [0.0] * 6, goal)
    ss.setStartAndGoalStates(start, goal, 0.25)
    return ss, si, start


@pytest.mark.slow
def test_kat_plans_with_a_plain_python_validity_function() -> None:
    from ompl import util as ou

    ou.RNG.setSeed(1)
    ss, si, start = _hand_made_setup([-1.0, -2.0, 0.0], [7.0, 2.0, 3.0], 0.0, 6.0, 1.5)
    space = si.getStateSpace()  # not si: si holds the checker, and a checker holding si is a cycle through C++

    def valid(state) -> bool:
        if not space.satisfiesBounds(state):
            return False
        pose = state[0]
        r = pose.rotation()
        pts = CORNERS @ quat_to_matrix((r.w, r.x, r.y, r.z)).T + [pose.getX(), pose.getY(), pose.getZ()]
        return not _in_wall(pts).any()

    ss.setStateValidityChecker(valid)
    si.setPropagationStepSize(0.02)
    planner = KAT(si, point_clearance=_point_clearance, body_radius=0.36)
    ss.setPlanner(planner)
    assert ss.solve(40.0).asString() == "Exact solution"
    check = check_path(si, ss.getSolutionPath(), start=start, goal=ss.getProblemDefinition().getGoal())
    assert check.ok, check.reason
    assert planner.report.passages == 1
    assert planner.report.max_tilt_deg > 25


def test_impossible_configurations_abort_cleanly() -> None:
    ss, si, _ = _hand_made_setup([-1.0, -1.0, 0.0], [3.0, 1.0, 2.0], 0.0, 2.0, 1.0)
    # the checker must not hold si: si holds the checker in C++, a cycle that Python's collector cannot
    # see, and nanobind reports the setup as leaked at exit (the space alone holds no reference back)
    space = si.getStateSpace()
    ss.setStateValidityChecker(lambda s: space.satisfiesBounds(s))
    ss.setPlanner(KAT(si, holonomic_space="se3"))
    ss.setup()  # OMPL picks a propagation step size of its own, far too coarse for feedback control
    assert si.getPropagationStepSize() > 0.05
    assert ss.solve(5.0).getStatus() == ob.PlannerStatus.ABORT  # OMPL spells ABORT "Unknown status"
    si.setPropagationStepSize(0.02)
    # the lifted stage needs no point_clearance: with a plain checker it probes attitudes by isValid
    ss.setPlanner(KAT(si, holonomic_space="lifted"))
    assert ss.solve(5.0).getStatus() == ob.PlannerStatus.EXACT_SOLUTION
    # with the paper's SE(3) stage the same free-space problem solves
    ss.setPlanner(KAT(si, holonomic_space="se3"))
    assert ss.solve(20.0).asString() == "Exact solution"


@pytest.mark.slow
@pytest.mark.parametrize("angle", [50, 85])
def test_kat_paths_are_certified_at_the_default_margin_and_fly_fast(angle: int) -> None:
    """Three seeds per scene: certified clearance >= the 2 cm margin, a flight of seconds, hover at both ends."""
    from ompl import util as ou

    from kat_ompl.dynamics.near_hover import NearHoverSet

    for seed in (1, 2, 3):
        ou.RNG.setSeed(seed)
        ss = control_setup(load_scene(SCENES / f"two_walls_{angle}.toml"))
        planner = KAT(ss.getSpaceInformation(), seed=seed)
        ss.setPlanner(planner)
        assert ss.solve(60.0).asString() == "Exact solution", planner.report.failure
        si = ss.getSpaceInformation()
        path = ss.getSolutionPath()
        check = check_path(si, path, goal=ss.getProblemDefinition().getGoal(), margin=0.02)
        assert check.ok and check.certified, check.reason
        assert check.certified_clearance >= 0.02
        r = planner.report
        assert r.certified and r.safety_margin == 0.02 and r.min_clearance >= 0.02
        assert len(r.window_clearances) == 2 and min(r.window_clearances) >= 0.02
        assert r.path_duration < 15.0  # was 82 to 97 s with near-hover connections
        assert 1.0 < r.lower_bound < r.path_duration
        # hover at both ends: speed, rate and tilt all small (the flight ends below goal_hover)
        still = NearHoverSet(epsilon=planner.options.goal_hover)
        first = np.array([path.getState(0)[1][i] for i in range(3)])
        assert np.linalg.norm(first) == 0.0
        from kat_ompl.dynamics.spaces import state_to_array

        assert still.contains(state_to_array(path.getState(path.getStateCount() - 1)))


def test_kat_refuses_a_start_closer_than_the_margin() -> None:
    from kat_ompl.world.scene import Scene

    scene = Scene.from_dict(
        {
            "name": "close",
            "bounds": {"low": [-2.0, -2.0, 0.0], "high": [4.0, 2.0, 3.0]},
            "robot": {"box": [0.5, 0.5, 0.12]},
            "start": {"position": [0.0, 0.0, 1.0]},
            "goal": {"position": [3.0, 0.0, 1.0]},
            "obstacles": [{"type": "box", "size": [0.1, 0.1, 0.1], "position": [0.0, 0.0, 1.12]}],
        }
    )  # the box is 1 cm above the robot's top face at the start
    ss = control_setup(scene)
    planner = KAT(ss.getSpaceInformation(), safety_margin=0.02)
    ss.setPlanner(planner)
    assert ss.solve(5.0).asString() == "Invalid start"


def test_the_report_says_what_was_proven_about_the_clearance() -> None:
    certified = KATReport(
        certified=True, min_clearance=0.0244, min_clearance_time=2.08, certified_clearance=0.0203, safety_margin=0.02
    )
    assert certified.clearance_statement() == (
        "smallest 24.4 mm at t = 2.08 s, certified >= 20.3 mm in continuous time (safety margin 20 mm)"
    )
    plain = KATReport(certified=False, checked_spacing=0.001, body_radius=0.5, body_radius_from="default")
    text = plain.clearance_statement()
    assert text.startswith("not certified: the validity checker answers only yes or no, so no margin is proven")
    assert "at most 1 mm of body travel apart" in text and "0.5 m (KAT's default" in text
    given = KATReport(certified=False, checked_spacing=0.001, body_radius=0.36, body_radius_from="option")
    assert given.clearance_statement().endswith("for a body radius of 0.36 m")
