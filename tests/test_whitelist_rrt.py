"""WhitelistRRT: solves SE(3) problems, runs in Benchmark, white list semantics, options, timing."""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable
from pathlib import Path

import numpy as np
import ompl.base as ob
import ompl.geometric as og
import ompl.util as ou
import pytest

from kat_ompl.errors import KATError, OptionsError
from kat_ompl.planners.whitelist_rrt import UNIFORM_BATCH, WhitelistRRT, WhitelistRRTOptions, _UniformSamples
from kat_ompl.toolkit.nearest import NearestNeighbors, embedding_for

from .conftest import CountingCondition, benchmark_log

Status = ob.PlannerStatus.PlannerStatusType
START = (-1.5, 0.0, 0.0)
GOAL = (1.5, 0.0, 0.0)


def free(state: ob.State) -> bool:
    return True


def box_between(state: ob.State) -> bool:
    """A 1 x 3 x 3 box centred between start and goal, leaving 0.5 gaps to the bounds."""
    return not (abs(state.getX()) < 0.5 and abs(state.getY()) < 1.5 and abs(state.getZ()) < 1.5)


def shell_around_goal(state: ob.State) -> bool:
    """A closed, 0.4 thick cubic shell around the goal: the goal cannot be reached."""
    d = max(abs(state.getX() - GOAL[0]), abs(state.getY() - GOAL[1]), abs(state.getZ() - GOAL[2]))
    return not 0.2 <= d <= 0.6


def se3_setup(valid: Callable[[ob.State], bool]) -> og.SimpleSetup:
    space = ob.SE3StateSpace()
    bounds = ob.RealVectorBounds(3)
    bounds.setLow(-2)
    bounds.setHigh(2)
    space.setBounds(bounds)
    ss = og.SimpleSetup(space)
    ss.setStateValidityChecker(valid)
    start, goal = space.allocState(), space.allocState()
    start.setXYZ(*START)
    start.rotation().setIdentity()
    goal.setXYZ(*GOAL)
    goal.rotation().setIdentity()
    ss.setStartAndGoalStates(start, goal, 0.05)
    return ss


def with_planner(ss: og.SimpleSetup, **options: object) -> WhitelistRRT:
    planner = WhitelistRRT(ss.getSpaceInformation(), **options)
    ss.setPlanner(planner)
    return planner


def xyz(state: ob.State) -> tuple[float, float, float]:
    return state.getX(), state.getY(), state.getZ()


def assert_valid_solution(ss: og.SimpleSetup) -> og.PathGeometric:
    path = ss.getSolutionPath()
    si = ss.getSpaceInformation()
    assert path.getStateCount() >= 2
    assert path.check()
    states = [path.getState(i) for i in range(path.getStateCount())]
    assert all(si.isValid(s) for s in states)
    assert all(si.checkMotion(a, b) for a, b in zip(states[:-1], states[1:], strict=True))
    assert xyz(states[0]) == pytest.approx(START)
    assert ss.getProblemDefinition().getGoal().isSatisfied(states[-1])
    return path


@pytest.mark.parametrize("valid", [free, box_between], ids=["free", "box"])
@pytest.mark.parametrize("whitelist", [True, False])
def test_solves_se3_problems(valid: Callable[[ob.State], bool], whitelist: bool) -> None:
    ss = se3_setup(valid)
    planner = with_planner(ss, whitelist=whitelist)
    status = ss.solve(10.0)
    assert status.getStatus() == Status.EXACT_SOLUTION
    assert ss.haveExactSolutionPath()
    path = assert_valid_solution(ss)
    if valid is box_between:  # the straight line is blocked
        assert any(abs(s.getY()) >= 1.5 or abs(s.getZ()) >= 1.5 for s in path.getStates())
    progress = planner.progress()
    assert progress["num_nodes"] == planner.num_nodes >= path.getStateCount()
    assert progress["goal_tests"] == planner.goal_tests == planner.num_nodes  # every node once, start included
    assert planner.iterations >= planner.num_nodes - 1
    assert progress["best_distance"] <= 0.05  # inside the goal region (threshold 0.05)


def test_solves_real_vector_goal_region_without_goal_bias() -> None:
    space = ob.RealVectorStateSpace(2)
    space.setBounds(0, 1)

    class Corner(ob.GoalRegion):
        def __init__(self, si: ob.SpaceInformation) -> None:
            super().__init__(si)
            self.setThreshold(0.05)

        def distanceGoal(self, state: ob.State) -> float:  # noqa: N802 (OMPL's name)
            return math.hypot(state[0] - 0.9, state[1] - 0.9)

    ss = og.SimpleSetup(space)
    ss.setStateValidityChecker(lambda s: not (0.4 < s[0] < 0.6 and s[1] < 0.8))
    start = space.allocState()
    start[0], start[1] = 0.1, 0.1
    ss.setStartState(start)
    ss.setGoal(Corner(ss.getSpaceInformation()))
    planner = with_planner(ss, goal_bias=0.5)
    assert ss.solve(5.0).getStatus() == Status.EXACT_SOLUTION
    last = ss.getSolutionPath().getState(ss.getSolutionPath().getStateCount() - 1)
    assert math.hypot(last[0] - 0.9, last[1] - 0.9) <= 0.05
    assert planner.goal_bias_nodes == []  # a goal region cannot be sampled: no goal-biased extension


def goal_bias_run(whitelist: bool, iterations: int = 2000) -> WhitelistRRT:
    """A run of a fixed number of iterations (the planner polls its condition once per iteration)."""
    ss = se3_setup(shell_around_goal)
    planner = with_planner(ss, whitelist=whitelist, goal_bias=0.5)
    ss.setup()
    planner.solve(CountingCondition(fire_at=iterations).condition())
    return planner


def test_whitelisted_nodes_are_tested_against_the_goal_once() -> None:
    planner = goal_bias_run(whitelist=True)
    tests = Counter(planner.goal_bias_nodes)
    assert len(tests) > 50
    assert max(tests.values()) == 1
    # every test takes exactly its node off the list; all other nodes are still on it
    assert planner.progress()["whitelist_size"] == planner.num_nodes - len(planner.goal_bias_nodes)


def test_without_whitelist_blocked_nodes_are_retested() -> None:
    planner = goal_bias_run(whitelist=False)
    tests = Counter(planner.goal_bias_nodes)
    assert max(tests.values()) > 1
    assert planner.progress()["whitelist_size"] == 0


def solution_coordinates(seed: int) -> list[tuple[float, float, float, float, float, float, float]]:
    ou.RNG.setSeed(seed)
    ss = se3_setup(box_between)
    with_planner(ss)
    assert ss.solve(10.0).getStatus() == Status.EXACT_SOLUTION
    out = []
    for s in ss.getSolutionPath().getStates():
        r = s.rotation()
        out.append((s.getX(), s.getY(), s.getZ(), r.w, r.x, r.y, r.z))
    return out


def test_same_seed_gives_the_same_path() -> None:
    first = solution_coordinates(42)
    assert solution_coordinates(42) == first
    assert solution_coordinates(43) != first


def test_short_time_limit_returns_on_time_with_an_approximate_solution() -> None:
    ss = se3_setup(shell_around_goal)
    with_planner(ss)
    ss.setup()
    deadline = CountingCondition(fire_at=3000)
    status = ss.getPlanner().solve(deadline.condition())
    assert deadline.polls >= deadline.fire_at and deadline.polls_after_firing < 5
    assert status.getStatus() == Status.APPROXIMATE_SOLUTION
    pdef = ss.getProblemDefinition()
    assert pdef.hasApproximateSolution() and not pdef.hasExactSolution()
    assert pdef.getSolutionDifference() > 0.6  # outside the shell
    path = ss.getSolutionPath()
    assert path.check() and xyz(path.getState(0)) == pytest.approx(START)


def test_direct_solve_with_a_time_limit_and_invalid_start() -> None:
    ss = se3_setup(lambda s: s.getX() > -1.0)  # the start (x = -1.5) is invalid
    planner = with_planner(ss)
    ss.setup()
    assert planner.solve(0.1).getStatus() == Status.INVALID_START
    assert planner.num_nodes == 0


def test_runs_in_benchmark_next_to_rrt(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)  # Benchmark writes .console files into the working folder
    ss = se3_setup(box_between)
    si = ss.getSpaceInformation()
    text = benchmark_log(ss, [WhitelistRRT(si), og.RRT(si)], tmp_path / "whitelist.log", max_time=2.0, runs=2)
    assert "geometric_WhitelistRRT" in text and "geometric_RRT" in text
    runs = text.split("geometric_WhitelistRRT\n", 1)[1].split("\n.\n", 1)[0]
    run_lines = [line for line in runs.splitlines() if line.count(";") > 10]
    assert len(run_lines) == 2


def test_setup_sets_the_automatic_range_and_clear_resets() -> None:
    ss = se3_setup(box_between)
    planner = with_planner(ss)
    ss.setup()
    assert planner.max_distance == pytest.approx(0.2 * ss.getSpaceInformation().getMaximumExtent())
    planner.setParam("range", "0.5")
    assert planner.max_distance == 0.5 and planner.getParam("range") == "0.5"
    ss.solve(10.0)
    assert planner.num_nodes > 0
    planner.clear()
    assert planner.progress() == {
        "iterations": 0.0,
        "num_nodes": 0.0,
        "goal_tests": 0.0,
        "goal_bias_tests": 0.0,
        "whitelist_size": 0.0,
        "skipped": 0.0,
        "best_distance": math.inf,
    }


def test_set_and_get_params_as_strings() -> None:
    planner = WhitelistRRT(se3_setup(free).getSpaceInformation(), WhitelistRRTOptions(goal_bias=0.1), range=0.3)
    assert planner.options == WhitelistRRTOptions(range=0.3, goal_bias=0.1, whitelist=True)
    planner.setParam("goal_bias", "0.25")
    planner.setParam("whitelist", "false")
    assert planner.getParam("goal_bias") == "0.25" and planner.getParam("whitelist") == "false"
    assert planner.settings() == {"range": 0.3, "goal_bias": 0.25, "whitelist": False, "dynamic_domain": 0.0}


@pytest.mark.parametrize("radius", [0.0, 0.5])
def test_a_dynamic_domain_skips_samples_beyond_a_blocked_node_without_a_check(radius: float) -> None:
    """The start is shut in a 0.3 m ball: once its extensions fail, far samples cost no validity check."""
    calls = []

    def pocket(state: ob.State) -> bool:
        calls.append(1)
        return (state.getX() - START[0]) ** 2 + state.getY() ** 2 + state.getZ() ** 2 < 0.3**2

    ss = se3_setup(pocket)
    planner = with_planner(ss, dynamic_domain=radius)
    ss.setup()
    planner.solve(CountingCondition(fire_at=2000).condition())
    assert planner.iterations == 1999 and not ss.haveExactSolutionPath()
    if radius == 0.0:
        assert planner.skipped == 0 and len(calls) >= planner.iterations  # every extension is checked
    else:
        assert planner.skipped > 0.9 * planner.iterations
        assert len(calls) < 0.2 * planner.iterations


@pytest.mark.parametrize(
    ("make", "name"),
    [
        (lambda si: WhitelistRRTOptions(goal_bias=1.5), "goal_bias"),
        (lambda si: WhitelistRRT(si, range=-1.0), "range"),
        (lambda si: WhitelistRRT(si, goal_biass=0.1), "goal_biass"),
        (lambda si: WhitelistRRT(si).setParam("goal_bias", "abc"), "goal_bias"),
        (lambda si: WhitelistRRT(si).setParam("whitelist", "maybe"), "whitelist"),
    ],
)
def test_bad_options_name_the_option(make: Callable[[ob.SpaceInformation], object], name: str) -> None:
    si = se3_setup(free).getSpaceInformation()
    with pytest.raises(OptionsError, match=name):
        make(si)


def test_unsupported_space_is_refused() -> None:
    si = ob.SpaceInformation(ob.SE2StateSpace())
    with pytest.raises(KATError, match="SE2StateSpace"):
        WhitelistRRT(si)


def test_a_set_sampler_draws_the_samples_and_hears_of_every_blocked_extension() -> None:
    space = ob.RealVectorStateSpace(3)
    space.setBounds(-2, 2)
    ss = og.SimpleSetup(space)
    ss.setStateValidityChecker(lambda s: not (abs(s[0]) < 0.5 and abs(s[1]) < 1.5 and abs(s[2]) < 1.5))
    start, goal = space.allocState(), space.allocState()
    for i in range(3):
        start[i], goal[i] = START[i], GOAL[i]
    ss.setStartAndGoalStates(start, goal, 0.05)
    si = ss.getSpaceInformation()

    class Recorder:
        def __init__(self) -> None:
            self.uniform = si.allocStateSampler()
            self.samples = 0
            self.blocked_motions: list[tuple[tuple[float, ...], tuple[float, ...]]] = []

        def sampleUniform(self, state: ob.State) -> None:  # noqa: N802 (OMPL's name)
            self.samples += 1
            self.uniform.sampleUniform(state)

        def blocked(self, a: ob.State, b: ob.State) -> None:
            assert not si.checkMotion(a, b)
            self.blocked_motions.append((tuple(a[i] for i in range(3)), tuple(b[i] for i in range(3))))

    recorder = Recorder()
    planner = with_planner(ss, goal_bias=0.0)
    planner.set_sampler(recorder)
    ss.setup()
    planner.solve(CountingCondition(fire_at=300).condition())
    assert recorder.samples == planner.iterations  # no goal bias: every iteration draws from it
    grown = planner.num_nodes - 1  # the start is not an extension
    assert recorder.blocked_motions and len(recorder.blocked_motions) == planner.iterations - grown
    planner.set_sampler(None)
    before = recorder.samples
    planner.clear()
    planner.solve(CountingCondition(fire_at=50).condition())
    assert recorder.samples == before  # back on the space's own sampler


def test_samples_drawn_ahead_get_the_nearest_node_of_the_tree_as_it_is_when_taken() -> None:
    """Nodes added between a batch's draw and a sample's turn are compared too; the samples are the sampler's."""
    ss = se3_setup(free)
    si = ss.getSpaceInformation()
    si.setup()
    embedding = embedding_for(si.getStateSpace())
    tree = NearestNeighbors(embedding.dim, min_buffer=8)
    ou.RNG.setSeed(5)
    samples = _UniformSamples(si, si.allocStateSampler(), embedding, UNIFORM_BATCH)
    ou.RNG.setSeed(5)
    reference, expected = si.allocStateSampler(), si.allocState()
    nodes: list[ob.State] = []

    def add(state: ob.State) -> None:
        copy = si.allocState()
        si.copyState(copy, state)
        nodes.append(copy)
        rows = embedding.rows(copy)
        tree.add(rows, len(nodes) - 1)
        samples.added(rows, len(nodes) - 1)

    start = si.allocState()
    start.setXYZ(*START)
    start.rotation().setIdentity()
    add(start)
    for k in range(3 * UNIFORM_BATCH + 5):
        state, near = samples.take(tree)
        reference.sampleUniform(expected)
        assert xyz(state) == xyz(expected)
        v = embedding.vector(state)
        brute = min(range(len(nodes)), key=lambda i: float(((embedding.rows(nodes[i]) - v) ** 2).sum(axis=1).min()))
        assert near == brute
        if k % 3:
            add(state)  # as an extension that succeeded: the later samples of the batch must see it
        if k == 10:  # many nodes within one batch (goal-biased extensions draw no uniform sample)
            for x in np.linspace(-1.9, 1.9, UNIFORM_BATCH):
                extra = si.allocState()
                extra.setXYZ(float(x), -float(x), 0.5)
                extra.rotation().setIdentity()
                add(extra)
    assert len(samples._new_rows) > 2 * UNIFORM_BATCH  # the store of new rows grew within a batch
