"""Is a control path really flyable? The dynamic-consistency check.

:func:`check_path` re-flies an ``oc.PathControl`` through the problem's own
propagator and validity checker and accepts it only when

* the first state is the start state;
* every later state equals the propagation of the previous state with the
  recorded control and duration (``si.propagate``), to ``tolerance`` in
  position, velocity, attitude and body rate;
* every control is inside the control space's bounds (the rotor bounds);
* every state, and states along each motion no more than ``resolution``
  apart, are valid and inside the bounds;
* the last state satisfies the goal and lies in ``S_holo*``.

KAT runs it on its own output before reporting an exact solution, and the
benchmarks run it on every planner's path.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

import numpy as np
from ompl import control as oc

from ..dynamics.near_hover import NearHoverSet
from ..dynamics.propagator import propagator_of
from ..dynamics.spaces import array_to_state, state_gap, state_to_array


@dataclasses.dataclass(frozen=True)
class PathCheck:
    """Outcome of :func:`check_path`.

    Attributes
    ----------
    ok : bool
    reason : str
        Empty when ``ok``; else the first failure, naming the state index.
    max_error : float
        Largest propagation mismatch seen (see :func:`~kat_ompl.dynamics.spaces.state_gap`).
    goal_distance : float
        ``goal.distanceGoal`` of the last state (0 when no goal is given).
    """

    ok: bool
    reason: str
    max_error: float
    goal_distance: float


def check_path(
    si: oc.SpaceInformation,
    path: oc.PathControl,
    start: Any = None,
    goal: Any = None,
    near_hover: NearHoverSet | None = None,
    resolution: float = 0.02,
    tolerance: float = 1e-4,
    should_stop: Callable[[], bool] | None = None,
) -> PathCheck:
    """Check a control path for dynamic consistency, bounds, validity and goal arrival.

    Parameters
    ----------
    si : ompl.control.SpaceInformation
    path : ompl.control.PathControl
    start : OMPL state, optional
        Expected first state.
    goal : ompl.base.Goal, optional
        Must be satisfied by the last state.
    near_hover : NearHoverSet, optional
        The last state must lie in it (default: ``NearHoverSet()``).
    resolution : float
        Largest spacing [m] of the states checked along each motion. They are
        propagated with the package's propagator when one is attached to
        ``si`` (:func:`~kat_ompl.dynamics.propagator.attach`), else interpolated.
    tolerance : float
        Largest allowed propagation mismatch.
    should_stop : callable, optional
        Polled every 64 states; when it returns true the check ends, not ok,
        with the reason "interrupted" (a planner's termination condition).
    """
    near_hover = near_hover or NearHoverSet()
    n = path.getStateCount()
    states = [state_to_array(path.getState(i)) for i in range(n)]
    prop = propagator_of(si)
    cbounds = si.getControlSpace().getBounds()
    lo, hi = list(cbounds.low), list(cbounds.high)
    dt = si.getPropagationStepSize()
    result = si.allocState()
    scratch = si.allocState()
    worst = 0.0

    def bad(reason: str) -> PathCheck:
        return PathCheck(False, reason, worst, math.inf)

    def valid(s: np.ndarray) -> bool:
        array_to_state(s, scratch)
        return bool(si.satisfiesBounds(scratch) and si.isValid(scratch))

    if n == 0:
        return bad("empty path")
    if start is not None and np.max(np.abs(states[0] - state_to_array(start))) > 1e-9:
        return bad("state 0 is not the start state")
    if not valid(states[0]):
        return bad("state 0 is invalid")
    for k in range(n - 1):
        if should_stop is not None and not k & 63 and should_stop():
            return bad("interrupted")
        u = path.getControl(k)
        dur = path.getControlDuration(k)
        thrusts = [u[i] for i in range(4)]
        if any(not (lo[i] - 1e-12 <= thrusts[i] <= hi[i] + 1e-12) for i in range(4)):
            return bad(f"control {k} {thrusts} is outside the bounds {lo}..{hi}")
        steps = round(dur / dt)
        if steps >= 1 and abs(steps * dt - dur) < 1e-9:
            si.propagate(path.getState(k), u, steps, result)
            nxt = state_to_array(result)
        elif prop is not None:
            nxt = np.array(prop.propagate_array(states[k], thrusts, dur))
        else:
            return bad(f"duration {dur} of control {k} is not a whole number of propagation steps")
        err = state_gap(nxt, states[k + 1])
        worst = max(worst, err)
        if err > tolerance:
            return bad(f"state {k + 1} differs from the propagation of state {k} by {err:.3g}")
        sweep = max(np.linalg.norm(states[k][7:10]), np.linalg.norm(states[k + 1][7:10])) * dur
        sub = max(1, math.ceil(sweep / resolution))
        s = states[k]
        for j in range(1, sub):
            s = (
                np.array(prop.propagate_array(s, thrusts, dur / sub))
                if prop is not None
                else states[k] + (states[k + 1] - states[k]) * (j / sub)
            )
            if not valid(s):
                return bad(f"the motion from state {k} to {k + 1} is invalid")
        if not valid(states[k + 1]):
            return bad(f"state {k + 1} is invalid or out of bounds")
    dist = 0.0
    if goal is not None:
        dist = float(goal.distanceGoal(path.getState(n - 1))) if hasattr(goal, "distanceGoal") else 0.0
        if not goal.isSatisfied(path.getState(n - 1)):
            return PathCheck(False, "the last state does not satisfy the goal", worst, dist)
    if not near_hover.contains(states[-1]):
        return PathCheck(False, "the last state is not in S_holo*", worst, dist)
    return PathCheck(True, "", worst, dist)
