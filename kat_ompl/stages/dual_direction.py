"""Stage 5: dual-direction planning through one narrow passage.

From the narrow state (maximum-margin pose, escape velocity ``speed * d``,
zero body rate) the model is flown forward in time under ``C_f`` and backward
in time under ``C_b`` until both ends are near-holonomic; every state and the
motion between states must be valid. Speeds are tried in the order given (the
paper: from the smallest up, the escape velocity being the smallest one that works; KAT
gives brisk speeds first, ``escape_speeds`` in :mod:`kat_ompl.planners.kat`).

Departure from the paper: while the body is still inside the passage both
controllers first hold the narrow attitude with zero body rate, and release
it once the hover attitude (and the attitude half-way to it) would be valid
at the current position and ``release_margin`` further along the velocity;
only then do they stabilize (``hold = False`` is the paper's scheme). Rolling
back to level at once sweeps the body into the window's edges unless the
passage is crossed very fast; holding the roll through the passage lets the
same window be crossed far slower.

Both ends stop where the state is in ``S_holo*`` (the paper's test of where
a local path may end) and the robot is at least ``exit_clearance`` from the
obstacles, so that a local path always carries the robot through its passage
(a slow crossing of a level window starts in ``S_holo*`` already) and the
connection flights, which track their references to a few centimetres, meet
it away from the obstacles; the connection stage flies into the backward end
without having to meet it exactly (see ``connection``).

Every motion of both rollouts is certified with the safety margin
(:mod:`kat_ompl.toolkit.certify`). Once a speed works, ``candidates - 1`` more (speed, direction) pairs are tried,
and all the local paths that work are returned: the paper keeps the one with the largest smallest clearance
(the first that fits is by construction the one that barely fits), KAT the ones that make
the flight quickest among those with room (``kat_ompl.planners.kat``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence

import numpy as np

from ..dynamics.controllers import GeometricController
from ..dynamics.model import QUATERNION, VELOCITY
from ..dynamics.near_hover import NearHoverSet
from ..dynamics.rollout import Rollout, fly
from ..dynamics.rotations import level_quaternion, quat_to_matrix, slerp
from ..toolkit.certify import MotionCertifier
from ..toolkit.view import ProblemView
from ..typed import Vector

__all__ = ["LocalPath", "free_to_level", "local_paths"]


@dataclasses.dataclass(frozen=True)
class LocalPath:
    """A dynamically feasible local path through a passage, from near-hover to near-hover.

    Attributes
    ----------
    rollout : Rollout
        States and controls in forward time.
    narrow_index : int
        Index of the narrow state in ``rollout.states``.
    speed : float
        Norm of the escape velocity [m/s].
    direction : (3,) float
        Its direction.
    tries : int
        Speed and direction pairs tried.
    clearance : float
        Smallest clearance measured along it [m].
    """

    rollout: Rollout
    narrow_index: int
    speed: float
    direction: np.ndarray
    tries: int
    clearance: float


class _HoldThenStabilize:
    """Policy: hold the narrow attitude until ``release(state)``, then ``C_f`` (or ``C_b`` backward).

    With ``level_out`` the release turns the body level and keeps its speed instead
    (:meth:`~kat_ompl.dynamics.controllers.GeometricController.level_out`).
    """

    def __init__(
        self,
        ctrl: GeometricController,
        pose: np.ndarray,
        release: Callable[[Vector], bool] | None,
        backward: bool,
        level_out: bool = False,
    ) -> None:
        self.ctrl, self.backward, self.level_out = ctrl, backward, level_out
        self.r_ref = quat_to_matrix(pose[QUATERNION])
        self.release = release
        self.released = release is None

    def __call__(self, s: Vector, t: float) -> Vector:
        if not self.released and self.release is not None and self.release(s):
            self.released = True
        if not self.released:
            return self.ctrl.hold(s, self.r_ref, backward=self.backward)
        if self.level_out:
            return self.ctrl.level_out(s, backward=self.backward)
        return self.ctrl.backward(s) if self.backward else self.ctrl.forward(s)


def free_to_level(
    view: ProblemView,
    ctrl: GeometricController,
    look_ahead: float,
    clearance: float,
    backward: bool,
    level_out: bool = False,
) -> Callable[[Vector], bool]:
    """Release test: the hover attitude, half-way to it and the attitude the stabilizer commands are free.

    With ``level_out`` the policy after the release turns level, and the hover attitude is what it commands.

    Free here and ``look_ahead`` [m] further along the velocity; where the validity checker gives a
    clearance, free means at least ``clearance`` [m] from the obstacles (the safety margin).
    """

    def free(p: Vector, q: Vector) -> bool:
        pose = [*p, *q]
        return view.pose_valid(pose) and (not view.has_clearance or view.clearance(pose) >= clearance)

    def release(s: Vector) -> bool:
        q = s[QUATERNION]
        level = level_quaternion(q)
        half = slerp(q, level, 0.5)
        commanded = level if level_out else ctrl.stabilizing_attitude(s, backward)
        v = np.asarray(s[VELOCITY])
        here = list(s[:3])
        ahead = list(np.asarray(here) + (-look_ahead if backward else look_ahead) * v / (np.linalg.norm(v) or 1.0))
        return (
            free(here, level)
            and free(ahead, level)
            and free(here, half)
            and free(here, commanded)
            and free(ahead, commanded)
        )

    return release


class _Certified:
    """A rollout's motion test: certify with the margin and remember the smallest clearance seen."""

    def __init__(self, certifier: MotionCertifier) -> None:
        self.certifier = certifier
        self.smallest = math.inf
        self._cache: dict[tuple[float, ...], float] = {}

    def _clearance(self, s: Vector) -> float:
        key = tuple(s)
        if key not in self._cache:
            if len(self._cache) > 4:
                self._cache.clear()
            self._cache[key] = self.certifier.state_clearance(s)
        return self._cache[key]

    def __call__(self, a: Vector, u: Vector, tau: float, b: Vector) -> bool:
        c_a, c_b = self._clearance(a), self._clearance(b)
        ok, seen, _ = self.certifier.motion(a, u, tau, b, c_a, c_b)
        if ok:
            self.smallest = min(self.smallest, c_a, c_b, seen)
        return ok


def local_paths(
    view: ProblemView,
    ctrl: GeometricController,
    near_hover: NearHoverSet,
    certifier: MotionCertifier,
    pose: np.ndarray,
    directions: Sequence[np.ndarray],
    speeds: Vector,
    *,
    hold: bool,
    release_margin: float,
    control_period: float,
    step: float,
    max_time: float,
    exit_clearance: float,
    candidates: int,
    should_stop: Callable[[], bool],
    exit_level: float | None = 0.15,
    braked_entry: bool = False,
) -> list[LocalPath]:
    """The first ``candidates`` local paths through ``pose`` that work, in the order found.

    At each speed of ``speeds`` (in the order given) the unit ``directions`` are tried
    in order (the escape direction first), until ``should_stop()`` becomes true; the list is empty when
    none works (the paper keeps the one with the largest clearance, ``kat_ompl.planners.kat`` the
    quickest sequence). ``max_time`` bounds each rollout until it
    ends at a state at least ``exit_clearance`` [m] from the obstacles: with ``exit_level`` a number,
    after the hold's release the body turns level at its speed and the rollout ends once the attitude
    part of the ``S_holo*`` measure (``w_omega |W| + w_r |r - r0|``) is below ``exit_level`` (the
    flight's connection takes over at that velocity); with None, as in the paper, the stabilizers
    brake and it ends in ``S_holo*``. ``braked_entry`` brakes the backward rollout into ``S_holo*``
    whatever ``exit_level`` says (the local path is then flown into near hover and left at speed).
    """
    model = ctrl.model
    forward_at_speed = exit_level is not None
    at_speed = {False: forward_at_speed, True: forward_at_speed and not braked_entry}  # by direction: backward?
    level = math.inf if exit_level is None else exit_level

    def ends(policy: _HoldThenStabilize) -> Callable[[Vector, float], bool]:
        def done(s: Vector, t: float) -> bool:
            if not at_speed[policy.backward]:
                return near_hover.contains(s) and certifier.state_clearance(s) >= exit_clearance
            if not policy.released or certifier.state_clearance(s) < exit_clearance:
                return False
            # the flight tracks its way out of any state, but flies into a settled one
            return not policy.backward or near_hover.measure(s) - near_hover.w_v * math.hypot(*s[VELOCITY]) < level

        return done

    found: list[LocalPath] = []
    tries = 0
    for speed, direction in ((v, d) for v in speeds for d in directions):
        if should_stop() or len(found) >= candidates:
            break
        tries += 1
        s0 = np.concatenate([pose[:7], speed * direction, np.zeros(3)])
        if not view.state_valid(s0):
            break
        check = _Certified(certifier)
        release = free_to_level(view, ctrl, release_margin, certifier.margin, False, at_speed[False]) if hold else None
        policy = _HoldThenStabilize(ctrl, pose, release, False, at_speed[False])
        fwd = fly(
            model, policy, s0,
            control_period=control_period, step=step, max_time=max_time, stop=ends(policy), motion_ok=check,
        )  # fmt: skip
        if not fwd.reached:
            continue
        release = free_to_level(view, ctrl, release_margin, certifier.margin, True, at_speed[True]) if hold else None
        policy = _HoldThenStabilize(ctrl, pose, release, True, at_speed[True])
        bwd = fly(
            model, policy, s0,
            control_period=control_period, step=step, max_time=max_time, stop=ends(policy), backward=True,
            motion_ok=check,
        )  # fmt: skip
        if not bwd.reached:
            continue
        joined = Rollout(
            states=np.vstack([bwd.states, fwd.states[1:]]),
            controls=np.vstack([bwd.controls, fwd.controls]),
            durations=np.concatenate([bwd.durations, fwd.durations]),
            reached=True,
        )
        found.append(
            LocalPath(
                rollout=joined,
                narrow_index=len(bwd.states) - 1,
                speed=float(speed),
                direction=direction,
                tries=tries,
                clearance=check.smallest,
            )
        )
    return [dataclasses.replace(lp, tries=tries) for lp in found]
