"""Stage 5: dual-direction planning through one narrow passage.

From the narrow state (maximum-margin pose, escape velocity ``speed * d``,
zero body rate) the model is flown forward in time under ``C_f`` and backward
in time under ``C_b`` until both ends are near-holonomic; every state and the
motion between states must be valid. Speeds are tried from the smallest up
(the paper: the escape velocity is the smallest one that works).

Departure from the paper: while the body is still inside the passage both
controllers first hold the narrow attitude with zero body rate, and release
it once the hover attitude (and the attitude half-way to it) would be valid
at the current position and ``release_margin`` further along the velocity;
only then do they stabilize (``hold = False`` is the paper's scheme). Rolling
back to level at once sweeps the body into the window's edges unless the
passage is crossed very fast; holding the roll through the passage lets the
same window be crossed far slower.

The backward end is flown on until it is settled at hover (near-holonomic
measure below ``settle_tolerance``), so that the connection stage can arrive
at it (see ``connection``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence

import numpy as np

from ..dynamics.controllers import GeometricController
from ..dynamics.model import QuadrotorModel
from ..dynamics.near_hover import NearHoverSet
from ..dynamics.rollout import Rollout, fly
from ..dynamics.rotations import level_quaternion, quat_to_matrix, slerp
from ..planning.view import ProblemView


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
    """

    rollout: Rollout
    narrow_index: int
    speed: float
    direction: np.ndarray
    tries: int


class _HoldThenStabilize:
    """Policy: hold the narrow attitude until ``release(state)``, then ``C_f`` (or ``C_b`` backward)."""

    def __init__(
        self,
        ctrl: GeometricController,
        pose: np.ndarray,
        release: Callable[[Sequence[float]], bool] | None,
        backward: bool,
    ) -> None:
        self.ctrl, self.backward = ctrl, backward
        self.r_ref = quat_to_matrix(pose[3:7])
        self.release = release
        self.released = release is None

    def __call__(self, s: Sequence[float], t: float) -> Sequence[float]:
        if not self.released and self.release is not None and self.release(s):
            self.released = True
        if not self.released:
            return self.ctrl.hold(s, self.r_ref, backward=self.backward)
        return self.ctrl.backward(s) if self.backward else self.ctrl.forward(s)


def free_to_level(view: ProblemView, margin: float, backward: bool) -> Callable[[Sequence[float]], bool]:
    """Release test: the hover attitude, and half-way to it, are valid here and ``margin`` further on."""

    def release(s: Sequence[float]) -> bool:
        q = s[3:7]
        level = level_quaternion(q)
        half = slerp(q, level, 0.5)
        v = np.asarray(s[7:10])
        ahead = np.asarray(s[:3]) + (-margin if backward else margin) * v / (np.linalg.norm(v) or 1.0)
        return (
            view.pose_valid([*s[:3], *level]) and view.pose_valid([*ahead, *level]) and view.pose_valid([*s[:3], *half])
        )

    return release


def plan_forward_backward(
    view: ProblemView,
    model: QuadrotorModel,
    ctrl: GeometricController,
    near_hover: NearHoverSet,
    pose: np.ndarray,
    directions: Sequence[np.ndarray],
    speeds: Sequence[float],
    hold: bool,
    release_margin: float,
    control_period: float,
    step: float,
    max_time: float,
    settle_tolerance: float,
    settle_time: float,
    should_stop: Callable[[], bool],
) -> LocalPath | None:
    """Find the smallest speed in ``speeds`` whose forward and backward rollouts are valid and near-holonomic.

    At each speed the unit ``directions`` are tried in order (the escape
    direction first). Returns None when none works or ``should_stop()``
    becomes true. ``max_time`` bounds each rollout until it is near-holonomic;
    the backward one has ``settle_time`` more to settle.
    """
    tries = 0
    for speed, direction in ((v, d) for v in speeds for d in directions):
        tries += 1
        if should_stop():
            return None
        s0 = np.concatenate([pose[:7], speed * direction, np.zeros(3)])
        if not view.state_valid(s0):
            return None
        fwd = fly(
            model,
            _HoldThenStabilize(ctrl, pose, free_to_level(view, release_margin, False) if hold else None, False),
            s0,
            control_period,
            step,
            max_time,
            lambda s, t: near_hover.contains(s),
            valid=view.motion_valid,
        )
        if not fwd.reached:
            continue
        bwd = fly(
            model,
            _HoldThenStabilize(ctrl, pose, free_to_level(view, release_margin, True) if hold else None, True),
            s0,
            control_period,
            step,
            max_time + settle_time,
            lambda s, t: near_hover.measure(s) < settle_tolerance,
            backward=True,
            valid=view.motion_valid,
        )
        if not bwd.reached:
            continue
        joined = Rollout(
            states=np.vstack([bwd.states, fwd.states[1:]]),
            controls=np.vstack([bwd.controls, fwd.controls]),
            durations=np.concatenate([bwd.durations, fwd.durations]),
            reached=True,
        )
        return LocalPath(
            rollout=joined, narrow_index=len(bwd.states) - 1, speed=float(speed), direction=direction, tries=tries
        )
    return None
