"""Each KAT stage on its own, on the bundled two-wall 50 degree scene."""

from __future__ import annotations

import importlib.util
import math
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import pytest
from ompl import base as ob
from ompl import control as oc

from kat_ompl.dynamics.controllers import GeometricController
from kat_ompl.dynamics.limits import motion_bounds
from kat_ompl.dynamics.model import integrate
from kat_ompl.dynamics.near_hover import NearHoverSet
from kat_ompl.dynamics.rotations import quat_mul, quat_to_matrix, rotvec_quat, tilt_angle
from kat_ompl.planners.whitelist_rrt import WhitelistRRT
from kat_ompl.setup import control_setup
from kat_ompl.stages.dual_direction import local_paths
from kat_ompl.stages.escape_velocity import escape_direction
from kat_ompl.stages.holonomic import (
    ALIGN_AFTER,
    ALIGNMENTS,
    LiftFailed,
    PassageSampler,
    _aligned_attitudes,
    _Crossing,
    _narrow_direction,
    core_probe,
    lead_setup,
    lift,
    solve_path,
)
from kat_ompl.stages.max_margin import max_margin_pose, probe_margin
from kat_ompl.stages.narrow_points import cluster, find_narrow_points
from kat_ompl.toolkit.certify import MotionCertifier
from kat_ompl.toolkit.paths import perpendicular_basis
from kat_ompl.toolkit.view import ProblemView
from kat_ompl.world.scene import Scene, load_scene

from .conftest import ROOT, SCENES, CountingCondition, yes_no_checker

ANGLE = math.radians(50.0)


def scene_view(path: Path, body_radius: float) -> tuple[Scene, oc.SimpleSetup, ProblemView]:
    """A scene, its control setup and the stages' view of it (clearance probed at a free pose)."""
    scene = load_scene(path)
    ss = control_setup(scene)
    view = ProblemView(ss.getSpaceInformation(), 0.02, body_radius)
    view.probe_clearance([0, 0, 2.5, 1, 0, 0, 0])
    return scene, ss, view


@pytest.fixture(scope="module")
def problem():
    return scene_view(SCENES / "two_walls_50.toml", 0.36)


def roll(a: float) -> np.ndarray:
    return np.array([math.cos(a / 2), math.sin(a / 2), 0.0, 0.0])


def known_path(dy: float = 0.0, dz: float = 0.0, droll: float = 0.0) -> np.ndarray:
    """Straight flight along y = dy, z = 2.5 + dz, rolled to +-50 deg (+ droll) within 0.8 m of each wall."""
    out = []
    for x in np.linspace(0.0, 16.0, 801):
        a = 0.0
        for wall, sign in ((5.0, 1.0), (11.0, -1.0)):
            d = abs(x - wall)
            if d < 0.8:
                a = sign * (ANGLE + droll) * min(1.0, (0.8 - d) / 0.3)
        out.append(np.concatenate([[x, dy, 2.5 + dz], roll(a)]))
    return np.array(out)


def test_known_path_is_valid(problem) -> None:
    _, _, view = problem
    assert view.path_valid(known_path())


def test_narrow_points_are_found_at_the_windows(problem) -> None:
    _, _, view = problem
    path = known_path()
    idx = find_narrow_points(path, view, offset=0.25, count=4)
    passages = cluster(path, idx, gap=0.5)
    assert len(passages) == 2
    for p, wall in zip(passages, (5.0, 11.0), strict=True):
        assert abs(p.centre[0] - wall) < 0.1
        assert abs(p.nearest[0] - wall) < 0.1
        assert 0.2 < p.length < 1.2
        assert p.tangent @ [1.0, 0.0, 0.0] > 0.99
    # free space is not narrow
    assert all(abs(path[i, 0] - 5.0) < 0.6 or abs(path[i, 0] - 11.0) < 0.6 for i in idx)


def test_max_margin_pose_has_more_clearance_than_the_centre(problem) -> None:
    _, _, view = problem
    path = known_path(dy=0.03, droll=math.radians(3))
    assert view.path_valid(path)
    passages = cluster(path, find_narrow_points(path, view, 0.25, 4), 0.5)
    rng = np.random.default_rng(0)
    for p in passages:
        result = max_margin_pose(view, p, rng, samples=400, radius=0.12, rotation=0.25, tilt_weight=0.05)
        assert result is not None
        assert view.pose_valid(result.pose)
        assert result.clearance == pytest.approx(view.clearance(result.pose))
        assert result.clearance > view.clearance(p.centre) + 0.01
        assert result.clearance > 0.02
        assert math.degrees(tilt_angle(result.pose[3:])) < 90  # upright, not upside down


def test_max_margin_prefers_upright_of_symmetric_poses(problem) -> None:
    _, _, view = problem
    path = known_path()
    passage = cluster(path, find_narrow_points(path, view, 0.25, 4), 0.5)[0]
    flipped = passage.__class__(
        centre=np.concatenate([passage.centre[:3], quat_mul(passage.centre[3:], np.array([0.0, 1, 0, 0]))]),
        nearest=passage.nearest,
        tangent=passage.tangent,
        members=passage.members,
        length=passage.length,
    )
    result = max_margin_pose(
        view, flipped, np.random.default_rng(1), samples=400, radius=0.12, rotation=0.25, tilt_weight=0.05
    )
    assert result is not None and math.degrees(tilt_angle(result.pose[3:])) < 70


def test_escape_direction_points_through_the_window(problem) -> None:
    _, _, view = problem
    rng = np.random.default_rng(2)
    pose = np.concatenate([[5.0, 0.0, 2.5], roll(ANGLE)])
    slanted = np.array([math.cos(0.5), math.sin(0.5), 0.0])  # a holonomic path crossing at 29 deg
    esc = escape_direction(view, pose, slanted, rng, directions=2000, mu=0.3, sigma=0.1)
    assert esc.kept > 20
    assert esc.direction @ [1.0, 0.0, 0.0] > math.cos(math.radians(10))
    assert np.linalg.norm(esc.direction) == pytest.approx(1.0)


def _local_path(view, model, speeds, hold: bool, margin: float = 0.02, exit_level: float | None = None):
    si = view.si
    certifier = MotionCertifier(
        lambda s, u, d: integrate(model, s, u, d, 0.005),
        view.state_clearance,
        view.state_valid,
        motion_bounds(model),
        body_radius=view.body_radius,
        margin=margin,
    )
    pose = np.concatenate([[5.0, 0.0, 2.5], roll(ANGLE)])
    found = local_paths(
        view,
        GeometricController(model),
        NearHoverSet(),
        certifier,
        pose,
        [np.array([1.0, 0.0, 0.0])],
        speeds,
        hold=hold,
        release_margin=0.1,
        control_period=si.getPropagationStepSize(),
        step=0.005,
        max_time=4.0,
        exit_clearance=0.15,
        candidates=3,
        should_stop=lambda: False,
        exit_level=exit_level,
    )
    assert len(found) <= 3 and all(lp.tries == found[0].tries for lp in found)
    widest = max(found, key=lambda lp: lp.clearance, default=None)  # the paper's choice
    return widest, pose, certifier


def test_dual_direction_rollouts_reach_near_hover_clear_of_the_wall_at_both_ends(problem) -> None:
    scene, _, view = problem
    view.probe_clearance([0.0, 0.0, 2.5, 1.0, 0.0, 0.0, 0.0])
    local, pose, certifier = _local_path(view, scene.model, np.arange(0.5, 8.0, 0.25), hold=True)
    assert local is not None
    states = local.rollout.states
    holo = NearHoverSet()
    for end in (states[0], states[-1]):
        assert holo.contains(end) and certifier.state_clearance(end) >= 0.15
    assert np.allclose(states[local.narrow_index, :7], pose)
    assert np.linalg.norm(states[local.narrow_index, 7:10]) == pytest.approx(local.speed)
    assert view.path_valid(states)
    assert local.clearance >= 0.02  # certified with the 2 cm margin all the way
    assert local.speed < 6.4  # the paper needed 6.4 m/s at 50 degrees
    # without the attitude hold (the paper's scheme) a crossing at that speed does not keep the margin
    paper, _, _ = _local_path(view, scene.model, [local.speed], hold=False)
    assert paper is None


def test_local_paths_at_speed_end_clear_of_the_wall_and_enter_level(problem) -> None:
    """exit_level: both ends exit_clearance clear and still fast; the entry settled and level, the exit not braked."""
    scene, _, view = problem
    view.probe_clearance([0.0, 0.0, 2.5, 1.0, 0.0, 0.0, 0.0])
    fast, _, certifier = _local_path(view, scene.model, np.arange(0.5, 8.0, 0.25), hold=True, exit_level=0.15)
    slow, _, _ = _local_path(view, scene.model, np.arange(0.5, 8.0, 0.25), hold=True)
    assert fast is not None and slow is not None
    holo = NearHoverSet()
    entry, exit_ = fast.rollout.states[0], fast.rollout.states[-1]
    for end in (entry, exit_):
        assert certifier.state_clearance(end) >= 0.15
        assert np.linalg.norm(end[7:10]) > 0.5 * fast.speed  # not braked to a near-hover
        assert not holo.contains(end)
    attitude = holo.measure(entry) - holo.w_v * np.linalg.norm(entry[7:10])
    assert attitude < 0.15
    assert fast.rollout.duration < 0.6 * slow.rollout.duration
    assert view.path_valid(fast.rollout.states)


def test_lift_turns_a_lead_path_into_a_valid_se3_path(problem) -> None:
    _, _, view = problem
    lead = np.array([[0.0, 0.0, 2.5], [16.0, 0.0, 2.5]])
    start_q = np.array([1.0, 0.0, 0.0, 0.0])
    path = lift(
        view,
        lead,
        start_q,
        start_q,
        np.random.default_rng(3),
        spacing=0.02,
        lead_in=0.8,
        offset_radius=0.12,
        tries=20000,
    )
    assert path is not None
    assert view.path_valid(path)
    for wall in (5.0, 11.0):
        k = int(np.argmin(np.abs(path[:, 0] - wall)))
        assert 35 < math.degrees(tilt_angle(path[k, 3:])) < 65


def test_rotvec_roundtrip() -> None:
    q = rotvec_quat(np.array([0.3, 0.0, 0.0]))
    assert np.allclose(q, roll(0.3))


def test_a_connection_whose_boundary_exceeds_the_limits_is_refused_not_stretched() -> None:
    """A boundary asking for more thrust than the model has: no duration fits, and none is invented.

    (A boundary beyond the reference limits but within the model is a local path's moving end: the
    reference may ask for what that end asks for.)
    """
    import math

    from kat_ompl.dynamics.model import QuadrotorModel
    from kat_ompl.stages.connection import FlightLimits, timed_reference

    limits = FlightLimits(max_speed=8.0, thrust_fraction=0.6, max_tilt=math.radians(45), yaw_rate=4.0)
    zero = np.zeros(4)
    start = (np.zeros(4), zero, zero)
    fine = timed_reference(start, (np.array([3.0, 0.0, 0.0, 0.0]), zero, zero), QuadrotorModel(), limits, 0.02)
    assert fine is not None and 0.5 < fine.duration < 5.0
    hard = (np.array([3.0, 0.0, 0.0, 0.0]), zero, np.array([40.0, 0.0, 0.0, 0.0]))  # 40 m/s^2 > 4 f_max / m = 33.5
    assert timed_reference(start, hard, QuadrotorModel(), limits, 0.02) is None


def test_max_margin_refinement_climbs_to_the_window_middle(problem) -> None:
    """The local search only improves on the uniform samples and finds the 65 mm of the 0.70 x 0.25 window."""
    _, _, view = problem
    path = known_path(dy=0.03, droll=math.radians(3))
    passage = cluster(path, find_narrow_points(path, view, 0.25, 4), 0.5)[0]
    kwargs = {"samples": 400, "radius": 0.12, "rotation": 0.25, "tilt_weight": 0.05}
    plain = max_margin_pose(view, passage, np.random.default_rng(5), **kwargs)
    refined = max_margin_pose(view, passage, np.random.default_rng(5), refine=200, **kwargs)
    assert plain is not None and refined is not None
    assert refined.clearance >= plain.clearance
    assert refined.clearance == pytest.approx(view.clearance(refined.pose))
    assert 0.060 < refined.clearance <= 0.065 + 1e-6  # (0.25 - 0.12) / 2: the window's room per side
    assert abs(math.degrees(tilt_angle(refined.pose[3:])) - 50.0) < 2.0


def test_the_core_probe_answers_as_the_query_does(problem) -> None:
    """Points answered from the last free ball get the answer the clearance query gives."""
    scene, ss, _ = problem
    query = ss.getSpaceInformation().getStateValidityChecker().point_clearance
    calls = []

    def counted(x: float, y: float, z: float) -> float:
        calls.append((x, y, z))
        return query(x, y, z)

    probe = core_probe(counted, 0.05)
    rng = np.random.default_rng(2)
    answers, direct = [], []
    for _ in range(40):  # motions as the lead planner checks them: points 0.025 m apart on a segment
        a, b = rng.uniform(scene.bounds_low, scene.bounds_high, size=(2, 3))
        for t in np.linspace(0.0, 1.0, max(2, int(np.linalg.norm(b - a) / 0.025))):
            p = a + t * (b - a)
            answers.append(probe(*p))
            direct.append(query(*p) > 0.05)
    assert answers == direct
    assert any(direct) and not all(direct)
    assert len(calls) < len(answers) / 5  # most points of free space need no query


def test_probe_margin_measures_the_room_by_validity_tests_alone(problem) -> None:
    """Centred in the 0.70 x 0.25 window at its angle the robot has (0.25 - 0.12) / 2 = 65 mm of room."""
    _, _, view = problem
    n1, n2 = np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])
    centred = np.concatenate([[5.0, 0.0, 2.5], roll(ANGLE)])
    room = probe_margin(view, centred, n1, n2, 0.12)
    assert 0.065 - 0.002 < room <= 0.065 + 1e-9
    thin = np.array([0.0, -math.sin(ANGLE), math.cos(ANGLE)])  # the body's b3: across the window's short side
    shifted = np.concatenate([centred[:3] + 0.03 * thin, centred[3:]])
    assert probe_margin(view, shifted, n1, n2, 0.12) == pytest.approx(room - 0.03, abs=0.002)
    assert probe_margin(view, np.concatenate([[5.0, 1.5, 2.5], roll(ANGLE)]), n1, n2, 0.12) == 0.0  # in the wall


TIGHT = ROOT / "benchmarks" / "scenes"


@pytest.fixture(scope="module")
def tight_small():
    """The 30 g quadrotor's scene: 0.15 x 0.055 m windows in 3 x 2.5 m walls at x = 2.5 and 5.5 m."""
    scene = load_scene(TIGHT / "tight_small_quad.toml")
    return scene, scene.collision_checker().point_clearance()


def lead_space() -> tuple[ob.RealVectorStateSpace, Callable[[Sequence[float]], ob.State]]:
    space = ob.RealVectorStateSpace(3)

    def state(p: Sequence[float]) -> ob.State:
        s = space.allocState()
        for i in range(3):
            s[i] = float(p[i])
        return s

    return space, state


class Marker:
    """A stand-in uniform sampler: every sample it draws is (-1, -1, -1)."""

    def sampleUniform(self, state: ob.State) -> None:  # noqa: N802 (OMPL's name)
        for i in range(3):
            state[i] = -1.0


def test_the_passage_sampler_leads_through_the_window_behind_a_blocked_extension(tight_small) -> None:
    """Run into the wall 0.3 m beside a 0.15 x 0.055 m window: the probe finds it and queues a way through."""
    scene, clearance = tight_small
    _, state = lead_space()
    core = 0.01
    sampler = PassageSampler(
        Marker(),
        clearance,
        core_radius=core,
        resolution=core / 2,
        radius=0.4,
        low=scene.bounds_low,
        high=scene.bounds_high,
        rng=np.random.default_rng(4),
        probes=4000,  # enough for the window's 0.5 % of the disc to be hit at once
    )
    sampler.blocked(state([2.0, 0.3, 1.5]), state([3.0, 0.3, 1.5]))
    out = []
    for _ in range(4):
        s = state([0.0, 0.0, 0.0])
        sampler.sampleUniform(s)
        out.append(np.array([s[0], s[1], s[2]]))
    front, inside, behind, after = out
    assert sampler.probed == 1 and sampler.openings == 1
    assert front[0] < 2.45 < inside[0] < 2.55 < behind[0]  # the wall's faces are at x = 2.45 and 2.55 m
    for a, b in ((front, inside), (inside, behind)):  # straight and open: the tree can follow them
        assert all(clearance(*(a + t * (b - a))) > core for t in np.linspace(0.0, 1.0, 200))
    assert np.allclose(after, -1.0)  # the queue used up: uniform again
    sampler.sampleUniform(state([0.0, 0.0, 0.0]))
    assert sampler.probed == 1  # each blocked extension is probed once


def test_probes_back_off_where_the_walls_have_no_opening() -> None:
    """A wall with no opening, the tree blocked before every sample: the probes get rarer with each miss."""
    from kat_ompl.stages.holonomic import PROBE_BACKOFF, PROBE_GAP
    from kat_ompl.world.collision import PointClearance
    from kat_ompl.world.obstacles import BoxObstacle

    clearance = PointClearance([BoxObstacle(size=(0.1, 40.0, 40.0), position=(2.5, 0.0, 0.0))])
    _, state = lead_space()
    sampler = PassageSampler(
        Marker(),
        clearance,
        core_radius=0.05,
        resolution=0.025,
        radius=2.0,
        low=[-10.0, -10.0, -10.0],
        high=[10.0, 10.0, 10.0],
        rng=np.random.default_rng(0),
        probes=64,
    )
    waits = [PROBE_GAP * 2**k for k in range(1, 8)]
    samples = len(waits) + sum(min(w, PROBE_BACKOFF) for w in waits)  # a probe, then its wait, seven times
    for _ in range(samples):
        sampler.blocked(state([1.0, 0.0, 0.0]), state([4.0, 0.0, 0.0]))
        s = state([0.0, 0.0, 0.0])
        sampler.sampleUniform(s)
        assert s[0] == -1.0  # no opening: every sample is uniform
    assert sampler.probed == 7 and sampler.openings == 0


def test_an_extension_that_meets_nothing_is_not_probed(tight_small) -> None:
    scene, clearance = tight_small
    _, state = lead_space()
    sampler = PassageSampler(
        Marker(),
        clearance,
        core_radius=0.01,
        resolution=0.005,
        radius=0.4,
        low=scene.bounds_low,
        high=scene.bounds_high,
        rng=np.random.default_rng(0),
        probes=64,
    )
    sampler.blocked(state([0.5, 0.0, 1.0]), state([2.0, 0.5, 1.5]))  # short of the wall
    s = state([0.0, 0.0, 0.0])
    sampler.sampleUniform(s)
    assert sampler.probed == 0 and s[0] == -1.0


def test_the_lead_path_through_15_mm_of_room() -> None:
    """With the probes the lead-path RRT crosses both windows of the 30 g quadrotor's scene within 5,000
    iterations (uniform samples needed a median of 27,241 in the benchmark of docs/benchmarks.md, which
    builds the problem as this test does)."""
    spec = importlib.util.spec_from_file_location("lead_paths", ROOT / "benchmarks" / "lead_paths.py")
    assert spec is not None and spec.loader is not None
    lead_paths = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(lead_paths)
    ss, planner, sampler, queries = lead_paths.lead_problem(TIGHT / "tight_small_quad.toml", 1, 64, 2.0)
    assert ss.solve(CountingCondition(fire_at=5000).condition()) and ss.haveExactSolutionPath()
    assert sampler.openings >= 2  # one window of each wall
    assert ss.getSolutionPath().check()
    assert queries[0] > 0 and planner.iterations < 5000


@pytest.fixture(scope="module")
def tight_60():
    """The default robot and a 0.58 x 0.20 m window at 60 deg in a wall at x = 8 m: 40 mm of room both ways."""
    scene, _, view = scene_view(TIGHT / "tight_window_60.toml", 0.359)
    return scene, view, scene.collision_checker().point_clearance()


def test_the_narrow_direction_of_a_window_is_across_its_long_axis(tight_60) -> None:
    _, _, clearance = tight_60
    axis = np.array([1.0, 0.0, 0.0])
    n1, n2 = perpendicular_basis(axis)
    centre = np.array([8.0, 0.0, 2.5])
    narrow = _narrow_direction(clearance, centre, n1, n2)
    across = np.array([0.0, -math.sin(math.radians(60.0)), math.cos(math.radians(60.0))])
    assert abs(narrow @ across) > math.cos(math.radians(5.0))  # 36 directions: within half a step
    line = centre + np.outer(np.linspace(-0.5, 0.5, 51), axis)
    attitudes = _aligned_attitudes(clearance, _Crossing(line, n1, n2), 25)
    assert len(attitudes) == ALIGNMENTS
    rotations = [quat_to_matrix(q) for q in attitudes]
    assert len({tuple(np.round(r, 6).ravel()) for r in rotations}) == ALIGNMENTS
    for r in rotations:
        assert np.isclose(np.abs(r.T @ narrow).max(), 1.0) and np.isclose(np.abs(r.T @ axis).max(), 1.0)
        assert np.linalg.det(r) == pytest.approx(1.0)


def test_the_lift_finds_the_attitude_of_a_window_with_40_mm_of_room(tight_60) -> None:
    """Uniform attitudes rarely fit the 60 deg window; the aligned ones do, after ALIGN_AFTER uniform tries."""
    scene, view, clearance = tight_60
    lead = np.array([scene.start.position, scene.goal.position])
    q0 = np.array([1.0, 0.0, 0.0, 0.0])
    kwargs = {"spacing": 0.02, "lead_in": 0.8, "offset_radius": 0.12, "point_clearance": clearance}
    with pytest.raises(LiftFailed, match="no attitude valid through blocked run 1 of 1"):
        lift(view, lead, q0, q0, np.random.default_rng(5), tries=ALIGN_AFTER, **kwargs)  # uniform ones only
    path = lift(view, lead, q0, q0, np.random.default_rng(5), tries=ALIGN_AFTER + 2000, **kwargs)
    assert path is not None and view.path_valid(path)
    k = int(np.argmin(np.abs(path[:, 0] - 8.0)))
    assert abs(math.degrees(tilt_angle(path[k, 3:])) - 60.0) < 5.0


def test_probe_margin_above_a_floor_answers_a_smaller_room_with_few_checks(problem) -> None:
    """Only a room above ``above`` is measured: a pose with less is told 0 after a handful of tests."""
    _, _, view = problem
    n1, n2 = np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])
    centred = np.concatenate([[5.0, 0.0, 2.5], roll(ANGLE)])
    room = probe_margin(view, centred, n1, n2, 0.12)
    before = view.checks
    assert probe_margin(view, centred, n1, n2, 0.12, above=room + 0.002) == 0.0
    assert view.checks - before <= 15  # the pose, then the tests at that room until one fails
    before = view.checks
    assert probe_margin(view, centred, n1, n2, 0.12, above=0.05) == pytest.approx(room, abs=0.001)
    assert view.checks - before < 7 * 15  # fewer bisection steps than from 0


def test_max_margin_with_a_yes_no_checker_finds_the_room_in_few_checks(problem) -> None:
    """Candidates of the refinement that cannot beat the best room are dropped at the first failed test."""
    scene, _, full = problem
    si = control_setup(scene).getSpaceInformation()
    si.setStateValidityChecker(yes_no_checker(scene))
    view = ProblemView(si, 0.02, 0.36)
    path = known_path(dy=0.03, droll=math.radians(3))
    passage = cluster(path, find_narrow_points(path, view, 0.25, 4), 0.5)[0]
    before = view.checks
    found = max_margin_pose(
        view, passage, np.random.default_rng(5), samples=400, radius=0.12, rotation=0.25, tilt_weight=0.05, refine=200
    )
    assert found is not None and not view.has_clearance
    assert 0.058 < full.clearance(found.pose) <= 0.065 + 1e-6  # the window's 65 mm per side, nearly
    assert view.checks - before < 4000  # 400 samples, 8 probed and 200 refined (13000 when every one was bisected)


def test_a_lead_search_that_ran_out_goes_on_with_its_tree() -> None:
    """``solve_path(..., planner=p)`` continues the search ``p`` stopped, not a new one."""

    def open_point(x: float, y: float, z: float) -> bool:  # a wall at x = 5 with a 0.3 m hole
        return not (4.9 < x < 5.1 and (abs(y - 2.0) > 0.15 or abs(z - 2.0) > 0.15))

    ss = lead_setup(
        open_point, resolution=0.02, low=[0, 0, 0], high=[10, 4, 4], start=[1, 1, 1], goal=[9, 3, 3], tolerance=0.25
    )
    first, planner = solve_path(ss, WhitelistRRT, CountingCondition(fire_at=40).condition(), 0.0)
    assert first is None and 1 < planner.num_nodes
    grown, nodes = planner.iterations, planner.num_nodes
    again, same = solve_path(ss, WhitelistRRT, CountingCondition(fire_at=100000).condition(), 0.0, planner=planner)
    assert same is planner and again is not None
    assert planner.iterations > grown and planner.num_nodes > nodes  # one tree, grown further
    assert np.allclose(again[0], [1, 1, 1]) and np.linalg.norm(again[-1] - [9, 3, 3]) <= 0.25
