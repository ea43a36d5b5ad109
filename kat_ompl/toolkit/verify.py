"""Is a control path really flyable? The dynamic-consistency and clearance check.

:func:`check_path` re-flies an ``oc.PathControl`` through the problem's own
propagator and validity checker and accepts it only when

* the first state is the start state;
* every later state equals the propagation of the previous state with the
  recorded control and duration (``si.propagate``), to ``tolerance`` in
  position, velocity, attitude and body rate;
* every control is inside the control space's bounds (the rotor bounds);
* every state is valid and inside the bounds, and every motion keeps
  ``margin`` from the obstacles in continuous time, certified as in
  :mod:`kat_ompl.toolkit.certify` (the validity checker's ``clearance`` and
  the model's thrust bounds); a checker without ``clearance`` can certify no
  margin, so then states along each motion are checked for validity at most
  1 mm of body travel apart and the result says ``certified = False``;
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

from ..dynamics.limits import motion_bounds
from ..dynamics.near_hover import NearHoverSet
from ..dynamics.propagator import propagator_of
from ..dynamics.spaces import StateWriter, state_gap, state_to_array
from .capabilities import capabilities
from .certify import MotionCertifier

__all__ = ["FALLBACK_RESOLUTION", "PathCheck", "check_path"]


FALLBACK_RESOLUTION = 0.001
"""Body travel [m] between the validity checks along a motion when no margin can be certified."""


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
    certified : bool
        Whether the clearance was certified (the validity checker has ``clearance`` and the
        propagator is the package's); false means only validity was checked, at 1 mm of travel.
    margin : float
        The margin checked [m].
    min_clearance : float
        Smallest clearance measured at a checked state or sub-state [m] (an upper bound of the
        continuous minimum; ``inf`` without a clearance query).
    min_clearance_index : int
        The state (or, past it, the motion) where it was measured.
    min_clearance_time : float
        Its time from the path's start [s].
    certified_clearance : float
        Proven lower bound of the continuous clearance over the whole path [m] (0 when not certified).
    motion_clearances : tuple of float
        Smallest clearance measured along each motion, its end state included [m].
    spacing : float
        Without certification, the largest body travel between the states checked along a motion
        [m] (:data:`FALLBACK_RESOLUTION`), bounded for a body of ``body_radius``; 0 when certified.
    body_radius : float
        The body radius [m] the motions' travel was bounded with.
    """

    ok: bool
    reason: str
    max_error: float
    goal_distance: float
    certified: bool = False
    margin: float = 0.0
    min_clearance: float = math.inf
    min_clearance_index: int = -1
    min_clearance_time: float = 0.0
    certified_clearance: float = 0.0
    motion_clearances: tuple[float, ...] = ()
    spacing: float = 0.0
    body_radius: float = 0.0


def check_path(
    si: oc.SpaceInformation,
    path: oc.PathControl,
    *,
    start: Any = None,
    goal: Any = None,
    near_hover: NearHoverSet | None = None,
    margin: float = 0.0,
    body_radius: float | None = None,
    tolerance: float = 1e-4,
    should_stop: Callable[[], bool] | None = None,
) -> PathCheck:
    """Check a control path for dynamic consistency, bounds, continuous clearance and goal arrival.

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
    margin : float
        Clearance [m] every motion must keep in continuous time (0: collision-free).
    body_radius : float, optional
        Radius of a sphere around the centre holding the robot [m]; default the validity
        checker's ``body_radius`` (the package's checker has one), else 0.5.
    tolerance : float
        Largest allowed propagation mismatch.
    should_stop : callable, optional
        Polled every 8 motions (one can take a few ms among 10^5 obstacles); when it returns true
        the check ends, not ok, with the reason "interrupted" (a planner's termination condition).
    """
    if not (math.isfinite(margin) and margin >= 0):
        raise ValueError(f"check_path: margin must be finite and >= 0, got {margin!r}")
    near_hover = near_hover or NearHoverSet()
    n = path.getStateCount()
    states = [state_to_array(path.getState(i)) for i in range(n)]
    prop = propagator_of(si)
    checker = si.getStateValidityChecker()
    offers = capabilities(checker)
    has_clearance = offers.clearance
    radius = body_radius if body_radius is not None else offers.radius()
    cbounds = si.getControlSpace().getBounds()
    lo, hi = list(cbounds.low), list(cbounds.high)
    dt = si.getPropagationStepSize()
    result = si.allocState()
    scratch = si.allocState()
    worst = 0.0

    def bad(reason: str) -> PathCheck:
        return PathCheck(False, reason, worst, math.inf, margin=margin)

    write = StateWriter(scratch)

    def valid(s: Any) -> bool:
        write(s)
        return bool(si.satisfiesBounds(scratch) and si.isValid(scratch))

    def clearance(s: Any) -> float:
        write(s)
        return float(checker.clearance(scratch))

    if n == 0:
        return bad("empty path")
    if prop is None:
        return bad("no kat_ompl QuadrotorPropagator on the SpaceInformation: motions cannot be re-flown")
    certifier = MotionCertifier(
        prop.propagate_array,
        clearance if has_clearance else None,
        valid,
        motion_bounds(prop.model),
        body_radius=radius,
        margin=margin,
        fallback_resolution=FALLBACK_RESOLUTION,
        pieces=prop.propagate_pieces,
    )
    if start is not None and np.max(np.abs(states[0] - state_to_array(start))) > 1e-9:
        return bad("state 0 is not the start state")
    c_prev = certifier.state_clearance(states[0])
    if c_prev <= 0.0:
        return bad("state 0 is invalid")
    if c_prev < margin:
        return bad(f"state 0 is {c_prev:.4f} m from an obstacle, closer than the margin {margin} m")
    t = 0.0
    best, best_index, best_time = c_prev, 0, 0.0
    lowest = math.inf
    per_motion: list[float] = []
    for k in range(n - 1):
        if should_stop is not None and not k & 7 and should_stop():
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
        else:
            nxt = np.array(prop.propagate_array(states[k], thrusts, dur))
        err = state_gap(nxt, states[k + 1])
        worst = max(worst, err)
        if err > tolerance:
            return bad(f"state {k + 1} differs from the propagation of state {k} by {err:.3g}")
        c_next = certifier.state_clearance(states[k + 1])
        if c_next <= 0.0:
            return bad(f"state {k + 1} is invalid or out of bounds")
        ok, seen, lower = certifier.motion(states[k], thrusts, dur, states[k + 1], c_prev, c_next)
        if not ok:
            what = "is invalid" if min(seen, c_next) <= 0.0 else f"comes within {seen:.4f} m of an obstacle"
            return bad(
                f"the motion from state {k} to {k + 1} (t = {t:.3f} s) {what}"
                + (f", closer than the margin {margin} m" if has_clearance else "")
            )
        m = min(seen, c_next)
        per_motion.append(m)
        if m < best:
            best, best_index, best_time = m, k + 1, t + dur
        lowest = min(lowest, lower)
        t += dur
        c_prev = c_next
    dist = 0.0
    done = PathCheck(
        True,
        "",
        worst,
        0.0,
        certified=has_clearance,
        margin=margin,
        min_clearance=best,
        min_clearance_index=best_index,
        min_clearance_time=best_time,
        certified_clearance=min(lowest, c_prev) if has_clearance else 0.0,
        motion_clearances=tuple(per_motion),
        spacing=0.0 if has_clearance else FALLBACK_RESOLUTION,
        body_radius=radius,
    )
    if goal is not None:
        dist = float(goal.distanceGoal(path.getState(n - 1))) if hasattr(goal, "distanceGoal") else 0.0
        if not goal.isSatisfied(path.getState(n - 1)):
            return dataclasses.replace(
                done, ok=False, reason="the last state does not satisfy the goal", goal_distance=dist
            )
    if not near_hover.contains(states[-1]):
        return dataclasses.replace(done, ok=False, reason="the last state is not in S_holo*", goal_distance=dist)
    return dataclasses.replace(done, goal_distance=dist)
