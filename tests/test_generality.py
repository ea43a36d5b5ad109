"""Any OMPL script: hand-built problems, KAT finding its model, plain checkers, impassable windows, statuses."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
from ompl import base as ob
from ompl import control as oc

from kat_ompl import KAT, QuadrotorModel, QuadrotorPropagator, control_setup, load_scene
from kat_ompl.dynamics.spaces import make_control_space, make_state_space
from kat_ompl.toolkit.status import status_text
from kat_ompl.world.passability import impassable_windows, rectangle_fits
from kat_ompl.world.scene import Scene

from .conftest import ROOT, SCENES, yes_no_checker

SMALL = QuadrotorModel(mass=0.03, inertia=(1.5e-5, 1.5e-5, 2.8e-5), arm_length=0.1, max_thrust=0.147)


def hand_built(model: QuadrotorModel) -> oc.SimpleSetup:
    """An ordinary oc.SimpleSetup through OMPL's own calls: no control_setup, no attach."""
    space = make_state_space([-1.0, -1.0, 0.0], [1.0, 1.0, 2.0])
    ss = oc.SimpleSetup(make_control_space(space, model))
    ss.setStatePropagator(QuadrotorPropagator(model, 0.005))
    ss.setStateValidityChecker(lambda s: True)
    ss.getSpaceInformation().setPropagationStepSize(0.02)
    return ss


def test_kat_finds_its_model_from_set_state_propagator() -> None:
    ss = hand_built(SMALL)
    assert KAT(ss.getSpaceInformation()).model() is SMALL


def test_model_keyword_wins() -> None:
    ss = hand_built(SMALL)
    other = QuadrotorModel(mass=1.0)
    assert KAT(ss.getSpaceInformation(), model=other).model() is other


def test_rectangle_fits_by_hand() -> None:
    assert rectangle_fits(0.5, 0.12, 0.7, 0.25)  # the bundled windows
    assert not rectangle_fits(0.5, 0.12, 0.4, 0.1)
    assert not rectangle_fits(0.5, 0.3, 0.7, 0.25)  # too thick for the short side
    # a long thin stick fits diagonally in a square it cannot enter straight
    assert rectangle_fits(1.3, 0.05, 1.0, 1.0) and not rectangle_fits(1.5, 0.05, 1.0, 1.0)


def one_wall_scene(
    name: str, window: dict, normal: tuple[float, float, float] = (1.0, 0.0, 0.0), size: float = 6.0
) -> Scene:
    """One 0.1 m wall across x = 4 m (width ``size`` [m]) with a window, between hovers at x = 0 and 8 m."""
    return Scene.from_dict(
        {
            "name": name,
            "bounds": {"low": [-1.0, -3.0, 0.0], "high": [9.0, 3.0, 5.0]},
            "robot": {"box": [0.5, 0.5, 0.12]},
            "start": {"position": [0.0, 0.0, 2.5]},
            "goal": {"position": [8.0, 0.0, 2.5]},
            "obstacles": [
                {
                    "type": "wall",
                    "position": [4.0, 0.0, 2.5],
                    "normal": list(normal),
                    "size": [size, 5.0],
                    "thickness": 0.1,
                    "window": window,
                }
            ],
        }
    )


def small_window_scene(width: float, height: float) -> Scene:
    return one_wall_scene("small_window", {"width": width, "height": height, "angle_deg": 30.0})


def test_an_impassable_window_is_named_and_kat_fails_fast() -> None:
    scene = small_window_scene(0.40, 0.10)
    assert impassable_windows(scene.obstacles, scene.robot) != []
    assert impassable_windows(small_window_scene(0.70, 0.25).obstacles, scene.robot) == []
    # 0.62 x 0.16 fits the 0.5 x 0.12 face, but not with 2.5 cm on every side
    tight = small_window_scene(0.62, 0.16)
    assert impassable_windows(tight.obstacles, tight.robot, 0.0) == []
    assert impassable_windows(tight.obstacles, tight.robot, 0.025) != []
    ss = control_setup(scene)
    planner = KAT(ss.getSpaceInformation())
    ss.setPlanner(planner)
    status = ss.solve(30.0)
    assert status == ob.PlannerStatus.INFEASIBLE
    assert planner.report.attempts == 0  # refused before any planning, not after the time limit
    assert "obstacles[0]" in planner.report.failure and "0.4 x 0.1 m" in planner.report.failure


def test_kat_scene_warns_about_an_impassable_window(tmp_path) -> None:
    text = (SCENES / "one_wall_30.toml").read_text()
    assert "width = 0.70" in text and "height = 0.25" in text
    path = tmp_path / "tiny.toml"
    path.write_text(text.replace("width = 0.70", "width = 0.40").replace("height = 0.25", "height = 0.10"))
    kat = [sys.executable, "-c", "import sys; from kat_ompl.cli import main; sys.exit(main())"]
    run = subprocess.run([*kat, "scene", str(path)], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0
    assert run.stderr.startswith("warning: obstacles[") and "too small" in run.stderr


def test_every_refusal_status_has_a_name() -> None:
    """OMPL 2.0.1's asString calls ABORT and INFEASIBLE "Unknown status" (C++); status_text names them."""
    assert ob.PlannerStatus(ob.PlannerStatus.ABORT).asString() == "Unknown status"  # the upstream gap, pinned
    assert status_text(ob.PlannerStatus.ABORT) == "Abort"
    assert status_text(ob.PlannerStatus(ob.PlannerStatus.INFEASIBLE)) == "Infeasible"
    assert status_text(ob.PlannerStatus.INVALID_START) == "Invalid start"
    named = [status_text(getattr(ob.PlannerStatus, n)) for n in ("INVALID_GOAL", "TIMEOUT", "EXACT_SOLUTION", "CRASH")]
    assert named == ["Invalid goal", "Timeout", "Exact solution", "Crash"]


def test_kat_plan_prints_an_infeasible_refusal_by_name(tmp_path) -> None:
    text = (SCENES / "one_wall_30.toml").read_text()
    path = tmp_path / "tiny.toml"
    path.write_text(text.replace("width = 0.70", "width = 0.40").replace("height = 0.25", "height = 0.10"))
    kat = [sys.executable, "-c", "import sys; from kat_ompl.cli import main; sys.exit(main())"]
    run = subprocess.run([*kat, "plan", str(path), "--time", "5"], capture_output=True, text=True, timeout=120)
    assert "solved: no (Infeasible)" in run.stdout, run.stdout + run.stderr
    assert "last failure: impassable window: obstacles[0]" in run.stdout


@pytest.mark.slow
def test_the_plain_checker_example_solves_without_a_clearance_query() -> None:
    run = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "plain_checker.py"), "--seed", "1"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode == 0, run.stdout + run.stderr[-1500:]
    assert "status: Exact solution" in run.stdout
    assert "clearance: not certified: the validity checker answers only yes or no" in run.stdout
    assert "at most 1 mm of body travel apart along every motion, for a body radius of 0.5 m (KAT's default" in (
        run.stdout
    )


def test_a_plain_checker_lead_path_needs_no_point_clearance() -> None:
    """The lifted stage's isValid-only probe opens the window and closes the wall."""
    from kat_ompl.stages.holonomic import attitude_probe
    from kat_ompl.toolkit.view import ProblemView

    scene = load_scene(SCENES / "two_walls_50.toml")
    space = make_state_space(scene.bounds_low, scene.bounds_high)
    si = oc.SpaceInformation(space, make_control_space(space, scene.model))
    si.setStateValidityChecker(yes_no_checker(scene))
    open_point = attitude_probe(ProblemView(si, 0.02, 0.36))
    assert open_point(5.0, 0.0, 2.5)  # the window centre: the robot fits rolled by about 45-60 degrees
    assert not open_point(5.0, 1.5, 2.5)  # inside the wall
    assert open_point(2.0, 0.0, 2.5)  # free space


def oblique_scene() -> Scene:
    """One wall whose normal is 40 degrees from the start-goal line, a 0.70 x 0.25 m window at 45 degrees."""
    c, s = math.cos(math.radians(40.0)), math.sin(math.radians(40.0))
    return one_wall_scene("oblique", {"width": 0.70, "height": 0.25, "angle_deg": 45.0}, normal=(c, s, 0.0), size=10.0)


def test_the_lift_crosses_an_oblique_wall_along_its_normal() -> None:
    """A lead path 40 degrees off the wall's normal: no attitude fits along it, one fits along the normal."""
    from kat_ompl.stages.holonomic import LiftFailed, lift
    from kat_ompl.toolkit.view import ProblemView

    ss = control_setup(oblique_scene())
    si = ss.getSpaceInformation()
    checker = si.getStateValidityChecker()
    view = ProblemView(si, 0.02, checker.body_radius)
    lead = np.array([[0.0, 0.0, 2.5], [8.0, 0.0, 2.5]])
    level = np.array([1.0, 0.0, 0.0, 0.0])
    kwargs = {"spacing": 0.02, "lead_in": 0.8, "offset_radius": 0.12, "tries": 3000}
    with pytest.raises(LiftFailed, match="blocked run 1 of 1"):
        lift(view, lead, level, level, np.random.default_rng(1), **kwargs)  # no clearance query: along the lead
    path = lift(view, lead, level, level, np.random.default_rng(1), point_clearance=checker.point_clearance, **kwargs)
    assert path is not None and view.path_valid(path)
    k = int(np.argmin([checker.point_clearance(*p) for p in path[:, :3]]))  # in the window
    step = path[k + 5, :3] - path[k - 5, :3]
    normal = np.array([math.cos(math.radians(40.0)), math.sin(math.radians(40.0)), 0.0])
    assert step @ normal / np.linalg.norm(step) > math.cos(math.radians(5.0))


def test_the_crossing_axis_is_the_wall_normal_or_the_lead_direction() -> None:
    from kat_ompl.stages.holonomic import _crossing_axis

    ss = control_setup(oblique_scene())
    clearance = ss.getSpaceInformation().getStateValidityChecker().point_clearance
    along = np.array([1.0, 0.0, 0.0])
    axis = _crossing_axis(clearance, np.array([4.0, 0.0, 2.5]), along, 0.72)
    assert axis @ [math.cos(math.radians(40.0)), math.sin(math.radians(40.0)), 0.0] > 0.999
    assert _crossing_axis(clearance, np.array([1.0, 0.0, 2.5]), along, 0.72) is along  # free space: no wall


def test_robot_size_lengths_scale_with_the_body_radius() -> None:
    from kat_ompl.planners.kat import REFERENCE_BODY_RADIUS, SCALED_LENGTHS, KATOptions

    default = KAT(control_setup(load_scene(SCENES / "two_walls_50.toml")).getSpaceInformation())
    assert default.length_scale() == 1.0
    small = KAT(control_setup(load_scene(ROOT / "benchmarks" / "scenes" / "small_quad.toml")).getSpaceInformation())
    assert small.length_scale() == pytest.approx(math.sqrt(0.1**2 + 0.1**2 + 0.025**2) / REFERENCE_BODY_RADIUS)
    assert KAT(hand_built(SMALL).getSpaceInformation()).length_scale() == 1.0  # a plain checker: size unknown
    assert KAT(hand_built(SMALL).getSpaceInformation(), length_scale=0.5).length_scale() == 0.5
    o = KATOptions()
    half = o.scaled(0.5)
    for name, value in o.as_dict().items():
        assert half.get(name) == (0.5 * value if name in SCALED_LENGTHS else value), name
    assert o.scaled(1.0) is o


def test_kat_says_which_mode_it_plans_in() -> None:
    scene_si = control_setup(load_scene(ROOT / "benchmarks" / "scenes" / "small_quad.toml")).getSpaceInformation()
    mode = KAT(scene_si).mode()
    assert "core sphere fits, from point_clearance (of the validity checker)" in mode
    assert "margin 0.02 m certified" in mode and "length scale 0.4, body radius 0.144 m" in mode
    plain = KAT(hand_built(SMALL).getSpaceInformation()).mode()
    assert "by isValid alone" in plain and "clearance not certified" in plain
    assert "body radius unknown: set body_radius" in plain
    given = KAT(hand_built(SMALL).getSpaceInformation(), point_clearance=lambda x, y, z: 1.0).mode()
    assert "from point_clearance (given to KAT)" in given
