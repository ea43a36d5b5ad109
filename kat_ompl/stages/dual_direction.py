"""Stage 5: dual-direction planning through one narrow passage.

From the narrow state (maximum-margin pose, escape velocity ``speed * d``,
zero body rate) the model is flown forward in time under ``C_f`` and backward
in time under ``C_b`` until both ends are near-holonomic; every state and the
motion between states must be valid. Speeds are tried from the smallest up
(the paper: the escape velocity is the smallest one that works).

Departure from the paper: while the body is still inside the passage (within
``hold_distance`` of the narrow position) both controllers first hold the
narrow attitude with zero body rate and only then stabilize (``hold_distance
= 0`` is the paper's scheme). Rolling back to level at once sweeps the body
into the window's edges unless the passage is crossed very fast; holding the
roll through the passage lets the same window be crossed far slower.

The backward end is flown on until it is settled at hover (near-holonomic
measure below ``settle_tolerance``), so that the connection stage can arrive
at it (see ``connection``).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable, Sequence

import numpy as np

from ..controllers import GeometricController, quat_to_matrix
from ..model import QuadrotorModel
from ..near_hover import NearHoverSet
from ..rollout import Rollout, fly
from .view import ProblemView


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
    """Policy: hold the narrow attitude until ``hold_distance`` from the narrow position, then ``C_f``/``C_b``."""

    def __init__(self, ctrl: GeometricController, pose: np.ndarray, hold_distance: float, backward: bool) -> None:
        self.ctrl, self.backward = ctrl, backward
        self.origin = pose[:3]
        self.r_ref = quat_to_matrix(pose[3:7])
        self.hold = hold_distance
        self.released = hold_distance <= 0.0

    def __call__(self, s: Sequence[float], t: float) -> Sequence[float]:
        if not self.released and math.dist(s[:3], self.origin) >= self.hold:
            self.released = True
        if not self.released:
            return self.ctrl.hold(s, self.r_ref, backward=self.backward)
        return self.ctrl.backward(s) if self.backward else self.ctrl.forward(s)


def plan_forward_backward(
    view: ProblemView,
    model: QuadrotorModel,
    ctrl: GeometricController,
    near_hover: NearHoverSet,
    pose: np.ndarray,
    directions: Sequence[np.ndarray],
    speeds: Sequence[float],
    hold_distance: float,
    control_period: float,
    step: float,
    max_time: float,
    settle_tolerance: float,
    should_stop: Callable[[], bool],
) -> LocalPath | None:
    """Find the smallest speed in ``speeds`` whose forward and backward rollouts are valid and near-holonomic.

    At each speed the unit ``directions`` are tried in order (the escape
    direction first). Returns None when none works or ``should_stop()``
    becomes true.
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
            model, _HoldThenStabilize(ctrl, pose, hold_distance, False), s0, control_period, step,
            max_time, lambda s, t: near_hover.contains(s), valid=view.motion_valid,
        )
        if not fwd.reached:
            continue
        bwd = fly(
            model, _HoldThenStabilize(ctrl, pose, hold_distance, True), s0, control_period, step,
            max_time, lambda s, t: near_hover.measure(s) < settle_tolerance, backward=True,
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
