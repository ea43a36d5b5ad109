"""Closed-loop flight of the model under a feedback policy, forward or backward in time.

A rollout applies a policy's rotor thrusts with a zero-order hold for one
control period, integrating the model with fixed RK4 steps, exactly as the
OMPL propagator does for one control of that duration; so every recorded
segment can be re-propagated through OMPL and gives the same state.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np

from ..typed import Vector
from .model import QuadrotorModel, integrate

__all__ = ["Rollout", "fly"]


Policy = Callable[[Vector, float], Vector]
"""``policy(state, elapsed_time) -> (f1, f2, f3, f4)``; elapsed time is >= 0 in both directions."""

StopTest = Callable[[Vector, float], bool]
"""``stop(state, elapsed_time) -> bool``: end the rollout after this state."""

MotionTest = Callable[[Vector, Vector, float, Vector], bool]
"""``motion_ok(a, thrusts, duration, b) -> bool`` for the motion from ``a`` to ``b`` in forward time."""


@dataclasses.dataclass
class Rollout:
    """States and controls of a flight, in forward time order.

    Attributes
    ----------
    states : (n + 1, 13) float
        ``states[k + 1]`` is ``states[k]`` propagated with ``controls[k]`` for ``durations[k]``.
    controls : (n, 4) float
        Rotor thrusts [N].
    durations : (n,) float
        Control durations [s] (positive).
    reached : bool
        Whether the stop test fired before the time limit.
    """

    states: np.ndarray
    controls: np.ndarray
    durations: np.ndarray
    reached: bool

    @property
    def duration(self) -> float:
        """Total flight time [s]."""
        return float(self.durations.sum())


def fly(
    model: QuadrotorModel,
    policy: Policy,
    start: Vector,
    *,
    control_period: float,
    step: float,
    max_time: float,
    stop: StopTest,
    backward: bool = False,
    motion_ok: MotionTest | None = None,
) -> Rollout:
    """Fly the closed loop from ``start`` until ``stop`` fires, ``max_time`` passes or ``motion_ok`` refuses.

    Parameters
    ----------
    model : QuadrotorModel
    policy : Policy
        Feedback law evaluated at the start of each control period.
    start : (13,) float
    control_period, step : float
        Zero-order-hold period and RK4 step [s].
    max_time : float
        Time limit [s].
    stop : StopTest
    backward : bool
        Integrate backward in time; the result is still returned in forward
        time order (its last state is ``start``).
    motion_ok : MotionTest, optional
        A motion check in forward time; the rollout ends (``reached = False``)
        at the first motion it refuses.

    Returns
    -------
    Rollout
    """
    sign = -1.0 if backward else 1.0
    states = [list(start)]
    controls: list[Vector] = []
    t = 0.0
    reached = stop(states[0], 0.0)
    while not reached and t < max_time - 1e-12:
        u = policy(states[-1], t)
        nxt = integrate(model, states[-1], u, sign * control_period, step)
        if motion_ok is not None:
            a, b = (nxt, states[-1]) if backward else (states[-1], nxt)
            if not motion_ok(a, u, control_period, b):
                break
        states.append(nxt)
        controls.append(u)
        t += control_period
        reached = stop(nxt, t)
    s = np.array(states)
    u_arr = np.array(controls, dtype=float).reshape(-1, 4)
    d = np.full(len(controls), control_period)
    if backward:
        s, u_arr = s[::-1].copy(), u_arr[::-1].copy()
    return Rollout(states=s, controls=u_arr, durations=d, reached=reached)
