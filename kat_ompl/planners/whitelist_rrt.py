"""White-listed goal-biased RRT: KAT's planner in holonomic space.

Guo et al., "A Kinodynamic Aggressive Trajectory Planner for Narrow Passages",
section "Planning in Holonomic Space with White-listed RRT": an RRT (LaValle,
"Planning Algorithms", 2006) whose goal-biased samples look for their nearest
neighbour only among the nodes that have not been tested against the goal yet
(the white list), so that a node that failed to connect to the goal, such as
one facing a wall, is tried once and then yields to other nodes. With
``whitelist = False`` the same code is the conventional RRT of the paper's
Table I.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any, ClassVar, Protocol

import numpy as np
import ompl.base as ob
import ompl.geometric as og
import ompl.util as ou

from ..options import ConfigurablePlanner, Options, option
from ..toolkit.nearest import NearestNeighbors, StateEmbedding, embedding_for

__all__ = ["ExtensionSampler", "WhitelistRRT", "WhitelistRRTOptions"]


_NAME = "WhitelistRRT"
_Status = ob.PlannerStatus.PlannerStatusType


@dataclasses.dataclass(frozen=True)
class WhitelistRRTOptions(Options):
    """Options of :class:`WhitelistRRT` (OMPL's names where OMPL's RRT has the same option)."""

    owner: ClassVar[str] = _NAME

    range: float = option(
        0.0,
        "maximum length of one tree extension [state-space distance]; "
        "0 = automatic, 0.2 x the space's maximum extent as in OMPL's RRT",
        0.0,
    )
    goal_bias: float = option(0.05, "probability of extending toward a goal sample instead of a uniform one", 0.0, 1.0)
    whitelist: bool = option(
        True,
        "goal-biased extensions start from the nearest node not yet tested against the goal "
        "(false: from the nearest node of the whole tree, conventional RRT)",
    )
    dynamic_domain: float = option(
        0.0,
        "sampling radius of a node whose extension failed [state-space distance]: a uniform sample farther "
        "than that from it, its nearest node, is drawn again without a motion check (dynamic-domain RRT); "
        "0 = off",
        0.0,
    )


class ExtensionSampler(Protocol):
    """A sampler that learns from the tree: told of every blocked extension, asked for the uniform samples.

    OMPL's Python bindings cannot give a space a state sampler allocator, so :meth:`WhitelistRRT.set_sampler`
    takes one instead (:class:`kat_ompl.stages.holonomic.PassageSampler` is KAT's).
    """

    def sampleUniform(self, state: ob.State) -> None: ...  # noqa: N802 (OMPL's name)

    def blocked(self, start: ob.State, target: ob.State) -> None: ...


class WhitelistRRT(ob.Planner):
    """White-listed goal-biased RRT for ``SE3StateSpace`` and ``RealVectorStateSpace`` problems.

    The loop is OMPL's ``og.RRT``: sample a state uniformly, find the nearest
    tree node, step at most ``range`` toward the sample, add the new state if
    the motion is valid and test it against the goal. When the goal bias fires
    (probability ``goal_bias``, goals that can be sampled only) the target is a
    goal sample and, with ``whitelist``, the nearest node is searched only
    among the white-listed nodes: every node is white-listed when it is added
    and taken off once it has been the start of a goal-biased extension,
    whatever the outcome. When the white list is empty the iteration samples
    uniformly instead.

    With ``dynamic_domain`` > 0 the uniform samples follow the dynamic-domain RRT (Yershova,
    Jaillet, Simeon, LaValle, "Dynamic-Domain RRTs", ICRA 2005): a node whose extension toward a
    uniform sample failed (a node facing an obstacle) gets a sampling domain of that radius, and a
    uniform sample whose nearest node lies farther than its node's radius is skipped before any
    motion check. The tree then grows along the obstacles' faces instead of testing the same
    blocked extensions again, which finds a narrow opening in a wall sooner when each test of a
    blocked point is dear (KAT's lead path with a plain ``isValid``). Goal-biased extensions are not
    restricted.

    Nearest neighbours are found in the Euclidean embedding of
    :mod:`kat_ompl.toolkit.nearest`, which is close to, but not exactly,
    ``si.distance`` on SE(3); step lengths, interpolation and motion checks use
    the space's own ``distance`` and ``interpolate``.

    Parameters
    ----------
    si : ompl.base.SpaceInformation
        Space information of an ``SE3StateSpace`` or ``RealVectorStateSpace``.
    options : WhitelistRRTOptions, optional
        Planner options; defaults to ``WhitelistRRTOptions()``.
    **overrides
        Options to change from ``options``, by name; strings are parsed as in
        :meth:`setParam`.

    Attributes
    ----------
    iterations : int
        Iterations of the sampling loop since the last :meth:`clear`.
    goal_tests : int
        Calls of the goal's satisfaction test since the last :meth:`clear`.
    goal_bias_nodes : list of int
        Ids of the tree nodes a goal-biased extension started from, in order
        (each one at most once with ``whitelist``).
    skipped : int
        Uniform samples skipped by the dynamic domain since the last :meth:`clear`.

    Raises
    ------
    KATError
        If the state space is not supported.
    OptionsError
        If an option is unknown or out of range.
    """

    # nanobind classes accept a single base ("nb_type_init(): invalid number of bases!"), so the
    # ConfigurablePlanner mixin's methods are taken over instead of inherited.
    options: WhitelistRRTOptions
    setParam = ConfigurablePlanner.setParam
    getParam = ConfigurablePlanner.getParam
    settings = ConfigurablePlanner.settings

    def __init__(self, si: ob.SpaceInformation, options: WhitelistRRTOptions | None = None, **overrides: Any) -> None:
        super().__init__(si, _NAME)
        base = WhitelistRRTOptions() if options is None else options
        self.options = base.replace(**overrides) if overrides else base
        self._embedding = embedding_for(si.getStateSpace())
        self._rng = ou.RNG()
        self._sampler: ob.StateSampler | None = None
        self._extension_sampler: ExtensionSampler | None = None
        self._samples: _UniformSamples | None = None
        self._max_distance = 0.0
        self._states: list[ob.State] = []
        self._parents: list[int] = []
        self._domain: list[float] = []  # sampling radius per node (inf: not restricted)
        self._tree = NearestNeighbors(self._embedding.dim)
        # queried only when the goal bias fires: a larger buffer, fewer rebuilds (benchmarks/nn_scaling.py)
        self._whitelist = NearestNeighbors(self._embedding.dim, buffer_factor=16.0)
        self._best_node = -1
        self._best_distance = math.inf
        self.iterations = 0
        self.goal_tests = 0
        self.goal_bias_nodes: list[int] = []
        self.skipped = 0

    def set_sampler(self, sampler: ExtensionSampler | None) -> None:
        """Take the samples that are not goal-biased from ``sampler`` (None: the space's uniform sampler).

        The sampler is also told of every extension that fails its motion check. It is kept by
        :meth:`clear`.
        """
        self._extension_sampler = sampler
        self._samples = None

    @property
    def num_nodes(self) -> int:
        """Number of nodes in the tree, start states included."""
        return len(self._states)

    @property
    def max_distance(self) -> float:
        """Extension length in use: ``range``, or the automatic value; set by :meth:`setup` and :meth:`clear`."""
        return self._max_distance

    def progress(self) -> dict[str, float]:
        """Counters of the current tree (the bindings cannot expose ``getPlannerProgressProperties``).

        Returns
        -------
        dict of str to float
            ``iterations``, ``num_nodes``, ``goal_tests``, ``goal_bias_tests``
            (goal-biased extensions), ``whitelist_size``, ``skipped`` (samples
            the dynamic domain skipped) and ``best_distance`` (smallest distance
            of a node to the goal; inf if none is known).
        """
        return {
            "iterations": float(self.iterations),
            "skipped": float(self.skipped),
            "num_nodes": float(self.num_nodes),
            "goal_tests": float(self.goal_tests),
            "goal_bias_tests": float(len(self.goal_bias_nodes)),
            "whitelist_size": float(len(self._whitelist)),
            "best_distance": self._best_distance,
        }

    def setup(self) -> None:
        """Set up the base planner, then choose the extension length."""
        super().setup()
        self._configure_range()
        whitelist = "on" if self.options.whitelist else "off"
        ou.OMPL_INFORM(
            f"{_NAME}: range {self._max_distance:g}, goal bias {self.options.goal_bias:g}, whitelist {whitelist}"
        )

    def clear(self) -> None:
        """Clear the base planner and free the tree, the white list and the counters."""
        super().clear()
        self._configure_range()
        self._sampler = None
        self._samples = None
        self._states = []
        self._parents = []
        self._domain = []
        self._tree.clear()
        self._whitelist.clear()
        self._best_node = -1
        self._best_distance = math.inf
        self.iterations = 0
        self.goal_tests = 0
        self.goal_bias_nodes = []
        self.skipped = 0

    def _configure_range(self) -> None:
        rng = self.options.range
        self._max_distance = rng if rng > 0 else 0.2 * self.getSpaceInformation().getMaximumExtent()

    def solve(self, ptc: ob.PlannerTerminationCondition | float) -> ob.PlannerStatus:
        """Grow the tree until the goal is reached or ``ptc`` says stop.

        Parameters
        ----------
        ptc : ompl.base.PlannerTerminationCondition or float
            Termination condition, checked once per iteration, or a time limit
            [s] (OMPL's ``Planner::solve(double)``, which this Python override
            hides).

        Returns
        -------
        ompl.base.PlannerStatus
            ``EXACT_SOLUTION`` if a node satisfies the goal,
            ``APPROXIMATE_SOLUTION`` (the path to the node nearest to the goal)
            otherwise, ``TIMEOUT`` if the goal gives no distance to judge
            nodes by, ``INVALID_START`` without a valid start state.
        """
        if isinstance(ptc, (int, float)):
            ptc = ob.timedPlannerTerminationCondition(float(ptc))
        self.checkValidity()
        si = self.getSpaceInformation()
        pdef = self.getProblemDefinition()
        goal = pdef.getGoal()
        goal_test = _goal_test(goal)
        pis = self.getPlannerInputStates()
        solution = -1
        solution_distance = math.inf
        start = pis.nextStart()
        while start:
            node = self._add_node(si, start, -1)
            satisfied, distance = self._test(goal_test, node)
            if satisfied and solution < 0:
                solution, solution_distance = node, distance
            start = pis.nextStart()
        if not self._states:
            ou.OMPL_WARN(f"{_NAME}: There are no valid initial states!")
            return ob.PlannerStatus(_Status.INVALID_START)
        if self._sampler is None:
            self._sampler = si.allocStateSampler()
        learner = self._extension_sampler
        sampler = self._sampler if learner is None else learner
        space = si.getStateSpace()
        sampleable = isinstance(goal, ob.GoalSampleableRegion)
        goal_bias = self.options.goal_bias
        use_whitelist = self.options.whitelist
        max_distance = self._max_distance
        domain_radius = self.options.dynamic_domain
        domain = self._domain
        embed = self._embedding.vector
        states = self._states
        if self._samples is None:
            # a sampler that learns from blocked extensions is asked one sample at a time, after them
            self._samples = _UniformSamples(si, sampler, self._embedding, 1 if learner is not None else UNIFORM_BATCH)
        samples = self._samples
        gstate = si.allocState()
        xstate = si.allocState()
        ou.OMPL_INFORM(f"{_NAME}: Starting planning with {len(states)} states already in datastructure")

        while solution < 0 and not ptc():
            self.iterations += 1
            biased = sampleable and self._rng.uniform01() < goal_bias and goal.maxSampleCount() > 0
            candidates = self._whitelist if use_whitelist else self._tree
            biased = biased and len(candidates) > 0
            if biased:
                rstate = gstate
                goal.sampleGoal(rstate)
                near = candidates.nearest(embed(rstate))
                if use_whitelist:
                    self._whitelist.remove(near)
                self.goal_bias_nodes.append(near)
            else:
                rstate, near = samples.take(self._tree)
            nstate = states[near]
            target = rstate
            d = si.distance(nstate, rstate)
            if not biased and d > domain[near]:
                self.skipped += 1
                continue
            if d > max_distance:
                space.interpolate(nstate, rstate, max_distance / d, xstate)
                target = xstate
            if si.checkMotion(nstate, target):
                node = self._add_node(si, target, near)
                satisfied, distance = self._test(goal_test, node)
                if satisfied:
                    solution, solution_distance = node, distance
            else:
                if not biased and domain_radius > 0.0:
                    domain[near] = domain_radius
                if learner is not None:
                    learner.blocked(nstate, target)

        approximate = solution < 0
        if approximate:
            solution, solution_distance = self._best_node, self._best_distance
        ou.OMPL_INFORM(
            f"{_NAME}: Created {len(states)} states in {self.iterations} iterations, "
            f"({len(self.goal_bias_nodes)} goal-biased)"
        )
        if solution < 0:
            return ob.PlannerStatus(_Status.TIMEOUT)
        path = og.PathGeometric(si)
        for node in self._branch(solution):
            path.append(states[node])
        pdef.addSolutionPath(path, approximate, solution_distance, self.getName())
        return ob.PlannerStatus(_Status.APPROXIMATE_SOLUTION if approximate else _Status.EXACT_SOLUTION)

    def _add_node(self, si: ob.SpaceInformation, state: ob.State, parent: int) -> int:
        """Copy ``state`` into the tree as a child of ``parent`` (-1 for a root); return its id."""
        copy = si.allocState()
        si.copyState(copy, state)
        node = len(self._states)
        self._states.append(copy)
        self._parents.append(parent)
        self._domain.append(math.inf)
        rows = self._embedding.rows(copy)
        self._tree.add(rows, node)
        if self._samples is not None:
            self._samples.added(rows, node)
        if self.options.whitelist:
            self._whitelist.add(rows, node)
        return node

    def _test(self, goal_test: Callable[[ob.State], tuple[bool, float]], node: int) -> tuple[bool, float]:
        """Goal test of a node: ``(satisfied, distance)``; remembers the node nearest to the goal."""
        self.goal_tests += 1
        satisfied, distance = goal_test(self._states[node])
        if distance < self._best_distance:
            self._best_distance = distance
            self._best_node = node
        return satisfied, distance

    def _branch(self, node: int) -> list[int]:
        """Node ids from the root to ``node``."""
        branch = []
        while node >= 0:
            branch.append(node)
            node = self._parents[node]
        branch.reverse()
        return branch


UNIFORM_BATCH = 64
"""Uniform samples :class:`_UniformSamples` draws at a time."""


class _UniformSamples:
    """The planner's uniform samples drawn ``batch`` at a time (:data:`UNIFORM_BATCH`), each with its nearest node.

    The nearest nodes of a batch are found in one query among the nodes of the tree when it is drawn
    (:meth:`~kat_ompl.toolkit.nearest.NearestNeighbors.nearest_many`), and a sample taken later is also
    compared with the nodes added since: each answer is the nearest node of the tree as it is when the
    sample is taken, and the samples are the sampler's, in its order. So the planner does what one
    query per sample does, without paying a kd-tree query's Python overhead for each.
    """

    def __init__(
        self, si: ob.SpaceInformation, sampler: ob.StateSampler, embedding: StateEmbedding, batch: int
    ) -> None:
        self._sampler = sampler
        self._batch = batch
        self._embedding = embedding
        self._states = [si.allocState() for _ in range(batch)]
        self._vectors = np.empty((batch, embedding.dim))
        self._near = np.empty(0, dtype=np.int64)
        self._d2 = np.empty(0)
        self._next = batch
        self._new_rows = np.empty((2 * batch, embedding.dim))  # rows of the nodes added since the draw
        self._new_ids = np.empty(2 * batch, dtype=np.int64)
        self._new = 0

    def added(self, rows: np.ndarray, node: int) -> None:
        """Note a node added to the tree after the current batch was drawn."""
        n, k = self._new, len(rows)
        if n + k > len(self._new_rows):
            self._new_rows = np.resize(self._new_rows, (2 * (n + k), self._embedding.dim))
            self._new_ids = np.resize(self._new_ids, 2 * (n + k))
        self._new_rows[n : n + k] = rows
        self._new_ids[n : n + k] = node
        self._new = n + k

    def take(self, tree: NearestNeighbors) -> tuple[ob.State, int]:
        """The next uniform sample (valid until the next batch is drawn) and the id of its nearest node in ``tree``."""
        if self._next == self._batch:
            for k, state in enumerate(self._states):
                self._sampler.sampleUniform(state)
                self._vectors[k] = self._embedding.vector(state)
            self._near, self._d2 = tree.nearest_many(self._vectors)
            self._next = 0
            self._new = 0
        k = self._next
        self._next += 1
        near = int(self._near[k])
        if self._new:
            diff = self._new_rows[: self._new] - self._vectors[k]
            d2 = np.einsum("ij,ij->i", diff, diff)
            j = int(d2.argmin())
            if d2[j] < self._d2[k]:
                near = int(self._new_ids[j])
        return self._states[k], near


def _goal_test(goal: ob.Goal) -> Callable[[ob.State], tuple[bool, float]]:
    """``state -> (satisfied, distance to goal)`` with the best API the goal's binding offers.

    Sampleable goals have ``isSatisfiedWithDistance``; goal regions give
    ``distanceGoal``; for any other goal the distance is unknown (inf), so no
    approximate solution can be judged.
    """
    if isinstance(goal, ob.GoalSampleableRegion):
        return goal.isSatisfiedWithDistance
    if isinstance(goal, ob.GoalRegion):
        return lambda state: (goal.isSatisfied(state), goal.distanceGoal(state))
    return lambda state: (goal.isSatisfied(state), math.inf)
